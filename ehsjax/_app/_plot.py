"""Matplotlib figures shared by the CLI and the notebooks (analogues of Figs. 2-9).

Every axis has units; legends name the controller and the preset; the paper's
reported error levels are drawn where they apply.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg") if matplotlib.get_backend().lower() in ("", "agg") else None
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .._designs import PAPER_REPORTED as PAPER_LEVELS  # noqa: E402

LABELS = {
    "pid": "PID",
    "bsc": "BSC (full state)",
    "proposed": "proposed (as printed)",
    "proposed-limited": "proposed (limited virtual controls)",
    "proposed-revised": "proposed (limited, step-3 width 125 N)",
}
COLORS = {"pid": "tab:green", "bsc": "tab:blue", "proposed": "tab:red", "proposed-limited": "tab:orange", "proposed-revised": "tab:purple"}


def _label(name, preset):
    return f"{LABELS.get(name, name)} [{preset}]"


def _valid(sim):
    ok = np.all(np.isfinite(sim.x), axis=1)
    return ok


def fig_tracking(sims: dict, preset: str):
    """Fig. 2: position and tracking error."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    first = next(iter(sims.values()))
    a1.plot(first.t, first.x1d, "k--", lw=1, label="reference $x_{1d}$")
    for name, s in sims.items():
        ok = _valid(s)
        a1.plot(s.t[ok], s.x[ok, 0], color=COLORS.get(name), lw=1, label=_label(name, preset))
        a2.plot(s.t_metric, s.error_metric, color=COLORS.get(name), lw=0.8, label=_label(name, preset))
    for name, lvl in PAPER_LEVELS.items():
        if name in sims:
            a2.axhline(lvl, color=COLORS[name], ls=":", lw=1, label=f"paper's {LABELS[name]} level +-{lvl:g} m")
            a2.axhline(-lvl, color=COLORS[name], ls=":", lw=1)
    a1.set_ylabel("position $x_1$ [m]")
    a2.set_ylabel("error $x_1 - x_{1d}$ [m]")
    a2.set_xlabel("time [s]")
    a2.set_yscale("symlog", linthresh=1e-6)
    a1.legend(fontsize=7)
    a2.legend(fontsize=6, ncol=2)
    a1.set_title("Tracking (cf. Fig. 2)")
    fig.tight_layout()
    return fig


def _state_fig(sims, preset, idx, ylabel, title, est_key=None):
    fig, ax = plt.subplots(figsize=(8, 4))
    for name, s in sims.items():
        ok = _valid(s)
        xs = s.extra["x_sf"] if s.extra else None
        val = xs[:, idx] if xs is not None else s.x[:, idx]
        ax.plot(s.t[ok], val[ok], color=COLORS.get(name), lw=1, label=_label(name, preset) + " actual")
        if "xhat" in s.diagnostics:
            ax.plot(s.t[ok], s.diagnostics["xhat"][ok, idx], color=COLORS.get(name), lw=1, ls="--",
                    label=_label(name, preset) + " estimate")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def fig_velocity(sims, preset):
    """Fig. 3: velocity `x2`."""
    return _state_fig(sims, preset, 1, "velocity $x_2$ [m/s]", "Velocity (cf. Fig. 3)")


def fig_force(sims, preset):
    """Fig. 4: load force `x3 = A1 P1 - A2 P2`."""
    return _state_fig(sims, preset, 2, "load force $x_3$ [N]", "Load force (cf. Fig. 4)")


