"""The Runge-Kutta stages' memory layout under vmap: ehsjax's state-major solvers against diffrax's.

    python benchmarks/stage_layout.py [--method dopri8] [--loop proposed-revised] [--t1 0.5]
        [--batches 1,8,64,256] [--repeat 3] [--json OUT]

The same method twice (diffrax's tableau, error estimate and dense output):
`Solver(method)` runs ehsjax's state-major solver (`dopri8`, the default:
`ehsjax.StateMajorDopri8`; `tsit5`, `dopri5`, `bosh3`), which keeps each state's
stages along a last axis, and `Solver("diffrax-" + method)` runs diffrax's own, which
keeps them along a first axis, so that under `vmap` a batch's stages are
`[batch, stage, state]`. Both at the default tolerances (rtol = atol = 1e-9 on the
scaled states, step cap and stall check on).

For each batch size: `ehsjax.sweep` of that many configurations (gains +-20 % around
the defaults, seeded) on ONE device (so the batch is one vmapped solve), over `--t1`;
the batch size 1 is `ehsjax.simulate`. Per row: CPU microseconds per configuration-step
(CPU seconds / the members' summed steps) and per configuration, medians of `--repeat`
interleaved warm rounds, the steps, and the largest relative difference of any metric
(`ehsjax.METRIC_NAMES`) of any member between the two solvers.
"""

from __future__ import annotations

import argparse
import sys

import jax
import numpy as np
from _common import SWEPT, check_json_path, emit, interleaved, log, machine_record, make_loop, median, sample_gains

import ehsjax as ej

def options(method):
    d = ej.DEFAULT_SOLVER
    return ej.Options(solver=ej.Solver(method, dt=d.dt, rtol=d.rtol, atol=d.atol))


def run_fns(loop, t1, n, seed, methods):
    plant, controller, reference = make_loop(loop)
    fns = {}
    if n == 1:
        for m in methods:
            fns[m] = lambda m=m: ej.simulate(plant, controller, reference, t1=t1, options=options(m))
        return fns
    params = sample_gains(controller, SWEPT[loop], n, seed)
    kw = dict(t1=t1, chunk_size=n, devices=jax.local_devices()[:1], progress=None, with_margins=False)
    for m in methods:
        fns[m] = lambda m=m: ej.sweep(plant, controller, params, reference, options=options(m), **kw)
    return fns


def steps_and_metrics(out, n):
    if n == 1:
        return np.array([int(out.stats["num_steps"])]), {k: np.atleast_1d(np.asarray(v, float))
                                                         for k, v in out.metrics.items()}
    return np.asarray(out.num_steps), {k: np.asarray(v, float) for k, v in out.metrics.items()}


def metric_difference(a: dict, b: dict) -> float:
    """The largest relative difference of any metric of any member (relative to the larger of the two)."""
    worst = 0.0
    for k in a:
        x, y = a[k], b[k]
        scale = np.maximum(np.abs(x), np.abs(y))
        ok = scale > 0
        if np.any(ok):
            worst = max(worst, float(np.max(np.abs(x - y)[ok] / scale[ok])))
    return worst


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", default="dopri8", choices=["dopri8", "tsit5", "dopri5", "bosh3"])
    ap.add_argument("--loop", default="proposed-revised", choices=sorted(SWEPT))
    ap.add_argument("--t1", type=float, default=0.5)
    ap.add_argument("--batches", default="1,8,64,256")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    check_json_path(a.json)
    batches = [int(b) for b in a.batches.split(",")]
    mine, theirs = a.method, f"diffrax-{a.method}"
    methods = (mine, theirs)
    if any(b < 1 for b in batches):
        raise SystemExit(f"--batches must be positive integers; got {a.batches!r}")
    out = {"machine": machine_record(), "settings": vars(a), "loop": a.loop, "preset": "paper",
           "solvers": {m: options(m).solver.describe() for m in methods},
           "note": "one device per batch (one vmapped solve); batch 1 is simulate; CPU = process_time",
           "rows": {}}
    for n in batches:
        log(f"batch {n}")
        meas = interleaved(run_fns(a.loop, a.t1, n, a.seed, methods), a.repeat, f"batch {n}")
        row, ms = {}, {}
        for m in methods:
            steps, met = steps_and_metrics(meas[m]["out"], n)
            cpu = median(meas[m]["cpu_s"])
            row[m] = {"solver": out["solvers"][m]["solver"], "cpu_s": cpu, "wall_s": median(meas[m]["wall_s"]),
                      "first_call_s": meas[m]["first_s"], "steps_sum": int(steps.sum()),
                      "steps_median": float(np.median(steps)), "us_per_config_step_cpu": cpu / steps.sum() * 1e6,
                      "ms_per_config_cpu": cpu / n * 1e3}
            ms[m] = met
        row["diffrax_over_state_major_per_config_step_cpu"] = (
            row[theirs]["us_per_config_step_cpu"] / row[mine]["us_per_config_step_cpu"])
        row["max_relative_metric_difference"] = metric_difference(ms[mine], ms[theirs])
        out["rows"][f"batch {n}"] = row
        log(f"  {n}: {row[mine]['us_per_config_step_cpu']:.2f} against "
            f"{row[theirs]['us_per_config_step_cpu']:.2f} us per configuration-step (CPU), "
            f"metrics within {row['max_relative_metric_difference']:.1e} (relative)")
        emit(out, a.json, show=False)
    emit(out, a.json)


if __name__ == "__main__":
    sys.exit(main())
