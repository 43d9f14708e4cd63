"""`ehsjax reproduce`: Section 5 - PID, BSC and the proposed controller on one preset."""

from __future__ import annotations

import io
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import jax
import numpy as np

from .._core._reference import paper_reference
from .._core._results import RESULT_CODES
from .._designs import CONTROLLER_NOTES, PAPER_REPORTED, make_controller
from .._loop._analysis import estimation_errors, true_terms_along
from .._loop._continuous import simulate
from .._loop._options import DEFAULT_OPTIONS, Options, check_horizon
from .._plant import PRESET_NOTES, ehs_preset
from .._plant._base import plant_reference
from ._inputs import apply_gains
from ._io import FIGURE_DPI, check_output_folder, write_bytes, write_json

DEFAULT_T1 = 6.0
REPRODUCE_CONTROLLERS = ("pid", "bsc", "proposed", "proposed-limited", "proposed-revised", "adrc")
"""The controllers `run_reproduce` compares by default."""
SAVE_DT = 1e-3  # spacing of the saved trajectories the figures are drawn from [s]


def _controllers(names, plant, gains, source=None):
    """The named controllers with the user's gains, all validated before anything runs:
    each gain goes to the controllers that know its name; a name none of them knows, or
    a value a controller refuses, raises (naming the gain, its value and the file)."""
    out = {}
    for name in names:
        if name not in CONTROLLER_NOTES:
            raise ValueError(f"unknown controller {name!r}; known: {list(CONTROLLER_NOTES)}")
        out[name] = make_controller(name, plant)
    if gains:
        unknown = [k for k in gains if not any(k in c.gain_names() for c in out.values())]
        if unknown:
            where = f" in {source!r}" if source else ""
            known = sorted({k for c in out.values() for k in c.gain_names()})
            raise ValueError(f"unknown gain name(s) {unknown}{where}: none of the controllers {list(out)} has them; "
                             f"known: {known}")
        for name, c in out.items():
            mine = {k: v for k, v in gains.items() if k in c.gain_names()}
            if mine:
                out[name] = apply_gains(c, mine, source)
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


def prepare_reproduce(out, preset="paper", t1=DEFAULT_T1, gains=None, plant_overrides=None, reference=None,
                      options=DEFAULT_OPTIONS, controllers=REPRODUCE_CONTROLLERS, gains_source=None):
    """Every check of `run_reproduce`, before anything runs and before `out` is created:
    `(out, t1, plant, reference, controllers by name)`. Nothing is compiled or written."""
    out = check_output_folder(out, "output folder")
    t1 = check_horizon(t1)
    if not isinstance(options, Options):
        raise ValueError(f"options must be an ehsjax.Options; got {options!r}")
    options.check(t1)
    plant = ehs_preset(preset, **(plant_overrides or {}))
    reference = paper_reference() if reference is None else reference
    plant_reference(plant, reference)
    ctrls = _controllers(controllers, plant, gains, gains_source)
    if not ctrls:
        raise ValueError("give at least one controller")
    for c in ctrls.values():
        c.init(plant, reference)  # order and structure checks, before compiling
    return out, t1, plant, reference, ctrls


