"""How long the README's first steps take: the quickstart's first `simulate` call
(compilation included) and a second call, each in a fresh process.

    python benchmarks/first_steps.py --json docs/quickstart_timing.json
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

from _common import check_json_path, emit

CHILD = r"""
import json, time
t0 = time.perf_counter()
import ehsjax as ej
t1 = time.perf_counter()
plant = ej.ehs_preset("paper")
c = ej.make_controller("proposed-revised", plant)
t2 = time.perf_counter()
sim = ej.simulate(plant, c, t1=4.0)
t3 = time.perf_counter()
again = ej.simulate(plant, c.with_gains({"kappa1": 510.0}), t1=4.0)
t4 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "first_simulate_s": t3 - t2, "second_simulate_new_gains_s": t4 - t3,
                  "result": sim.result, "max_abs_error_steady": sim.metrics["max_abs_error_steady"],
                  "num_steps": sim.stats["num_steps"], "solver": sim.meta["solver"]}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", default=None, help="write the measurement here")
    ap.add_argument("--repeats", type=int, default=2, help="fresh processes; the fastest is reported")
    a = ap.parse_args()
    check_json_path(a.json)
    runs = []
    for _ in range(a.repeats):
        out = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, check=True)
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    doc = {
        "what": "the README quickstart: ej.simulate(ehs_preset('paper'), proposed-revised, t1=4.0) in a fresh process",
        "first_simulate_s": min(r["first_simulate_s"] for r in runs),
        "second_simulate_new_gains_s": min(r["second_simulate_new_gains_s"] for r in runs),
        "reported": "the fastest of the fresh processes (the least disturbed by other jobs)",
        "runs": runs,
        "load_average_1_5_15": list(os.getloadavg()),
        "cpu_count": os.cpu_count(),
        "machine": "a shared CPU: other jobs ran at the same time (see the load average)",
    }
    emit(doc, a.json)


if __name__ == "__main__":
    main()
