"""Figures of the studies beyond one run: sweeps (heatmaps with the zero level of a (72)
margin), tuning histories, Monte Carlo histograms, scenario certificates and
falsification."""

from __future__ import annotations

import matplotlib.pyplot as plt
import matplotlib.ticker
import numpy as np
from matplotlib.lines import Line2D

from ._figure_style import COLORS, STOP_MARKER, grid, input_unit, legend_right, output_unit


def _worst_step(mv):
    """A per-step margin (configs x steps) reduced to its worst applicable step (step 1 of
    the EHS has no unknown part, so it is left out when there are others)."""
    mv = np.asarray(mv, dtype=float)
    if mv.ndim == 1:
        return mv
    return np.min(mv[:, 1:] if mv.shape[1] > 1 else mv, axis=1)


def fig_sweep(res, metric: str = "rms_error_steady", margin: str | None = "observer_upper_bound"):
    """Heatmap of `log10` of a metric over the first two swept parameters (failed runs
    marked with an x, every cell labelled when the grid is small), with the zero level of a
    (72) margin drawn dashed red where it changes sign (default: the best-Q ceiling of the
    observer condition; a per-step margin such as `omega` is reduced to its worst
    step). A margin that does not change sign is named in the title with its range;
    one that is constant over the grid is named with its value."""
    names = list(res.params)
    vals = np.asarray(res.metrics[metric], dtype=float)
    val = np.log10(np.where(np.isfinite(vals) & (vals > 0), vals, np.nan))
    ctrl = res.meta.get("controller", "")
    t1 = res.meta.get("t1")
    what = f"{ctrl}, {res.n} runs" + (f", t1 = {t1:g} s" if t1 is not None else "")
    bad = np.asarray(res.result) != 0
    fig, ax = plt.subplots(figsize=(8, 5.2), layout="constrained")
    if len(names) == 1:
        _sweep_line(ax, res, names[0], vals, bad, metric, f"{metric}: {what}", COLORS.get(ctrl, "tab:purple"))
        return fig
    xs, ys = np.unique(res.params[names[0]]), np.unique(res.params[names[1]])
    title = f"log10 {metric} [{output_unit(res.meta)}]: {what}"
    if len(xs) * len(ys) == res.n:
        Z = np.full((len(ys), len(xs)), np.nan)
        ix = np.searchsorted(xs, res.params[names[0]])
        iy = np.searchsorted(ys, res.params[names[1]])
        Z[iy, ix] = val
        ax.set_facecolor("0.8")  # cells without a finite value (failed runs) show grey
        im = ax.pcolormesh(xs, ys, Z, shading="nearest", cmap="viridis")
        failed = np.zeros_like(Z, dtype=bool)
        failed[iy, ix] = bad
        if failed.any():
            for i0, j0 in zip(*np.nonzero(failed), strict=True):
                ax.plot(xs[j0], ys[i0], color="r", **STOP_MARKER)
            ax.plot([], [], color="r", label="failed run", **STOP_MARKER)
        if res.n <= 64:  # small grid: write each value into its cell
            mid = np.nanmean(Z) if np.isfinite(Z).any() else 0.0
            for k in range(res.n):
                if np.isfinite(val[k]):
                    ax.annotate(f"{vals[k]:.2g}", (res.params[names[0]][k], res.params[names[1]][k]), ha="center",
                                va="center", fontsize=7, color="k" if val[k] > mid else "w")
        if margin and margin in res.margins and np.ndim(res.margins[margin]) in (1, 2):
            title += _margin_zero_level(ax, res.margins[margin], margin, xs, ys, ix, iy, Z.shape)
        cb = fig.colorbar(im, ax=ax)
        cb.set_label(f"log10 {metric} [{output_unit(res.meta)}]")
    else:
        im = ax.scatter(res.params[names[0]], res.params[names[1]], c=val, cmap="viridis")
        if bad.any():
            ax.plot(res.params[names[0]][bad], res.params[names[1]][bad], color="r", label="failed run",
                    **STOP_MARKER)
        cb = fig.colorbar(im, ax=ax)
        cb.set_label(f"log10 {metric} [{output_unit(res.meta)}]")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2, frameon=False)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel(names[0])
    ax.set_ylabel(names[1])
    return fig


