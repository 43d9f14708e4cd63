"""`ehsjax reproduce` timed from fresh processes: every controller at once (one run per
core, the default) against one run at a time, interleaved.

Each round starts the README's main job, `ehsjax reproduce --preset paper --out DIR`,
in a new Python process (import, every compilation, the six runs, metrics.json and the
figures), once with the default and once with `--runs-at-once 1`, in turn. Wall time
from the parent, CPU time and peak resident memory of the child from `resource`; the
per-controller times and step counts from each run's metrics.json. The metrics of the
two settings are compared value by value.

    python benchmarks/reproduce_timing.py --repeat 2 --json docs/reproduce_timing.json
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import check_json_path, emit, log, machine_record, median

SETTINGS = {"one run per core (default)": [], "one run at a time (--runs-at-once 1)": ["--runs-at-once", "1"]}


def _one(extra: list[str], out: Path) -> dict:
    cmd = [sys.executable, "-m", "ehsjax", "reproduce", "--preset", "paper", "--out", str(out), "--quiet", *extra]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load = os.getloadavg()[0]
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    metrics = json.loads((out / "metrics.json").read_text())
    return {
        "wall_s": wall,
        "cpu_s": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
        "peak_rss_gib_of_the_largest_child_so_far": after.ru_maxrss / 2**20,
        "load_average_1_min_at_start": load,
        "runs_at_a_time": metrics["runs_at_a_time"],
        "wall_time_s_all_runs": metrics["wall_time_s_all_runs"],
        "wall_time_s_per_controller_including_compile": metrics["wall_time_s"],
        "num_steps": {k: v["num_steps"] for k, v in metrics["controllers"].items()},
        "_controllers": metrics["controllers"],
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=2, help="rounds (each runs both settings, in turn)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    check_json_path(args.json)
    if args.repeat < 1:
        raise SystemExit(f"--repeat must be >= 1; got {args.repeat}")
    doc = {"machine": machine_record(), "command": "ehsjax reproduce --preset paper --out DIR",
           "what": "the README's main job: Section 5 (six controllers, t1 = 6 s) with metrics.json and the figures, "
                   "each run a fresh process (import and every compilation included)",
           "settings": {k: {"extra_flags": v, "runs": []} for k, v in SETTINGS.items()}}
    first = {}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeat):
            for i, (name, extra) in enumerate(SETTINGS.items()):
                row = _one(extra, Path(tmp) / f"round{r}_setting{i}")
                ctrls = row.pop("_controllers")
                first.setdefault("reference", ctrls)
                row["metrics_equal_to_the_first_run"] = ctrls == first["reference"]
                doc["settings"][name]["runs"].append(row)
                log(f"round {r}: {name}: {row['wall_s']:.1f} s wall, {row['cpu_s']:.1f} s CPU")
    for s in doc["settings"].values():
        s["median_wall_s"] = median([x["wall_s"] for x in s["runs"]])
        s["median_cpu_s"] = median([x["cpu_s"] for x in s["runs"]])
    a, b = (doc["settings"][k]["median_wall_s"] for k in SETTINGS)
    doc["one_at_a_time_over_default_wall"] = b / a
    doc["wall_time_s"] = a
    emit(doc, args.json)


if __name__ == "__main__":
    main()
