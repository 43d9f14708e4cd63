"""`ehsjax montecarlo`: robustness over plants drawn around a preset."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..._batch._montecarlo import MC_PARAMETERS, montecarlo
from ..._core._validate import check_spread
from .._io import atomic_write, check_output_path, write_figure, write_json
from .._progress import progress_bar
from .._tables import format_montecarlo
from ._common import (
    CommonInputs,
    RunTime,
    add_common,
    add_resume,
    add_solver,
    add_yes,
    check_count,
    check_memory,
    check_parameter_box,
    check_run_time,
    check_seed,
    check_t1,
    checkpoint_for,
    common_request,
    finish_checkpoint,
    parameter_names,
    print_run_time,
    start_checkpoint,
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


@dataclass(frozen=True)
class MontecarloRequest:
    """Every checked input of `ehsjax montecarlo`: the loop, horizon and options (`common`),
    the digital loop (`sampled`, or None), the draws (`samples`, `spread`, `seed`, the
    parameter `names`), the batching (`chunk_size`, the `checkpoint` folder, `resume`), the
    files (`out`, `plot`, `json`), the expected `run_time`, `quiet`."""

    common: CommonInputs
    sampled: Any
    samples: int
    spread: float
    seed: int
    names: tuple[str, ...]
    chunk_size: int
    checkpoint: Path
    resume: bool
    out: str
    plot: str | None
    json: str | None
    run_time: RunTime
    quiet: bool


def montecarlo_request(args) -> MontecarloRequest:
    """The one reader of `args`: every value checked before anything is compiled (output
    paths, numbers, names, the sampled box at both ends, memory, expected time, checkpoint)."""
    check_output_path(args.out, ".npz", "--out")
    if args.plot is not None:
        check_output_path(args.plot, ".png", "--plot")
    if args.json is not None:
        check_output_path(args.json, ".json", "--json")
    samples = check_count(args.samples, "--samples")
    spread = check_spread(args.spread, "--spread")
    seed = check_seed(args.seed)
    chunk_size = check_count(args.chunk_size, "--chunk-size")
    t1 = check_t1(args.t1)
    names = parameter_names(args.params)
    common = common_request(args, t1)
    names = tuple(common.plant.uncertain_parameters()) if names is None else names
    sampled, options = sampled_loop_from(args, common.plant, common.controller, common.reference, t1, common.options)
    common = dataclasses.replace(common, options=options)
    check_parameter_box(common.plant, names, spread)
    check_memory(t1, options, batch=min(chunk_size, samples), fix="shorten --t1 or lower --chunk-size")
    run_time = check_run_time(args.yes, common.controller_name, samples, t1)
    folder = checkpoint_for(args.out, args.resume)
    return MontecarloRequest(common, sampled, samples, spread, seed, names, chunk_size, folder, bool(args.resume),
                             args.out, args.plot, args.json, run_time, bool(args.quiet))


def run(args) -> int:
    return _execute(montecarlo_request(args))


def _execute(req: MontecarloRequest) -> int:
    """Run the checked request: the batched draws, the file, the table, the figure and JSON."""
    c = req.common
    print_run_time("montecarlo", req.run_time)
    print(f"ehsjax montecarlo: {c.controller.display_name()!r} on preset {c.preset!r}, {req.samples} plants, "
          f"+-{100 * req.spread:g}% uniform on {list(req.names)}, seed {req.seed}, t1 = {c.t1:g} s")
    start_checkpoint(req.checkpoint, req.resume)
    mc = montecarlo(c.plant, c.controller, req.samples, req.spread, req.seed, c.t1, reference=c.reference,
                    names=req.names, options=c.options, chunk_size=req.chunk_size,
                    progress=progress_bar("montecarlo"), checkpoint=req.checkpoint, resume=req.resume,
                    sampled=req.sampled)
    mc.sweep.meta.update(preset=c.preset, controller_preset=c.controller_name)
    atomic_write(req.out, mc.save, ".npz")
    finish_checkpoint(req.checkpoint)
    print(format_montecarlo(mc.table, c.plant.output_unit()))
    m = mc.sweep.meta
    grid = m.get("metric_grid") or f"a {m['metric_dt']:g} s grid"
    print(f"(solver {m['solver']}; steady window {m['steady_window']}; metrics on {grid}; "
          f"{m['wall_time_s']:.1f} s wall incl. compile)")
    if m.get("sampled_loop"):
        print(f"(every plant: {sampled_text(m['sampled_loop'])})")
    if req.plot:
        from .._study_figures import fig_montecarlo

        write_figure(req.plot, fig_montecarlo(mc))
        print(f"wrote {req.plot}")
    if req.json:
        doc = {"table": mc.table, "spread": req.spread, "seed": req.seed, "t1": c.t1, "controller": c.controller_name,
               "preset": c.preset, "box": m["montecarlo_box"], "sampled_loop": m.get("sampled_loop")}
        write_json(req.json, doc)
        print(f"wrote {req.json}")
    print(f"wrote {req.out}")
    return 0