def fig_control(sims, preset):
    """Fig. 5: control input."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6))
    for name, s in sims.items():
        ok = np.isfinite(s.u_metric)
        a1.plot(s.t_metric[ok], s.u_metric[ok], color=COLORS.get(name), lw=0.8, label=_label(name, preset))
        sel = ok & (s.t_metric <= 0.1)
        a2.plot(s.t_metric[sel], s.u_metric[sel], color=COLORS.get(name), lw=0.8)
    a1.set_ylabel("u [V]")
    a1.set_yscale("symlog", linthresh=1.0)
    a2.set_ylabel("u [V], first 0.1 s")
    a2.set_yscale("symlog", linthresh=1.0)
    a2.set_xlabel("time [s]")
    a1.set_title("Control input (cf. Fig. 5)")
    a1.legend(fontsize=7)
    fig.tight_layout()
    return fig


def fig_estimates(sim, name, preset):
    """Fig. 6: actual vs estimated states of (1)."""
    n = sim.diagnostics["xhat"].shape[1]
    fig, axes = plt.subplots(n - 1, 1, figsize=(8, 2.6 * (n - 1)), sharex=True)
    axes = np.atleast_1d(axes)
    ok = _valid(sim)
    units = ["m", "m/s", "N", "units of $x_4$"]
    for k in range(1, n):
        ax = axes[k - 1]
        ax.plot(sim.t[ok], sim.extra["x_sf"][ok, k], "k", lw=1, label=f"actual $x_{k + 1}$")
        ax.plot(sim.t[ok], sim.diagnostics["xhat"][ok, k], "r-.", lw=1, label=f"estimate $\\hat x_{k + 1}$")
        ax.set_ylabel(f"$x_{k + 1}$ [{units[k] if k < len(units) else ''}]")
        ax.legend(fontsize=7)
    axes[0].set_title(f"Actual vs estimated states (cf. Fig. 6) - {_label(name, preset)}")
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    return fig


def fig_theta(sim, name, preset):
    """Fig. 7: norm estimates `theta_hat_k` for the steps with a network."""
    th = sim.diagnostics["theta_hat"]
    steps = [k for k in range(th.shape[1]) if np.nanmax(np.abs(th[:, k])) > 0]
    fig, axes = plt.subplots(len(steps), 1, figsize=(8, 2.6 * len(steps)), sharex=True)
    axes = np.atleast_1d(axes)
    ok = _valid(sim)
    for ax, k in zip(axes, steps, strict=True):
        ax.plot(sim.t[ok], th[ok, k], lw=1)
        ax.set_ylabel(f"$\\hat\\theta_{k + 1}$ [-]")
    axes[0].set_title(f"Norm estimates (cf. Fig. 7) - {_label(name, preset)}")
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    return fig


def fig_positive_part(sim, name, preset):
    """Fig. 8: positive part `0.5 theta_hat phi^T phi` and `phi_hat` per network step."""
    pp, ph = sim.diagnostics["positive_part"], sim.diagnostics["phi_hat"]
    steps = [k for k in range(pp.shape[1]) if np.nanmax(np.abs(pp[:, k])) > 0]
    fig, axes = plt.subplots(len(steps), 1, figsize=(8, 2.6 * len(steps)), sharex=True)
    axes = np.atleast_1d(axes)
    ok = _valid(sim)
    units = {1: "m/s$^2$", 2: "N/s"}
    for ax, k in zip(axes, steps, strict=True):
        ax.plot(sim.t[ok], pp[ok, k], "b", lw=1, label="positive part $0.5\\hat\\theta\\varphi^T\\varphi$")
        ax.plot(sim.t[ok], ph[ok, k], "r-.", lw=1, label="$\\hat\\phi$")
        ax.set_ylabel(f"step {k + 1} [{units.get(k, '')}]")
        ax.legend(fontsize=7)
    axes[0].set_title(f"Positive part and lumped estimate (cf. Fig. 8) - {_label(name, preset)}")
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    return fig


def fig_approximation(sim, name, preset):
    """Fig. 9: `positive part + phi_hat` against the true `f_k + d_k + (g_k - g_k^known) x_{k+1}`."""
    pp, ph = sim.diagnostics["positive_part"], sim.diagnostics["phi_hat"]
    f = sim.extra["f_true"]
    target = sim.extra["lumped_true"] + pp
    steps = [k for k in range(pp.shape[1]) if np.nanmax(np.abs(pp[:, k])) > 0]
    fig, axes = plt.subplots(len(steps), 1, figsize=(8, 2.8 * len(steps)), sharex=True)
    axes = np.atleast_1d(axes)
    ok = _valid(sim)
    units = {1: "m/s$^2$", 2: "N/s"}
    n = pp.shape[1]
    for ax, k in zip(axes, steps, strict=True):
        nxt = "u" if k == n - 1 else f"x_{k + 2}"
        ax.plot(sim.t[ok], f[ok, k], "k", lw=1, label=f"true $f_{k + 1}$")
        ax.plot(sim.t[ok], target[ok, k], "g", lw=0.8, alpha=0.7,
                label=f"true $f_{k + 1} + d_{k + 1} + (g_{k + 1} - g^{{known}}_{k + 1}){nxt}$")
        ax.plot(sim.t[ok], pp[ok, k] + ph[ok, k], "r-.", lw=1, label="estimate: positive part + $\\hat\\phi$")
        ax.set_ylabel(f"step {k + 1} [{units.get(k, '')}]")
        ax.legend(fontsize=7)
    axes[0].set_title(f"Approximation of the unknown dynamics (cf. Fig. 9) - {_label(name, preset)}")
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    return fig


def fig_sweep(res, metric: str = "rms_error_steady", margin: str | None = "observer_upper_bound"):
    """Heatmap of a metric over the first two swept parameters (failures hatched),
    with the zero level of a (72) margin overlaid when it is available (default: the
    best-Q ceiling of the observer condition; per-step margins such as `omega` are
    2-D arrays and are overlaid for their worst step)."""
    names = list(res.params)
    val = np.log10(np.where(np.isfinite(res.metrics[metric]), res.metrics[metric], np.nan))
    fig, ax = plt.subplots(figsize=(7, 5))
    if len(names) == 1:
        x = res.params[names[0]]
        ax.semilogy(x, res.metrics[metric], "o-")
        ax.set_xlabel(names[0])
        ax.set_ylabel(f"{metric} [m]")
    else:
        xs, ys = np.unique(res.params[names[0]]), np.unique(res.params[names[1]])
        if len(xs) * len(ys) == res.n:
            Z = np.full((len(ys), len(xs)), np.nan)
            ix = np.searchsorted(xs, res.params[names[0]])
            iy = np.searchsorted(ys, res.params[names[1]])
            Z[iy, ix] = val
            im = ax.pcolormesh(xs, ys, Z, shading="nearest", cmap="viridis")
            failed = np.zeros_like(Z, dtype=bool)
            failed[iy, ix] = res.result != 0
            if failed.any():
                ax.contourf(xs, ys, failed.astype(float), levels=[0.5, 1.5], hatches=["xx"], colors="none")
            mk = f"{margin}" if margin else None
            if mk and mk in res.margins and np.ndim(res.margins[mk]) in (1, 2):
                mv = res.margins[mk]
                mv = mv if mv.ndim == 1 else np.min(mv[:, 1:] if mv.shape[1] > 1 else mv, axis=1)
                M = np.full_like(Z, np.nan)
                M[iy, ix] = mv
                if np.nanmin(M) < 0 < np.nanmax(M):
                    ax.contour(xs, ys, M, levels=[0.0], colors="w", linewidths=1.5)
                ax.set_title(f"log10 {metric} [m]; (72) {mk} margin in [{np.nanmin(M):.3g}, {np.nanmax(M):.3g}]", fontsize=9)
            else:
                ax.set_title(f"log10 {metric} [m] (hatched: failed)", fontsize=9)
        else:
            im = ax.scatter(res.params[names[0]], res.params[names[1]], c=val, cmap="viridis")
            bad = res.result != 0
            ax.scatter(res.params[names[0]][bad], res.params[names[1]][bad], marker="x", c="r", label="failed")
            ax.set_title(f"log10 {metric} [m]", fontsize=9)
        fig.colorbar(im, ax=ax)
        ax.set_xlabel(names[0])
        ax.set_ylabel(names[1])
    fig.tight_layout()
    return fig


def fig_tune_history(res):
    """Cost, steady RMS error and observer-margin ceiling per iteration, per start."""
    h = res.history
    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    it = np.arange(h["cost"].shape[0])
    for k in range(h["cost"].shape[1]):
        axes[0].plot(it, h["cost"][:, k], marker=".", label=f"start {k}")
        axes[1].semilogy(it, h["rms_error_steady"][:, k], marker=".")
        axes[2].plot(it, h["observer_margin_ceiling"][:, k], marker=".")
    axes[0].set_ylabel("cost [-]")
    axes[1].set_ylabel("steady RMS error [m]")
    axes[2].set_ylabel("observer margin\nceiling (72) [-]")
    axes[2].set_xlabel("iteration")
    axes[0].legend(fontsize=7)
    axes[0].set_title(f"Tuning {', '.join(res.names)} ({res.meta['controller']})", fontsize=9)
    fig.tight_layout()
    return fig


def fig_montecarlo(mc, metric: str = "max_abs_error_steady"):
    """Histogram of `log10` of a steady error metric over the stable samples; the
    number of unstable samples in the title."""
    res = mc.sweep
    ok = res.result == 0
    v = res.metrics[metric][ok]
    fig, ax = plt.subplots(figsize=(7, 4))
    if v.size:
        lv = np.log10(np.maximum(v, 1e-300))
        ax.hist(lv, bins=max(5, min(40, int(np.sqrt(v.size)) + 1)), color="tab:purple", alpha=0.8)
        ax.axvline(np.log10(np.median(v)), color="k", ls="--", lw=1, label=f"median {np.median(v):.3g} m")
        ax.legend()
    ax.set_xlabel(f"log10 {metric} [m]")
    ax.set_ylabel("samples")
    ctrl = res.meta.get("controller", "")
    ax.set_title(f"Monte Carlo: {ctrl}, {res.n} plants, +-{100 * mc.spread:g}% on {', '.join(res.params)}\n"
                 f"stable {int(ok.sum())}/{res.n}", fontsize=9)
    fig.tight_layout()
    return fig


def fig_scenario(cert):
    """A scenario certificate: the distribution of the smallest spec margin over
    the samples (violations left of 0, failed runs at the clip value), and the
    smallest margin against each drawn parameter's position in its box."""
    m = np.asarray(cert.smallest)
    failed = np.asarray(cert.result) != 0
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    ax = axes[0]
    ok_v = m[~failed]
    if ok_v.size:
        ax.hist(ok_v, bins=max(5, min(40, int(np.sqrt(ok_v.size)) + 1)), color="tab:purple", alpha=0.8,
                label=f"finished runs ({ok_v.size})")
    ax.axvline(0.0, color="r", lw=1.2, label="spec bound (margin 0)")
    if "smallest_margin" in cert.nominal:
        ax.axvline(cert.nominal["smallest_margin"], color="k", ls="--", lw=1, label="nominal plant")
    ax.set_xlabel("smallest spec margin [-] (1 - value/bound; < 0 violates)")
    ax.set_ylabel("samples")
    ax.legend(fontsize=7)
    ax.set_title(f"{cert.n_violations} of {cert.n_samples} violate ({int(failed.sum())} failed runs); "
                 f"eps_k = {cert.epsilon_bound:.3g} at beta = {cert.beta:g}", fontsize=9)
    ax = axes[1]
    for name, (lo, hi) in cert.box.items():
        pos = (np.asarray(cert.params[name]) - lo) / (hi - lo) if hi > lo else np.full(m.shape, 0.5)
        ax.scatter(pos, m, s=8, alpha=0.6, label=name)
    ax.axhline(0.0, color="r", lw=1.2)
    ax.set_xlabel("position in the box [-] (0 = lo, 1 = hi)")
    ax.set_ylabel("smallest spec margin [-]")
    ax.legend(fontsize=7, ncol=2)
    ctrl = cert.meta.get("controller", "")
    ax.set_title(f"{ctrl}: margin against each parameter (t1 = {cert.meta.get('t1', float('nan')):g} s)", fontsize=9)
    fig.tight_layout()
    return fig


