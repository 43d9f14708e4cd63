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

import json
import sys
from pathlib import Path

from _common import emit, fresh_process_arguments, fresh_process_rounds, machine_record, timed_child

SETTINGS = {"one run per core (default)": [], "one run at a time (--runs-at-once 1)": ["--runs-at-once", "1"]}


def _one(extra: list[str], out: Path) -> dict:
    cmd = [sys.executable, "-m", "ehsjax", "reproduce", "--preset", "paper", "--out", str(out), "--quiet", *extra]
    row = timed_child(cmd)
    metrics = json.loads((out / "metrics.json").read_text())
    return {
        **row,
        "runs_at_a_time": metrics["runs_at_a_time"],
        "wall_time_s_all_runs": metrics["wall_time_s_all_runs"],
        "wall_time_s_per_controller_including_compile": metrics["wall_time_s"],
        "num_steps": {k: v["num_steps"] for k, v in metrics["controllers"].items()},
        "_controllers": metrics["controllers"],
    }


def main():
    args = fresh_process_arguments(__doc__, 2, "settings")
    doc = {"machine": machine_record(), "command": "ehsjax reproduce --preset paper --out DIR",
           "what": "the README's main job: Section 5 (six controllers, t1 = 6 s) with metrics.json and the figures, "
                   "each run a fresh process (import and every compilation included)"}
    first = {}

    def one(extra, out):
        row = _one(extra, out)
        ctrls = row.pop("_controllers")
        first.setdefault("reference", ctrls)
        row["metrics_equal_to_the_first_run"] = ctrls == first["reference"]
        return row

    doc["settings"] = fresh_process_rounds(SETTINGS, one, args.repeat)
    a, b = (doc["settings"][k]["median_wall_s"] for k in SETTINGS)
    doc["one_at_a_time_over_default_wall"] = b / a
    doc["wall_time_s"] = a
    emit(doc, args.json)


if __name__ == "__main__":
    main()
