"""The analogues of the paper's Figs. 2-9, from the runs of `ehsjax reproduce` (or any
`Simulation`s): tracking, states, input, and per design with an NDSO the estimates,
the norm estimates, the positive part and the approximation of the unknown dynamics."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from .._designs import PAPER_REPORTED as PAPER_LEVELS
from .._designs import PAPER_TEXT
from ._figure_style import (
    STOP_MARKER,
    ZOOM_S,
    colors_for,
    grid,
    label,
    last_finite,
    legend_right,
    robust_ylim,
    run_text,
    stop_handle,
    stopped_label,
    symlog_for,
    valid,
)


def fig_tracking(sims: dict, preset: str):
    """Fig. 2: position and `|x1 - x1d|` (log scale), over the whole run and the first 0.6 s.

    Left column: the whole horizon (steady window shaded, the paper's reported levels
    dotted); right column: the first 0.6 s. A log-magnitude error axis keeps the
    5e-7 m of `bsc` / `proposed-revised` and the 1e-4 m of `pid` readable together.
    """
    names = list(sims)
    col = colors_for(names)
    first = next(iter(sims.values()))
    fig, ax = plt.subplots(2, 2, figsize=(12, 6.8), sharex="col", width_ratios=(2.6, 1), layout="constrained")
    (a1, z1), (a2, z2) = ax
    handles = []
    for a in (a1, z1):
        a.plot(first.t, first.x1d, "k--", lw=1.1, zorder=4)
    handles.append(Line2D([], [], color="k", ls="--", lw=1.1, label="reference $x_{1d}$"))
    stopped = False
    for name, s in sims.items():
        stopped |= _tracking_run(s, col[name], (a1, z1), (a2, z2))
        handles.append(Line2D([], [], color=col[name], lw=1.6, label=stopped_label(name, s)))
    for name, lvl in PAPER_LEVELS.items():
        if name in sims:
            a2.axhline(lvl, color=col[name], ls=":", lw=1.4)
            text = PAPER_TEXT.get(name, f"{lvl:.3g} m")
            handles.append(Line2D([], [], color=col[name], ls=":", lw=1.4, label=f"paper: {label(name)} {text}"))
    steady = first.meta.get("steady_window")
    if steady and steady[1] > steady[0]:
        for a in (a1, a2):
            a.axvspan(steady[0], steady[1], color="0.5", alpha=0.07, lw=0)
        handles.append(Patch(color="0.5", alpha=0.15, label=f"steady window {steady[0]:g}-{steady[1]:g} s"))
    if stopped:
        handles.append(stop_handle())
    finals = [np.abs(s.error_metric) for s in sims.values() if s.result == 0]
    lo = min((np.nanpercentile(e[np.isfinite(e)], 1) for e in finals if np.isfinite(e).any()), default=1e-9)
    for a in (a2, z2):
        a.set_yscale("log")
        a.set_ylim(max(lo / 3, 1e-12), 1.0)
    a1.set_ylabel("position $x_1$ [m]")
    a2.set_ylabel("$|x_1 - x_{1d}|$ [m]")
    a2.set_xlabel("time [s]")
    z2.set_xlabel("time [s], first 0.6 s")
    a1.set_title(f"Tracking (cf. Fig. 2): {run_text(first, preset)}", fontsize=10)
    z1.set_title(f"first {ZOOM_S:g} s", fontsize=10)
    z1.set_xlim(0, ZOOM_S)
    grid(a1, a2, z1, z2)
    legend_right(fig, handles)
    return fig



def _tracking_run(s, c, position_axes, error_axes) -> bool:
    """One run's position and |error| on the whole-run and zoomed axes, with a stop
    marker where it ended early; whether it did."""
    ok = valid(s)
    em = np.abs(s.error_metric)
    okm = np.isfinite(em)
    for a, zoom in zip(position_axes, (False, True), strict=True):
        sel = ok & (s.t <= ZOOM_S) if zoom else ok
        a.plot(s.t[sel], s.x[sel, 0], color=c, lw=1.1)
    for a, zoom in zip(error_axes, (False, True), strict=True):
        sel = okm & (s.t_metric <= ZOOM_S) if zoom else okm
        a.plot(s.t_metric[sel], em[sel], color=c, lw=0.8)
    j, jm = last_finite(ok, s.result), last_finite(okm, s.result)
    if j is not None:
        for a in position_axes:
            a.plot(s.t[j], s.x[j, 0], color=c, **STOP_MARKER)
    if jm is not None:
        for a in error_axes:
            a.plot(s.t_metric[jm], em[jm], color=c, **STOP_MARKER)
    return j is not None

def _state_fig(sims, preset, idx, ylabel, title):
    """A state of (1) (actual solid, NDSO estimate dashed) over the whole run (y-range of
    the motion after 0.6 s) and over the first 0.6 s (symlog: the transients of up to
    20 m/s / 1188 N and the wind-up of a diverging design stay on the axes)."""
    names = list(sims)
    col = colors_for(names)
    first = next(iter(sims.values()))
    fig, (a, z) = plt.subplots(1, 2, figsize=(12, 4.2), width_ratios=(2.6, 1), layout="constrained")
    steady_vals, handles, any_est, stopped = [], [], False, False
    for name, s in sims.items():
        c = col[name]
        ok = valid(s)
        xs = s.extra.get("x_sf") if s.extra else None
        val = xs[:, idx] if xs is not None else s.x[:, idx]
        est = s.diagnostics["xhat"][:, idx] if "xhat" in s.diagnostics else None
        for ax, sel in ((a, ok), (z, ok & (s.t <= ZOOM_S))):
            ax.plot(s.t[sel], val[sel], color=c, lw=1.1)
            if est is not None:
                ax.plot(s.t[sel], est[sel], color=c, lw=1.1, ls="--")
        if s.result == 0:
            late = ok & (s.t > ZOOM_S)
            steady_vals.append(val[late])
            if est is not None:
                steady_vals.append(est[late])
        j = last_finite(ok, s.result)
        if j is not None:
            stopped = True
            z.plot(s.t[j], val[j], color=c, **STOP_MARKER)
            if est is not None:
                z.plot(s.t[j], est[j], color=c, **STOP_MARKER)
        any_est |= est is not None
        handles.append(Line2D([], [], color=c, lw=1.6, label=stopped_label(name, s)))
    handles.append(Line2D([], [], color="k", lw=1.1, label="actual state"))
    if any_est:
        handles.append(Line2D([], [], color="k", lw=1.1, ls="--", label="NDSO estimate $\\hat x$"))
    if stopped:
        handles.append(stop_handle())
    robust_ylim(a, steady_vals, q=0.0, pad=0.15)
    symlog_for(z, steady_vals)
    z.set_xlim(0, ZOOM_S)
    a.set_xlabel("time [s]")
    z.set_xlabel(f"time [s], first {ZOOM_S:g} s")
    a.set_ylabel(ylabel)
    a.set_title(f"{title}: {run_text(first, preset)} (y-range of the motion after {ZOOM_S:g} s)", fontsize=10)
    z.set_title(f"first {ZOOM_S:g} s (symlog)", fontsize=10)
    grid(a, z)
    legend_right(fig, handles)
    return fig


def fig_velocity(sims, preset):
    """Fig. 3: velocity `x2` (actual, and the NDSO estimate for the proposed designs)."""
    return _state_fig(sims, preset, 1, "velocity $x_2$ [m/s]", "Velocity (cf. Fig. 3)")


def fig_force(sims, preset):
    """Fig. 4: load force `x3 = A1 P1 - A2 P2` (actual, and the NDSO estimate)."""
    return _state_fig(sims, preset, 2, "load force $x_3$ [N]", "Load force (cf. Fig. 4)")


def fig_control(sims, preset, zoom_s: float = 0.1):
    """Fig. 5: control input `u` over the whole run and the first 0.1 s (symlog: linear
    over the range of the finished runs' input after 0.6 s, a few volts, logarithmic
    beyond, up to the 6e4 V of `bsc`'s first milliseconds)."""
    names = list(sims)
    col = colors_for(names)
    first = next(iter(sims.values()))
    fig, (a, z) = plt.subplots(1, 2, figsize=(12, 4.2), width_ratios=(2.6, 1), layout="constrained")
    handles, stopped, steady = [], False, []
    for name, s in sims.items():
        c = col[name]
        ok = np.isfinite(s.u_metric)
        if s.result == 0:
            steady.append(s.u_metric[ok & (s.t_metric > ZOOM_S)])
        a.plot(s.t_metric[ok], s.u_metric[ok], color=c, lw=0.8)
        sel = ok & (s.t_metric <= zoom_s)
        z.plot(s.t_metric[sel], s.u_metric[sel], color=c, lw=0.9)
        j = last_finite(ok, s.result)
        if j is not None:
            stopped = True
            for ax in (a, z):
                ax.plot(s.t_metric[j], s.u_metric[j], color=c, **STOP_MARKER)
        handles.append(Line2D([], [], color=c, lw=1.6, label=stopped_label(name, s)))
    if stopped:
        handles.append(stop_handle())
    for ax in (a, z):
        lin = symlog_for(ax, steady)
        ax.set_xlabel("time [s]")
    z.set_xlim(0, zoom_s)
    z.set_xlabel(f"time [s], first {zoom_s:g} s")
    a.set_ylabel(f"u [V] (symlog, linear within +-{lin:g} V)")
    a.set_title(f"Control input (cf. Fig. 5): {run_text(first, preset)}", fontsize=10)
    z.set_title(f"first {zoom_s:g} s", fontsize=10)
    grid(a, z)
    legend_right(fig, handles)
    return fig


_STATE_UNITS = ["m", "m/s", "N", "units of $x_4$"]


def fig_estimates(sim, name, preset):
    """Fig. 6: actual vs NDSO-estimated states of (1) (left) and the estimation error
    `|x_k - xhat_k|` on a log scale (right), for one design."""
    n = sim.diagnostics["xhat"].shape[1]
    fig, axes = plt.subplots(n - 1, 2, figsize=(12, 2.5 * (n - 1) + 0.6), sharex=True, width_ratios=(2.2, 1),
                             layout="constrained", squeeze=False)
    ok = valid(sim)
    j = last_finite(ok, sim.result)
    xs, xh = sim.extra["x_sf"], sim.diagnostics["xhat"]
    for k in range(1, n):
        a, b = axes[k - 1]
        u = _STATE_UNITS[k] if k < len(_STATE_UNITS) else ""
        a.plot(sim.t[ok], xs[ok, k], "k", lw=1.1, label=f"actual $x_{k + 1}$")
        a.plot(sim.t[ok], xh[ok, k], color="tab:red", ls="-.", lw=1.1, label=f"estimate $\\hat x_{k + 1}$")
        err = np.abs(xs[ok, k] - xh[ok, k])
        b.semilogy(sim.t[ok], np.maximum(err, 1e-300), color="tab:red", lw=0.8)
        if j is not None:
            a.plot(sim.t[j], xh[j, k], color="tab:red", **STOP_MARKER)
        robust_ylim(a, [xs[ok, k], xh[ok, k]])
        a.set_ylabel(f"$x_{k + 1}$ [{u}]")
        b.set_ylabel(f"$|x_{k + 1} - \\hat x_{k + 1}|$ [{u}]")
        if err.size and np.isfinite(err).any() and np.nanmax(err) > 0:
            b.set_ylim(max(np.nanpercentile(err, 1), np.nanmax(err) * 1e-8), np.nanmax(err) * 3)
        a.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)
        grid(a, b)
    what = f"{label(name)}, {run_text(sim, preset, stop=True)}"
    axes[0, 0].set_title(f"Actual vs estimated states (cf. Fig. 6): {what}", fontsize=10)
    axes[0, 1].set_title("estimation error (log)", fontsize=10)
    axes[-1, 0].set_xlabel("time [s]")
    axes[-1, 1].set_xlabel("time [s]")
    return fig