def fig_falsification(fals):
    """Gradient falsification: the smallest margin found so far against the number
    of rollouts, gradient search against random samples; and the worst case's
    tracking error and input with the spec's bounds."""
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    ax = axes[0]
    ex = np.asarray(fals.history["exact"])
    starts = ex.shape[1]
    n_grad = starts * np.arange(1, ex.shape[0] + 1)
    ax.plot(n_grad, np.minimum.accumulate(ex.min(axis=1)), marker="o", color="tab:red",
            label="gradient (each rollout + backward pass)")
    if fals.random is not None:
        bsf = np.asarray(fals.random["best_so_far"])
        ax.plot(np.arange(1, bsf.size + 1), bsf, color="tab:gray", label="uniform random samples")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("rollouts")
    ax.set_ylabel("smallest spec margin so far [-]")
    ax.legend(fontsize=7)
    ax.set_title("worst case found", fontsize=9)
    sim = fals.simulation
    spec = fals.spec
    steady = sim.meta["steady_window"]
    ax = axes[1]
    ax.plot(sim.t_metric, np.abs(sim.error_metric), color="tab:red", lw=0.8)
    ax.hlines(spec.e_max, steady[0], steady[1], colors="k", linestyles="--", label=f"e_max = {spec.e_max:.3g} m")
    ax.axvspan(steady[0], steady[1], color="0.9", zorder=0)
    ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("|x1 - x1d| [m]")
    ax.legend(fontsize=7)
    ax.set_title(f"worst case: smallest margin {fals.worst['smallest_margin']:.3g} (grey: steady window)", fontsize=9)
    ax = axes[2]
    ax.plot(sim.t_metric, sim.u_metric, color="tab:blue", lw=0.8)
    for s in (1, -1):
        ax.axhline(s * spec.u_max, color="k", ls="--", lw=1)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("u [V]")
    ax.set_title("worst case input; dashed: +-u_max", fontsize=9)
    fig.suptitle(", ".join(f"{k} = {v:.4g}" for k, v in fals.worst["params"].items()), fontsize=8)
    fig.tight_layout()
    return fig
