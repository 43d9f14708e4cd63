"""`ehsjax montecarlo`: robustness over plants drawn around a preset."""

from __future__ import annotations

from ..._batch._montecarlo import MC_PARAMETERS, check_montecarlo, montecarlo
from ..._loop._options import check_horizon
from .._io import atomic_write, write_figure, write_json
from .._progress import progress_bar
from .._tables import format_montecarlo
from ._common import CLIError, add_common, add_solver, options_from, setup

HELP = "robustness: plant parameters uniform in +-spread, batched runs, quantiles"


def add_arguments(p):
    add_common(p)
    add_solver(p)
    p.add_argument("--samples", type=int, required=True, help="number of sampled plants")
    p.add_argument("--spread", type=float, default=0.2, help="relative half-width, in (0, 1) (default 0.2 = +-20%%)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--t1", type=float, default=3.0, help="horizon [s] (default 3)")
    p.add_argument("--params", default=",".join(MC_PARAMETERS), help="comma-separated plant parameters to draw")
    p.add_argument("--chunk-size", type=int, default=64)
    p.add_argument("--out", required=True, help="FILE.npz (per-sample parameters, metrics, result codes, meta)")
    p.add_argument("--plot", default=None, help="histogram PNG")
    p.add_argument("--json", default=None, help="the summary table as JSON")


def run(args) -> int:
    if not str(args.out).endswith(".npz"):
        raise CLIError(f"--out must end in .npz; got {args.out!r}")
    if args.plot is not None and not str(args.plot).endswith(".png"):
        raise CLIError(f"--plot must end in .png; got {args.plot!r}")
    samples, spread = check_montecarlo(args.samples, args.spread)
    if args.seed < 0:
        raise CLIError(f"--seed must be >= 0; got {args.seed}")
    if args.chunk_size <= 0:
        raise CLIError(f"--chunk-size must be positive; got {args.chunk_size}")
    t1 = check_horizon(args.t1)
    names = tuple(n.strip() for n in args.params.split(",") if n.strip())
    plant, controller, ref = setup(args)
    print(f"ehsjax montecarlo: {controller.display_name()!r} on preset {args.preset!r}, {samples} plants, "
          f"+-{100 * spread:g}% uniform on {list(names)}, seed {args.seed}, t1 = {t1:g} s")
    mc = montecarlo(plant, controller, samples, spread, args.seed, t1, reference=ref, names=names,
                    options=options_from(args), chunk_size=args.chunk_size,
                    progress=progress_bar("montecarlo"))
    mc.sweep.meta.update(preset=args.preset, controller_preset=args.controller)
    atomic_write(args.out, mc.save, ".npz")
    print(format_montecarlo(mc.table))
    m = mc.sweep.meta
    print(f"(solver {m['solver']}; steady window {m['steady_window']}; metrics on a {m['metric_dt']:g} s grid; "
          f"{m['wall_time_s']:.1f} s wall incl. compile)")
    if args.plot:
        from .._plot import fig_montecarlo

        write_figure(args.plot, fig_montecarlo(mc))
        print(f"wrote {args.plot}")
    if args.json:
        doc = {"table": mc.table, "spread": spread, "seed": args.seed, "t1": t1, "controller": args.controller,
               "preset": args.preset, "box": m["montecarlo_box"]}
        write_json(args.json, doc)
        print(f"wrote {args.json}")
    print(f"wrote {args.out}")
    return 0
