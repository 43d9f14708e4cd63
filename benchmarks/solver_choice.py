"""How the default solver was chosen: agreement with a tight reference, steps, wall time.

    python benchmarks/solver_choice.py [--t1 4] [--controllers pid,bsc,proposed-revised] --json OUT

For each controller and each candidate (adaptive Tsit5 at several tolerances, a
fixed-step Tsit5), prints the maximum difference of the error signal x1 - x1d
(1e-4 s grid) to ehsjax.REFERENCE_SOLVER, the step count, and compile / warm times.
"""

import argparse
import json
import time

import numpy as np

import ehsjax as ej

CANDIDATES = {
    "tsit5 rtol 1e-7": ej.Solver("tsit5", dt=1e-7, rtol=1e-7, atol=1e-9),
    "tsit5 rtol 1e-8": ej.Solver("tsit5", dt=1e-7, rtol=1e-8, atol=1e-10),
    "tsit5 rtol 1e-9 (default)": ej.DEFAULT_SOLVER,
    "dopri5 rtol 1e-9": ej.Solver("dopri5", dt=1e-7, rtol=1e-9, atol=1e-11),
    "tsit5 fixed 1e-5": ej.Solver("tsit5", dt=1e-5),
}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--t1", type=float, default=4.0)
    ap.add_argument("--controllers", default="pid,bsc,proposed-revised")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    plant = ej.ehs_preset("paper")
    out = {"t1": a.t1, "reference": ej.REFERENCE_SOLVER.describe(), "results": []}
    for name in a.controllers.split(","):
        c = ej.make_controller(name, plant)
        t0 = time.perf_counter()
        ref = ej.simulate(plant, c, t1=a.t1, options=ej.Options(solver=ej.REFERENCE_SOLVER))
        ref_s = time.perf_counter() - t0
        for label, solver in CANDIDATES.items():
            t0 = time.perf_counter()
            s = ej.simulate(plant, c, t1=a.t1, options=ej.Options(solver=solver))
            first = time.perf_counter() - t0
            t0 = time.perf_counter()
            s = ej.simulate(plant, c, t1=a.t1, options=ej.Options(solver=solver))
            warm = time.perf_counter() - t0
            d = np.abs(s.error_metric - ref.error_metric)
            row = {
                "controller": name, "solver": label, "result": s.result, "steps": s.stats["num_steps"],
                "first_call_s": first, "warm_s": warm,
                "max_abs_diff_to_reference_m": float(np.max(d)) if s.result == 0 and ref.result == 0 else None,
                "reference_steps": ref.stats["num_steps"], "reference_s": ref_s,
                "max_abs_error_steady": s.metrics["max_abs_error_steady"],
            }
            out["results"].append(row)
            print(json.dumps(row), flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