def _network_steps(arr):
    return [k for k in range(arr.shape[1]) if np.nanmax(np.abs(np.where(np.isfinite(arr[:, k]), arr[:, k], 0))) > 0]


def _per_step_figure(sim, name, preset, steps, width, row_height, title, draw):
    """One row per network step `k` in `steps`: `draw(ax, k, ok)` plots the step's curves
    (on the save-grid rows `ok` where the state is finite) and returns `(series, colour,
    ylabel)`; a run that stopped early gets the stop marker on `series` at its last finite
    sample. The title says what was run."""
    fig, axes = plt.subplots(len(steps), 1, figsize=(width, row_height * len(steps) + 0.6), sharex=True,
                             layout="constrained", squeeze=False)
    ok = valid(sim)
    j = last_finite(ok, sim.result)
    for ax, k in zip(axes[:, 0], steps, strict=True):
        series, color, ylabel = draw(ax, k, ok)
        if j is not None:
            ax.plot(sim.t[j], series[j], color=color, **STOP_MARKER)
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)
        grid(ax)
    what = f"{label(name)}, {run_text(sim, preset, stop=True)}"
    axes[0, 0].set_title(f"{title}: {what}", fontsize=10)
    axes[-1, 0].set_xlabel("time [s]")
    return fig


def fig_theta(sim, name, preset):
    """Fig. 7: norm estimates `theta_hat_k` (adaptive laws (49), (57)) for the steps with a
    network; the initial value `theta_hat_k(0)` dotted."""
    th = sim.diagnostics["theta_hat"]

    def draw(ax, k, ok):
        ax.plot(sim.t[ok], th[ok, k], color="tab:purple", lw=1.2, label=f"$\\hat\\theta_{k + 1}$")
        ax.axhline(th[0, k], color="0.4", ls=":", lw=1, label=f"initial value {th[0, k]:g}")
        return th[:, k], "tab:purple", f"$\\hat\\theta_{k + 1}$ [-]"

    return _per_step_figure(sim, name, preset, _network_steps(th), 9, 2.4, "Norm estimates (cf. Fig. 7)", draw)


