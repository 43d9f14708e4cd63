"""`ehsjax simulate`: one closed loop, saved as .npz."""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from ..._core._metrics import METRIC_NAMES, metric_unit
from ..._core._result import result_arrays, save_result
from ..._core._results import RESULT_CODES
from ..._loop._analysis import estimation_errors, true_terms_along
from ..._loop._continuous import simulate
from .._io import atomic_write, check_output_path, json_ready
from ._common import (
    CommonInputs,
    add_common,
    add_solver,
    check_memory,
    check_t1,
    common_request,
    fmt,
    how,
    state_size,
)
from ._grammar import progress_message

HELP = "simulate one closed loop and save it as .npz"


def add_arguments(p):
    add_common(p)
    add_solver(p)
    p.add_argument("--t1", type=float, default=4.0, help="horizon [s]")
    p.add_argument("--out", required=True, help="FILE.npz: trajectory, metrics, meta (ehsjax.load reads it)")


def _arrays(plant, controller, sim, meta):
    arrays = {"t": sim.t, "x": sim.x, "u": sim.u, "x1d": sim.x1d,
              "t_metric": sim.t_metric, "error_metric": sim.error_metric, "u_metric": sim.u_metric}
    if controller.estimates_state:
        tr = true_terms_along(plant, controller, sim)
        arrays.update(
            xhat=sim.diagnostics["xhat"], theta_hat=sim.diagnostics["theta_hat"],
            phi_hat=sim.diagnostics["phi_hat"], positive_part=sim.diagnostics["positive_part"],
            x_true=tr["x_sf"], f_true=tr["f_true"], d_true=tr["d_true"], lumped_true=tr["lumped_true"],
        )
        if plant.order >= 3:
            arrays.update(f2_true=tr["f_true"][:, 1], f3_true=tr["f_true"][:, 2])
        meta["max_abs_estimation_error_steady"] = estimation_errors(plant, controller, sim, meta["steady_window"])
    # Strict JSON (no NaN/Infinity: a failed run's inf metrics are null, listed in "notes").
    clean, bad = json_ready(meta)
    if bad:
        clean["notes"] = [f"{len(bad)} non-finite value(s) written as null: {', '.join(bad)}"]
    arrays["meta"] = np.asarray(json.dumps(clean, allow_nan=False))
    return arrays


SAVE_DT = 1e-3  # the saved trajectory's spacing (simulate's default)


@dataclass(frozen=True)
class SimulateRequest:
    """Every checked input of `ehsjax simulate`: the loop, horizon and options (`common`),
    the output file `out` and `quiet`."""

    common: CommonInputs
    out: str
    quiet: bool


def simulate_request(args) -> SimulateRequest:
    """The one reader of `args`: everything checked before anything is compiled (output
    path, horizon, inputs, solver, memory)."""
    check_output_path(args.out, ".npz", "--out")
    t1 = check_t1(args.t1)
    common = common_request(args, t1)
    check_memory(t1, common.options, save_dt=SAVE_DT,
                 n_state=state_size(common.plant, common.controller, common.reference))
    return SimulateRequest(common, args.out, bool(args.quiet))


def run(args) -> int:
    return _execute(simulate_request(args))


def _execute(req: SimulateRequest) -> int:
    """Run the checked request: one closed loop, one file, a summary."""
    c = req.common
    plant, controller, t1 = c.plant, c.controller, c.t1
    progress_message(req.quiet, f"simulating {controller.display_name()} for {t1:g} s (the first run compiles the "
                                "loop) ...")
    sim = simulate(plant, controller, c.reference, t1, options=c.options, save_dt=min(SAVE_DT, t1))
    progress_message(req.quiet, f"done in {sim.meta['wall_time_s_including_any_compile']:.1f} s including "
                                "compilation")
    meta = dict(sim.meta)
    meta.update(preset=c.preset, metrics=sim.metrics, result=sim.result,
                result_text=RESULT_CODES[sim.result], stats=sim.stats)
    arrays = _arrays(plant, controller, sim, meta)
    # One file: the Simulation as `ehsjax.load` reads it, plus the flat arrays and `meta` this
    # command has always written (those the Simulation already holds under the same name are kept once).
    own = result_arrays(sim)
    extra = {k: v for k, v in arrays.items() if k not in own}
    atomic_write(req.out, lambda tmp: save_result(sim, tmp, extra), ".npz")
    print(f"{controller.display_name()} on preset {c.preset!r}: {RESULT_CODES[sim.result]}")
    for k in [m for m in METRIC_NAMES if m in sim.metrics]:
        unit = metric_unit(k, plant.output_unit(), plant.input_unit())
        print(f"  {k:26s} {fmt(sim.metrics[k])}{' ' + unit if unit else ''}")
    print("  (step metrics: 10-90% rise, 2% settling band, from the error's initial step; integrals over [0, t1])")
    if "max_abs_estimation_error_steady" in meta:
        est = meta["max_abs_estimation_error_steady"]
        print(f"  {'max |x_k - xhat_k| steady':26s} " + ", ".join(fmt(v) for v in est))
    print(f"  ({how(meta)}; {sim.stats['num_steps']} steps)")
    print(f"wrote {req.out}")
    return 0
