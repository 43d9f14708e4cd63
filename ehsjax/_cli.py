"""The `ehsjax` command line: simulate, reproduce, certify, sweep, tune."""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np


class CLIError(Exception):
    """Bad input: reported on stderr with exit code 2."""


def _atomic_write(path: str | Path, write_fn, suffix: str):
    """Write through a temporary file in the same folder, then rename: nothing
    half-written is ever left at `path`."""
    path = Path(path)
    if path.parent and not path.parent.exists():
        raise CLIError(f"output folder {str(path.parent)!r} does not exist")
    fd, tmp = tempfile.mkstemp(dir=str(path.parent or "."), suffix=suffix)
    os.close(fd)
    try:
        write_fn(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def _add_common(p, *, controllers=True):
    from ._plant import PRESETS
    from ._presets import CONTROLLERS

    if controllers:
        p.add_argument("--controller", default="proposed", help=f"one of {list(CONTROLLERS)}")
    p.add_argument("--preset", default="paper", help=f"plant preset, one of {sorted(PRESETS)}")
    p.add_argument("--plant", default=None, help="JSON file of plant parameter overrides by the paper's symbols")
    p.add_argument("--gains", default=None, help="JSON file of gain name -> value")
    p.add_argument("--reference", default=None, help="JSON file of a sum-of-sines reference")


def _add_solver(p):
    p.add_argument("--solver", default=None, help="solver method (default: the measured default)")
    p.add_argument("--rtol", type=float, default=None)
    p.add_argument("--atol", type=float, default=None)
    p.add_argument("--dt", type=float, default=None, help="fixed step [s] (with no rtol/atol)")


def _solver_from(args):
    from ._closed_loop import DEFAULT_SOLVER, Solver

    if args.solver is None and args.rtol is None and args.atol is None and args.dt is None:
        return DEFAULT_SOLVER
    method = args.solver or DEFAULT_SOLVER.method
    if args.rtol is None and args.atol is None and args.dt is not None:
        return Solver(method, dt=args.dt)
    rtol = args.rtol if args.rtol is not None else DEFAULT_SOLVER.rtol
    atol = args.atol if args.atol is not None else DEFAULT_SOLVER.atol
    return Solver(method, dt=args.dt or DEFAULT_SOLVER.dt, rtol=rtol, atol=atol, dtmax=DEFAULT_SOLVER.dtmax)


def _setup(args):
    """Plant, controller, reference from the common options (validated, nothing compiled)."""
    from ._plant import ehs_preset
    from ._presets import load_gains, load_plant_overrides, make_controller
    from ._reference import SineSumReference, paper_reference

    overrides = load_plant_overrides(args.plant) if args.plant else {}
    plant = ehs_preset(args.preset, **overrides)
    gains = load_gains(args.gains) if args.gains else None
    controller = make_controller(args.controller, plant, gains) if hasattr(args, "controller") else None
    ref = SineSumReference.from_json(args.reference) if args.reference else paper_reference()
    return plant, controller, ref


def _fmt(v):
    if isinstance(v, bool):
        return "yes" if v else "NO"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _how(meta) -> str:
    s = meta["solver"]
    if "rtol" in s:
        sol = f"{s['method']} adaptive (rtol={s['rtol']:g}, atol={s['atol']:g})"
    else:
        sol = f"{s['method']} fixed dt={s['dt']:g} s"
    return (
        f"solver {sol}; horizon t1={meta['t1']:g} s; metrics on a {meta['metric_dt']:g} s grid; "
        f"steady window [{meta['steady_window'][0]:g}, {meta['steady_window'][1]:g}] s; "
        f"transient window [0, {meta['transient_window'][1]:g}] s"
    )


def cmd_simulate(args) -> int:
    from ._analysis import estimation_errors, true_terms_along
    from ._closed_loop import check_horizon, simulate
    from ._metrics import RESULT_CODES

    if not args.out:
        raise CLIError("--out FILE.npz is required")
    if not str(args.out).endswith(".npz"):
        raise CLIError(f"--out must end in .npz; got {args.out!r}")
    t1 = check_horizon(args.t1)
    plant, controller, ref = _setup(args)
    solver = _solver_from(args)
    sim = simulate(plant, controller, ref, t1, solver=solver)
    meta = dict(sim.meta)
    meta.update(preset=args.preset, metrics=sim.metrics, result=sim.result,
                result_text=RESULT_CODES[sim.result], stats=sim.stats)
    arrays = {"t": sim.t, "x": sim.x, "u": sim.u, "x1d": sim.x1d,
              "t_metric": sim.t_metric, "error_metric": sim.error_metric, "u_metric": sim.u_metric}
    if "xhat" in sim.diagnostics:
        tr = true_terms_along(plant, sim)
        arrays.update(
            xhat=sim.diagnostics["xhat"], theta_hat=sim.diagnostics["theta_hat"],
            phi_hat=sim.diagnostics["phi_hat"], positive_part=sim.diagnostics["positive_part"],
            x_true=tr["x_sf"], f_true=tr["f_true"], d_true=tr["d_true"], lumped_true=tr["lumped_true"],
        )
        if plant.order >= 3:
            arrays.update(f2_true=tr["f_true"][:, 1], f3_true=tr["f_true"][:, 2])
        meta["max_abs_estimation_error_steady"] = estimation_errors(plant, sim, meta["steady_window"])
    arrays["meta"] = np.asarray(json.dumps(meta, default=float))
    _atomic_write(args.out, lambda tmp: np.savez(open(tmp, "wb"), **arrays), ".npz")
    print(f"{controller.name} on preset {args.preset!r}: {RESULT_CODES[sim.result]}")
    for k, v in sim.metrics.items():
        unit = " V" if k == "max_abs_u" else ("" if k == "success" else " m")
        print(f"  {k:26s} {_fmt(v)}{unit}")
    if "max_abs_estimation_error_steady" in meta:
        print(f"  {'max |x_k - xhat_k| steady':26s} " + ", ".join(_fmt(v) for v in meta["max_abs_estimation_error_steady"]))
    print(f"  ({_how(meta)}; {sim.stats['num_steps']} steps)")
    print(f"wrote {args.out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ehsjax", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("simulate", help="simulate one closed loop and save it as .npz")
    _add_common(p)
    _add_solver(p)
    p.add_argument("--t1", type=float, default=4.0, help="horizon [s] (default 4)")
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_simulate)

    from . import _cli_extra

    _cli_extra.register(sub, _add_common, _add_solver)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (CLIError, ValueError) as e:
        print(f"ehsjax {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
