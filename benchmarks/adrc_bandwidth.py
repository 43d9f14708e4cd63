"""The measured rule behind the ADRC default bandwidths.

Usage:

    python benchmarks/adrc_bandwidth.py [--t1 T] [--preset NAME] [--ratios 4 ...]
        [--lo 250] [--hi 4000] [--per-octave 8] [--json OUT]

Rule: the largest observer bandwidth `omega_o` whose run succeeds with a peak `|u|`
over `[0, t1]` no larger than `proposed-revised`'s on the same run (same preset, the
paper's reference, the default options), with `omega_c = omega_o / ratio`
(`ratio = 4` gives the default; 3 and 5 are shown beside it when asked for).
Found on a geometric grid (`per-octave` points per doubling from `lo` to `hi`,
one `ehsjax.sweep`), then refined by bisection (`ehsjax.simulate`) between the
largest admissible grid point and the next one when that one failed only the `|u|`
budget (peak `|u|` grows monotonically with `omega_o` there; checked on the grid).

Every setting is printed in the JSON, with its metrics and result code, and the
proposed-revised run it is compared against. Wall times include compilation.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _common import check_json_path, emit

import ehsjax as ej


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t1", type=float, default=2.0)
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--ratios", type=float, nargs="+", default=[4.0])
    ap.add_argument("--lo", type=float, default=250.0)
    ap.add_argument("--hi", type=float, default=4000.0)
    ap.add_argument("--per-octave", type=int, default=8)
    ap.add_argument("--bisect", type=int, default=10, help="bisection steps after the grid")
    ap.add_argument("--chunk-size", type=int, default=8,
                    help="sweep chunk: small, so the slow, high-bandwidth members do not hold up the rest")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    check_json_path(args.json)

    plant = ej.ehs_preset(args.preset)
    t0 = time.perf_counter()
    prop = ej.simulate(plant, ej.make_controller("proposed-revised", plant), t1=args.t1)
    prop_wall = time.perf_counter() - t0
    u_budget = prop.metrics["max_abs_u"]

    octaves = np.log2(args.hi / args.lo)
    k = np.arange(int(round(octaves * args.per_octave)) + 1)
    omega_o = args.lo * 2.0 ** (k / args.per_octave)

    adrc = ej.make_controller("adrc", plant)
    out = {
        "rule": ("largest omega_o on the grid with success and max_abs_u <= proposed-revised's max_abs_u "
                 "on the same run; omega_c = omega_o / ratio"),
        "preset": args.preset,
        "t1": args.t1,
        "reference": ej.paper_reference().to_dict(),
        "proposed_revised": {"metrics": prop.metrics, "stats": prop.stats, "result": prop.result,
                             "wall_s_including_compile": prop_wall, "meta_solver": prop.meta["solver"]},
        "u_budget": u_budget,
        "by_ratio": {},
    }
    for ratio in args.ratios:
        t0 = time.perf_counter()
        res = ej.sweep(plant, adrc, {"omega_o": omega_o, "omega_c": omega_o / ratio}, t1=args.t1,
                       chunk_size=args.chunk_size, progress=False, with_margins=False)
        wall = time.perf_counter() - t0
        settings = []
        for i in range(res.n):
            settings.append({
                "omega_o": float(res.params["omega_o"][i]),
                "omega_c": float(res.params["omega_c"][i]),
                **{m: (bool(v[i]) if m == "success" else float(v[i])) for m, v in res.metrics.items()},
                "result": int(res.result[i]),
            })
        ok = [s for s in settings if s["success"] and s["max_abs_u"] <= u_budget]
        chosen = max(ok, key=lambda s: s["omega_o"]) if ok else None
        refined = _bisect(plant, adrc, settings, chosen, ratio, u_budget, args) if chosen else None
        out["by_ratio"][f"{ratio:g}"] = {
            "chosen_on_grid": chosen,
            "refined": refined,
            "settings": settings,
            "sweep_wall_s_including_compile": wall,
            "num_steps_per_config": res.meta.get("num_steps_per_config"),
            "solver": res.meta.get("solver"),
        }
    emit(out, args.json)


def _bisect(plant, adrc, settings, chosen, ratio, u_budget, args):
    above = [s for s in settings if s["omega_o"] > chosen["omega_o"]]
    if not above or not above[0]["success"]:
        return {"skipped": "the next grid point failed (not only the |u| budget)", "omega_o": chosen["omega_o"]}
    lo, hi = chosen["omega_o"], above[0]["omega_o"]
    steps = []
    for _ in range(args.bisect):
        mid = 0.5 * (lo + hi)
        sim = ej.simulate(plant, adrc.with_gains({"omega_o": mid, "omega_c": mid / ratio}), t1=args.t1)
        m = sim.metrics
        good = m["success"] and m["max_abs_u"] <= u_budget
        steps.append({"omega_o": mid, "omega_c": mid / ratio, **m, "result": sim.result,
                      "num_steps": sim.stats["num_steps"]})
        lo, hi = (mid, hi) if good else (lo, mid)
    return {"omega_o": lo, "omega_c": lo / ratio, "first_inadmissible_omega_o": hi, "steps": steps}


if __name__ == "__main__":
    main()