def run_reproduce(out: str | Path, preset: str = "paper", t1: float = DEFAULT_T1, gains: dict | None = None,
                  plant_overrides: dict | None = None, reference=None, options=DEFAULT_OPTIONS, figures: bool = True,
                  controllers=REPRODUCE_CONTROLLERS, log=print, gains_source: str | None = None,
                  concurrency: int | None = None) -> dict:
    """Run the comparison of Section 5, write `metrics.json` and figures into `out`.

    `gains` (a gains file's contents, read from `gains_source`) apply to every
    controller that knows the name (a name no controller knows raises). `out` is a
    folder: an existing file or a missing parent is refused, and it is created only
    once every input is validated; every file in it is written atomically.
    `concurrency`: how many controllers' runs overlap (None: one per local device, which
    on a CPU is one per core, see `EHSJAX_HOST_DEVICES`); each
    run's `wall_time_s` is then measured while others run.
    """
    if concurrency is not None and (isinstance(concurrency, bool) or not isinstance(concurrency, int)
                                    or concurrency < 1):
        raise ValueError(f"concurrency must be an integer >= 1 (or None: one run per device); got {concurrency!r}")
    out, t1, plant, reference, ctrls = prepare_reproduce(out, preset, t1, gains, plant_overrides, reference, options,
                                                         controllers, gains_source)
    out.mkdir(parents=False, exist_ok=True)
    at_once = min(len(ctrls), concurrency if concurrency is not None else jax.local_device_count())
    sims, timings, pngs, t_all = _runs(plant, ctrls, reference, t1, options, at_once, figures, preset, log)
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
        "runs_at_a_time": at_once,
        "wall_time_s_all_runs": t_all,
    }
    write_json(out / "metrics.json", metrics)
    if figures:
        pngs = {**_comparison_figures(sims, preset), **pngs}
        for fname, png in pngs.items():
            write_bytes(out / fname, png, ".png")
    return metrics


def _runs(plant, ctrls, reference, t1, options, at_once, figures, preset, log):
    """Every controller's run, `at_once` at a time: `(sims, wall times, the observer
    figures as PNG bytes, wall time of all runs)`, logged in the controllers' order."""
    sims, timings, pngs = {}, {}, {}

    def one(name):
        t0 = time.perf_counter()
        s = simulate(plant, ctrls[name], reference, t1, options=options, save_dt=min(SAVE_DT, t1))
        s.extra = true_terms_along(plant, ctrls[name], s)
        return s, time.perf_counter() - t0

    # Each controller is its own program: most of a run's first call is tracing and
    # compiling it, which XLA does outside Python's lock, so runs of different
    # controllers overlap on the cores (results are the same as one at a time).
    t_all = time.perf_counter()
    with ThreadPoolExecutor(max_workers=at_once) as pool:
        futures = {name: pool.submit(one, name) for name in ctrls}
        try:
            for name, fut in futures.items():
                s, timings[name] = fut.result()
                sims[name] = s
                if figures and ctrls[name].estimates_state:
                    # drawn here, while the other runs go on; written once all are done
                    pngs.update(_design_figures(s, name, preset))
                log(f"  {name:17s} {RESULT_CODES[s.result].split(':')[0]:8s} ({s.stats['num_steps']} steps, "
                    f"{timings[name]:.1f} s incl. compile" + (f", {at_once} runs at a time)" if at_once > 1 else ")"))
        except BaseException:
            for fut in futures.values():
                fut.cancel()
            raise
    return sims, timings, pngs, time.perf_counter() - t_all


def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    try:
        fig.savefig(buf, dpi=FIGURE_DPI, format="png")
    finally:
        plt.close(fig)
    return buf.getvalue()


def _comparison_figures(sims: dict, preset: str) -> dict:
    """Figs. 2-5 over every run, as PNG bytes by file name."""
    from . import _paper_figures as paper

    return {
        "fig2_tracking.png": _png(paper.fig_tracking(sims, preset)),
        "fig3_velocity.png": _png(paper.fig_velocity(sims, preset)),
        "fig4_load_force.png": _png(paper.fig_force(sims, preset)),
        "fig5_control.png": _png(paper.fig_control(sims, preset)),
    }


def _design_figures(s, name: str, preset: str) -> dict:
    """The observer/network figures (Figs. 6-9) of one design with an NDSO, the literal
    one included (its figures end with an x where the run stopped), as PNG bytes."""
    from . import _paper_figures as paper

    tag = name.replace("-", "_")
    return {
        f"fig6_estimates_{tag}.png": _png(paper.fig_estimates(s, name, preset)),
        f"fig7_theta_{tag}.png": _png(paper.fig_theta(s, name, preset)),
        f"fig8_positive_part_{tag}.png": _png(paper.fig_positive_part(s, name, preset)),
        f"fig9_approximation_{tag}.png": _png(paper.fig_approximation(s, name, preset)),
    }
