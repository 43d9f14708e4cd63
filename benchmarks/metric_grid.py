"""What the metric grid costs a sweep, and how much its metrics move with its spacing.

    python benchmarks/metric_grid.py [--t1 1,2] [--n 64] [--grids 1e-4,2e-4,5e-4,1e-3] [--repeat 3] --json OUT

A sweep evaluates the controller on the metric grid (`Options.metric_dt`, default
1e-4 s): each grid point is a dense interpolation of the state and one evaluation of
`(e, u)`, inside the solver's loop. This measures the price of that grid, which bounds
what metrics accumulated without a grid (on the solver's own steps, or as integral
states) could save: `ehsjax.sweep` of `proposed-revised` on preset `paper`, `--n`
configurations (gains +-20 % around the defaults, seeded), on the default solver, at
every grid spacing in `--grids` (each compiled once), timed in warm interleaved rounds
(CPU seconds of the whole process, both devices, per configuration; best of
`--repeat`). The metrics of every spacing are compared with those of the finest:
the largest relative difference over the configurations of the steady-window
`max_abs_error_steady` and `rms_error_steady`, the transient peak and `max_abs_u`
(the peak input), and the solver steps per configuration (the grid does not change
the steps, which is checked).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _common import SWEPT, check_json_path, emit, machine_record, make_loop, sample_gains

import ehsjax as ej

METRICS = ("max_abs_error_steady", "rms_error_steady", "peak_abs_error_transient", "max_abs_u")


def _key(dt: float) -> str:
    """A spacing's key in the JSON, without a dot (1e-4 -> "1e-04")."""
    return f"{dt:.0e}"


def _floats(text: str) -> list[float]:
    return [float(x) for x in text.split(",") if x.strip()]


def one_horizon(t1, n, grids, repeat):
    plant, controller, reference = make_loop("proposed-revised")
    params = sample_gains(controller, SWEPT["proposed-revised"], n, seed=0)
    runs, first = {}, {}
    for dt in grids:
        options = ej.Options(metric_dt=dt)
        run = (lambda options=options: ej.sweep(plant, controller, params, reference, t1, options=options,
                                                chunk_size=n, with_margins=False))
        t = time.perf_counter()
        runs[dt], first[dt] = run, run()
        print(f"t1 = {t1:g} s, metric_dt = {dt:g} s: first call {time.perf_counter() - t:.1f} s", flush=True)
    cpu = {dt: [] for dt in grids}
    for r in range(repeat):
        for dt in (grids if r % 2 == 0 else list(reversed(grids))):
            c = time.process_time()
            runs[dt]()
            cpu[dt].append((time.process_time() - c) / n)
    finest = min(grids)
    ref = first[finest]
    rows = {}
    for dt in grids:
        res = first[dt]
        diff = {m: float(np.max(np.abs(res.metrics[m] - ref.metrics[m]) / np.abs(ref.metrics[m]))) for m in METRICS}
        rows[_key(dt)] = {
            "metric_dt_s": dt, "cpu_s_per_config": min(cpu[dt]), "cpu_rounds": cpu[dt],
            "over_finest_cpu": min(cpu[dt]) / min(cpu[finest]),
            "max_rel_difference_vs_finest": diff,
            "steps_equal_finest": bool(np.array_equal(res.num_steps, ref.num_steps)),
            "median_steps": float(np.median(res.num_steps)),
            "all_success": bool(np.all(res.result == 0)),
        }
        print(f"   metric_dt {dt:g}: {min(cpu[dt]):.4f} CPU s per configuration ({rows[_key(dt)]['over_finest_cpu']:.3f}x"
              f" the finest); metrics vs finest: " + ", ".join(f"{m} {v:.1e}" for m, v in diff.items())
              + f"; steps equal: {rows[_key(dt)]['steps_equal_finest']}", flush=True)
    return {"t1": t1, "n": n, "solver": ej.DEFAULT_OPTIONS.solver.text(), "rows": rows}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t1", default="1,2")
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--grids", default="1e-4,2e-4,5e-4,1e-3")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    check_json_path(a.json)
    grids = sorted(_floats(a.grids))
    if not grids or min(grids) <= 0:
        raise SystemExit(f"--grids must be positive spacings in seconds; got {a.grids!r}")
    out = {"machine": machine_record(), "loop": "proposed-revised", "preset": "paper",
           "timing": f"CPU seconds of the process (both devices) per configuration, best of {a.repeat} warm "
                     "interleaved rounds", "horizons": []}
    for t1 in _floats(a.t1):
        out["horizons"].append(one_horizon(t1, a.n, grids, a.repeat))
        emit(out, a.json, show=False)
    emit(out, a.json)


if __name__ == "__main__":
    main()
