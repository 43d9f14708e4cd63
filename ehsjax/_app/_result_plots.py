"""`.plot()` of every result: the figure a user wants first, labelled with the plant's
names and units.

Registered with `ehsjax._core._result.register_plotter` when `ehsjax` is imported;
matplotlib itself is imported on the first `.plot()` only. Labels come from the
`plant` argument where one is given (`plant.state_labels()`, `output_name()`,
`output_unit()`, `input_name()`, `input_unit()`), else from the names and units the
loops record in the result's `meta["units"]`, else from ehsjax's own plant of the
recorded class, else generic names (`x1`, `y`, `u`).
"""

from __future__ import annotations

import numpy as np

from .._core._result import register_plotter, register_state_namer, register_units


def _plt():
    # matplotlib is imported here, on the first `.plot()`; `P` has the study figures and `grid`
    import matplotlib.pyplot as plt

    from . import _study_figures

    return plt, _study_figures


class _Labels:
    def __init__(self, state, y_name, y_unit, u_name, u_unit):
        self.state, self.y_name, self.y_unit, self.u_name, self.u_unit = state, y_name, y_unit, u_name, u_unit

    def y(self, what=None):
        name = what or self.y_name
        return f"{name} [{self.y_unit}]" if self.y_unit else name

    def u(self):
        return f"{self.u_name} [{self.u_unit}]" if self.u_unit else self.u_name


def _from_plant(plant) -> _Labels:
    return _Labels(tuple(plant.state_labels()), plant.output_name(), plant.output_unit(), plant.input_name(),
                   plant.input_unit())


def _own_plant(kind: str):
    # Names and units are static per class: a preset of ehsjax's own plant of that class has them.
    from .._plant import EHS, EHSValve, ehs_preset, ehs_valve_preset

    if kind == EHS.__name__:
        return ehs_preset("paper")
    if kind == EHSValve.__name__:
        return ehs_valve_preset("paper")
    return None


def labels_for(meta: dict, plant=None, p: int | None = None) -> _Labels:
    """Axis labels of a result with `meta`, from `plant` if given (see the module docstring)."""
    if plant is not None:
        return _from_plant(plant)
    rec = meta.get("units") if isinstance(meta, dict) else None  # plant_units(plant), recorded by the loops
    if isinstance(rec, dict) and rec.get("states") is not None:
        return _Labels(tuple(str(s) for s in rec["states"]), str(rec.get("output_name", "y")),
                       str(rec.get("output", "")), str(rec.get("input_name", "u")), str(rec.get("input", "")))
    try:
        own = _own_plant(str(meta.get("plant", ""))) if isinstance(meta, dict) else None
    except Exception:  # a preset that cannot be built here: fall back to generic names
        own = None
    if own is not None and (p is None or len(own.state_names) == p):
        return _from_plant(own)
    return _Labels(tuple(f"x{i + 1}" for i in range(p or 0)), "y", "", "u", "")


def _units(meta):
    lab = labels_for(meta, None, None)
    return lab.y_unit, lab.u_unit


def _state_names(meta, p):
    lab = labels_for(meta, None, p)
    return [s.split(" [")[0] for s in lab.state]


def _refuse_failed(what: str, result) -> None:
    from .._core._results import RESULT_CODES

    code = int(result)
    raise ValueError(f"this {what} did not succeed (result {code}: {RESULT_CODES.get(code, '?')}), so it has no "
                     "successful run to plot; pass failed=True to draw the samples before it stopped")


def _time_panels(t, e, u, x1d_t, x1d, lab: _Labels, title: str, steady=None):
    plt, P = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(9, 7.5), sharex=True, layout="constrained")
    ok = np.isfinite(e)
    if x1d is not None:
        r_on_t = np.interp(t, x1d_t, x1d)
        axes[0].plot(x1d_t, x1d, "k--", lw=1.2, label="reference")
        axes[0].plot(t[ok], (e + r_on_t)[ok], color="tab:purple", lw=1.2, label=lab.y_name)
        axes[0].set_ylabel(lab.y())
        axes[0].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)
    axes[1].plot(t[ok], e[ok], color="tab:red", lw=0.9)
    axes[1].set_ylabel("tracking error" + (f" [{lab.y_unit}]" if lab.y_unit else ""))
    if steady is not None:
        for ax in axes[:2]:
            ax.axvspan(steady[0], steady[1], color="0.93", zorder=0)
    axes[2].plot(t[np.isfinite(u)], u[np.isfinite(u)], color="tab:blue", lw=0.8)
    axes[2].set_ylabel(lab.u())
    axes[2].set_xlabel("t [s]")
    P.grid(*axes)
    axes[0].set_title(title, fontsize=10)
    return fig


def _title(r, extra="") -> str:
    m = r.meta
    from .._core._results import RESULT_CODES

    status = "" if int(r.result) == 0 else f" - stopped: {RESULT_CODES.get(int(r.result), '?')}"
    how = f"solver {m.get('solver', '?')}, t1 = {m.get('t1', float('nan')):g} s"
    return f"{m.get('controller', '')} on {m.get('plant', '')}{extra} ({how}){status}\ngrey: steady window"


def plot_simulation(sim, *, plant=None, failed: bool = False):
    """Output and reference, tracking error (grey: the steady window) and input against time."""
    if int(sim.result) != 0 and not failed:
        _refuse_failed("simulation", sim.result)
    lab = labels_for(sim.meta, plant, np.asarray(sim.x).shape[1])
    return _time_panels(np.asarray(sim.t_metric), np.asarray(sim.error_metric), np.asarray(sim.u_metric),
                        np.asarray(sim.t), np.asarray(sim.x1d), lab, _title(sim), sim.meta.get("steady_window"))


