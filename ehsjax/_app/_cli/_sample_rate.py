"""`ehsjax sample-rate`: the longest sample period at which each digital design meets the spec."""

from __future__ import annotations

import argparse
import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..._batch._sample_rate import sample_rate_search
from ..._designs import CONTROLLERS, make_controller, make_plant
from ..._loop._options import DEFAULT_OPTIONS, Bounds, Options
from .._io import check_output_path, write_figure, write_json
from ._common import CLIError, check_t1, fmt
from ._grammar import deprecated

HELP = "the sample rate each digital controller needs (log grid over Ts, then bisection), with a figure"


def add_arguments(p):
    p.add_argument("--controllers", default="proposed-revised,adrc,pid",
                   help=f"comma-separated names from: {', '.join(CONTROLLERS)} (default proposed-revised,adrc,pid)")
    p.add_argument("--preset", default="paper", help="EHS parameter preset (default paper)")
    p.add_argument("--methods", default="euler,zoh",
                   help="comma-separated: euler, zoh, or zoh[block+block] (exact ZOH of those declared blocks "
                        "only, e.g. zoh[chi+zeta+theta]); a zoh[...] a controller does not declare is skipped")
    p.add_argument("--grid", default="1e-4,2e-4,5e-4,1e-3,2e-3", help="sample periods [s] of the log grid")
    p.add_argument("--bisect", type=int, default=1, help="bisection rounds in log Ts after the grid (default 1)")
    p.add_argument("--delays", default="0", help="computation delays to try, samples (comma-separated 0,1)")
    p.add_argument("--bits", default="none", help="position-sensor bits to try (comma-separated; none: exact)")
    p.add_argument("--y-range", default=None, help="LO,HI of the quantiser [m] (default the stroke 0,L)")
    p.add_argument("--factor", type=float, default=2.0, help="spec: steady max |e| <= factor x continuous (2)")
    p.add_argument("--t1", type=float, default=1.0, help="horizon [s] (default 1; steady window [t1/2, t1])")
    p.add_argument("--interval-steps", type=int, default=2000,
                   help="solver step budget per sample interval (exhausted: code 2, fails the spec; default 2000)")
    p.add_argument("--u-bound", type=float, default=1e4,
                   help="|u_k| above this counts as divergence (default 1e4 V, 100x the designs' peaks)")
    p.add_argument("--out", dest="json", default=None,
                   help="FILE.json (required): every lane, the limits, how obtained, as strict JSON")
    p.add_argument("--json", dest="json", help=argparse.SUPPRESS, action=deprecated("--out", "--json"))
    p.add_argument("--figure", default=None, help="OUT.png: steady max |e| against the sample rate")


def _floats(text, flag):
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise CLIError(f"{flag} must be comma-separated numbers; got {text!r}") from None


def _bits(text):
    out = []
    for v in text.split(","):
        v = v.strip().lower()
        if v in ("none", ""):
            out.append(None)
            continue
        try:
            out.append(int(v))
        except ValueError:
            raise CLIError(f"--bits entries must be integers 1..32 or none; got {v!r}") from None
        if not 1 <= out[-1] <= 32:
            raise CLIError(f"--bits entries must be integers 1..32 or none; got {out[-1]}")
    return out


# ---- the sampled-loop flags of the single-loop commands (sweep, montecarlo) ----------------
# One dialect with this command: --bits, --y-range and --interval-steps mean the same here;
# --method and --delay are the one-value forms of --methods and --delays.
SAMPLED_FLAGS = ("--method", "--delay", "--bits", "--y-range", "--noise", "--noise-model", "--noise-seed",
                 "--u-limit", "--interval-steps")


def add_sampled_loop(p) -> None:
    """The digital sampled loop's flags (off unless `--sample-period` is given)."""
    g = p.add_argument_group("digital sampled loop (every run is the DigitalController step of "
                             "ehsjax.discretize with a zero-order hold on u; off unless --sample-period is given)")
    g.add_argument("--sample-period", type=float, default=None, help="Ts [s] of the digital loop (0 < Ts <= --t1)")
    g.add_argument("--method", default=None, help="discretisation: euler or zoh (default euler)")
    g.add_argument("--delay", type=int, default=None, help="computation delay, samples: 0 or 1 (default 0)")
    g.add_argument("--bits", default=None, help="position-sensor bits 1..32, or none: exact y (default none)")
    g.add_argument("--y-range", default=None, help="LO,HI of the quantiser, in the output's unit (default the "
                                                   "plant's output range, for the EHS the stroke 0,L)")
    g.add_argument("--noise", type=float, default=None, help="measurement noise on y: bound (uniform) or standard "
                                                             "deviation (gaussian), in the output's unit (default 0)")
    g.add_argument("--noise-model", default=None, help="uniform or gaussian (default uniform)")
    g.add_argument("--noise-seed", type=int, default=None, help="seed of the noise sequence (default 0)")
    g.add_argument("--u-limit", type=float, default=None, help="input clip |u_k| <= U, in the input's unit "
                                                               "(default none)")
    g.add_argument("--interval-steps", type=int, default=None,
                   help="solver step budget per sample interval (exhausted: code 2; default ceil(2.5e6 Ts) + 2000)")


