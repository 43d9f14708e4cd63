"""`ehsjax montecarlo`: robustness over plants drawn around a preset."""

from __future__ import annotations

from ..._batch._box import parameter_box
from ..._batch._montecarlo import MC_PARAMETERS, montecarlo
from ..._core._validate import check_spread
from .._io import atomic_write, check_output_path, write_figure, write_json
from .._progress import progress_bar
from .._tables import format_montecarlo
from ._common import (
    CLIError,
    add_common,
    add_resume,
    add_solver,
    add_yes,
    check_count,
    check_memory,
    check_run_time,
    check_seed,
    check_t1,
    checkpoint_for,
    finish_checkpoint,
    options_from,
    setup,
)
from ._sample_rate import add_sampled_loop, sampled_loop_from, sampled_text

HELP = "robustness: plant parameters uniform in +-spread, batched runs, quantiles"


def add_arguments(p):
    add_common(p)
    add_solver(p)
    p.add_argument("--samples", type=int, required=True, help="number of sampled plants")
    p.add_argument("--spread", type=float, default=0.2, help="relative half-width, in (0, 1) (default 0.2 = +-20%%)")
    p.add_argument("--seed", type=int, default=0, help="seed of the draws")
    p.add_argument("--t1", type=float, default=3.0, help="horizon [s] (default 3)")
    p.add_argument("--params", default=None,
                   help="comma-separated plant parameters to draw (default: the plant's uncertain_parameters(), "
                        f"for the EHS {','.join(MC_PARAMETERS)})")
    p.add_argument("--chunk-size", type=int, default=64, help="configurations per batched call")
    add_resume(p)
    p.add_argument("--out", required=True, help="FILE.npz (per-sample parameters, metrics, result codes, meta)")
    p.add_argument("--plot", default=None, help="histogram PNG")
    p.add_argument("--json", default=None, help="the summary table as JSON")
    add_sampled_loop(p)
    add_yes(p)


def _checked(args):
    """Every value checked before anything is compiled: output paths, numbers, names, the
    sampled box (each parameter at both ends); returns what `run` needs."""
    check_output_path(args.out, ".npz", "--out")
    if args.plot is not None:
        check_output_path(args.plot, ".png", "--plot")
    if args.json is not None:
        check_output_path(args.json, ".json", "--json")
    samples = check_count(args.samples, "--samples")
    spread = check_spread(args.spread, "--spread")
    check_seed(args.seed)
    check_count(args.chunk_size, "--chunk-size")
    t1 = check_t1(args.t1)
    names = None if args.params is None else tuple(n.strip() for n in args.params.split(",") if n.strip())
    if names is not None and not names:
        raise CLIError("--params names no plant parameter")
    if names is not None and len(set(names)) != len(names):
        raise CLIError(f"--params names a parameter twice: {list(names)}")
    plant, controller, ref = setup(args)
    names = tuple(plant.uncertain_parameters()) if names is None else names
    options = options_from(args)
    options.check(t1)
    sampled, options = sampled_loop_from(args, plant, controller, ref, t1, options)
    known = plant.parameter_names()
    unknown = [n for n in names if n not in known]
    if unknown:
        raise CLIError(f"unknown plant parameter(s) {unknown} in --params; known: {sorted(known)}")
    try:
        box = parameter_box(plant, spread, names)
        for n, (lo, hi) in box.items():  # both ends of the box through the plant's checks
            plant.replace(**{n: lo})
            plant.replace(**{n: hi})
    except ValueError as e:
        raise CLIError(f"the +-{100 * spread:g}% box is not a valid plant: {e}") from None
    return samples, spread, t1, names, plant, controller, ref, options, sampled


def run(args) -> int:
    # Everything is checked before anything is compiled (_checked), then memory and expected time.
    samples, spread, t1, names, plant, controller, ref, options, sampled = _checked(args)
    check_memory(t1, options, batch=min(args.chunk_size, samples), fix="shorten --t1 or lower --chunk-size")
    check_run_time(args, args.controller, samples, t1, "montecarlo")
    print(f"ehsjax montecarlo: {controller.display_name()!r} on preset {args.preset!r}, {samples} plants, "
          f"+-{100 * spread:g}% uniform on {list(names)}, seed {args.seed}, t1 = {t1:g} s")
    folder = checkpoint_for(args)
    mc = montecarlo(plant, controller, samples, spread, args.seed, t1, reference=ref, names=names,
                    options=options, chunk_size=args.chunk_size,
                    progress=progress_bar("montecarlo"), checkpoint=folder, resume=args.resume, sampled=sampled)
    mc.sweep.meta.update(preset=args.preset, controller_preset=args.controller)
    atomic_write(args.out, mc.save, ".npz")
    finish_checkpoint(folder)
    print(format_montecarlo(mc.table, plant.output_unit()))
    m = mc.sweep.meta
    grid = m.get("metric_grid") or f"a {m['metric_dt']:g} s grid"
    print(f"(solver {m['solver']}; steady window {m['steady_window']}; metrics on {grid}; "
          f"{m['wall_time_s']:.1f} s wall incl. compile)")
    if m.get("sampled_loop"):
        print(f"(every plant: {sampled_text(m['sampled_loop'])})")
    if args.plot:
        from .._study_figures import fig_montecarlo

        write_figure(args.plot, fig_montecarlo(mc))
        print(f"wrote {args.plot}")
    if args.json:
        doc = {"table": mc.table, "spread": spread, "seed": args.seed, "t1": t1, "controller": args.controller,
               "preset": args.preset, "box": m["montecarlo_box"], "sampled_loop": m.get("sampled_loop")}
        write_json(args.json, doc)
        print(f"wrote {args.json}")
    print(f"wrote {args.out}")
    return 0
