"""Which solver and tolerance the closed loops should use: accuracy, steps, wall and CPU time.

    python benchmarks/solver_choice.py [--quick] [--t1 2] [--loops pid,bsc,proposed-revised,proposed-valve]
        [--methods tsit5,dopri5,dopri8] [--tols 1e-7,1e-8,3e-9,1e-9] [--repeat 3] [--json OUT]

For every loop and every candidate (adaptive Tsit5, Dopri5, Dopri8 at rtol = atol on
the scaled states `y / S`), `ehsjax.simulate` is called once to compile, then
`--repeat` warm rounds are run with the candidates interleaved (so that a change of
the machine's load hits all of them alike); the median wall and CPU
(`time.process_time`) seconds of the warm calls are reported with the steps and
`max |e - e_tight|`, the largest difference of the error signal `x1 - x1d` on the
1e-4 s metric grid from `ehsjax.REFERENCE_SOLVER` (Tsit5, rtol 1e-11, atol 1e-13,
unscaled), or, where that does not finish within its step budget (the order-4 valve
plant), from Dopri8 at rtol = atol = 1e-12 on the scaled states (`ehsjax.SCALED_REFERENCE_SOLVER`).

The recommendation is the candidate with every loop within `--within` (1e-8 m) of
the reference and the fewest total warm wall-seconds over the loops (the choice by
CPU seconds is printed beside it). The JSON (`--json`) records every setting, the
machine and the versions.

The loops, the timing and the JSON writer are the benchmarks' shared ones (`_common.py`).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from _common import LOOPS, check_json_path, emit, interleaved, log, machine_record, make_loop, median

import ehsjax as ej


def candidates(methods, tols) -> dict:
    return {f"{m} {t:g}": ej.Solver(m, dt=1e-7, rtol=t, atol=t) for m in methods for t in tols}


def is_default(solver) -> bool:
    d = ej.DEFAULT_SOLVER
    return (solver.method, solver.rtol, solver.atol, solver.scaled) == (d.method, d.rtol, d.atol, d.scaled)


def tight_reference(plant, controller, reference, t1, which="auto"):
    """`(Simulation, record)` of the tight reference: `REFERENCE_SOLVER`, or where it
    fails (`which="auto"`) or is not wanted (`which="scaled"`) `SCALED_REFERENCE_SOLVER`."""
    tries = {"auto": [ej.REFERENCE_SOLVER, ej.SCALED_REFERENCE_SOLVER], "unscaled": [ej.REFERENCE_SOLVER],
             "scaled": [ej.SCALED_REFERENCE_SOLVER]}[which]
    attempts = []
    for solver in tries:
        t0, c0 = time.perf_counter(), time.process_time()
        ref = ej.simulate(plant, controller, reference, t1=t1, options=ej.Options(solver=solver), save_dt=t1)
        attempts.append({"solver": solver.describe(), "steps": ref.stats["num_steps"], "result": ref.result,
                         "wall_s_including_compile": time.perf_counter() - t0,
                         "cpu_s_including_compile": time.process_time() - c0})
        if ref.result == 0:
            break
    return ref, {"used": attempts[-1]["solver"], "attempts": attempts}


def run_loop(name, cands, t1, repeat, which="auto"):
    plant, controller, reference = make_loop(name)
    log(f"[{name}] tight reference ({which}, t1 = {t1})")
    ref, ref_row = tight_reference(plant, controller, reference, t1, which)
    log(f"[{name}] reference: {ref_row}")
    fns = {k: (lambda s=s: ej.simulate(plant, controller, reference, t1=t1, options=ej.Options(solver=s)))
           for k, s in cands.items()}
    meas = interleaved(fns, repeat, label=name)
    rows = []
    for k, s in cands.items():
        m = meas[k]
        sim = m["out"]
        ok = sim.result == 0 and ref.result == 0
        d = float(np.max(np.abs(sim.error_metric - ref.error_metric))) if ok else None
        rows.append({
            "loop": name, "candidate": k, "solver": s.describe(), "is_current_default": is_default(s),
            "result": sim.result, "steps": sim.stats["num_steps"], "rejected": sim.stats["num_rejected_steps"],
            "steps_per_simulated_s": sim.stats["num_steps"] / t1,
            "warm_wall_s": median(m["wall_s"]), "warm_cpu_s": median(m["cpu_s"]),
            "warm_wall_s_all": m["wall_s"], "warm_cpu_s_all": m["cpu_s"], "first_call_s": m["first_s"],
            "max_abs_e_minus_e_tight_m": d,
        })
        log(f"[{name}] {k}: steps {rows[-1]['steps']}, wall {rows[-1]['warm_wall_s']:.3f} s, "
            f"cpu {rows[-1]['warm_cpu_s']:.3f} s, diff {d}")
    return ref_row, rows


def recommend(rows, loops, cands, within):
    summary = []
    for k, s in cands.items():
        rs = [r for r in rows if r["candidate"] == k]
        diffs = [r["max_abs_e_minus_e_tight_m"] for r in rs]
        ok = len(rs) == len(loops) and all(d is not None and d <= within for d in diffs)
        summary.append({
            "candidate": k, "is_current_default": is_default(s), "all_loops_within": ok,
            "worst_max_abs_e_minus_e_tight_m": max((d for d in diffs if d is not None), default=None),
            "failed_loops": [r["loop"] for r in rs if r["max_abs_e_minus_e_tight_m"] is None
                             or r["max_abs_e_minus_e_tight_m"] > within],
            "total_steps": int(sum(r["steps"] for r in rs)),
            "total_warm_wall_s": float(sum(r["warm_wall_s"] for r in rs)),
            "total_warm_cpu_s": float(sum(r["warm_cpu_s"] for r in rs)),
        })
    passing = [s for s in summary if s["all_loops_within"]]
    by_wall = min(passing, key=lambda s: s["total_warm_wall_s"]) if passing else None
    by_cpu = min(passing, key=lambda s: s["total_warm_cpu_s"]) if passing else None
    return summary, by_wall, by_cpu


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="t1 0.5 s, Dopri8 and Tsit5 at 1e-8 and 1e-9, one round")
    ap.add_argument("--t1", type=float, default=None, help="horizon [s] (default 2; --quick 0.5)")
    ap.add_argument("--loops", default=",".join(LOOPS))
    ap.add_argument("--methods", default=None, help="default tsit5,dopri5,dopri8")
    ap.add_argument("--tols", default=None, help="rtol = atol values, default 1e-7,1e-8,3e-9,1e-9")
    ap.add_argument("--repeat", type=int, default=None, help="warm rounds (default 3; --quick 1)")
    ap.add_argument("--within", type=float, default=1e-8, help="accuracy required of every loop [m]")
    ap.add_argument("--reference", choices=("auto", "unscaled", "scaled"), default="auto",
                    help="auto: REFERENCE_SOLVER, Dopri8 1e-12 on the scaled states where it does not finish")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    check_json_path(a.json)
    t1 = a.t1 if a.t1 is not None else (0.5 if a.quick else 2.0)
    methods = (a.methods or ("tsit5,dopri8" if a.quick else "tsit5,dopri5,dopri8")).split(",")
    tols = [float(x) for x in (a.tols or ("1e-8,1e-9" if a.quick else "1e-7,1e-8,3e-9,1e-9")).split(",")]
    repeat = a.repeat if a.repeat is not None else (1 if a.quick else 3)
    loops = a.loops.split(",")
    for name in loops:
        if name not in LOOPS:
            ap.error(f"unknown loop {name!r}; known: {', '.join(LOOPS)}")
    cands = candidates(methods, tols)
    out = {
        "command": " ".join(["python benchmarks/solver_choice.py", *(sys.argv[1:] if argv is None else argv)]),
        "machine": machine_record(),
        "settings": {"t1": t1, "loops": {n: LOOPS[n] for n in loops}, "candidates": {k: s.describe() for k, s in
                     cands.items()}, "reference": ej.REFERENCE_SOLVER.describe(),
                     "reference_fallback": ej.SCALED_REFERENCE_SOLVER.describe(), "reference_rule": a.reference,
                     "metric_dt": ej.DEFAULT_OPTIONS.metric_dt,
                     "within_m": a.within, "repeat": repeat, "current_default": ej.DEFAULT_SOLVER.describe(),
                     "timed_call": "ehsjax.simulate(plant, controller, reference, t1, options=Options(solver=...)) "
                                   "with the default save_dt 1e-3 s (what a user's call costs)",
                     "statistic": "median of the warm rounds; candidates interleaved within each round"},
        "references": {}, "rows": [],
    }
    for name in loops:
        ref_row, rows = run_loop(name, cands, t1, repeat, a.reference)
        out["references"][name] = ref_row
        out["rows"] += rows
    summary, by_wall, by_cpu = recommend(out["rows"], loops, cands, a.within)
    out["summary"] = summary
    out["recommendation"] = {
        "rule": f"every loop within {a.within:g} m of the reference; fewest total warm wall-seconds",
        "by_wall": by_wall["candidate"] if by_wall else None,
        "by_cpu": by_cpu["candidate"] if by_cpu else None,
        "current_default": f"{ej.DEFAULT_SOLVER.method} {ej.DEFAULT_SOLVER.rtol:g}",
        "differs_from_current_default": (by_wall is not None and not by_wall["is_current_default"]),
    }
    emit(out, a.json)
    print(f"recommendation: {out['recommendation']}", file=sys.stderr)


if __name__ == "__main__":
    main()
