"""`ehsjax sweep`: a batched gain or plant-parameter sweep."""

from __future__ import annotations

import math

import numpy as np

from ..._batch._params import grid, random_samples
from ..._batch._sweep import sweep
from ..._core._metrics import METRIC_NAMES
from ..._core._results import RESULT_CODES
from ..._loop._options import check_horizon
from .._io import atomic_write, write_figure
from .._progress import progress_bar
from ._common import CLIError, add_common, add_solver, options_from, setup

HELP = "batched gain / parameter sweep in one compiled call"


def add_arguments(p):
    add_common(p)
    add_solver(p)
    p.add_argument("--param", action="append", default=[], help="name=lo:hi:count (repeatable)")
    p.add_argument("--log", action="store_true", help="log-spaced grid / log-uniform samples")
    p.add_argument("--random", type=int, default=None, help="N random samples in the box instead of a grid")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--t1", type=float, default=2.0)
    p.add_argument("--chunk-size", type=int, default=64)
    p.add_argument("--metric", default="rms_error_steady", help="metric to rank by")
    p.add_argument("--top", type=int, default=5)
    p.add_argument("--out", required=True)
    p.add_argument("--plot", default=None, help="heatmap PNG (first two parameters)")


def parse_range(text: str) -> tuple[str, float, float, int]:
    """`name=lo:hi:count` -> `(name, lo, hi, count)`."""
    try:
        name, rng = text.split("=", 1)
        lo, hi, cnt = rng.split(":")
        lo, hi = float(lo), float(hi)
        cnt = int(cnt)
    except ValueError:
        raise CLIError(f"--param must look like name=lo:hi:count (e.g. kappa1=100:1000:8); got {text!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise CLIError(f"range of {name!r} must be finite; got {lo}:{hi}")
    if cnt <= 0:
        raise CLIError(f"count of {name!r} must be positive; got {cnt}")
    if hi < lo or (hi == lo and cnt > 1):
        raise CLIError(f"range of {name!r} is empty or inverted: {lo}:{hi}")
    return name.strip(), lo, hi, cnt


def _params(args):
    ranges = [parse_range(t) for t in args.param]
    names = [r[0] for r in ranges]
    if len(set(names)) != len(names):
        raise CLIError(f"a parameter is given twice: {names}")
    if args.random is not None:
        if args.random <= 0:
            raise CLIError(f"--random must be a positive count; got {args.random}")
        return names, random_samples({n: (lo, hi) for n, lo, hi, _ in ranges}, args.random, args.seed, log=args.log)
    return names, grid({n: (lo, hi, c) for n, lo, hi, c in ranges}, log=args.log)


def _report(res, names, args):
    ok = int(np.sum(res.result == 0))
    print(f"{res.n} configurations of {res.meta['controller']!r} on preset {args.preset!r}: {ok} succeeded")
    for code in sorted(set(res.result.tolist()) - {0}):
        print(f"  {int(np.sum(res.result == code))} x code {code}: {RESULT_CODES[code]}")
    print(f"best {args.top} by {args.metric}:")
    cols = names + [m for m in METRIC_NAMES if m != "success"]
    print("  " + " ".join(f"{c:>14s}" for c in cols))
    for row in res.best(args.metric, args.top):
        print("  " + " ".join(f"{row[c]:14.4g}" for c in cols))
    if res.margins:
        print("(72) margins per configuration saved as margin_* arrays")
    m = res.meta
    print(f"(solver {m['solver']}; t1={m['t1']:g} s; steady window {m['steady_window']}; metrics on a "
          f"{m['metric_dt']:g} s grid; chunks of {m['chunk_size']} on {len(m['devices'])} device(s); "
          f"{m['wall_time_s']:.1f} s wall incl. compile)")


def run(args) -> int:
    if not args.param:
        raise CLIError("give at least one --param name=lo:hi:count")
    if not str(args.out).endswith(".npz"):
        raise CLIError(f"--out must end in .npz; got {args.out!r}")
    if args.metric not in METRIC_NAMES or args.metric == "success":
        raise CLIError(f"--metric must be one of {[m for m in METRIC_NAMES if m != 'success']}; got {args.metric!r}")
    if args.top <= 0:
        raise CLIError(f"--top must be positive; got {args.top}")
    t1 = check_horizon(args.t1)
    plant, controller, ref = setup(args)
    names, params = _params(args)
    res = sweep(plant, controller, params, ref, t1, options=options_from(args), chunk_size=args.chunk_size,
                progress=progress_bar("sweep"))
    res.meta["preset"] = args.preset
    atomic_write(args.out, res.save, ".npz")
    _report(res, names, args)
    if args.plot:
        from .._plot import fig_sweep

        write_figure(args.plot, fig_sweep(res, args.metric))
        print(f"wrote {args.plot}")
    print(f"wrote {args.out}")
    return 0
