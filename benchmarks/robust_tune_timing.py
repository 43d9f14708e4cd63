"""`ehsjax.tune_robust` timed from fresh processes, with each gradient: reverse mode through
the solver (`adjoint=diffrax.RecursiveCheckpointAdjoint()`) and the loop's continuous
adjoint (`adjoint=None`, the default `ExponentialAdjoint()`), in turn.

Each round runs, in a new Python process per gradient (import and every compilation
included), the robust tuning of the certificates page without its certificates:
`proposed-revised` on preset `paper`, its 7 default gains, `Spec(5e-6, 200.0)`, 8
training plants (`SCENARIO_PARAMETERS`, +-20 %, seed 0), `aggregate="worst"`, 10 Adam
steps, `t1 = 2 s`, `certify_samples=0`. Wall time from the parent, CPU time and peak
memory of the child; the cost histories and tuned gains compared between the gradients.

    python benchmarks/robust_tune_timing.py --repeat 1 --json docs/robust_tune_timing.json
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from _common import (child_env, compare_gradients, emit, fresh_process_arguments, fresh_process_rounds, machine_record,
                     timed_child)

CHILD = r"""
import json, sys
import diffrax
import ehsjax as ej
plant = ej.ehs_preset("paper")
ctrl = ej.make_controller("proposed-revised", plant)
adjoint = diffrax.RecursiveCheckpointAdjoint() if sys.argv[2] == "reverse" else None
r = ej.tune_robust(plant, ctrl, ej.Spec(5e-6, 200.0), train_samples=8, plant_params=ej.SCENARIO_PARAMETERS,
                   steps=10, t1=2.0, aggregate="worst", certify_samples=0, adjoint=adjoint)
with open(sys.argv[1], "w") as f:
    json.dump(r.to_dict(), f)
"""
SETTINGS = {"reverse mode (adjoint=RecursiveCheckpointAdjoint())": ["reverse"],
            "continuous adjoint (adjoint=None, the default)": ["adjoint"]}


def _one(extra: list[str], out: Path) -> dict:
    row = timed_child([sys.executable, "-c", CHILD, str(out), *extra], child_env(None))
    doc = json.loads(out.read_text())
    return {**row, "cost_history": doc["history"]["cost"], "gains": doc["final"],
            "gradient": doc["how"]["gradient"], "tune_wall_time_s": doc["how"]["wall_time_s_tuning"]}


def main():
    args = fresh_process_arguments(__doc__, 1, "gradients")
    doc = {"machine": machine_record(),
           "call": "tune_robust(paper, proposed-revised, Spec(5e-6, 200), train_samples=8, "
                   "plant_params=SCENARIO_PARAMETERS, steps=10, t1=2.0, aggregate='worst', certify_samples=0)",
           "settings": fresh_process_rounds(SETTINGS, _one, args.repeat, ".json")}
    rev, adj = (doc["settings"][k] for k in SETTINGS)
    emit(compare_gradients(doc, rev, adj), args.json)


if __name__ == "__main__":
    main()
