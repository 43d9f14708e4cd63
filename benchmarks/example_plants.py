"""The design rule on every example plant: proposed, PID, BSC and ADRC from one rule.

Usage:

    python benchmarks/example_plants.py --json docs/example_plants.json [--quick]

For each example plant (`flexible-joint`, `dc-motor-arm`, `friction-mass`, each on
its `paper` preset) and the paper's EHS (`ehs`, `paper` preset), the four designs of
`ej.design` at the plant's `design_bandwidth()` (observer bandwidth: the rule's
default, 4x), built by name (`ej.make_controller("rule-proposed", plant)`, ...), are
simulated with `ej.simulate` (default `ej.Options()`: the default solver, metrics
every 1e-4 s, steady window from 2 s to the horizon) on the plant's
`default_reference()`. The horizon is a 2 s transient plus two periods of the
reference's slowest sine, rounded up to a whole second; the EHS runs the paper's
4 s (steady window [2, 4] s, one period). On the EHS the paper's hand-picked
`proposed-revised` and `pid` are run beside the rule's designs.

Per run: steady max |e| and RMS e (over the steady window, on the metric grid),
peak |u| over the run, the result code and its text, solver steps per simulated
second (`sim.stats["num_steps"] / t1`, accepted steps), and the wall time of the
call (compilation included; the machine is shared, so wall times are indicative
only). A design the rule refuses (a `ValueError` from `ej.design`) is kept with the
rule's message. Non-finite numbers are written as null with a note naming them.
The file is written atomically (a temporary file renamed over the target).

`--quick` runs 1 s horizons for development; its numbers are not results.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time

import numpy as np
from _common import check_json_path, emit

import ehsjax as ej

PLANTS = ("flexible-joint", "dc-motor-arm", "friction-mass", "ehs")
RULE = ("rule-proposed", "rule-pid", "rule-bsc", "rule-adrc")
EHS_HAND_PICKED = ("proposed-revised", "pid")
TRANSIENT_S = 2.0
EHS_T1 = 4.0


def horizon(model: str, reference) -> float:
    """2 s transient + two periods of the slowest sine, rounded up to whole seconds."""
    if model == "ehs":
        return EHS_T1
    f = np.asarray(reference.frequency_hz, dtype=np.float64).ravel()
    f = f[f > 0]
    return float(math.ceil(TRANSIENT_S + 2.0 / float(np.min(f))))


def _num(v):
    v = float(v)
    return v if math.isfinite(v) else None


def run_one(plant, name: str, reference, t1: float) -> dict:
    rec: dict = {"controller": name}
    try:
        c = ej.make_controller(name, plant)
    except ValueError as err:
        rec.update(refused=True, message=str(err))
        return rec
    rec["refused"] = False
    start = time.perf_counter()
    sim = ej.simulate(plant, c, reference, t1)
    wall = time.perf_counter() - start
    m = sim.metrics
    notes = []
    out = {}
    for key in ("max_abs_error_steady", "rms_error_steady", "peak_abs_error_transient", "max_abs_u"):
        out[key] = _num(m[key])
        if out[key] is None:
            notes.append(f"{key} is {m[key]!r} (the run did not finish: result {sim.result}); written as null")
    st0, st1 = sim.meta["steady_window"]
    sel = (sim.t_metric >= st0 - 1e-12) & (sim.t_metric <= st1 + 1e-12)
    u_steady = np.abs(np.asarray(sim.u_metric)[sel])
    out["max_abs_u_steady"] = _num(np.max(u_steady)) if bool(m["success"]) and u_steady.size else None
    if out["max_abs_u_steady"] is None:
        notes.append("max_abs_u_steady is not reported for a run that did not finish; written as null")
    steps = int(sim.stats["num_steps"])
    rec.update(
        result=int(sim.result),
        result_text=sim.meta["result_text"],
        success=bool(m["success"]),
        **out,
        num_steps=steps,
        num_rejected_steps=int(sim.stats.get("num_rejected_steps", -1)),
        steps_per_simulated_s=steps / t1,
        wall_s_including_compile=wall,
        gains={k: _json_gain(v) for k, v in sim.meta["gains"].items()},
    )
    if notes:
        rec["notes"] = notes
    rec["_meta"] = sim.meta  # solver description etc.; moved to the plant's record
    return rec


def _json_gain(v):
    """A gain as JSON: numbers (and arrays of them) as floats, non-finite ones as null, text as is."""
    if isinstance(v, str | bool) or v is None:
        return v
    if isinstance(v, dict):
        return {str(k): _json_gain(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_json_gain(x) for x in v]
    a = np.asarray(v)
    if a.dtype.kind not in "biuf":
        return str(v)
    if a.ndim:
        return [_json_gain(x) for x in a.tolist()]
    return _num(a.item())


def run_plant(model: str, quick: bool) -> dict:
    plant = ej.make_plant(model, "paper")
    reference = plant.default_reference()
    t1 = 1.0 if quick else horizon(model, reference)
    names = RULE + (EHS_HAND_PICKED if model == "ehs" else ())
    runs = {}
    meta = None
    for name in names:
        print(f"[{model}] {name} (t1 = {t1:g} s) ...", file=sys.stderr, flush=True)
        rec = run_one(plant, name, reference, t1)
        m = rec.pop("_meta", None)
        if m is not None and meta is None:
            meta = m
        runs[name] = rec
        print(f"[{model}] {name}: " + (f"refused: {rec['message']}" if rec["refused"] else
              f"code {rec['result']} ({rec['result_text']}), max|e| {rec['max_abs_error_steady']}, "
              f"peak|u| {rec['max_abs_u']}, {rec['steps_per_simulated_s']:.0f} steps/s, "
              f"{rec['wall_s_including_compile']:.1f} s wall"), file=sys.stderr, flush=True)
    bw = float(plant.design_bandwidth())
    return {
        "plant_model": model,
        "preset": "paper",
        "plant_class": type(plant).__name__,
        "order": int(plant.order),
        "state_labels": list(plant.state_labels()),
        "output_unit": plant.output_unit(),
        "input_unit": plant.input_unit(),
        "input_range": [_num(v) for v in plant.input_range()] if plant.input_range() is not None else None,
        "input_range_note": "the plant's stated input range; the rule's designs do not saturate (u is not clipped)",
        "bandwidth_rad_s": bw,
        "observer_bandwidth_rad_s": 4.0 * bw,
        "reference": reference.to_dict(),
        "t1_s": t1,
        "horizon": ("the paper's 4 s" if model == "ehs" and not quick else
                    "2 s transient + two periods of the reference, rounded up to a whole second"
                    if not quick else "--quick: 1 s, not a result"),
        "steady_window_s": None if meta is None else meta["steady_window"],
        "solver": None if meta is None else meta["solver"],
        "metric_dt_s": None if meta is None else meta["metric_dt"],
        "error_bound": None if meta is None else meta["error_bound"],
        "controllers": runs,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", default=None, help="write the results here (strict JSON, atomically)")
    ap.add_argument("--quick", action="store_true", help="1 s horizons, for development (not results)")
    ap.add_argument("--plants", nargs="+", default=list(PLANTS), choices=PLANTS)
    a = ap.parse_args()
    check_json_path(a.json)
    cmd = "python benchmarks/example_plants.py" + (" --quick" if a.quick else "") + (
        f" --json {a.json}" if a.json else "") + (f" --plants {' '.join(a.plants)}" if a.plants != list(PLANTS) else "")
    doc = {
        "what": ("ehsjax's design rule (ej.design via ej.make_controller('rule-*', plant), at the plant's "
                 "design_bandwidth(), observer bandwidth 4x) on the example plants and the paper's EHS, "
                 "each on its paper preset and default_reference(); on the EHS also the paper's hand-picked "
                 "proposed-revised and pid"),
        "command": cmd,
        "quick": a.quick,
        "measures": {
            "max_abs_error_steady": "max |y - x1d| over the steady window, metric grid (output unit)",
            "rms_error_steady": "RMS of y - x1d over the steady window, metric grid (output unit)",
            "peak_abs_error_transient": "max |e| over the transient window [0, 1] s (output unit)",
            "max_abs_u": "max |u| over the whole run, metric grid (input unit)",
            "max_abs_u_steady": "max |u| over the steady window, metric grid (input unit)",
            "steps_per_simulated_s": "accepted solver steps / t1",
            "wall_s_including_compile": "one ej.simulate call, compilation included, on a shared machine",
            "refused": "true when ej.design refuses the design; message is the rule's ValueError",
        },
        "versions": {"ehsjax": ej.__version__, "python": sys.version.split()[0], "platform": platform.platform()},
        "machine": {"cpu_count": os.cpu_count(), "load_average_1_5_15_start": list(os.getloadavg()),
                    "note": "a shared CPU: other jobs ran at the same time"},
        "plants": {},
    }
    t0 = time.perf_counter()
    for model in a.plants:
        doc["plants"][model] = run_plant(model, a.quick)
        if a.json:  # after every plant, so an interrupted run keeps what it had
            emit(doc, a.json, show=False)
    doc["machine"]["load_average_1_5_15_end"] = list(os.getloadavg())
    doc["total_wall_s"] = time.perf_counter() - t0
    emit(doc, a.json)


if __name__ == "__main__":
    main()