def sampled_loop_from(args, plant, controller, reference, t1, options):
    """`(SampledLoop or None, options)` from the flags, every value checked before anything
    is computed (a CLIError or ValueError naming the flag and the value)."""
    from ..._loop._sampled_loop import SampledLoop

    given = [f for f in SAMPLED_FLAGS if getattr(args, f[2:].replace("-", "_")) is not None]
    if args.sample_period is None:
        if given:
            raise CLIError(f"{given[0]} sets the digital sampled loop: give --sample-period TS too")
        return None, options
    if not (math.isfinite(args.sample_period) and 0 < args.sample_period <= t1):
        raise CLIError(f"--sample-period must be in (0, --t1={t1:g}] s; got {args.sample_period!r}")
    bits = None if args.bits is None else _bits(args.bits)
    if bits is not None and len(bits) != 1:
        raise CLIError(f"--bits takes one value here (1..32 or none); got {args.bits!r}")
    bits = None if bits is None else bits[0]
    y_range = None
    if args.y_range is not None:
        y_range = tuple(_floats(args.y_range, "--y-range"))
        if len(y_range) != 2:
            raise CLIError(f"--y-range must be LO,HI; got {args.y_range!r}")
        if bits is None:
            raise CLIError(f"--y-range {args.y_range} is the quantiser's range: give --bits too")
    if args.interval_steps is not None:
        if args.interval_steps < 1:
            raise CLIError(f"--interval-steps must be >= 1; got {args.interval_steps}")
        options = dataclasses.replace(options, solver=dataclasses.replace(options.solver,
                                                                          max_steps=int(args.interval_steps)))
    noise = 0.0 if args.noise is None else args.noise
    if not (math.isfinite(noise) and noise >= 0):
        raise CLIError(f"--noise must be finite and >= 0; got {noise!r}")
    u_limit = args.u_limit
    if u_limit is not None and not u_limit > 0:
        raise CLIError(f"--u-limit must be > 0; got {u_limit!r}")
    seed = 0 if args.noise_seed is None else args.noise_seed
    if not 0 <= seed < 2**32:
        raise CLIError(f"--noise-seed must be an integer in [0, 2**32); got {seed}")
    loop = SampledLoop(Ts=float(args.sample_period), method="euler" if args.method is None else args.method,
                       delay=0 if args.delay is None else args.delay, bits=bits, y_range=y_range, noise=float(noise),
                       noise_model="uniform" if args.noise_model is None else args.noise_model, seed=int(seed),
                       u_limit=u_limit)
    try:
        return loop.checked(plant, controller, reference, t1), options
    except ValueError as e:
        raise CLIError(f"the digital sampled loop (--sample-period and its flags): {e}") from None


def sampled_text(d: dict) -> str:
    """One line from a `SampledLoop.describe()` record: which digital loop was run."""
    q = "exact y" if d["bits"] is None else f"{d['bits']}-bit y over {d['y_range']}"
    return (f"digital sampled loop at Ts = {d['Ts']:g} s ({d['rate_hz']:g} Hz), {d['method']}, delay "
            f"{d['delay_samples']}, {q}, noise {d['noise']:g} ({d['noise_model']}, seed {d['seed']}), u limit "
            f"{d['u_limit']}")


@dataclass(frozen=True)
class SampleRateRequest:
    """Every checked input of `ehsjax sample-rate`: the files (`json`, `figure`), the
    horizon `t1`, the `controllers` by name, the discretisation `methods`, the log `grid`
    of sample periods and `bisect` rounds, the `delays`, the sensor `bits` and quantiser
    `y_range`, the spec `factor`, the step budget `interval_steps`, the divergence
    `u_bound`, the `options` they make, the `preset` and its `plant`."""

    json: str
    figure: str | None
    t1: float
    controllers: tuple[str, ...]
    methods: tuple[str, ...]
    grid: tuple[float, ...]
    bisect: int
    delays: tuple[int, ...]
    bits: tuple
    y_range: tuple | None
    factor: float
    interval_steps: int
    u_bound: float
    options: Options
    preset: str
    plant: Any


