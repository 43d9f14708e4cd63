"""Options shared by the commands: plant, controller, gains, reference, solver, and how results are described."""

from __future__ import annotations

from ..._core._reference import SineSumReference, paper_reference
from ..._designs import CONTROLLER_PLANT, CONTROLLERS, PLANT_MODELS, make_controller, make_plant
from ..._loop._options import DEFAULT_OPTIONS, DEFAULT_SOLVER, Options, Solver
from ..._plant import PRESETS
from .._inputs import load_gains, load_plant_overrides
from .._io import CLIError

__all__ = ["CLIError", "add_common", "add_solver", "fmt", "how", "options_from", "setup", "solver_from"]


def add_common(p, *, controllers=True, default_controller="proposed"):
    if controllers:
        p.add_argument("--controller", default=default_controller, help=f"one of {list(CONTROLLERS)}")
    p.add_argument("--plant-model", default=None,
                   help=f"one of {sorted(PLANT_MODELS)} (default: the model the controller is designed for)")
    p.add_argument("--preset", default="paper", help=f"plant preset, one of {sorted(PRESETS)}")
    p.add_argument("--plant", default=None, help="JSON file of plant parameter overrides by the paper's symbols")
    p.add_argument("--gains", default=None, help="JSON file of gain name -> value")
    p.add_argument("--reference", default=None, help="JSON file of a sum-of-sines reference")


def add_solver(p):
    p.add_argument("--solver", default=None, help="solver method (default: the measured default)")
    p.add_argument("--rtol", type=float, default=None)
    p.add_argument("--atol", type=float, default=None)
    p.add_argument("--dt", type=float, default=None, help="fixed step [s] (with no rtol/atol)")


def solver_from(args) -> Solver:
    if args.solver is None and args.rtol is None and args.atol is None and args.dt is None:
        return DEFAULT_SOLVER
    method = args.solver or DEFAULT_SOLVER.method
    if args.rtol is None and args.atol is None and args.dt is not None:
        return Solver(method, dt=args.dt)
    rtol = args.rtol if args.rtol is not None else DEFAULT_SOLVER.rtol
    atol = args.atol if args.atol is not None else DEFAULT_SOLVER.atol
    return Solver(method, dt=args.dt or DEFAULT_SOLVER.dt, rtol=rtol, atol=atol, dtmax=DEFAULT_SOLVER.dtmax)


def options_from(args, base: Options = DEFAULT_OPTIONS) -> Options:
    """`base` with the solver named on the command line."""
    return Options(solver_from(args), base.bounds, base.metric_dt, base.steady_start, base.transient_end)


def setup(args):
    """Plant, controller, reference from the common options (validated, nothing compiled)."""
    overrides = load_plant_overrides(args.plant) if args.plant else {}
    name = getattr(args, "controller", None)
    model = args.plant_model or (CONTROLLER_PLANT[name] if name in CONTROLLER_PLANT else "ehs")
    plant = make_plant(model, args.preset, **overrides)
    gains = load_gains(args.gains) if args.gains else None
    controller = make_controller(name, plant, gains) if name is not None else None
    ref = SineSumReference.from_json(args.reference) if args.reference else paper_reference()
    return plant, controller, ref


def fmt(v):
    if isinstance(v, bool):
        return "yes" if v else "NO"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def how(meta) -> str:
    """One line: how the numbers of a result were obtained."""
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
