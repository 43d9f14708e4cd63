"""Sub-commands beyond `simulate` (registered by `ehsjax._cli`)."""

from __future__ import annotations


def cmd_reproduce(args) -> int:
    from ._cli import _solver_from
    from ._closed_loop import check_horizon
    from ._presets import load_gains, load_plant_overrides
    from ._reference import SineSumReference
    from ._reproduce import format_table, run_reproduce

    t1 = check_horizon(args.t1)
    gains = load_gains(args.gains) if args.gains else None
    overrides = load_plant_overrides(args.plant) if args.plant else None
    ref = SineSumReference.from_json(args.reference) if args.reference else None
    print(f"ehsjax reproduce: preset {args.preset!r}, t1 = {t1:g} s, writing to {args.out}/")
    metrics = run_reproduce(args.out, args.preset, t1, gains, overrides, ref, _solver_from(args),
                            figures=not args.no_figures)
    print()
    print(format_table(metrics))
    print(f"\nwrote {args.out}/metrics.json" + ("" if args.no_figures else " and figures fig2-fig9 (PNG)"))
    return 0


def register(sub, add_common, add_solver):
    from ._reproduce import DEFAULT_T1

    p = sub.add_parser("reproduce", help="Section 5: PID, BSC and the proposed controller, metrics and figures")
    add_common(p, controllers=False)
    add_solver(p)
    p.add_argument("--out", default="reproduce_out", help="output folder (default reproduce_out)")
    p.add_argument("--t1", type=float, default=DEFAULT_T1, help=f"horizon [s] (default {DEFAULT_T1:g})")
    p.add_argument("--no-figures", action="store_true", help="metrics only")
    p.set_defaults(func=cmd_reproduce)
