"""The batched sweep against the compiled peer on every core, the same configurations, interleaved rounds.

    python benchmarks/head_to_head.py [--t1 1,2] [--batch 64] [--rounds 5] [--json OUT]

`proposed-revised` on preset `paper`, `--batch` configurations (gains +-20 % around
the defaults, seeded, as in `closed_loop_cost.py`). Per horizon, each round runs the
whole batch twice, in turn (the order alternating between rounds):

- ehsjax: one `ehsjax.sweep` call over every CPU device (the default solver);
- the compiled peer as a user runs it on this machine: `closed_loop_cost.py`'s numba
  right-hand side with numbalsoda's LSODA (rtol = atol on `y / S`, 1e-8 unless
  `--peer-rtol`), the same configurations split over one worker process per core
  (`multiprocessing`, spawned and warmed before the rounds).

Each round gives the ratio of the two wall times (the peer's over the sweep's: the
throughput per machine of the sweep over the peer's) and of their CPU seconds (the
sweep's `process_time`, all threads; the workers' `process_time` summed). Taking each
ratio within one round, seconds apart, keeps the machine's changing speed out of it;
the medians and ranges over the rounds are reported.

Before the rounds, each configuration's error signal `e = x1 - x1d` on the 1e-4 s
metric grid from the peer is compared with ehsjax's `simulate` of the same
configuration (both are checked against the tight reference on the loop as given in
`closed_loop_cost.py`): the two compute the same runs.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import sys
import time

import jax
import numpy as np
from _common import SWEPT, check_json_path, emit, log, machine_record, make_loop, median, sample_gains

import ehsjax as ej

LOOP = "proposed-revised"
_PEER = {}  # in each worker: the compiled loop and the reference signal per grid


def _peer_init():
    import closed_loop_cost as clc

    loop = clc._compiled_loop()
    if isinstance(loop, str):
        raise RuntimeError(loop)
    _PEER["loop"], _PEER["index"] = loop, {k: clc._G_OFFSET + i for k, i in clc._G_INDEX.items()}


def _peer_share(t1: float, rtol: float, rows: list[dict], keep: bool):
    """Solve every configuration of `rows` (gain name -> value); `(CPU s, [(ok, nfev, e or None)])`."""
    from numbalsoda import lsoda

    import closed_loop_cost as clc

    _, rhs_c, z0, S, data, *_, gains, _ = _PEER["loop"]
    ts = ej.metric_grid(t1, ej.DEFAULT_OPTIONS.metric_dt)
    key = ("x1d", t1)
    if key not in _PEER:
        _PEER[key] = np.array([clc.peer.reference(t, gains["reference"])[0] for t in ts])
    x1d = _PEER[key]
    c0 = time.process_time()
    out = []
    for g in rows:
        d = data.copy()
        for name, value in g.items():
            d[_PEER["index"][name]] = value
        usol, ok = lsoda(rhs_c.address, z0, ts, data=d, rtol=rtol, atol=rtol, mxstep=10 ** 7)
        out.append((bool(ok), int(d[-1]), usol[:, 0] * S[0] - x1d if keep else None))
    return time.process_time() - c0, out


def _peer_batch(pool, n_proc, t1, rtol, rows, keep=False):
    shares = [rows[i::n_proc] for i in range(n_proc)]
    w0 = time.perf_counter()
    parts = pool.starmap(_peer_share, [(t1, rtol, s, keep) for s in shares])
    wall = time.perf_counter() - w0
    runs = [None] * len(rows)
    for i, (_, part) in enumerate(parts):
        runs[i::n_proc] = part
    return wall, sum(p[0] for p in parts), runs


def _configs(controller, n, seed):
    params = sample_gains(controller, SWEPT[LOOP], n, seed)
    return params, [{k: float(v[i]) for k, v in params.items()} for i in range(n)]


def agreement(plant, controller, reference, t1, rows, peer_runs):
    """The largest difference of the error signal between the peer and ehsjax's
    `simulate`, over the configurations, and whether every run of both succeeded."""
    diffs, ok = [], True
    for g, (ok_p, _, e_p) in zip(rows, peer_runs):
        sim = ej.simulate(plant, controller.with_gains(g), reference, t1=t1)
        ok = ok and ok_p and sim.result == 0
        diffs.append(float(np.max(np.abs(np.asarray(sim.error_metric) - e_p))))
    return {"max_abs_e_peer_minus_e_ehsjax_m": max(diffs), "median_m": median(diffs), "all_succeeded": bool(ok)}


def one_horizon(pool, n_proc, t1, n, rounds, seed, peer_rtol):
    plant, controller, reference = make_loop(LOOP)
    params, rows = _configs(controller, n, seed)
    kw = dict(t1=t1, chunk_size=n, progress=None, with_margins=False)
    res = ej.sweep(plant, controller, params, reference, **kw)  # compile
    _, _, peer_runs = _peer_batch(pool, n_proc, t1, peer_rtol, rows, keep=True)  # warm, and the check
    rec = {"t1": t1, "agreement": agreement(plant, controller, reference, t1, rows, peer_runs),
           "sweep_success": int(np.sum(res.result == 0)), "sweep_steps_median": float(np.median(res.num_steps)),
           "peer_nfev_median": float(np.median([r[1] for r in peer_runs])), "rounds": []}
    log(f"[t1={t1:g}] agreement {rec['agreement']}")
    for r in range(rounds):
        timed = {}
        for which in (("sweep", "peer") if r % 2 == 0 else ("peer", "sweep")):
            time.sleep(0.3)
            if which == "sweep":
                w0, c0 = time.perf_counter(), time.process_time()
                ej.sweep(plant, controller, params, reference, **kw)
                timed["sweep"] = (time.perf_counter() - w0, time.process_time() - c0)
            else:
                w, c, _ = _peer_batch(pool, n_proc, t1, peer_rtol, rows)
                timed["peer"] = (w, c)
        rec["rounds"].append({"sweep_wall_s": timed["sweep"][0], "sweep_cpu_s": timed["sweep"][1],
                              "peer_wall_s": timed["peer"][0], "peer_cpu_s": timed["peer"][1],
                              "peer_over_sweep_wall": timed["peer"][0] / timed["sweep"][0],
                              "peer_over_sweep_cpu": timed["peer"][1] / timed["sweep"][1]})
        log(f"[t1={t1:g}] round {r + 1}/{rounds}: {rec['rounds'][-1]}")
    for k in ("peer_over_sweep_wall", "peer_over_sweep_cpu"):
        v = [x[k] for x in rec["rounds"]]
        rec[k] = {"median": median(v), "min": min(v), "max": max(v)}
    rec["per_config_wall_s"] = {w: median([x[f"{w}_wall_s"] for x in rec["rounds"]]) / n for w in ("sweep", "peer")}
    return rec


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t1", default="1,2", help="horizons, comma-separated (default 1,2)")
    ap.add_argument("--batch", type=int, default=64, help="configurations (default 64)")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds per horizon (default 5)")
    ap.add_argument("--peer-rtol", type=float, default=1e-8, help="the compiled peer's rtol = atol on y / S")
    ap.add_argument("--processes", type=int, default=None, help="peer worker processes (default: one per core)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    check_json_path(a.json)
    horizons = [float(x) for x in a.t1.split(",")]
    for t1 in horizons:
        if not t1 > 0:
            ap.error(f"--t1: every horizon must be > 0; got {t1:g}")
    if a.batch < 1 or a.rounds < 1:
        ap.error(f"--batch and --rounds must be >= 1; got {a.batch} and {a.rounds}")
    if a.processes is not None and a.processes < 1:
        ap.error(f"--processes must be >= 1; got {a.processes}")
    if not a.peer_rtol > 0:
        ap.error(f"--peer-rtol must be > 0; got {a.peer_rtol:g}")
    try:
        import numba  # noqa: F401
        import numbalsoda  # noqa: F401
    except ImportError as e:
        raise SystemExit(f"the compiled peer needs numba and numbalsoda ({e}); pip install -e '.[peers]'")
    n_proc = a.processes or os.cpu_count() or 1
    out = {"command": " ".join(["python benchmarks/head_to_head.py", *(sys.argv[1:] if argv is None else argv)]),
           "machine": machine_record(),
           "settings": {"loop": LOOP, "preset": "paper", "batch": a.batch, "rounds": a.rounds, "seed": a.seed,
                        "gains": "uniform +-20 % around the defaults (_common.SWEPT)",
                        "ehsjax": {"solver": ej.DEFAULT_SOLVER.describe(), "devices": [str(d) for d in jax.devices()]},
                        "peer": {"solver": "numbalsoda LSODA on closed_loop_cost.py's numba right-hand side",
                                 "rtol": a.peer_rtol, "atol": a.peer_rtol, "states": "y / S",
                                 "processes": n_proc},
                        "metric_dt": ej.DEFAULT_OPTIONS.metric_dt,
                        "statistic": "per round: wall (perf_counter) and CPU (process_time; the workers' summed) of "
                                     "the whole batch; medians and ranges over the rounds"},
           "horizons": []}
    started = time.perf_counter()
    with mp.get_context("spawn").Pool(n_proc, initializer=_peer_init) as pool:
        for t1 in horizons:
            out["horizons"].append(one_horizon(pool, n_proc, t1, a.batch, a.rounds, a.seed, a.peer_rtol))
            emit(out, a.json, show=False)
    out["total_wall_s"] = time.perf_counter() - started
    emit(out, a.json)


if __name__ == "__main__":
    main()