def _sweep_line(ax, res, name, vals, bad, metric, title, color):
    """One swept parameter: the metric against it (log y), failed runs marked."""
    x = res.params[name]
    ax.semilogy(x[~bad], vals[~bad], "o-", color=color)
    if bad.any():
        ax.plot(x[bad], np.full(bad.sum(), np.nanmax(vals[~bad]) if (~bad).any() else 1.0), color="r",
                label="failed run", **STOP_MARKER)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)
    ax.set_xlabel(name)
    ax.set_ylabel(f"{metric} [{output_unit(res.meta)}]")
    ax.set_title(title, fontsize=9)
    grid(ax)


def _margin_zero_level(ax, margin_values, margin, xs, ys, ix, iy, shape) -> str:
    """Draw the zero level of a (72) margin over the grid where it changes sign; returns
    the line the title gets (the margin's range, or its value where it is constant)."""
    M = np.full(shape, np.nan)
    M[iy, ix] = _worst_step(margin_values)
    lo, hi = np.nanmin(M), np.nanmax(M)
    if np.isclose(lo, hi, rtol=1e-9, atol=0.0):
        return f"\n(72) margin {margin} constant = {lo:.4g} over the grid"
    if lo < 0 < hi:
        ax.contour(xs, ys, M, levels=[0.0], colors="tab:red", linewidths=2.0, linestyles="--")
        ax.plot([], [], color="tab:red", ls="--", lw=2.0, label=f"(72) {margin} margin = 0")
        return f"\nred dashed: zero level of the (72) {margin} margin (range {lo:.3g} to {hi:.3g})"
    return f"\n(72) margin {margin} {'> 0' if lo > 0 else '< 0'} everywhere: {lo:.3g} to {hi:.3g}"


def fig_tune_history(res):
    """Cost, steady RMS error and observer-margin ceiling per iteration, per start;
    rejected steps (non-finite rollout) marked with an x. The title names the design
    (`res.meta['controller']`) and the tuned gains."""
    h = res.history
    cost = np.asarray(h["cost"], dtype=float)
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True, layout="constrained")
    it = np.arange(cost.shape[0])
    rej = np.asarray(h.get("rejected", np.zeros_like(cost, dtype=bool)), dtype=bool)
    handles = []
    for k in range(cost.shape[1]):
        line = axes[0].plot(it, cost[:, k], marker=".")[0]
        c = line.get_color()
        axes[1].semilogy(it, np.asarray(h["rms_error_steady"], dtype=float)[:, k], marker=".", color=c)
        axes[2].plot(it, np.asarray(h["observer_margin_ceiling"], dtype=float)[:, k], marker=".", color=c)
        r = rej[:, k] if rej.ndim == 2 else np.zeros(len(it), bool)
        if r.any():
            axes[0].plot(it[r], np.where(np.isfinite(cost[r, k]), cost[r, k], np.nanmax(cost)), color=c,
                         **STOP_MARKER)
        handles.append(Line2D([], [], color=c, marker=".", label=f"start {k}"))
    if rej.any():
        handles.append(Line2D([], [], color="k", label="rejected step", **STOP_MARKER))
    meta = res.meta
    win = meta.get("steady_window")
    axes[0].set_ylabel("cost [-]\n(1 = start)")
    axes[1].set_ylabel(f"steady RMS error [{output_unit(meta)}]" + (f"\n[{win[0]:g}, {win[1]:g}] s" if win else ""))
    axes[2].set_ylabel("observer margin\nceiling (72) [-]")
    axes[2].set_xlabel("iteration")
    axes[2].xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
    grid(*axes)
    legend_right(fig, handles)
    t1 = meta.get("t1")
    axes[0].set_title(f"Gradient tuning of {meta.get('controller', '')}" + (f" (t1 = {t1:g} s)" if t1 else "")
                      + f"\ntuned: {', '.join(res.names)}", fontsize=10)
    return fig


def fig_montecarlo(mc, metric: str = "max_abs_error_steady"):
    """Histogram of `log10` of a steady error metric over the stable samples; the
    number of unstable samples in the title."""
    res = mc.sweep
    ok = res.result == 0
    v = res.metrics[metric][ok]
    ctrl = res.meta.get("controller", "")
    fig, ax = plt.subplots(figsize=(8, 4), layout="constrained")
    if v.size:
        lv = np.log10(np.maximum(v, 1e-300))
        ax.hist(lv, bins=max(5, min(40, int(np.sqrt(v.size)) + 1)), color=COLORS.get(ctrl, "tab:purple"), alpha=0.8)
        ax.axvline(np.log10(np.median(v)), color="k", ls="--", lw=1,
                   label=f"median {np.median(v):.3g} {output_unit(res.meta)}")
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)
    ax.set_xlabel(f"log10 {metric} [{output_unit(res.meta)}]")
    ax.set_ylabel("samples")
    t1 = res.meta.get("t1")
    ax.set_title(f"Monte Carlo: {ctrl}, {res.n} plants, +-{100 * mc.spread:g}% on {', '.join(res.params)}"
                 + (f", t1 = {t1:g} s" if t1 else "") + f"\nstable {int(ok.sum())}/{res.n}", fontsize=9)
    grid(ax)
    return fig