_STEP_UNITS = {1: "m/s$^2$", 2: "N/s"}


def fig_positive_part(sim, name, preset):
    """Fig. 8: the positive part `0.5 theta_hat_k phi_k^T phi_k` and the lumped estimate
    `phi_hat_k` (22), per network step."""
    pp, ph = sim.diagnostics["positive_part"], sim.diagnostics["phi_hat"]

    def draw(ax, k, ok):
        ax.plot(sim.t[ok], pp[ok, k], color="tab:blue", lw=1.2,
                label=f"positive part $\\frac{{1}}{{2}}\\hat\\theta_{k + 1}\\varphi_{k + 1}^T\\varphi_{k + 1}$")
        ax.plot(sim.t[ok], ph[ok, k], color="tab:red", ls="-.", lw=1.2, label=f"$\\hat\\phi_{k + 1}$")
        robust_ylim(ax, [pp[ok, k], ph[ok, k]])
        return ph[:, k], "tab:red", f"step {k + 1} [{_STEP_UNITS.get(k, '')}]"

    return _per_step_figure(sim, name, preset, _network_steps(pp), 10, 2.6,
                            "Positive part and lumped estimate (cf. Fig. 8)", draw)


def fig_approximation(sim, name, preset):
    """Fig. 9: the estimate `positive part + phi_hat_k` against the true `f_k` and against
    what the observer estimates, `f_k + d_k + (g_k - g_k^known) x_{k+1}` (with
    `x_{n+1} = u`; `g_k^known` from the controller's nominal model). y-limits follow
    the bulk of the data; spikes of a few samples at t = 0 are clipped."""
    pp, ph = sim.diagnostics["positive_part"], sim.diagnostics["phi_hat"]
    f = sim.extra["f_true"]
    target = sim.extra["lumped_true"] + pp
    n = pp.shape[1]

    def draw(ax, k, ok):
        nxt = "u" if k == n - 1 else f"x_{k + 2}"
        est = pp[:, k] + ph[:, k]
        ax.plot(sim.t[ok], f[ok, k], "k", lw=1.1, label=f"true $f_{k + 1}$")
        ax.plot(sim.t[ok], target[ok, k], color="tab:green", lw=1.0,
                label=f"true $f_{k + 1} + d_{k + 1} + (g_{k + 1} - g^{{known}}_{k + 1}){nxt}$")
        ax.plot(sim.t[ok], est[ok], color="tab:red", ls="-.", lw=1.2,
                label=f"estimate $\\frac{{1}}{{2}}\\hat\\theta\\varphi^T\\varphi + \\hat\\phi_{k + 1}$")
        robust_ylim(ax, [f[ok, k], target[ok, k], est[ok]])
        return est, "tab:red", f"step {k + 1} [{_STEP_UNITS.get(k, '')}]"

    return _per_step_figure(sim, name, preset, _network_steps(pp), 10, 2.7,
                            "Approximation of the unknown dynamics (cf. Fig. 9)", draw)