def plot_sampled(sim, *, plant=None, failed: bool = False):
    """Tracking error and held input against time (the true output's error on the metric grid)."""
    if int(sim.result) != 0 and not failed:
        _refuse_failed("sampled simulation", sim.result)
    lab = labels_for(sim.meta, plant)
    extra = f", Ts = {sim.meta['Ts']:g} s" if sim.meta.get("Ts") is not None else ""
    fig = _time_panels(np.asarray(sim.t_metric), np.asarray(sim.error_metric), np.asarray(sim.u_metric),
                       None, None, lab, _title(sim, extra), sim.meta.get("steady_window"))
    fig.axes[0].set_visible(False)
    return fig


def _any_success(result, what):
    if not np.any(np.asarray(result) == 0):
        raise ValueError(f"this {what} has no successful run (result codes {sorted(set(np.asarray(result).tolist()))})"
                         ": there is nothing to plot")


def plot_sweep(res, *, metric: str = "rms_error_steady", margin: str | None = "observer_upper_bound"):
    """Heatmap of a metric over the first two swept parameters (line over one parameter)."""
    if metric not in res.metrics:
        raise ValueError(f"unknown metric {metric!r}; known: {sorted(res.metrics)}")
    _any_success(res.result, "sweep")
    _, P = _plt()
    return P.fig_sweep(res, metric, margin)


def plot_tune(res):
    """Cost, steady RMS error and observer-margin ceiling per iteration and start."""
    _, P = _plt()
    return P.fig_tune_history(res)


def plot_montecarlo(mc, *, metric: str = "max_abs_error_steady"):
    """Histogram of a steady error metric over the stable plants."""
    if metric not in mc.sweep.metrics:
        raise ValueError(f"unknown metric {metric!r}; known: {sorted(mc.sweep.metrics)}")
    _any_success(mc.sweep.result, "Monte Carlo run")
    _, P = _plt()
    return P.fig_montecarlo(mc, metric)


def plot_scenario(cert):
    """The distribution of each spec margin over the samples, and the most varying margin
    against each parameter's position in its box."""
    _any_success(cert.result, "scenario certificate")
    _, P = _plt()
    return P.fig_scenario(cert)


def plot_falsification(fals):
    """The smallest margin found against the rollouts (gradient and random) and the worst case."""
    if fals.simulation is None:
        raise ValueError("this falsification result has no worst-case simulation to plot")
    _, P = _plt()
    return P.fig_falsification(fals)


def plot_certificate(cert):
    """The signed margin of every condition of the certificate (positive = holds)."""
    plt, P = _plt()
    rows = [c for c in cert.conditions if isinstance(c, dict) and isinstance(c.get("margin"), int | float)]
    if not rows:
        raise ValueError("this certificate has no condition with a numeric margin to plot")
    names = [str(c.get("name", c.get("condition", f"#{i}"))) for i, c in enumerate(rows)]
    vals = np.array([float(c["margin"]) for c in rows])
    fig, ax = plt.subplots(figsize=(9, 0.35 * len(rows) + 1.8), layout="constrained")
    colors = ["tab:green" if v >= 0 else "tab:red" for v in vals]
    shown = np.where(np.isfinite(vals), vals, 0.0)
    ax.barh(np.arange(len(rows)), shown, color=colors)
    ax.set_yticks(np.arange(len(rows)), names, fontsize=8)
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xscale("symlog", linthresh=1e-3)
    ax.set_xlabel("margin [-] (positive = holds; symmetric log scale)")
    ax.set_title(f"Certificate of (72): all hold = {bool(cert.all_hold)}, Hurwitz = {bool(cert.hurwitz)}, "
                 f"observer margin best Q = {cert.observer_margin_best_Q:.3g}", fontsize=9)
    P.grid(ax)
    return fig


def plot_robust_tune(res):
    """Cost, worst spec margin and mean steady RMS error over the training plants per iteration."""
    plt, P = _plt()
    h = res.history
    keys = [k for k in ("cost", "worst_margin", "mean_rms") if k in h]
    units = {"cost": "cost [-]", "worst_margin": "worst spec margin [-]", "mean_rms": "mean steady RMS error [m]"}
    fig, axes = plt.subplots(len(keys), 1, figsize=(9, 2.3 * len(keys) + 1), sharex=True, layout="constrained",
                             squeeze=False)
    for ax, k in zip(axes[:, 0], keys, strict=True):
        v = np.asarray(h[k], dtype=float)
        ax.plot(np.arange(v.shape[0]), v, marker=".")
        ax.set_ylabel(units[k])
        P.grid(ax)
    axes[-1, 0].set_xlabel("iteration")
    axes[0, 0].set_title(f"Robust tuning of {res.meta.get('controller', '')}: {', '.join(res.names)}", fontsize=10)
    return fig


for _kind, _fn in {
    "Simulation": plot_simulation,
    "SampledSimulation": plot_sampled,
    "SweepResult": plot_sweep,
    "TuneResult": plot_tune,
    "MonteCarloResult": plot_montecarlo,
    "ScenarioCertificate": plot_scenario,
    "FalsificationResult": plot_falsification,
    "Certificate": plot_certificate,
    "RobustTuneResult": plot_robust_tune,
}.items():
    register_plotter(_kind, _fn)
register_state_namer(_state_names)
register_units(_units)
