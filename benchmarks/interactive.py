"""Interactive speed of `ehsjax.simulate`: first call (compile) and warm call per controller.

    python benchmarks/interactive.py [--t1 4] --json OUT

The warm call uses new gain values (a re-run with changed gains must not recompile).
"""

import argparse
import json
import platform
import time

import jax
from _common import check_json_path, emit

import ehsjax as ej

CHANGED = {"pid": {"Kp": 450.0}, "bsc": {"kappa1": 450.0}, "proposed": {"kappa1": 450.0},
           "proposed-revised": {"kappa1": 450.0}}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--t1", type=float, default=4.0)
    ap.add_argument("--controllers", default="pid,bsc,proposed,proposed-revised")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    check_json_path(a.json)
    plant = ej.ehs_preset("paper")
    rows = []
    for name in a.controllers.split(","):
        c = ej.make_controller(name, plant)
        t0 = time.perf_counter()
        s = ej.simulate(plant, c, t1=a.t1)
        first = time.perf_counter() - t0
        c2 = c.with_gains(CHANGED[name])
        t0 = time.perf_counter()
        s2 = ej.simulate(plant, c2, t1=a.t1)
        warm = time.perf_counter() - t0
        row = {"controller": name, "t1": a.t1, "first_call_s": first, "warm_call_new_gains_s": warm,
               "compile_s_estimate": first - warm, "steps": s2.stats["num_steps"], "result": s2.result,
               "solver": ej.DEFAULT_SOLVER.describe()}
        rows.append(row)
        print(json.dumps(row), flush=True)
    out = {"device": str(jax.devices()[0]), "machine": platform.processor() or platform.machine(), "rows": rows}
    if a.json:
        emit(out, a.json, show=False)


if __name__ == "__main__":
    main()
