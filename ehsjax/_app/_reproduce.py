"""`ehsjax reproduce`: Section 5 - PID, BSC and the proposed controller on one preset."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .._core._reference import paper_reference
from .._core._results import RESULT_CODES
from .._designs import CONTROLLER_NOTES, PAPER_REPORTED, make_controller
from .._loop._analysis import estimation_errors, true_terms_along
from .._loop._continuous import simulate
from .._loop._options import DEFAULT_OPTIONS
from .._plant import PRESET_NOTES, ehs_preset
from ._io import write_figure, write_json

DEFAULT_T1 = 6.0


def _controllers(names, plant, gains):
    """The named controllers with the user's gains, all validated before anything runs."""
    out = {}
    for name in names:
        c = make_controller(name, plant)
        if gains:
            mine = {k: v for k, v in gains.items() if k in c.gain_names()}
            if name.startswith("proposed"):
                unknown = [k for k in gains if k not in c.gain_names()]
                if unknown:
                    raise ValueError(f"unknown gain name(s) {unknown} for controller {name!r}")
            c = c.with_gains(mine) if mine else c
        out[name] = c
    return out


def _stop_record(s) -> dict:
    """Where a failed run stopped: the last finite metric sample and saved state."""
    ok = np.isfinite(s.error_metric) & np.isfinite(s.u_metric)
    last = int(np.nonzero(ok)[0][-1]) if ok.any() else 0
    rows = np.nonzero(np.all(np.isfinite(s.x), axis=1))[0]
    j = int(rows[-1]) if rows.size else 0
    return {
        "stopped_at_s": float(s.t_metric[last]),
        "state_at_stop": {"t_s": float(s.t[j]), "x_m": float(s.x[j, 0]), "v_m_per_s": float(s.x[j, 1]),
                          "max_abs_u_before_stop_V": float(np.max(np.abs(s.u_metric[ok]))) if ok.any() else None},
    }


def _controller_record(plant, c, s) -> dict:
    m = dict(s.metrics)
    m["result"] = RESULT_CODES[s.result]
    m["num_steps"] = s.stats["num_steps"]
    if c.estimates_state:
        m["max_abs_estimation_error_steady"] = estimation_errors(plant, c, s, s.meta["steady_window"])
    if s.result != 0:
        m.update(_stop_record(s))
    return m


def run_reproduce(out: str | Path, preset: str = "paper", t1: float = DEFAULT_T1, gains: dict | None = None,
                  plant_overrides: dict | None = None, reference=None, options=DEFAULT_OPTIONS, figures: bool = True,
                  controllers=("pid", "bsc", "proposed", "proposed-limited", "proposed-revised", "adrc"),
                  log=print) -> dict:
    """Run the comparison of Section 5, write `metrics.json` and figures into `out`.

    `gains` (a gains file's contents) apply to the proposed controllers (both
    variants); names the PID or BSC know are applied to them too.
    """
    out = Path(out)
    plant = ehs_preset(preset, **(plant_overrides or {}))
    reference = paper_reference() if reference is None else reference
    ctrls = _controllers(controllers, plant, gains)
    out.mkdir(parents=True, exist_ok=True)
    sims, timings = {}, {}
    for name, c in ctrls.items():
        t0 = time.perf_counter()
        s = simulate(plant, c, reference, t1, options=options)
        timings[name] = time.perf_counter() - t0
        s.extra = true_terms_along(plant, c, s)
        sims[name] = s
        log(f"  {name:17s} {RESULT_CODES[s.result].split(':')[0]:8s} ({s.stats['num_steps']} steps, "
            f"{timings[name]:.1f} s incl. compile)")
    first = next(iter(sims.values()))
    metrics = {
        "preset": preset,
        "preset_note": PRESET_NOTES.get(preset, ""),
        "t1": t1,
        "steady_window": first.meta["steady_window"],
        "transient_window": first.meta["transient_window"],
        "metric_grid_dt": first.meta["metric_dt"],
        "solver": options.solver.describe(),
        "reference": reference.to_dict(),
        "controllers": {name.replace("-", "_"): _controller_record(plant, ctrls[name], s) for name, s in sims.items()},
        "controller_notes": {k: CONTROLLER_NOTES[k] for k in sims},
        "paper": dict(PAPER_REPORTED),
        "wall_time_s": timings,
    }
    write_json(out / "metrics.json", metrics)
    if figures:
        _figures(out, sims, {k: c.estimates_state for k, c in ctrls.items()}, preset)
    return metrics


def _figures(out: Path, sims: dict, estimates: dict, preset: str):
    import matplotlib.pyplot as plt

    from . import _plot

    figs = {
        "fig2_tracking.png": _plot.fig_tracking(sims, preset),
        "fig3_velocity.png": _plot.fig_velocity(sims, preset),
        "fig4_load_force.png": _plot.fig_force(sims, preset),
        "fig5_control.png": _plot.fig_control(sims, preset),
    }
    prop = {k: s for k, s in sims.items() if estimates[k]}
    # The NN/observer figures for the variant that ran to the end (else the literal one).
    for name, s in prop.items():
        tag = name.replace("-", "_")
        figs[f"fig6_estimates_{tag}.png"] = _plot.fig_estimates(s, name, preset)
        figs[f"fig7_theta_{tag}.png"] = _plot.fig_theta(s, name, preset)
        figs[f"fig8_positive_part_{tag}.png"] = _plot.fig_positive_part(s, name, preset)
        figs[f"fig9_approximation_{tag}.png"] = _plot.fig_approximation(s, name, preset)
    for fname, fig in figs.items():
        write_figure(out / fname, fig)
        plt.close(fig)
