"""`ehsjax sweep`: a batched gain or plant-parameter sweep."""

from __future__ import annotations

import math

import numpy as np

from ..._batch._params import MAX_CONFIGS, grid, parse_range, random_samples, resolve, validate_values
from ..._batch._sweep import sweep
from ..._core._metrics import METRIC_NAMES, metric_unit
from ..._core._results import RESULT_CODES
from .._io import atomic_write, check_output_path, write_figure
from .._progress import progress_bar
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

HELP = "batched gain / parameter sweep in one compiled call"


def add_arguments(p):
    add_common(p)
    add_solver(p)
    p.add_argument("--param", action="append", default=[], help="name=lo:hi:count (repeatable)")
    p.add_argument("--log", action="store_true", help="log-spaced grid / log-uniform samples")
    p.add_argument("--random", type=int, default=None, help="N random samples in the box instead of a grid")
    p.add_argument("--seed", type=int, default=0, help="seed of --random")
    p.add_argument("--t1", type=float, default=2.0, help="horizon [s]")
    p.add_argument("--chunk-size", type=int, default=64, help="configurations per batched call")
    add_resume(p)
    p.add_argument("--metric", default="rms_error_steady",
                   help=f"metric to rank by, one of {[m for m in METRIC_NAMES if m != 'success']}")
    p.add_argument("--top", type=int, default=5, help="rows of the ranked table")
    p.add_argument("--out", required=True, help="FILE.npz: parameters, metrics, result codes, meta (ehsjax.load)")
    p.add_argument("--plot", default=None, help="heatmap PNG (first two parameters)")
    add_sampled_loop(p)
    add_yes(p)


def _params(args, plant, controller):
    """The swept values, after checking names, counts, sizes and values (nothing allocated
    before the total number of configurations is known to be within the limit)."""
    try:
        ranges = [parse_range(t) for t in args.param]
    except ValueError as e:
        raise CLIError(str(e)) from None
    names = [r[0] for r in ranges]
    if len(set(names)) != len(names):
        raise CLIError(f"a parameter is given twice: {names}")
    spec = resolve(plant, controller, names, what="sweep parameter (--param)")
    # The extremes of every range through the constructors' checks (e.g. gamma2 < 0, Ps <= Pt).
    validate_values(plant, controller, spec, [np.array([lo, hi]) for _, lo, hi, _ in ranges])
    if args.random is not None:
        n = check_count(args.random, "--random")
        return names, n, lambda: random_samples({n_: (lo, hi) for n_, lo, hi, _ in ranges}, n, args.seed,
                                                log=args.log)
    grid_ranges = {n_: (lo, hi, c) for n_, lo, hi, c in ranges}
    n = math.prod(c for _, _, _, c in ranges)
    if n > MAX_CONFIGS:
        counts = " x ".join(str(c) for _, _, _, c in ranges)
        raise CLIError(f"the grid has {counts} = {n} configurations, above the limit of {MAX_CONFIGS}: use fewer "
                       "points per --param (or --random N)")
    if args.log:
        bad = [(n_, lo) for n_, lo, _, _ in ranges if lo <= 0]
        if bad:
            raise CLIError(f"--log needs positive ranges; {bad[0][0]!r} starts at {bad[0][1]}")
    return names, n, lambda: grid(grid_ranges, log=args.log)


def _report(res, names, args):
    ok = int(np.sum(res.result == 0))
    print(f"{res.n} configurations of {res.meta['controller']!r} on preset {args.preset!r}: {ok} succeeded")
    for code in sorted(set(res.result.tolist()) - {0}):
        print(f"  {int(np.sum(res.result == code))} x code {code}: {RESULT_CODES[code]}")
    print(f"best {args.top} by {args.metric}:")
    shown = ["max_abs_error_steady", "rms_error_steady", "max_abs_u", "overshoot", "settling_time", "iae",
             "total_variation_u"]
    cols = names + shown + ([args.metric] if args.metric not in shown else [])
    print("  " + " ".join(f"{c[:14]:>14s}" for c in cols))
    units = res.meta.get("units") or {}
    yu, uu = units.get("output", "m"), units.get("input", "V")
    shown_units = [f"[{metric_unit(c, yu, uu)}]" if c in METRIC_NAMES and metric_unit(c, yu, uu) else "" for c in cols]
    print("  " + " ".join(f"{u:>14s}" for u in shown_units))
    for row in res.best(args.metric, args.top):
        print("  " + " ".join(f"{row[c]:14.4g}" for c in cols))
    print("  (every metric of ehsjax.METRIC_NAMES is in the file; step metrics: 10-90% rise, 2% settling band)")
    if res.margins:
        print("(72) margins per configuration saved as margin_* arrays")
    m = res.meta
    grid = m.get("metric_grid") or f"a {m['metric_dt']:g} s grid"
    print(f"(solver {m['solver']}; t1={m['t1']:g} s; steady window {m['steady_window']}; metrics on {grid}; "
          f"chunks of {m['chunk_size']} on {len(m['devices'])} device(s); {m['wall_time_s']:.1f} s wall incl. compile)")
    if res.meta.get("sampled_loop"):
        s = res.meta["sampled_loop"]
        print(f"(every configuration: {sampled_text(s)}, at most {s['interval_max_steps']} solver steps per interval)")


def run(args) -> int:
    # Everything is checked before anything is allocated or compiled: output paths, names,
    # numbers, sizes, memory, expected time.
    if not args.param:
        raise CLIError("give at least one --param name=lo:hi:count")
    check_output_path(args.out, ".npz", "--out")
    if args.plot:
        check_output_path(args.plot, ".png", "--plot")
    if args.metric not in METRIC_NAMES or args.metric == "success":
        raise CLIError(f"--metric must be one of {[m for m in METRIC_NAMES if m != 'success']}; got {args.metric!r}")
    check_count(args.top, "--top")
    check_count(args.chunk_size, "--chunk-size")
    check_seed(args.seed)
    t1 = check_t1(args.t1)
    plant, controller, ref = setup(args)
    options = options_from(args)
    options.check(t1)
    sampled, options = sampled_loop_from(args, plant, controller, ref, t1, options)
    names, n, make_values = _params(args, plant, controller)
    check_memory(t1, options, batch=min(args.chunk_size, n), what="--t1", fix="shorten --t1 or lower --chunk-size")
    check_run_time(args, args.controller, n, t1, "sweep")
    folder = checkpoint_for(args)
    params = make_values()
    res = sweep(plant, controller, params, ref, t1, options=options, chunk_size=args.chunk_size,
                progress=progress_bar("sweep"), checkpoint=folder, resume=args.resume, sampled=sampled)
    res.meta["preset"] = args.preset
    atomic_write(args.out, res.save, ".npz")
    finish_checkpoint(folder)
    _report(res, names, args)
    if args.plot:
        from .._study_figures import fig_sweep

        write_figure(args.plot, fig_sweep(res, args.metric))
        print(f"wrote {args.plot}")
    print(f"wrote {args.out}")
    return 0
