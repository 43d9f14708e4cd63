"""`ehsjax tune` timed from fresh processes, with each gradient: reverse mode through the
solver (`--gradient reverse`) and the loop's continuous adjoint (`--gradient adjoint`, the
default), in turn.

Each round runs `ehsjax tune --steps 15 --t1 2 --no-evaluate --out FILE` (proposed-revised,
preset paper, 7 gains, one start; import and every compilation included) in a new Python
process, once per gradient. Wall time from the parent, CPU time and peak resident memory
of the child; the cost history and the tuned gains from each output file, compared
between the two gradients.

    python benchmarks/tune_timing.py --repeat 1 --json docs/tune_timing.json

`--cache` runs each gradient twice per round with JAX's persistent compilation cache in a
new, empty folder (`JAX_COMPILATION_CACHE_DIR`): the first process compiles and writes it
("cold cache"), the next reads it ("warm cache"). Without it, no process uses the cache.

    python benchmarks/tune_timing.py --repeat 1 --cache --json docs/tune_timing_cache.json
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from _common import (child_env, compare_gradients, emit, fresh_process_arguments, fresh_process_rounds, machine_record,
                     timed_child)

COMMAND = ["tune", "--steps", "15", "--t1", "2", "--no-evaluate", "--quiet"]
SETTINGS = {"reverse mode (--gradient reverse)": ["--gradient", "reverse"],
            "continuous adjoint (--gradient adjoint, the default)": ["--gradient", "adjoint"]}


def _one(extra: list[str], out: Path) -> dict:
    folder = None
    if extra and extra[0].startswith("cache:"):  # a --cache setting: its round's folder for this gradient
        mode, extra = extra[0].split(":")[1], extra[1:]
        folder = out.parent / f"cache_{out.name.split('_')[0]}_{extra[-1]}"
        if (mode == "cold") == folder.exists():
            raise SystemExit(f"{folder}: a cold run needs a new folder, a warm one its cold run's")
        folder.mkdir(exist_ok=True)
    row = timed_child([sys.executable, "-m", "ehsjax", *COMMAND, "--out", str(out), *extra], child_env(folder))
    doc = json.loads(out.read_text())
    return {**row, "cost_history": [float(np.min(c)) for c in doc["history"]["cost"]], "gains": doc["gains"],
            "gradient": doc["meta"]["gradient"], "tune_wall_time_s": doc["meta"]["wall_time_s"]}


def main():
    args = fresh_process_arguments(__doc__, 1, "gradients", cache=True)
    settings = SETTINGS
    if args.cache:
        settings = {f"{k}, {m} cache": [f"cache:{m}", *v] for k, v in SETTINGS.items() for m in ("cold", "warm")}
    doc = {"machine": machine_record(), "command": "ehsjax " + " ".join(COMMAND) + " --out FILE",
           "settings": fresh_process_rounds(settings, _one, args.repeat, ".json")}
    if args.cache:
        doc["cache"] = ("JAX's persistent compilation cache: per round and gradient a new empty folder; 'cold' "
                        "compiled and wrote it, 'warm' was the next process and read it")
        doc["warm_over_cold_wall"] = {k: doc["settings"][f"{k}, warm cache"]["median_wall_s"]
                                      / doc["settings"][f"{k}, cold cache"]["median_wall_s"] for k in SETTINGS}
    rev, adj = (doc["settings"][next(s for s in settings if s.startswith(k))] for k in SETTINGS)
    emit(compare_gradients(doc, rev, adj), args.json)


if __name__ == "__main__":
    main()