def sample_rate_request(args) -> SampleRateRequest:
    """The one reader of `args`: output paths, horizon, names and numbers checked before
    anything is computed."""
    if not args.json:
        raise CLIError("--out FILE.json is required (where the sample-rate result is written)")
    check_output_path(args.json, ".json", "--out")
    if args.figure:
        check_output_path(args.figure, ".png", "--figure")
    t1 = check_t1(args.t1)
    names = tuple(n.strip() for n in args.controllers.split(",") if n.strip())
    for n in names:
        if n not in CONTROLLERS:
            raise CLIError(f"unknown controller {n!r}; known: {', '.join(CONTROLLERS)}")
    grid = tuple(_floats(args.grid, "--grid"))
    delays = tuple(int(v) for v in _floats(args.delays, "--delays"))
    bits = tuple(_bits(args.bits))
    y_range = None if args.y_range is None else tuple(_floats(args.y_range, "--y-range"))
    if args.interval_steps < 1:
        raise CLIError(f"--interval-steps must be >= 1; got {args.interval_steps}")
    if not (args.u_bound > 0 and math.isfinite(args.u_bound)):
        raise CLIError(f"--u-bound must be finite and > 0; got {args.u_bound}")
    solver = dataclasses.replace(DEFAULT_OPTIONS.solver, max_steps=int(args.interval_steps))
    options = dataclasses.replace(DEFAULT_OPTIONS, solver=solver, bounds=Bounds(u_bound=float(args.u_bound)))
    plant = make_plant("ehs", args.preset)
    methods = tuple(v.strip() for v in args.methods.split(",") if v.strip())
    return SampleRateRequest(args.json, args.figure, t1, names, methods, grid, args.bisect, delays, bits, y_range,
                             args.factor, args.interval_steps, args.u_bound, options, args.preset, plant)


def run(args) -> int:
    return _execute(sample_rate_request(args))


def _search(req: SampleRateRequest, name: str) -> dict:
    """The search of one controller (a zoh[...] it does not declare skipped), printed."""
    c = make_controller(name, req.plant)
    declared = c.linear_parts(req.plant, None)
    methods = []
    for m in req.methods:
        if m.startswith("zoh[") and any(b not in declared for b in m[4:-1].split("+")):
            print(f"{name}: method {m} skipped (declared linear blocks: {sorted(declared)})")
            continue
        methods.append(m)
    r = sample_rate_search(req.plant, c, None, req.t1, grid=list(req.grid), methods=methods, delays=list(req.delays),
                           quantisations=list(req.bits), y_range=req.y_range, factor=req.factor, bisect=req.bisect,
                           options=req.options)
    print(f"{name}: continuous steady max |e| {fmt(r['continuous']['max_abs_error_steady'])} m; spec: {r['spec']}")
    for lim in r["limits"]:
        q = "exact y" if lim["bits"] is None else f"{lim['bits']}-bit y"
        rate = "none on the grid" if lim["Ts_max"] is None else f"Ts <= {lim['Ts_max']:.4g} s " \
            f"({lim['rate_min_hz']:.4g} Hz)"
        print(f"  {lim['method']:24s} delay {lim['delay']}  {q:10s}  {rate}; {lim['note']}")
    print(f"  ({r['wall_s']:.0f} s wall, t1 = {req.t1:g} s, steady window {r['steady_window']})")
    return r


def _execute(req: SampleRateRequest) -> int:
    """Run the checked request: every controller's search, the JSON record, the figure."""
    results = [_search(req, n) for n in req.controllers]
    doc = {"command": "ehsjax sample-rate", "preset": req.preset, "t1": req.t1, "grid": list(req.grid),
           "factor": req.factor, "interval_step_budget": req.interval_steps, "u_bound": req.u_bound,
           "how": "sampled loop of ehsjax.simulate_sampled on the digital controller's step (ZOH on u, plant by "
                  "the default solver between samples), all grid points and variants of a controller in one vmapped "
                  "call per delay; continuous reference by ehsjax.simulate on the same horizon",
           "results": results}
    write_json(req.json, doc)
    print(f"wrote {req.json}")
    if req.figure:
        write_figure(req.figure, _figure(results, req.t1))
        print(f"wrote {req.figure}")
    return 0


def _figure(results, t1):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.6))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    styles = ["-", "--", ":", "-."]
    for ci, r in enumerate(results):
        col = colors[ci % len(colors)]
        ce = r["continuous"]["max_abs_error_steady"]
        if ce is not None and math.isfinite(ce):
            ax.axhline(ce, color=col, lw=0.8, alpha=0.6)
        keys = sorted({(row["method"], row["delay"], row["bits"]) for row in r["rows"]}, key=str)
        for mi, key in enumerate(keys):
            pts = sorted((row["rate_hz"], row["max_abs_error_steady"]) for row in r["rows"]
                         if (row["method"], row["delay"], row["bits"]) == key)
            xs = np.asarray([p[0] for p in pts])
            ys = np.asarray([np.nan if p[1] is None else p[1] for p in pts], dtype=float)
            lab = f"{r['controller']} {key[0]}" + (f", delay {key[1]}" if key[1] else "") + (
                f", {key[2]}-bit" if key[2] else "")
            ax.plot(xs, ys, styles[mi % len(styles)], marker="o", color=col, label=lab, ms=4)
            bad = np.isnan(ys)
            if bad.any():
                ax.plot(xs[bad], np.full(bad.sum(), ax.get_ylim()[1] if np.isfinite(ys).any() else 1.0), "x",
                        color=col, ms=6)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("sample rate 1/Ts [Hz]")
    ax.set_ylabel("steady max |e| [m]")
    ax.set_title(f"Digital controllers: steady error vs sample rate (paper reference, t1 = {t1:g} s)\n"
                 "thin lines: continuous loop; x: failed (diverged or step budget)", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return fig
