"""Batched sweeps: chunk size, devices and ordering, the pilot's ranking, and agreement checks.

    python benchmarks/sweep.py [--quick] [--controller proposed-revised] [--n 256] [--t1 2] [--spread 0.2]
        [--chunk-sizes 64,256] [--devices all,1] [--repeat 2] [--check 4] [--peer-subset 2] [--json OUT]

For `--n` configurations of one loop (gains uniform in `+-spread` around the
defaults, seeded; the gains of `_common.SWEPT`), on the default solver:

1. `ehsjax.sweep` with every chunk size x device set (`all`: chunks split over all
   local devices with `pmap`; `1`: the first device only), in the given order, and
   with `order="pilot"` where there is more than one chunk. Per row: the first
   call (compile + run), the median warm wall and CPU seconds, seconds per
   configuration, and the lock-step waste the sweep reports (given order, order
   run, best possible order).
2. The pilot's ranking: the steps of a `sweep` over the pilot horizon (0.1 s)
   against the steps of the full horizon, Spearman's rank correlation (what
   `order="pilot"` relies on).
3. Agreement: the sweep's metrics against `ehsjax.simulate` one configuration at
   a time (`--check` configurations), and the error signal of `simulate` against
   the numpy peer (`numpy_peer.py`, `scipy.integrate.solve_ivp` LSODA at rtol 1e-8,
   per-state `atol = rtol * S`) on `--peer-subset` configurations.

The JSON records every setting, the machine and the versions. For the cost of a
closed-loop second against the scipy and compiled peers see `closed_loop_cost.py`.
"""

from __future__ import annotations

import argparse
import sys
import time

import jax
import numpy as np
import numpy_peer as peer
from _common import (
    LOOPS,
    SWEPT,
    check_json_path,
    emit,
    interleaved,
    log,
    machine_record,
    make_loop,
    median,
    sample_gains,
)

import ehsjax as ej


def spearman(a, b) -> float:
    ra = np.argsort(np.argsort(a)).astype(float)
    rb = np.argsort(np.argsort(b)).astype(float)
    return float(np.corrcoef(ra, rb)[0, 1]) if np.std(ra) > 0 and np.std(rb) > 0 else float("nan")


