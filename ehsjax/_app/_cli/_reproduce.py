"""`ehsjax reproduce`: Section 5 of the paper, metrics and figures."""

from __future__ import annotations

from ..._core._reference import SineSumReference
from ..._loop._options import check_horizon
from .._inputs import load_gains, load_plant_overrides
from .._reproduce import DEFAULT_T1, run_reproduce
from .._tables import format_reproduce
from ._common import add_common, add_solver, options_from

HELP = "Section 5: PID, BSC and the proposed controller, metrics and figures"


def add_arguments(p):
    add_common(p, controllers=False)
    add_solver(p)
    p.add_argument("--out", default="reproduce_out", help="output folder (default reproduce_out)")
    p.add_argument("--t1", type=float, default=DEFAULT_T1, help=f"horizon [s] (default {DEFAULT_T1:g})")
    p.add_argument("--no-figures", action="store_true", help="metrics only")


def run(args) -> int:
    t1 = check_horizon(args.t1)
    gains = load_gains(args.gains) if args.gains else None
    overrides = load_plant_overrides(args.plant) if args.plant else None
    ref = SineSumReference.from_json(args.reference) if args.reference else None
    print(f"ehsjax reproduce: preset {args.preset!r}, t1 = {t1:g} s, writing to {args.out}/")
    metrics = run_reproduce(args.out, args.preset, t1, gains, overrides, ref, options_from(args),
                            figures=not args.no_figures)
    print()
    print(format_reproduce(metrics))
    print(f"\nwrote {args.out}/metrics.json" + ("" if args.no_figures else " and figures fig2-fig9 (PNG)"))
    return 0