def fig_scenario(cert):
    """A scenario certificate: the distribution of each spec margin over the samples
    (violations left of 0; failed runs are counted in the title), and the margin
    that varies most over the samples against each drawn parameter's position in
    its box (a margin that binds equally for every plant says nothing about which
    parameter matters)."""
    failed = np.asarray(cert.result) != 0
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    ax = axes[0]
    conds = [k for k in cert.margins if k != "stable"]
    values = {k: (np.asarray(cert.smallest) if k == "smallest" else np.asarray(cert.margins[k]))[~failed]
              for k in conds + ["smallest"]}
    if (~failed).any():
        edges = np.histogram_bin_edges(np.concatenate(list(values.values())),
                                       bins=max(5, min(40, int(np.sqrt((~failed).sum())) + 1)))
        for k, v in values.items():  # one set of bins for every margin, so the bars compare
            ax.hist(v, bins=edges, alpha=0.5 if k != "smallest" else 0.9,
                    histtype="stepfilled" if k != "smallest" else "step", lw=1.5,
                    label="smallest margin" if k == "smallest" else k)
    ax.axvline(0.0, color="r", lw=1.2, label="bound (margin 0)")
    ax.set_xlabel("spec margin [-] (1 - value/bound; < 0 violates)")
    ax.set_ylabel("samples")
    ax.legend(fontsize=7)
    ax.set_title(f"{cert.n_violations} of {cert.n_samples} violate ({int(failed.sum())} failed runs); "
                 f"eps_k = {cert.epsilon_bound:.3g} at beta = {cert.beta:g}", fontsize=9)
    ax = axes[1]
    ok = ~failed
    spread = {k: float(np.ptp(np.asarray(cert.margins[k])[ok])) if ok.any() else 0.0 for k in conds}
    show = max(spread, key=spread.get) if conds else "stable"
    m = np.asarray(cert.margins[show])
    for name, (lo, hi) in cert.box.items():
        pos = (np.asarray(cert.params[name]) - lo) / (hi - lo) if hi > lo else np.full(m.shape, 0.5)
        ax.scatter(pos, m, s=8, alpha=0.6, label=name)
    if np.min(m) < 0:  # else the bound stays out of view, so the spread of the margins shows
        ax.axhline(0.0, color="r", lw=1.2)
    ax.set_xlabel("position in the box [-] (0 = lo, 1 = hi)")
    ax.set_ylabel(f"margin {show} [-]")
    ax.legend(fontsize=7, ncol=2)
    ctrl = cert.meta.get("controller", "")
    ax.set_title(f"{ctrl}, t1 = {cert.meta.get('t1', float('nan')):g} s: the most varying margin", fontsize=9)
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
    ax.set_ylabel(f"{fals.comparison['target']} so far [-]")
    ax.legend(fontsize=7)
    ax.set_title("worst case found", fontsize=9)
    sim = fals.simulation
    spec = fals.spec
    steady = sim.meta["steady_window"]
    ax = axes[1]
    ax.plot(sim.t_metric, np.abs(sim.error_metric), color="tab:red", lw=0.8)
    ax.hlines(spec.e_max, steady[0], steady[1], colors="k", linestyles="--",
              label=f"e_max = {spec.e_max:.3g} {output_unit(sim.meta)}")
    ax.axvspan(steady[0], steady[1], color="0.9", zorder=0)
    ax.set_yscale("log")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"|x1 - x1d| [{output_unit(sim.meta)}]")
    ax.legend(fontsize=7)
    ax.set_title(f"worst case: {fals.comparison['target']} {fals.worst['target_margin']:.3g} (grey: steady window)",
                 fontsize=9)
    ax = axes[2]
    ax.plot(sim.t_metric, sim.u_metric, color="tab:blue", lw=0.8)
    for s in (1, -1):
        ax.axhline(s * spec.u_max, color="k", ls="--", lw=1)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"u [{input_unit(sim.meta)}]")
    ax.set_title("worst case input; dashed: +-u_max", fontsize=9)
    fig.suptitle(", ".join(f"{k} = {v:.4g}" for k, v in fals.worst["params"].items()), fontsize=8)
    fig.tight_layout()
    return fig