def sweep_rows(plant, controller, reference, params, t1, chunks, device_sets, repeat):
    devs = jax.local_devices()
    n = len(next(iter(params.values())))
    fns = {}
    for ds in device_sets:
        dv = devs if ds == "all" else devs[: int(ds)]
        for ch in chunks:
            base = dict(t1=t1, chunk_size=ch, devices=dv, progress=None, with_margins=False)
            fns[f"chunk {ch}, {len(dv)} device(s), given"] = (
                lambda b=base: ej.sweep(plant, controller, params, reference, order="given", **b))
            if ch < n:
                fns[f"chunk {ch}, {len(dv)} device(s), pilot"] = (
                    lambda b=base: ej.sweep(plant, controller, params, reference, order="pilot", **b))
    meas = interleaved(fns, repeat, "sweep")
    rows = []
    for k, m in meas.items():
        res = m["out"]
        w, c = median(m["wall_s"]), median(m["cpu_s"])
        rows.append({"row": k, "chunk_size": res.meta["chunk_size"], "devices": res.meta["devices"],
                     "order": res.meta["order"], "pilot": res.meta["pilot"], "first_call_s": m["first_s"],
                     "warm_wall_s": w, "warm_cpu_s": c, "warm_wall_s_all": m["wall_s"], "warm_cpu_s_all": m["cpu_s"],
                     "compile_s_estimate": m["first_s"] - w, "s_per_config_wall": w / n, "s_per_config_cpu": c / n,
                     "lockstep_waste": {k2: v for k2, v in res.meta["lockstep_waste"].items() if k2 != "definition"},
                     "steps_per_config": res.meta["num_steps_per_config"], "n_success": int(np.sum(res.result == 0))})
        log(f"[sweep] {k}: warm {w:.2f} s wall, {c:.2f} s cpu, waste {rows[-1]['lockstep_waste']}")
    return rows, meas


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="32 configurations x 0.5 s, chunks 8 and 32, one round")
    ap.add_argument("--controller", default="proposed-revised", choices=list(LOOPS))
    ap.add_argument("--n", type=int, default=None, help="configurations (default 256)")
    ap.add_argument("--t1", type=float, default=None, help="horizon [s] (default 2)")
    ap.add_argument("--spread", type=float, default=0.2, help="gains uniform in +-spread around the defaults")
    ap.add_argument("--chunk-sizes", default=None, help="default 64,256")
    ap.add_argument("--devices", default="all,1", help="device sets: 'all' and/or a count")
    ap.add_argument("--repeat", type=int, default=None, help="warm rounds (default 2)")
    ap.add_argument("--check", type=int, default=None, help="configurations re-run with simulate (default 4)")
    ap.add_argument("--peer-subset", type=int, default=None, help="configurations run by the numpy peer (default 2)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    check_json_path(a.json)
    q = a.quick
    n = a.n or (32 if q else 256)
    t1 = a.t1 or (0.5 if q else 2.0)
    chunks = [int(x) for x in (a.chunk_sizes or ("8,32" if q else "64,256")).split(",")]
    if min(chunks) >= n:  # the pilot's ranking reads its horizon from a pilot-ordered row
        ap.error(f"--chunk-sizes needs a value below --n ({n}) for the pilot-ordered rows")
    device_sets = a.devices.split(",")
    repeat = a.repeat or (1 if q else 2)
    n_check = a.check if a.check is not None else (2 if q else 4)
    n_peer = a.peer_subset if a.peer_subset is not None else (1 if q else 2)
    plant, controller, reference = make_loop(a.controller)
    names = SWEPT[a.controller]
    params = sample_gains(controller, names, n, a.seed, a.spread)
    out = {
        "command": " ".join(["python benchmarks/sweep.py", *(sys.argv[1:] if argv is None else argv)]),
        "machine": machine_record(),
        "settings": {"controller": a.controller, "plant_controller": LOOPS[a.controller], "n": n, "t1": t1,
                     "swept": names, "spread": a.spread, "seed": a.seed, "chunk_sizes": chunks,
                     "device_sets": device_sets, "repeat": repeat, "solver": ej.DEFAULT_SOLVER.describe(),
                     "statistic": "median of the warm rounds; rows interleaved within each round"},
    }
    rows, meas = sweep_rows(plant, controller, reference, params, t1, chunks, device_sets, repeat)
    out["rows"] = rows
    res = next(iter(meas.values()))["out"]

    # the pilot's ranking: steps over the pilot horizon (as recorded by the pilot-ordered
    # sweeps above, in their meta) against the full horizon's
    pilot_t1 = next(r["pilot"]["t1"] for r in rows if r["pilot"])
    log(f"[pilot] steps over {pilot_t1} s")
    kw = dict(chunk_size=max(chunks), progress=None, with_margins=False)
    t0 = time.perf_counter()
    short = ej.sweep(plant, controller, params, reference, t1=pilot_t1, **kw)
    out["pilot_ranking"] = {
        "pilot_t1": pilot_t1, "spearman_rho_pilot_vs_full_steps": spearman(short.num_steps, res.num_steps),
        "full_steps": {"min": int(res.num_steps.min()), "median": float(np.median(res.num_steps)),
                       "max": int(res.num_steps.max())},
        "pilot_steps": {"min": int(short.num_steps.min()), "median": float(np.median(short.num_steps)),
                        "max": int(short.num_steps.max())},
        "pilot_sweep_wall_s_including_compile": time.perf_counter() - t0,
    }
    log(f"[pilot] {out['pilot_ranking']}")

    # agreement with simulate, one configuration at a time
    def cfg(i):
        return controller.with_gains({k: float(v[i]) for k, v in params.items()})

    checks, sims = [], {}
    for i in range(min(n_check, n)):
        t0, c0 = time.perf_counter(), time.process_time()
        sims[i] = ej.simulate(plant, cfg(i), reference, t1=t1)
        rec = {"config": i, "wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0,
               "result": sims[i].result, "sweep_result": int(res.result[i])}
        for m in ("rms_error_steady", "max_abs_error_steady", "max_abs_u"):
            rec[f"{m}_abs_diff"] = abs(float(res.metrics[m][i]) - sims[i].metrics[m])
        checks.append(rec)
        log(f"[check] {rec}")
    out["sweep_vs_simulate"] = checks

    # agreement with the numpy peer
    peers = []
    for i in range(min(n_peer, n)):
        if LOOPS[a.controller][0] != "paper":
            peers.append({"config": i, "status": "skipped: the numpy peer models the 4-state plant of preset paper"})
            continue
        c = cfg(i)
        if i not in sims:
            sims[i] = ej.simulate(plant, c, reference, t1=t1)
        pp, gains = peer.peer_parameters(plant, c, reference)
        S = peer.state_scale(plant, c, reference, a.controller)
        r = peer.simulate_numpy(a.controller, pp, gains, t1, rtol=1e-8, atol=1e-8 * S, method="LSODA",
                                t_eval=sims[i].t_metric)
        rec = {"config": i, "method": "LSODA", "rtol": 1e-8, "atol": "rtol * S", "wall_s": r["wall_s"],
               "nfev": r["nfev"], "success": r["success"]}
        if r["success"] and sims[i].result == 0:
            rec["max_abs_e_diff_m"] = float(np.max(np.abs(r["error"] - sims[i].error_metric)))
        peers.append(rec)
        log(f"[peer] {rec}")
    out["simulate_vs_numpy_peer"] = peers
    emit(out, a.json)


if __name__ == "__main__":
    main()
