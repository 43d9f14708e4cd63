"""`ehsjax sweep`: a batched gain or plant-parameter sweep."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..._batch._params import MAX_CONFIGS, grid, parse_range, random_samples, resolve, validate_values
from ..._batch._sweep import sweep
from ..._batch._tolerance import DEFAULT_MEMBERS, DEFAULT_RTOLS, tolerance_search
from ..._core._metrics import METRIC_NAMES, metric_unit
from ..._core._results import RESULT_CODES
from ..._plant._base import plant_units
from .._io import atomic_write, check_output_path, write_figure
from .._progress import progress_bar
from ._common import (
    CLIError,
    CommonInputs,
    RunTime,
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
    common_request,
    finish_checkpoint,
    print_run_time,
    start_checkpoint,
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
    p.add_argument("--tolerance-search", action="store_true",
                   help="before the sweep, find the loosest rtol = atol of 1e-6..1e-9 that keeps the loop as given "
                        "and 4 of the configurations within --within of the tight reference "
                        "(ehsjax.tolerance_search), and sweep at it")
    p.add_argument("--within", type=float, default=1e-8,
                   help="largest |e - e_ref| [output units] that --tolerance-search accepts")
    add_sampled_loop(p)
    add_yes(p)


@dataclass(frozen=True)
class ParameterGrid:
    """The swept values, checked: `ranges` `(name, lo, hi, count)`, a grid of their counts
    or (`random`) that many samples of the box drawn with `seed`; `log` spacing."""

    ranges: tuple
    random: int | None
    seed: int
    log: bool

    @property
    def names(self) -> list[str]:
        return [r[0] for r in self.ranges]

    @property
    def size(self) -> int:
        return self.random if self.random is not None else math.prod(c for _, _, _, c in self.ranges)

    def values(self) -> dict:
        """The values of every configuration (allocated here, after every check)."""
        if self.random is not None:
            return random_samples({n: (lo, hi) for n, lo, hi, _ in self.ranges}, self.random, self.seed,
                                  log=self.log)
        return grid({n: (lo, hi, c) for n, lo, hi, c in self.ranges}, log=self.log)


def _parameter_grid(param, random, seed, log, plant, controller) -> ParameterGrid:
    """The swept values, after checking names, counts, sizes and values (nothing allocated
    before the total number of configurations is known to be within the limit)."""
    try:
        ranges = tuple(parse_range(t) for t in param)
    except ValueError as e:
        raise CLIError(str(e)) from None
    names = [r[0] for r in ranges]
    if len(set(names)) != len(names):
        raise CLIError(f"a parameter is given twice: {names}")
    spec = resolve(plant, controller, names, what="sweep parameter (--param)")
    # The extremes of every range through the constructors' checks (e.g. gamma2 < 0, Ps <= Pt).
    validate_values(plant, controller, spec, [np.array([lo, hi]) for _, lo, hi, _ in ranges])
    if random is not None:
        return ParameterGrid(ranges, check_count(random, "--random"), seed, log)
    n = math.prod(c for _, _, _, c in ranges)
    if n > MAX_CONFIGS:
        counts = " x ".join(str(c) for _, _, _, c in ranges)
        raise CLIError(f"the grid has {counts} = {n} configurations, above the limit of {MAX_CONFIGS}: use fewer "
                       "points per --param (or --random N)")
    if log:
        bad = [(n_, lo) for n_, lo, _, _ in ranges if lo <= 0]
        if bad:
            raise CLIError(f"--log needs positive ranges; {bad[0][0]!r} starts at {bad[0][1]}")
    return ParameterGrid(ranges, None, seed, log)


def _report(res, req: SweepRequest):
    ok = int(np.sum(res.result == 0))
    names = req.grid.names
    print(f"{res.n} configurations of {res.meta['controller']!r} on preset {req.common.preset!r}: {ok} succeeded")
    for code in sorted(set(res.result.tolist()) - {0}):
        print(f"  {int(np.sum(res.result == code))} x code {code}: {RESULT_CODES[code]}")
    print(f"best {req.top} by {req.metric}:")
    shown = ["max_abs_error_steady", "rms_error_steady", "max_abs_u", "overshoot", "settling_time", "iae",
             "total_variation_u"]
    cols = names + shown + ([req.metric] if req.metric not in shown else [])
    print("  " + " ".join(f"{c[:14]:>14s}" for c in cols))
    units = res.meta.get("units") or {}
    yu, uu = units.get("output", "m"), units.get("input", "V")
    shown_units = [f"[{metric_unit(c, yu, uu)}]" if c in METRIC_NAMES and metric_unit(c, yu, uu) else "" for c in cols]
    print("  " + " ".join(f"{u:>14s}" for u in shown_units))
    for row in res.best(req.metric, req.top):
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


def _report_search(found, options, unit):
    """What `--tolerance-search` found, and how."""
    within = f"{found['within']:g} {unit}".strip()
    how = (f"on the loop as given and {len(found['members']) - 1} of the configurations, against the tight "
           f"reference over [0, {found['t1']:g}] s on the {found['metric_dt']:g} s metric grid; "
           f"{found['wall_s']:.1f} s")
    if found["unchecked"]:
        print(f"tolerance search: no tight reference finished for {'; '.join(found['unchecked'])}: not checked")
    if found["rtol"] is None:
        print(f"tolerance search: no rtol of {found['candidates']} keeps every checked run within {within} "
              f"({how}); sweeping at {options.solver.text()}")
        return
    worst = max(r["max_abs_e_minus_e_ref"] for r in found["rows"] if r["rtol"] == found["rtol"])
    steps = {s["rtol"]: s["median_steps"] for s in found["steps"]}[found["rtol"]]
    print(f"tolerance search: rtol = atol = {found['rtol']:g} keeps every checked run within {within} "
          f"(worst {worst:.2g} {unit}; median {steps:.0f} steps) {how}")
    print("  (only the checked runs are compared with the reference; the rest of the sweep is not)")


@dataclass(frozen=True)
class SweepRequest:
    """Every checked input of `ehsjax sweep`: the loop, horizon and options (`common`), the
    digital loop (`sampled`, or None), the `grid`, the ranking (`metric`, `top`), the
    batching (`chunk_size`, the `checkpoint` folder, `resume`), the files (`out`, `plot`),
    the expected `run_time`, `quiet`."""

    common: CommonInputs
    sampled: Any
    grid: ParameterGrid
    metric: str
    top: int
    chunk_size: int
    checkpoint: Path
    resume: bool
    out: str
    plot: str | None
    run_time: RunTime
    quiet: bool
    within: float | None = None


def _tolerance_search_bound(args, sampled) -> float | None:
    """The bound of `--tolerance-search` (None without it), checked against the flags it excludes."""
    if not args.tolerance_search:
        return None
    given = [f for f, v in (("--rtol", args.rtol), ("--atol", args.atol), ("--dt", args.dt)) if v is not None]
    if given:
        raise CLIError(f"--tolerance-search chooses the tolerance itself; leave out {', '.join(given)}")
    if sampled is not None:
        raise CLIError("--tolerance-search checks the continuous loop; it does not combine with --sample-period")
    w = args.within
    if not (isinstance(w, float) and math.isfinite(w) and w > 0):
        raise CLIError(f"--within must be a positive number; got {w!r}")
    return w


def sweep_request(args) -> SweepRequest:
    """The one reader of `args`: everything checked before anything is allocated or
    compiled (output paths, names, numbers, sizes, memory, expected time, checkpoint)."""
    if not args.param:
        raise CLIError("give at least one --param name=lo:hi:count")
    check_output_path(args.out, ".npz", "--out")
    if args.plot:
        check_output_path(args.plot, ".png", "--plot")
    if args.metric not in METRIC_NAMES or args.metric == "success":
        raise CLIError(f"--metric must be one of {[m for m in METRIC_NAMES if m != 'success']}; got {args.metric!r}")
    top = check_count(args.top, "--top")
    chunk_size = check_count(args.chunk_size, "--chunk-size")
    seed = check_seed(args.seed)
    t1 = check_t1(args.t1)
    common = common_request(args, t1)
    sampled, options = sampled_loop_from(args, common.plant, common.controller, common.reference, t1, common.options)
    common = dataclasses.replace(common, options=options)
    within = _tolerance_search_bound(args, sampled)
    values = _parameter_grid(args.param, args.random, seed, args.log, common.plant, common.controller)
    check_memory(t1, options, batch=min(chunk_size, values.size), what="--t1",
                 fix="shorten --t1 or lower --chunk-size")
    run_time = check_run_time(args.yes, common.controller_name, values.size, t1)
    folder = checkpoint_for(args.out, args.resume)
    return SweepRequest(common, sampled, values, args.metric, top, chunk_size, folder, bool(args.resume), args.out,
                        args.plot, run_time, bool(args.quiet), within)


def run(args) -> int:
    return _execute(sweep_request(args))


def _execute(req: SweepRequest) -> int:
    """Run the checked request: the batched sweep, its file, the ranked table, the heatmap."""
    c = req.common
    print_run_time("sweep", req.run_time)
    if req.within is not None:
        print(f"ehsjax sweep: the tolerance search runs first and is not in that estimate: it simulates the loop as "
              f"given and up to {DEFAULT_MEMBERS} of the configurations against a tight reference, at up to "
              f"{len(DEFAULT_RTOLS)} tolerances (one compilation each)")
    start_checkpoint(req.checkpoint, req.resume)
    params = req.grid.values()
    options, found = c.options, None
    if req.within is not None:
        found = tolerance_search(c.plant, c.controller, c.reference, c.t1, params=params, options=c.options,
                                 within=req.within)
        _report_search(found, c.options, plant_units(c.plant).get("output", ""))
        options = found["options"] or c.options
    res = sweep(c.plant, c.controller, params, c.reference, c.t1, options=options, chunk_size=req.chunk_size,
                progress=progress_bar("sweep"), checkpoint=req.checkpoint, resume=req.resume, sampled=req.sampled)
    res.meta["preset"] = c.preset
    if found is not None:
        res.meta["tolerance_search"] = {k: v for k, v in found.items() if k != "options"}
    atomic_write(req.out, res.save, ".npz")
    finish_checkpoint(req.checkpoint)
    _report(res, req)
    if req.plot:
        from .._study_figures import fig_sweep

        write_figure(req.plot, fig_sweep(res, req.metric))
        print(f"wrote {req.plot}")
    print(f"wrote {req.out}")
    return 0
