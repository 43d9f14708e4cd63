"""Norm estimation (2 parameters) against the conventional RBFNN (14 weights), same runs.

    python benchmarks/adaptive_laws.py [--t1 3] --json OUT

Both are `proposed-revised` on preset `paper`, differing only in the adaptive law.
Reports tracking, state-estimation quality, compile time, warm run time, steps,
time per step, and the cost of one right-hand-side evaluation (jit, timed over
many calls).
"""

import argparse
import json
import time

import jax
import numpy as np
from _common import check_json_path, emit

import ehsjax as ej


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--t1", type=float, default=3.0)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    check_json_path(a.json)
    plant = ej.ehs_preset("paper")
    ref = ej.paper_reference()
    rows = []
    for name in ("proposed-revised", "proposed-weights"):
        c = ej.make_controller(name, plant)
        t0 = time.perf_counter()
        ej.simulate(plant, c, ref, a.t1)
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        s = ej.simulate(plant, c, ref, a.t1)
        warm = time.perf_counter() - t0
        y = (plant.initial_state(), c.init(plant, ref))
        f = jax.jit(lambda t, y: ej.vector_field(t, y, (plant, c, ref)))
        jax.block_until_ready(f(0.1, y))
        t0 = time.perf_counter()
        for _ in range(2000):
            out = f(0.1, y)
        jax.block_until_ready(out)
        rhs_us = (time.perf_counter() - t0) / 2000 * 1e6
        n_adapted = int(sum(np.size(v) for v in jax.tree_util.tree_leaves(s.controller_state.get("weights", ())))
                        / s.t.shape[0]) if c.adaptive_law == "weights" else int(np.sum([b is not None for b in c.bases]))
        row = {
            "controller": name, "adaptive_law": c.adaptive_law, "adapted_parameters": n_adapted,
            "metrics": s.metrics, "max_abs_estimation_error_steady": ej.estimation_errors(plant, s, s.meta["steady_window"]),
            "compile_s_estimate": first - warm, "warm_run_s": warm, "steps": s.stats["num_steps"],
            "warm_us_per_step": warm / s.stats["num_steps"] * 1e6, "rhs_eval_us_jit_dispatch_included": rhs_us,
            "t1": a.t1, "solver": ej.DEFAULT_SOLVER.describe(),
        }
        rows.append(row)
        print(json.dumps(row), flush=True)
    if a.json:
        emit({"rows": rows, "device": str(jax.devices()[0])}, a.json, show=False)


if __name__ == "__main__":
    main()
