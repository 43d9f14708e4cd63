"""`ehsjax.tolerance_search` before a sweep: the tolerance it finds, checked on every member.

    python benchmarks/tolerance_search.py [--loop proposed-revised] [--t1 1] [--n 64] [--members 4]
        [--within 1e-8] [--repeat 3] [--json OUT]

`--n` configurations of `--loop` (its swept gains +-20 % around the defaults, seeded as
in `closed_loop_cost.py`); `ehsjax.tolerance_search` checks the loop as given and
`--members` of them against the tight reference and returns the loosest rtol of
1e-6..1e-9 within `--within`. Its answer is then checked on every configuration, each
run alone with `simulate` at the answer's options and at the defaults, against its own
tight reference (`REFERENCE_SOLVER`): how many stay within `--within`, the worst
distance, the steps. Last, `ehsjax.sweep` of all the configurations at the defaults
and at the answer's options, timed in `--repeat` warm interleaved rounds (CPU seconds
of the whole process per configuration, both devices, median), with their metrics
compared.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
from _common import SWEPT, check_json_path, emit, interleaved, log, machine_record, make_loop, median, sample_gains

import ehsjax as ej

METRICS = ("rms_error_steady", "max_abs_error_steady", "peak_abs_error_transient", "max_abs_u")


def every_member(plant, controller, reference, params, t1, found):
    """Each configuration alone: `max |e - e_ref|` and steps at the found options and the defaults."""
    ref_opts = dataclasses.replace(ej.DEFAULT_OPTIONS, solver=ej.REFERENCE_SOLVER)
    names, rows = list(params), []
    for i in range(len(params[names[0]])):
        c = controller.with_gains({k: float(params[k][i]) for k in names})
        ref = ej.simulate(plant, c, reference, t1, options=ref_opts, save_dt=t1)
        row = {"configuration": i, "reference_result": int(ref.result), "reference_steps": ref.stats["num_steps"]}
        for key, opts in (("found", found), ("default", ej.DEFAULT_OPTIONS)):
            sim = ej.simulate(plant, c, reference, t1, options=opts, save_dt=t1)
            ok = sim.result == 0 and ref.result == 0
            row[key] = {"result": int(sim.result), "steps": sim.stats["num_steps"],
                        "max_abs_e_minus_e_ref": float(np.max(np.abs(sim.error_metric - ref.error_metric)))
                        if ok else None}
        rows.append(row)
        if i % 8 == 7:
            log(f"  checked {i + 1} configurations")
    return rows


def summary_of(rows, within):
    out = {}
    for key in ("found", "default"):
        d = [r[key]["max_abs_e_minus_e_ref"] for r in rows]
        ok = [x is not None and x <= within for x in d]
        out[key] = {"within": int(sum(ok)), "of": len(rows), "worst_max_abs_e_minus_e_ref":
                    max((x for x in d if x is not None), default=None),
                    "median_steps": median([r[key]["steps"] for r in rows])}
    return out


def sweeps(plant, controller, reference, params, t1, found, repeat):
    fns = {k: (lambda o=o: ej.sweep(plant, controller, params, reference, t1=t1, options=o, with_margins=False))
           for k, o in (("default", ej.DEFAULT_OPTIONS), ("found", found))}
    meas = interleaved(fns, repeat, label="sweep")
    n = len(next(iter(params.values())))
    out = {k: {"cpu_s_per_configuration": median(m["cpu_s"]) / n, "wall_s_per_configuration": median(m["wall_s"]) / n,
               "cpu_s_all": m["cpu_s"], "wall_s_all": m["wall_s"], "first_call_s": m["first_s"],
               "median_steps": float(np.median(m["out"].num_steps)), "all_finished": bool(np.all(m["out"].result == 0))}
           for k, m in meas.items()}
    a, b = meas["default"]["out"].metrics, meas["found"]["out"].metrics
    out["largest_relative_metric_difference"] = {
        k: float(np.max(np.abs(b[k] - a[k]) / np.maximum(np.abs(a[k]), 1e-300))) for k in METRICS}
    out["default_over_found_cpu"] = out["default"]["cpu_s_per_configuration"] / out["found"]["cpu_s_per_configuration"]
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--loop", default="proposed-revised", choices=sorted(SWEPT))
    ap.add_argument("--t1", type=float, default=1.0)
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--members", type=int, default=4)
    ap.add_argument("--within", type=float, default=1e-8)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    check_json_path(args.json)
    if args.n < 1 or args.repeat < 1:
        raise SystemExit(f"--n and --repeat must be >= 1; got {args.n}, {args.repeat}")
    plant, controller, reference = make_loop(args.loop)
    params = sample_gains(controller, SWEPT[args.loop], args.n, seed=0)
    doc = {"command": "python benchmarks/tolerance_search.py " + " ".join(
        f"--{k.replace('_', '-')} {v}" for k, v in vars(args).items() if v is not None),
        "machine": machine_record(), "loop": args.loop, "t1": args.t1, "n": args.n}
    t0 = time.perf_counter()
    out = ej.tolerance_search(plant, controller, reference, args.t1, params=params, members=args.members,
                              within=args.within)
    doc["search"] = {**{k: v for k, v in out.items() if k != "options"}, "wall_s_including_compile":
                     time.perf_counter() - t0}
    log(f"tolerance_search: rtol {out['rtol']} in {doc['search']['wall_s_including_compile']:.1f} s")
    emit(doc, args.json, show=False)
    if out["options"] is None:
        return emit(doc, args.json)
    rows = every_member(plant, controller, reference, params, args.t1, out["options"])
    doc["every_member"] = {"summary": summary_of(rows, args.within), "rows": rows}
    emit(doc, args.json, show=False)
    doc["sweep"] = sweeps(plant, controller, reference, params, args.t1, out["options"], args.repeat)
    emit(doc, args.json)


if __name__ == "__main__":
    main()
