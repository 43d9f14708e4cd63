"""The cost of a closed-loop second: ehsjax single and batched, against scipy and compiled peers.

    python benchmarks/closed_loop_cost.py [--quick] [--json OUT] [--repeat 3] [--batch-repeat 1] [--one-chunk]
        [--loops pid,bsc,proposed-revised,proposed-valve] [--no-peers] [--no-compiled-peer]

Everything is measured in one process (the fresh-process numbers in a child
process), on the default solver (`ehsjax.DEFAULT_SOLVER`), with wall
(`perf_counter`) and CPU (`process_time`, all threads) seconds side by side:

1. A fresh process: `import ehsjax`, the first call of a 4 s `simulate` of
   `proposed-revised` (compile + run) and its warm calls.
2. Per loop (PID, BSC, proposed-revised on preset `paper`; the order-4 valve plant
   with `proposed-valve`), horizon `--t1` (2 s): one `simulate` (steps per
   simulated second, microseconds per step, compile = first call - warm call)
   and one `sweep` of `--batch` (64) configurations, gains +-20 % around the
   defaults, seeded (microseconds per configuration-step = wall / sum of the
   members' steps, configurations per second, the lock-step waste).
3. `proposed-revised`, `--n` (256) configurations x 2 s: the warm `sweep` with
   `order="given"` and `order="pilot"` (chunks of 64; with `--one-chunk` also one
   chunk of all), each with the lock-step waste it reports; and `simulate` one configuration at a
   time (the unbatched loop) on the first `--unbatched` of them.
4. The scipy peers: `scipy.integrate.solve_ivp` (LSODA, BDF, Radau, DOP853) on
   `numpy_peer.py`'s right-hand side with rtol and per-state `atol = rtol * S`
   (`numpy_peer.state_scale`: the package's own scales). Per method, rtol is
   searched in 1e-7..1e-9 on `--peer-search-t1` (0.5 s) for the fastest setting
   within 1e-8 m of `ehsjax.REFERENCE_SOLVER`; that setting is then timed on
   `--peer-t1` (2 s) and checked again (a tighter rtol is tried if it fails
   there). The fastest (CPU seconds: scipy runs on one core) is "the scipy peer".
   Each solve stops at a wall budget (`--peer-budget`), recorded when reached.
5. A compiled peer, if `numbalsoda` and `numba` are installed (`pip install -e
   ".[peers]"`; skipped with a message otherwise): the same right-hand side as a
   numba `cfunc` (checked against `numpy_peer.py`), integrated by numbalsoda's
   LSODA and DOP853 in the scaled coordinates `y / S` with `atol = rtol` (the same
   error test as per-state `atol = rtol * S`).

`--table-only` runs the one-run table instead (`proposed-revised`, horizons
`--table-t1`): `simulate`, `sweep` and the same two with `diffrax.Dopri8` in place
of the default `ehsjax.StateMajorDopri8`, the gradients, scipy's LSODA, the compiled
peer and its finite differences, and both at matched accuracy.

The ratios (scipy peer / batched ehsjax per configuration, unbatched / batched,
compiled peer / batched) and the headline numbers are printed at the end and
kept in the JSON with every setting, the machine and the versions.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.monitoring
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
from ehsjax.lowlevel import resolve, rollout_terms

WITHIN = 1e-8  # m: accuracy every peer setting must reach against the tight reference
PEER_METHODS = ("LSODA", "BDF", "Radau", "DOP853")
PEER_RTOLS = (1e-7, 1e-8, 1e-9)

FRESH = r"""
import json, sys, time
t0 = time.perf_counter(); c0 = time.process_time()
import ehsjax as ej
out = {"import_s": time.perf_counter() - t0, "import_cpu_s": time.process_time() - c0}
plant = ej.ehs_preset("paper"); c = ej.make_controller("proposed-revised", plant)
t1 = float(sys.argv[1]); repeat = int(sys.argv[2])
t0 = time.perf_counter(); c0 = time.process_time()
s = ej.simulate(plant, c, t1=t1)
out.update(first_call_s=time.perf_counter() - t0, first_call_cpu_s=time.process_time() - c0, result=s.result,
           steps=s.stats["num_steps"], solver=ej.DEFAULT_SOLVER.describe())
w, cp = [], []
for k in range(repeat):
    c2 = c.with_gains({"kappa1": 500.0 * (1.0 + 0.01 * (k + 1))})  # new gains: must not recompile
    t0 = time.perf_counter(); c0 = time.process_time()
    ej.simulate(plant, c2, t1=t1)
    w.append(time.perf_counter() - t0); cp.append(time.process_time() - c0)
out.update(warm_wall_s_all=w, warm_cpu_s_all=cp)
print("RESULT " + json.dumps(out))
"""


def fresh_process(t1, repeat):
    """`import ehsjax` and a first `simulate` in a new Python process."""
    log(f"[fresh process] import + first {t1:g} s simulate of proposed-revised")
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", FRESH, str(t1), str(repeat)], capture_output=True, text=True,
                       timeout=900)
    line = [x for x in r.stdout.splitlines() if x.startswith("RESULT ")]
    if r.returncode != 0 or not line:
        return {"error": r.stderr[-2000:]}
    out = json.loads(line[-1][7:])
    out["process_wall_s"] = time.perf_counter() - t0
    out["t1"] = t1
    out["warm_wall_s"] = median(out["warm_wall_s_all"])
    out["warm_cpu_s"] = median(out["warm_cpu_s_all"])
    out["compile_s_estimate"] = out["first_call_s"] - out["warm_wall_s"]
    log(f"[fresh process] {json.dumps(out)}")
    return out


# ---- ehsjax, per loop --------------------------------------------------------------------
def loop_costs(name, t1, n_batch, repeat, batch_repeat, seed):
    plant, controller, reference = make_loop(name)
    log(f"[{name}] simulate, t1 = {t1:g} s")
    m = interleaved({"simulate": lambda: ej.simulate(plant, controller, reference, t1=t1)}, repeat, name)["simulate"]
    sim = m["out"]
    steps = sim.stats["num_steps"]
    w, c = median(m["wall_s"]), median(m["cpu_s"])
    single = {"result": sim.result, "steps": steps, "rejected": sim.stats["num_rejected_steps"],
              "steps_per_simulated_s": steps / t1, "first_call_s": m["first_s"], "warm_wall_s": w, "warm_cpu_s": c,
              "warm_wall_s_all": m["wall_s"], "warm_cpu_s_all": m["cpu_s"], "compile_s_estimate": m["first_s"] - w,
              "us_per_step_wall": w / steps * 1e6, "us_per_step_cpu": c / steps * 1e6,
              "max_abs_error_steady_m": sim.metrics["max_abs_error_steady"]}
    log(f"[{name}] single: {json.dumps({k: v for k, v in single.items() if not k.endswith('_all')})}")
    params = sample_gains(controller, SWEPT[name], n_batch, seed)
    kw = dict(t1=t1, chunk_size=n_batch, progress=None, with_margins=False)
    log(f"[{name}] sweep of {n_batch}")
    mb = interleaved({"sweep": lambda: ej.sweep(plant, controller, params, reference, **kw)}, batch_repeat,
                     name)["sweep"]
    res = mb["out"]
    w, c = median(mb["wall_s"]), median(mb["cpu_s"])
    total = float(np.sum(res.num_steps))
    batched = {"n_configs": n_batch, "swept": SWEPT[name], "n_success": int(np.sum(res.result == 0)),
               "steps_per_config": res.meta["num_steps_per_config"], "sum_steps": total,
               "lockstep_waste": res.meta["lockstep_waste"]["given_order"], "devices": res.meta["devices"],
               "chunk_size": res.meta["chunk_size"], "first_call_s": mb["first_s"], "warm_wall_s": w,
               "warm_cpu_s": c, "warm_wall_s_all": mb["wall_s"], "warm_cpu_s_all": mb["cpu_s"],
               "compile_s_estimate": mb["first_s"] - w,
               "us_per_configuration_step_wall": w / total * 1e6, "us_per_configuration_step_cpu": c / total * 1e6,
               "configs_per_s": n_batch / w, "s_per_config_wall": w / n_batch, "s_per_config_cpu": c / n_batch}
    log(f"[{name}] batched: {json.dumps({k: v for k, v in batched.items() if not k.endswith('_all')})}")
    return {"single": single, "batched": batched}


class CompileWatch:
    """Sums the compile durations jax reports (`jax.monitoring`) while active."""

    def __init__(self):
        self.total, self.active = 0.0, False
        jax.monitoring.register_event_duration_secs_listener(self)

    def __call__(self, event, duration, **kwargs):
        if self.active and "compile" in event and "cache" not in event:
            self.total += float(duration)


WATCH = CompileWatch()


def big_sweep(n, t1, chunk, batch_repeat, seed, n_unbatched, repeat, one_chunk):
    """`n` configurations of proposed-revised: sweep orders and chunking, and the unbatched loop.

    The chunk-`chunk` sweep was compiled by the per-loop batch of the same size and
    horizon, so every call here is a warm call; `jax.monitoring` confirms it
    (`compile_s_during_call`)."""
    plant, controller, reference = make_loop("proposed-revised")
    params = sample_gains(controller, SWEPT["proposed-revised"], n, seed)
    kw = dict(t1=t1, progress=None, with_margins=False)
    fns = {
        f"given, chunks of {chunk}": lambda: ej.sweep(plant, controller, params, reference, chunk_size=chunk,
                                                      order="given", **kw),
        f"pilot, chunks of {chunk}": lambda: ej.sweep(plant, controller, params, reference, chunk_size=chunk,
                                                      order="pilot", **kw),
    }
    if one_chunk and n > chunk:
        fns[f"given, one chunk of {n}"] = lambda: ej.sweep(plant, controller, params, reference, chunk_size=n,
                                                           order="given", **kw)
        fns[f"given, one chunk of {n}"]()  # compile (a new chunk shape)
    log(f"[sweep {n} x {t1:g} s] {list(fns)}")
    meas = {k: {"wall_s": [], "cpu_s": [], "compile_s": []} for k in fns}
    for r in range(batch_repeat):
        for k, f in fns.items():
            WATCH.total, WATCH.active = 0.0, True
            t0, c0 = time.perf_counter(), time.process_time()
            res = f()
            meas[k]["wall_s"].append(time.perf_counter() - t0)
            meas[k]["cpu_s"].append(time.process_time() - c0)
            WATCH.active = False
            meas[k]["compile_s"].append(WATCH.total)
            meas[k]["out"] = res
            log(f"  sweep {n} {k}: {meas[k]['wall_s'][-1]:.1f} s wall, {meas[k]['cpu_s'][-1]:.1f} s cpu, "
                f"compile during call {WATCH.total:.2f} s")
    rows = {}
    for k, m in meas.items():
        res = m["out"]
        w, c = median(m["wall_s"]), median(m["cpu_s"])
        rows[k] = {"warm_wall_s": w, "warm_cpu_s": c, "warm_wall_s_all": m["wall_s"], "warm_cpu_s_all": m["cpu_s"],
                   "compile_s_during_call": m["compile_s"], "order": res.meta["order"],
                   "chunk_size": res.meta["chunk_size"], "devices": res.meta["devices"],
                   "pilot": res.meta["pilot"], "lockstep_waste": {k2: v for k2, v in res.meta["lockstep_waste"].items()
                                                                 if k2 != "definition"},
                   "steps_per_config": res.meta["num_steps_per_config"], "sum_steps": float(np.sum(res.num_steps)),
                   "n_success": int(np.sum(res.result == 0)), "s_per_config_wall": w / n, "s_per_config_cpu": c / n,
                   "us_per_configuration_step_wall": w / float(np.sum(res.num_steps)) * 1e6,
                   "us_per_configuration_step_cpu": c / float(np.sum(res.num_steps)) * 1e6}
        log(f"[sweep {n}] {k}: {json.dumps({k2: v for k2, v in rows[k].items() if not k2.endswith('_all')})}")
    # the same configurations one at a time (compiled by the per-loop simulate of the same horizon)
    k_unb = min(n_unbatched, n)
    cfg = [controller.with_gains({g: float(params[g][i]) for g in params}) for i in range(k_unb)]
    ej.simulate(plant, cfg[0], reference, t1=t1)  # compile, if not done yet
    walls, cpus = [], []
    for _ in range(max(1, repeat // 2)):
        for c in cfg:
            t0, c0 = time.perf_counter(), time.process_time()
            ej.simulate(plant, c, reference, t1=t1)
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
    unb = {"configs": k_unb, "call": "ehsjax.simulate(plant, controller.with_gains(...), reference, t1) per "
           "configuration (default save_dt 1e-3 s)", "s_per_config_wall": median(walls),
           "s_per_config_cpu": median(cpus), "wall_s_all": walls, "cpu_s_all": cpus}
    log(f"[unbatched] {k_unb} configs: median {unb['s_per_config_wall']:.3f} s wall, "
        f"{unb['s_per_config_cpu']:.3f} s cpu")
    return {"n_configs": n, "t1": t1, "swept": SWEPT["proposed-revised"], "spread": 0.2, "seed": seed,
            "rows": rows}, unb


# ---- peers --------------------------------------------------------------------------------
class Budget(Exception):
    pass


def reference_error(t1):
    """The tight reference's error signal of proposed-revised on the metric grid."""
    plant, controller, reference = make_loop("proposed-revised")
    t0, c0 = time.perf_counter(), time.process_time()
    ref = ej.simulate(plant, controller, reference, t1=t1, options=ej.Options(solver=ej.REFERENCE_SOLVER), save_dt=t1)
    rec = {"t1": t1, "solver": ej.REFERENCE_SOLVER.describe(), "steps": ref.stats["num_steps"], "result": ref.result,
           "wall_s_including_compile": time.perf_counter() - t0, "cpu_s_including_compile": time.process_time() - c0}
    log(f"[reference] {rec}")
    return ref.t_metric, ref.error_metric, rec


def scipy_solve(method, rtol, t1, t_eval, e_ref, budget_s):
    plant, controller, reference = make_loop("proposed-revised")
    pp, gains = peer.peer_parameters(plant, controller, reference)
    S = peer.state_scale(plant, controller, reference, "proposed-revised")
    c = peer.prepare(gains, "proposed-revised")
    y0 = peer.initial_state(pp, gains, "proposed-revised")
    deadline = time.perf_counter() + budget_s
    count = [0]

    def f(t, y):
        count[0] += 1
        if count[0] % 2000 == 0 and time.perf_counter() > deadline:
            raise Budget()
        return peer.rhs_prepared(t, y, pp, c)

    from scipy.integrate import solve_ivp

    row = {"method": method, "rtol": rtol, "atol": "rtol * S (numpy_peer.state_scale)", "t1": t1}
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        sol = solve_ivp(f, (0.0, t1), y0, method=method, t_eval=t_eval, rtol=rtol, atol=rtol * S)
    except Budget:
        row.update(status=f"stopped at the wall budget of {budget_s:g} s", nfev=count[0])
    except Exception as e:  # e.g. BDF's or Radau's numerical Jacobian overflowing to inf
        row.update(status=f"failed: {e!r}"[:300], nfev=count[0])
    else:
        ok = bool(sol.success) and sol.y.shape[1] == len(t_eval)
        row.update(status="ok" if ok else f"failed: {sol.message}", nfev=int(sol.nfev),
                   njev=int(getattr(sol, "njev", 0)))
        if ok:
            x1d = np.array([peer.reference(t, gains["reference"])[0] for t in t_eval])
            row["max_abs_e_minus_e_tight_m"] = float(np.max(np.abs(sol.y[0] - x1d - e_ref)))
    row["wall_s"] = time.perf_counter() - t0
    row["cpu_s"] = time.process_time() - c0
    row["within"] = row.get("max_abs_e_minus_e_tight_m", math.inf) <= WITHIN
    log(f"[scipy] {json.dumps(row)}")
    return row


def scipy_peers(search_t1, t1, methods, rtols, budget_search, budget, ref_short, ref_long):
    ts_s, e_s, _ = ref_short
    ts_l, e_l, _ = ref_long
    search = [scipy_solve(m, r, search_t1, ts_s, e_s, budget_search) for m in methods for r in rtols]
    timed = []
    for m in methods:
        ok = [r for r in search if r["method"] == m and r["within"]]
        if not ok:
            timed.append({"method": m, "status": f"no rtol in {list(rtols)} reached {WITHIN:g} m on {search_t1:g} s"})
            continue
        # every setting the search passed, fastest first: the short horizon's ranking
        # need not hold on the long one (LSODA at 1e-7 is the fastest on 0.5 s and
        # slower than at 1e-8 on 2 s), and the peer must be the fastest on the long one
        for r in sorted(ok, key=lambda r: r["cpu_s"]):
            row = scipy_solve(m, r["rtol"], t1, ts_l, e_l, budget)
            row["search_rank_by_cpu"] = 1 + sorted(ok, key=lambda x: x["cpu_s"]).index(r)
            timed.append(row)
    ok = [r for r in timed if r.get("within")]
    fastest = min(ok, key=lambda r: r["cpu_s"]) if ok else None
    return {"search": search, "timed": timed, "peer": fastest,
            "rule": f"per method every rtol within {WITHIN:g} m on {search_t1:g} s is timed on {t1:g} s; "
                    f"the peer: the fastest (CPU s: scipy runs on one core) run on "
                    f"{t1:g} s within {WITHIN:g} m"}


# ---- the compiled peer ---------------------------------------------------------------------
def _compiled_loop():
    """The compiled peer's pieces: `(numba, rhs_c, z0, S, data, core, y0, pp, gains, c)` for numbalsoda (a
    numba `cfunc` of numpy_peer's proposed loop in `z = y / S`), or a `str` saying why it is skipped."""
    try:
        import numba as nb
        from numbalsoda import lsoda_sig
    except ImportError as e:
        msg = f"skipped: numbalsoda + numba not installed ({e}); pip install -e '.[peers]'"
        log(f"[compiled peer] {msg}")
        return msg
    plant, controller, reference = make_loop("proposed-revised")
    pp, gains = peer.peer_parameters(plant, controller, reference)
    c = peer.prepare(gains, "proposed-revised")
    S = peer.state_scale(plant, controller, reference, "proposed-revised")
    if c["n"] != 3 or len(gains["reference"]["sines"]) != 1:
        return "skipped: the numba loop is written for n = 3 and one sine"
    core, data = _numba_proposed(nb, pp, c, S)

    @nb.cfunc(lsoda_sig)
    def rhs_c(t, z_, dz_, d_):
        core(t, nb.carray(z_, (18,)), nb.carray(d_, (data.shape[0],)), nb.carray(dz_, (18,)))

    y0 = peer.initial_state(pp, gains, "proposed-revised")
    return nb, rhs_c, y0 / S, S, data, core, y0, pp, gains, c


def compiled_peer(t1, ts, e_ref, rtols):
    """numbalsoda's LSODA and DOP853 on a numba version of numpy_peer's proposed loop."""
    t0 = time.perf_counter()
    loop = _compiled_loop()
    if isinstance(loop, str):
        return {"status": loop}
    from numbalsoda import dop853, lsoda

    _, rhs_c, z0, S, data, core, y0, pp, gains, _ = loop
    # check against numpy_peer at the initial state and random physical states
    rng = np.random.default_rng(1)
    worst = 0.0
    for k in range(200):
        y = y0 if k == 0 else y0 + S * rng.normal(size=18) * rng.choice([1e-3, 0.1, 1.0])
        if k:
            y[2:4] = rng.uniform(0.0, 1e7, size=2)
        out = np.empty(18)
        core(0.37 * k % 2.0, y / S, data, out)
        a = peer.rhs(0.37 * k % 2.0, y, pp, gains, "proposed-revised")
        worst = max(worst, float(np.max(np.abs(out * S - a) / (np.abs(a) + 1e-12 * np.max(np.abs(a)) + 1e-300))))
    compile_s = time.perf_counter() - t0
    log(f"[compiled peer] numba RHS vs numpy_peer, 200 states: max relative difference {worst:.1e}")
    x1d = np.array([peer.reference(t, gains["reference"])[0] for t in ts])
    rows = []
    for name, solver in (("numbalsoda LSODA", lsoda), ("numbalsoda DOP853", dop853)):
        solver(rhs_c.address, z0, ts[:3], data=data.copy(), rtol=1e-6, atol=1e-6, mxstep=10 ** 7)  # compile
        for rtol in rtols:
            walls, cpus = [], []
            for _ in range(3):
                d = data.copy()
                w0, c0 = time.perf_counter(), time.process_time()
                usol, ok = solver(rhs_c.address, z0, ts, data=d, rtol=rtol, atol=rtol, mxstep=10 ** 7)
                walls.append(time.perf_counter() - w0)
                cpus.append(time.process_time() - c0)
            err = float(np.max(np.abs(usol[:, 0] * S[0] - x1d - e_ref))) if ok else None
            row = {"solver": name, "rtol": rtol, "atol": "rtol on y / S (= rtol * S on y)", "t1": t1,
                   "success": bool(ok), "nfev": int(d[-1]), "wall_s": median(walls), "cpu_s": median(cpus),
                   "wall_s_all": walls, "max_abs_e_minus_e_tight_m": err,
                   "within": err is not None and err <= WITHIN}
            rows.append(row)
            log(f"[compiled peer] {json.dumps(row)}")
    ok = [r for r in rows if r["within"]]
    return {"status": "ok", "numba_rhs_max_rel_diff_vs_numpy_peer": worst, "compile_and_check_s": compile_s,
            "rows": rows, "peer": min(ok, key=lambda r: r["cpu_s"]) if ok else None,
            "note": "one configuration, one core; the data array's last entry counts evaluations"}


# the plant parameters at the front of _numba_proposed's data array, in order
_PLANT_KEYS = ("L", "A1", "A2", "m", "b1", "b2", "b3", "Fext", "beta", "V10", "V20", "kt", "Ps", "Pt", "Ct", "dp_lam")


def _numba_proposed(nb, pp, c, S):
    """A numba `core(t, z, d, dz)` of numpy_peer's proposed loop in `z = y / S` (n = 3)."""
    P = [float(pp[k]) for k in _PLANT_KEYS]
    G = (list(c["kappa"]) + list(c["eta"]) + list(c["z_eps"]) + list(c["tau"]) + list(c["vlimit"])
         + list(c["gamma"]) + list(c["lam"]) + list(c["omega"]) + list(c["obs_gain"])
         + [float(c["iota"]), float(c["project_theta"])])
    data = np.array(P + G + list(S) + [0.0])  # the last entry counts evaluations
    o_g, o_s = len(P), len(P) + len(G)
    sine = c["reference"]["sines"][0]
    R_OFF, R_A = float(c["reference"]["offset"]), float(sine["amplitude"])
    R_W, R_PH = 2.0 * math.pi * float(sine["frequency_hz"]), float(sine["phase"])
    nmax = max([1] + [b[1].shape[1] for b in c["bases"] if b is not None])
    NN = np.zeros(3, np.int64)
    MASK = np.zeros((3, 3))
    CEN = np.zeros((3, 3, nmax))
    WID = np.ones((3, nmax))
    for k, b in enumerate(c["bases"]):
        if b is None:
            continue
        inputs, centres, widths = b
        NN[k] = centres.shape[1]
        for row, i in enumerate(inputs):
            MASK[k, i] = 1.0
            CEN[k, i, :NN[k]] = centres[row]
        WID[k, :NN[k]] = widths

    @nb.njit(inline="always")
    def ssqrt(dp, lam):
        return dp / math.sqrt(math.sqrt(dp * dp + lam * lam))  # the package's form, no pow

    @nb.njit
    def core(t, z, d, dz):
        d[d.shape[0] - 1] += 1.0
        y = np.empty(18)
        for j in range(18):
            y[j] = z[j] * d[o_s + j]
        L, A1, A2, m, b1, b2, b3, Fext, beta, V10, V20, kt, Ps, Pt, Ct, lamp = d[0:16]
        kap, eta, zeps = d[o_g:o_g + 3], d[o_g + 3:o_g + 6], d[o_g + 6:o_g + 9]
        tau, vlim = d[o_g + 9:o_g + 11], d[o_g + 11:o_g + 13]
        gam, lam, om, lg = d[o_g + 13:o_g + 16], d[o_g + 16:o_g + 19], d[o_g + 19:o_g + 22], d[o_g + 22:o_g + 25]
        iota, proj = d[o_g + 25], d[o_g + 26]
        pos, v, P1, P2 = y[0], y[1], y[2], y[3]
        xh, eh, th, chi, zeta = y[4:7], y[7:10], y[10:13], y[13:15], y[15:18]
        x1d = R_OFF + R_A * math.sin(R_W * t + R_PH)
        dx1d = R_A * R_W * math.cos(R_W * t + R_PH)
        V1, V2 = V10 + A1 * pos, V20 + A2 * (L - pos)
        Pn = 0.5 * (Ps + Pt)
        g = np.array([1.0, 1.0 / m, (A1 / V1 * ssqrt(Ps - Pn, lamp) + A2 / V2 * ssqrt(Pn - Pt, lamp)) * beta * kt])
        vin = np.array([pos, xh[1], xh[2]])
        phisq = np.zeros(3)
        for k in range(3):
            acc = 0.0
            for j in range(NN[k]):
                d2 = 0.0
                for i in range(3):
                    diff = vin[i] - CEN[k, i, j]
                    d2 += MASK[k, i] * diff * diff
                ph = math.exp(-d2 / (2.0 * WID[k, j]) ** 2)
                acc += ph * ph
            phisq[k] = acc
        innov = pos - xh[0]
        pp_ = np.empty(3)
        drift = np.empty(3)
        for k in range(3):
            pp_[k] = 0.5 * th[k] * phisq[k]
            drift[k] = pp_[k] + lg[k] * innov + eh[k] + om[k] * xh[k]
        # command-filtered finite-time backstepping on (y, xhat_2, xhat_3)
        s = np.empty(3)
        zz = np.empty(3)
        alpha = np.zeros(2)
        cdot = np.zeros(2)
        u = 0.0
        for k in range(3):
            if k == 0:
                s[k] = vin[0] - x1d
                cd = dx1d
            else:
                s[k] = vin[k] - chi[k - 1]
                cd = cdot[k - 1]
            zz[k] = s[k] - zeta[k]
            numer = -drift[k] + cd - kap[k] * s[k] - eta[k] * zz[k] * math.exp(
                0.5 * (iota - 1.0) * math.log(zz[k] * zz[k] + zeps[k] * zeps[k]))  # the package's form, no pow
            if k > 0:
                numer -= g[k - 1] * s[k - 1]
            if k < 2:
                alpha[k] = numer / g[k]
                cdot[k] = (min(max(alpha[k], -vlim[k]), vlim[k]) - chi[k]) / tau[k]
            else:
                u = numer / g[2]
        dy = np.empty(18)
        # plant (73)
        if u >= 0:
            R1, R2 = ssqrt(Ps - P1, lamp), ssqrt(P2 - Pt, lamp)
        else:
            R1, R2 = ssqrt(P1 - Pt, lamp), ssqrt(Ps - P2, lamp)
        qL = Ct * (P1 - P2)
        dy[0] = v
        dy[1] = (A1 * P1 - A2 * P2 - b1 * v - b2 * math.tanh(b3 * v) - Fext) / m
        dy[2] = beta / V1 * (kt * u * R1 - A1 * v - qL)
        dy[3] = beta / V2 * (-kt * u * R2 + A2 * v + qL)
        nxt = np.array([xh[1], xh[2], u])
        for k in range(3):
            drive = g[k] * nxt[k]
            dy[4 + k] = pp_[k] + drive + lg[k] * innov + eh[k] + om[k] * xh[k]
            dy[7 + k] = -om[k] * (pp_[k] + drive + eh[k] + om[k] * xh[k])
            r = 0.5 * gam[k] * zz[k] * phisq[k] - lam[k] * th[k]
            if proj > 0.5 and th[k] <= 0.0 and r < 0.0:
                r = 0.0
            dy[10 + k] = r
        dy[13], dy[14] = cdot[0], cdot[1]
        for k in range(3):
            zd = -kap[k] * zeta[k]
            if k < 2:
                zd += g[k] * (chi[k] - alpha[k]) + g[k] * zeta[k + 1]
            if k > 0:
                zd -= g[k - 1] * zeta[k - 1]
            dy[15 + k] = zd
        for j in range(18):
            dz[j] = dy[j] / d[o_s + j]

    return core, data


# ---- one table, one run: every peer against ehsjax single, batched and gradient -------------
GRAD_NAMES = ("kappa1", "kappa2", "kappa3", "omega2", "omega3", "gamma2", "gamma3")
# where each tuned gain sits in _numba_proposed's data array: _G_OFFSET (after its plant entries) + _G_INDEX
_G_OFFSET = len(_PLANT_KEYS)
_G_INDEX = {"kappa1": 0, "kappa2": 1, "kappa3": 2, "gamma2": 14, "gamma3": 15, "omega2": 20, "omega3": 21}


def _timed(f, repeat):
    walls, cpus, out = [], [], None
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        out = f()
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    return out, median(walls), median(cpus), walls


def _tracking(e, ts, t1):
    w = ts >= 0.5 * t1
    return float(np.mean(e[w] ** 2))


def _gradient_rows(plant, controller, reference, t1, ts_fd, repeat, grad_batch, seed):
    """ehsjax's gradient of the tuning cost (log of the steady mean e^2 on a 5e-4 s grid) in
    7 gains: reverse mode, forward mode and the continuous adjoint (`tune`'s default), and
    reverse mode and the adjoint vmapped over `grad_batch` starts."""
    import diffrax
    import jax.numpy as jnp

    rows = {}
    names = list(GRAD_NAMES)
    spec = tuple(resolve(plant, controller, names))
    g0 = controller.gains()
    v0 = jnp.array([g0[n] for n in names])
    tsj = jnp.asarray(ts_fd)
    opts = ej.Options(bounds=ej.Bounds(enabled=False), metric_dt=5e-4)

    def cost(v, adjoint=None):
        tr, *_ = rollout_terms(plant, controller, spec, v, reference, t1, tsj, opts, (t1 / 2, t1), adjoint=adjoint)
        return jnp.log(tr)

    def adjoint_cost(v):
        return cost(v, ej.ExponentialAdjoint())

    fwd = jax.jit(cost)
    rev = jax.jit(jax.value_and_grad(cost))
    fwm = jax.jit(lambda v: (cost(v), jax.jacfwd(lambda x: cost(x, diffrax.ForwardMode()))(v)))
    adj = jax.jit(jax.value_and_grad(adjoint_cost))
    for f in (fwd, rev, fwm, adj):
        jax.block_until_ready(f(v0))  # compile
    val, w_f, c_f, _ = _timed(lambda: jax.block_until_ready(fwd(v0)), repeat)
    (val_r, g_r), w_r, c_r, _ = _timed(lambda: jax.block_until_ready(rev(v0)), repeat)
    (val_m, g_m), w_m, c_m, _ = _timed(lambda: jax.block_until_ready(fwm(v0)), repeat)
    (val_a, g_a), w_a, c_a, _ = _timed(lambda: jax.block_until_ready(adj(v0)), repeat)
    g_r, g_m, g_a = np.asarray(g_r), np.asarray(g_m), np.asarray(g_a)
    rows["ehsjax tuning cost, forward only"] = {"wall_s": w_f, "cpu_s": c_f, "value": float(val)}
    rows["ehsjax gradient in 7 gains, reverse mode (recursive checkpointing)"] = {
        "wall_s": w_r, "cpu_s": c_r, "over_forward_cpu": c_r / c_f,
        "relative_sensitivities": (g_r * np.asarray(v0)).tolist()}
    rows["ehsjax gradient in 7 gains, forward mode (jacfwd, diffrax.ForwardMode)"] = {
        "wall_s": w_m, "cpu_s": c_m, "over_forward_cpu": c_m / c_f,
        "max_rel_diff_vs_reverse": float(np.max(np.abs(g_m - g_r)) / np.max(np.abs(g_r)))}
    rows["ehsjax gradient in 7 gains, continuous adjoint (ExponentialAdjoint, tune's default)"] = {
        "wall_s": w_a, "cpu_s": c_a, "over_forward_cpu": c_a / c_f,
        "max_rel_diff_vs_reverse": float(np.max(np.abs(g_a - g_r)) / np.max(np.abs(g_r)))}
    if grad_batch > 1:
        rng = np.random.default_rng(seed)
        vb = jnp.asarray(np.asarray(v0) * rng.uniform(0.9, 1.1, size=(grad_batch, len(names))))
        for label, f in (("reverse mode", cost), ("continuous adjoint", adjoint_cost)):
            batched = jax.jit(jax.vmap(jax.value_and_grad(f)))
            jax.block_until_ready(batched(vb))
            _, w_b, c_b, _ = _timed(lambda b=batched: jax.block_until_ready(b(vb)), 1)
            rows[f"ehsjax gradient in 7 gains, {label}, {grad_batch} starts vmapped (per start)"] = {
                "wall_s": w_b / grad_batch, "cpu_s": c_b / grad_batch}
    return rows


def summary_table(t1, n_batch, repeat, seed, with_compiled=True, with_scipy=True, grad_batch=4):
    """proposed-revised, preset paper, horizon t1: every peer and ehsjax, back to back."""
    plant, controller, reference = make_loop("proposed-revised")
    rows = {}
    ts_fd = ej.metric_grid(t1, 5e-4)
    ts_m = ej.metric_grid(t1, ej.DEFAULT_OPTIONS.metric_dt)
    ref = ej.simulate(plant, controller, reference, t1=t1, options=ej.Options(solver=ej.REFERENCE_SOLVER), save_dt=t1)
    e_ref = ref.error_metric
    # ehsjax single
    ej.simulate(plant, controller, reference, t1=t1)  # compile
    sim, w, c, _ = _timed(lambda: ej.simulate(plant, controller, reference, t1=t1), repeat)
    rows["ehsjax simulate (one configuration)"] = {
        "wall_s": w, "cpu_s": c, "steps": sim.stats["num_steps"], "result": sim.result,
        "max_abs_e_minus_e_tight_m": float(np.max(np.abs(sim.error_metric - e_ref)))}
    # ehsjax batched
    params = sample_gains(controller, SWEPT["proposed-revised"], n_batch, seed)
    kw = dict(t1=t1, chunk_size=n_batch, progress=None, with_margins=False)
    ej.sweep(plant, controller, params, reference, **kw)  # compile
    res, w, c, _ = _timed(lambda: ej.sweep(plant, controller, params, reference, **kw), 1)
    rows[f"ehsjax sweep ({n_batch} configurations, per configuration)"] = {
        "wall_s": w / n_batch, "cpu_s": c / n_batch, "batch_wall_s": w, "batch_cpu_s": c,
        "devices": res.meta["devices"], "n_success": int(np.sum(res.result == 0)),
        "steps_per_config_median": float(np.median(res.num_steps))}
    # The same two runs with diffrax.Dopri8 (the same method, diffrax's layout of the stages)
    # in place of the default's ehsjax.StateMajorDopri8.
    d = ej.DEFAULT_SOLVER
    dx = ej.Options(solver=ej.Solver("diffrax-dopri8", dt=d.dt, rtol=d.rtol, atol=d.atol))
    ej.simulate(plant, controller, reference, t1=t1, options=dx)  # compile
    sim_d, w, c, _ = _timed(lambda: ej.simulate(plant, controller, reference, t1=t1, options=dx), repeat)
    rows["diffrax.Dopri8 in place of the default solver: simulate (one configuration)"] = {
        "wall_s": w, "cpu_s": c, "steps": sim_d.stats["num_steps"], "result": sim_d.result,
        "max_abs_e_minus_e_tight_m": float(np.max(np.abs(sim_d.error_metric - e_ref)))}
    ej.sweep(plant, controller, params, reference, options=dx, **kw)  # compile
    res_d, w, c, _ = _timed(lambda: ej.sweep(plant, controller, params, reference, options=dx, **kw), 1)
    rows[f"diffrax.Dopri8 in place of the default solver: sweep ({n_batch} configurations, per configuration)"] = {
        "wall_s": w / n_batch, "cpu_s": c / n_batch, "batch_wall_s": w, "batch_cpu_s": c,
        "n_success": int(np.sum(res_d.result == 0)), "steps_per_config_median": float(np.median(res_d.num_steps))}
    rows.update(_gradient_rows(plant, controller, reference, t1, ts_fd, repeat, grad_batch, seed))
    if with_scipy:
        r = scipy_solve("LSODA", 1e-8, t1, ts_m, e_ref, 600.0)
        rows["scipy LSODA, rtol 1e-8, per-state atol (one configuration)"] = {
            "wall_s": r["wall_s"], "cpu_s": r["cpu_s"], "nfev": r.get("nfev"), "status": r.get("status"),
            "max_abs_e_minus_e_tight_m": r.get("max_abs_e_minus_e_tight_m")}
    if with_compiled:
        cp = _compiled_rows(t1, ts_m, e_ref, ts_fd, list(GRAD_NAMES), repeat)
        rows.update(cp)
    rows.update(_matched_rows(t1, n_batch, repeat, seed, e_ref, ts_m, with_compiled))
    return {"loop": "proposed-revised", "preset": "paper", "t1": t1, "solver": ej.DEFAULT_SOLVER.describe(),
            "reference": {"solver": ej.REFERENCE_SOLVER.describe(), "steps": ref.stats["num_steps"]},
            "tuning_cost": "log(mean e^2 over [t1/2, t1]) on a 5e-4 s grid, no divergence bounds", "rows": rows}


MATCHED_RTOLS = (1e-6, 1e-7, 1e-8, 1e-9)  # loosest first


def _loosest(rtols, error_of):
    """The loosest rtol whose error against the tight reference is within WITHIN, with
    every tried setting's error (None: none of them)."""
    tried = {}
    for r in rtols:
        tried[f"{r:g}"] = err = error_of(r)
        if err is not None and err <= WITHIN:
            return r, tried
    return None, tried


def _matched_rows(t1, n_batch, repeat, seed, e_ref, ts_m, with_compiled):
    """ehsjax (Dopri8) and the compiled peer (LSODA) each at the loosest rtol of
    MATCHED_RTOLS within WITHIN of the tight reference (searched on the same horizon),
    then timed: the comparison at matched accuracy rather than at each solver's default.
    ehsjax's rtol is what `ehsjax.tolerance_search` answers for the batch (the loop as
    given and 4 of its configurations checked); the peer's is searched on the loop as
    given (it runs one configuration)."""
    plant, controller, reference = make_loop("proposed-revised")
    params = sample_gains(controller, SWEPT["proposed-revised"], n_batch, seed)
    found = ej.tolerance_search(plant, controller, reference, t1, params=params, within=WITHIN,
                                rtols=MATCHED_RTOLS)
    rows = {}
    if found["options"] is not None:
        kw = dict(t1=t1, chunk_size=n_batch, progress=None, with_margins=False, options=found["options"])
        ej.sweep(plant, controller, params, reference, **kw)  # compile
        res, w, c, _ = _timed(lambda: ej.sweep(plant, controller, params, reference, **kw), 1)
        worst = {f"{r:g}": max(x["max_abs_e_minus_e_ref"] for x in found["rows"] if x["rtol"] == r)
                 for r in MATCHED_RTOLS if any(x["rtol"] == r for x in found["rows"])}
        rows[f"matched accuracy: ehsjax sweep, Dopri8 at the loosest rtol within {WITHIN:g} m "
             f"({n_batch} configurations, per configuration)"] = {
            "wall_s": w / n_batch, "cpu_s": c / n_batch, "rtol": found["rtol"],
            "how": "ehsjax.tolerance_search: the loop as given and 4 of the configurations checked",
            "checked": found["members"], "worst_error_of_the_checked_by_rtol_m": worst,
            "n_success": int(np.sum(res.result == 0)), "steps_per_config_median": float(np.median(res.num_steps))}
    if with_compiled:
        rows.update(_compiled_matched(t1, ts_m, e_ref, repeat))
    return rows


def _compiled_matched(t1, ts_m, e_ref, repeat):
    loop = _compiled_loop()
    if isinstance(loop, str):
        return {"matched accuracy: compiled peer": {"status": loop}}
    from numbalsoda import lsoda

    _, rhs_c, z0, S, data, _, _, _, gains, _ = loop
    x1d = np.array([peer.reference(t, gains["reference"])[0] for t in ts_m])

    def solve(r):
        d = data.copy()
        usol, ok = lsoda(rhs_c.address, z0, ts_m, data=d, rtol=r, atol=r, mxstep=10 ** 7)
        return usol, ok, d

    solve(1e-6)  # compile

    def err(r):
        usol, ok, _ = solve(r)
        return float(np.max(np.abs(usol[:, 0] * S[0] - x1d - e_ref))) if ok else None

    r_c, tried = _loosest(MATCHED_RTOLS, err)
    if r_c is None:
        return {"matched accuracy: compiled peer": {"status": f"no rtol in {list(MATCHED_RTOLS)} within {WITHIN:g} m",
                                                    "errors_by_rtol_m": tried}}
    (usol, ok, d), w, c, _ = _timed(lambda: solve(r_c), repeat)
    return {f"matched accuracy: compiled peer, numbalsoda LSODA at the loosest rtol within {WITHIN:g} m "
            "(one configuration)": {"wall_s": w, "cpu_s": c, "rtol": r_c, "errors_by_rtol_m": tried,
                                    "nfev": int(d[-1]), "success": bool(ok)}}


def _compiled_rows(t1, ts_m, e_ref, ts_fd, names, repeat):
    loop = _compiled_loop()
    if isinstance(loop, str):
        return {"compiled peer (numba + numbalsoda LSODA)": {"status": loop}}
    from numbalsoda import lsoda

    _, rhs_c, z0, S, data, _, _, _, gains, _ = loop
    lsoda(rhs_c.address, z0, ts_m[:3], data=data.copy(), rtol=1e-6, atol=1e-6, mxstep=10 ** 7)  # compile
    x1d_m = np.array([peer.reference(t, gains["reference"])[0] for t in ts_m])
    x1d_f = np.array([peer.reference(t, gains["reference"])[0] for t in ts_fd])

    def solve(d, ts):
        return lsoda(rhs_c.address, z0, ts, data=d, rtol=1e-8, atol=1e-8, mxstep=10 ** 7)

    def one():
        d = data.copy()
        return solve(d, ts_m), d

    ((usol, ok), d), w, cpu, _ = _timed(one, repeat)
    rows = {"compiled peer: numbalsoda LSODA, rtol 1e-8 on y / S (one configuration)": {
        "wall_s": w, "cpu_s": cpu, "success": bool(ok), "nfev": int(d[-1]),
        "max_abs_e_minus_e_tight_m": float(np.max(np.abs(usol[:, 0] * S[0] - x1d_m - e_ref))) if ok else None}}

    def fd_gradient():
        h = 1e-4
        d0 = data.copy()
        u0, _ = solve(d0, ts_fd)
        j0 = math.log(_tracking(u0[:, 0] * S[0] - x1d_f, ts_fd, t1))
        g = []
        for n in names:
            d = data.copy()
            d[_G_OFFSET + _G_INDEX[n]] *= 1.0 + h
            u, _ = solve(d, ts_fd)
            g.append((math.log(_tracking(u[:, 0] * S[0] - x1d_f, ts_fd, t1)) - j0) / h)
        return j0, g

    (j0, g), w, cpu, _ = _timed(fd_gradient, repeat)
    rows["compiled peer: one-sided finite-difference gradient in 7 gains (8 LSODA solves)"] = {
        "wall_s": w, "cpu_s": cpu, "value": j0, "relative_sensitivities": g,
        "step": "relative 1e-4 on each gain"}
    return rows


def summary_ratios(tab):
    r = tab["rows"]
    get = lambda prefix: next((v for k, v in r.items() if k.startswith(prefix) and "cpu_s" in v), None)  # noqa: E731
    single, batch = get("ehsjax simulate"), get("ehsjax sweep")
    single_d, batch_d = get("diffrax.Dopri8 in place of the default solver: simulate"), \
        get("diffrax.Dopri8 in place of the default solver: sweep")
    fwd, rev, fwm = get("ehsjax tuning cost, forward"), get("ehsjax gradient in 7 gains, reverse mode (rec"), \
        get("ehsjax gradient in 7 gains, forward")
    sp, cp, cfd = get("scipy LSODA"), get("compiled peer: numbalsoda"), get("compiled peer: one-sided")
    out = {"note": "CPU-second ratios within this one run; batched ehsjax uses every core it finds (its CPU "
                   "seconds are summed over them), the peers one core each. Per machine of P cores the "
                   "peers' throughput is P times one process's."}
    out["cores"] = os.cpu_count() or 1
    adj, adj_b = get("ehsjax gradient in 7 gains, continuous adjoint (Exp"), \
        get("ehsjax gradient in 7 gains, continuous adjoint, ")
    mb, mc = get("matched accuracy: ehsjax sweep"), get("matched accuracy: compiled peer, ")
    # Each ratio: its key, the row divided and the row it is divided by (CPU seconds). The
    # throughput per machine is the peer's CPU over the batch's: with one peer process per
    # core and the batch over every core, both use the same cores.
    for key, num, den in [
            ("sweep_with_diffrax_dopri8_over_default_per_config_cpu", batch_d, batch),
            ("simulate_with_diffrax_dopri8_over_default_cpu", single_d, single),
            ("scipy_over_batched_per_config_cpu", sp, batch),
            ("compiled_over_batched_per_config_cpu", cp, batch),
            ("batched_throughput_per_machine_over_compiled_one_process_per_core", cp, batch),
            ("single_over_compiled_cpu", single, cp),
            ("reverse_gradient_over_forward_cpu", rev, fwd),
            ("forward_mode_gradient_over_forward_cpu", fwm, fwd),
            ("compiled_fd_gradient_over_ehsjax_reverse_gradient_cpu", cfd, rev),
            ("adjoint_gradient_over_forward_cpu", adj, fwd),
            ("compiled_fd_gradient_over_ehsjax_adjoint_gradient_cpu", cfd, adj),
            ("compiled_fd_gradient_over_ehsjax_batched_adjoint_gradient_per_start_cpu", cfd, adj_b),
            ("matched_accuracy_batched_throughput_per_machine_over_compiled_one_process_per_core", mc, mb)]:
        if num and den:
            out[key] = num["cpu_s"] / den["cpu_s"]
    return out


def table_markdown(out) -> str:
    """The one-run table of `out["table"]` as markdown (what docs/benchmarks.md shows)."""
    tabs = out.get("table") or []
    if not tabs:
        return ""
    keys = list(tabs[0]["rows"])
    hs = " | ".join(f"t1 = {t['t1']:g} s: CPU s (wall s)" for t in tabs)
    lines = [f"| work | {hs} |", "|---|" + "---|" * len(tabs)]
    for k in keys:
        cells = []
        for t in tabs:
            r = t["rows"].get(k, {})
            if r.get("cpu_s") is None:
                cells.append(str(r.get("status", "")))
                continue
            extra = ""
            if r.get("max_abs_e_minus_e_tight_m") is not None:
                extra = f"; {r['max_abs_e_minus_e_tight_m']:.1e} m from the reference"
            cells.append(f"{r['cpu_s']:.3g} ({r['wall_s']:.3g}){extra}")
        lines.append(f"| {k} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append("| ratio (CPU seconds, this run) | " + " | ".join(f"t1 = {t['t1']:g} s" for t in tabs) + " |")
    lines.append("|---|" + "---|" * len(tabs))
    names = [k for k in tabs[0]["ratios"] if k not in ("note", "cores")]
    for n in names:
        lines.append(f"| {n.replace('_', ' ')} | " + " | ".join(
            f"{t['ratios'][n]:.3g}" if t["ratios"].get(n) is not None else "" for t in tabs) + " |")
    return "\n".join(lines) + "\n"


def strict(obj):
    """`obj` as the strict JSON the benchmarks write (`_common.emit`), read back (for the log lines)."""
    return json.loads(emit(obj, show=False))


def write_json(path, out):
    """Write `out` to `path` as strict JSON, atomically (`_common.emit`); returns the text."""
    return emit(out, path, show=False)


# ---- summary -------------------------------------------------------------------------------
def ratios_and_headline(out):
    fr = out.get("fresh_process", {})
    sw = out.get("sweep", {}).get("rows", {})
    given = next((r for k, r in sw.items() if k.startswith("given, chunks")), None)
    best = min(sw.values(), key=lambda r: r["warm_wall_s"]) if sw else None
    unb = out.get("unbatched")
    sp = (out.get("scipy") or {}).get("peer")
    cp = (out.get("compiled_peer") or {}).get("peer")
    rat = {}
    for label, row in (("default_sweep", given), ("fastest_sweep_row", best)):
        if row is None:
            continue
        r = {"sweep_row": next(k for k, v in sw.items() if v is row)}
        for key in ("wall", "cpu"):
            b = row[f"s_per_config_{key}"]
            r[f"batched_s_per_config_{key}"] = b
            if sp:
                r[f"scipy_peer_over_batched_{key}"] = sp[f"{key}_s"] / b
            if unb:
                r[f"unbatched_over_batched_{key}"] = unb[f"s_per_config_{key}"] / b
            if cp:
                r[f"compiled_peer_over_batched_{key}"] = cp[f"{key}_s"] / b
        rat[label] = r
    out["ratios"] = rat
    rat = rat.get("default_sweep", {})

    out["headline"] = {
        "warm_simulate_s": {"t1": fr.get("t1"), "wall": fr.get("warm_wall_s"), "cpu": fr.get("warm_cpu_s")},
        "first_call_simulate_s": {"t1": fr.get("t1"), "wall": fr.get("first_call_s"), "cpu": fr.get("first_call_cpu_s"),
                                  "import_wall": fr.get("import_s")},
        "sweep_s": {"n": out.get("sweep", {}).get("n_configs"), "t1": out.get("sweep", {}).get("t1"),
                    "wall": given["warm_wall_s"] if given else None, "cpu": given["warm_cpu_s"] if given else None},
        "ratios_default_sweep": rat,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="PID and proposed-revised, t1 0.5 s, 16-config batches, 32-config sweep, LSODA and DOP853 "
                         "peers on 0.1 / 0.5 s, one warm round")
    ap.add_argument("--loops", default=None)
    ap.add_argument("--t1", type=float, default=None, help="horizon of the per-loop runs and the sweep (default 2)")
    ap.add_argument("--batch", type=int, default=None, help="configurations per loop batch (default 64)")
    ap.add_argument("--n", type=int, default=None, help="configurations of the big sweep (default 256)")
    ap.add_argument("--chunk-size", type=int, default=64)
    ap.add_argument("--unbatched", type=int, default=None, help="configurations run one at a time (default 8)")
    ap.add_argument("--repeat", type=int, default=None, help="warm rounds of single runs (default 3)")
    ap.add_argument("--batch-repeat", type=int, default=None, help="warm rounds of batched runs (default 1)")
    ap.add_argument("--one-chunk", action="store_true", help="also time the big sweep as one chunk of all")
    ap.add_argument("--fresh-t1", type=float, default=4.0)
    ap.add_argument("--peer-search-t1", type=float, default=None, help="default 0.5 s (--quick 0.1)")
    ap.add_argument("--peer-t1", type=float, default=None, help="default = --t1")
    ap.add_argument("--peer-methods", default=None, help="default LSODA,BDF,Radau,DOP853")
    ap.add_argument("--peer-budget", type=float, default=240.0, help="wall budget of one timed peer solve [s]")
    ap.add_argument("--peer-search-budget", type=float, default=60.0, help="wall budget of one search solve [s]")
    ap.add_argument("--no-peers", action="store_true")
    ap.add_argument("--no-compiled-peer", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None)
    ap.add_argument("--table-t1", default="1,2", help="horizons of the one-table summary (default 1,2)")
    ap.add_argument("--table-only", action="store_true", help="only the one-table summary (every peer, one run)")
    ap.add_argument("--no-table", action="store_true")
    ap.add_argument("--render", default=None, metavar="JSON", help="print the one-run table of a JSON as markdown")
    a = ap.parse_args(argv)
    check_json_path(a.json)
    if a.render:
        print(table_markdown(json.loads(Path(a.render).read_text())), end="")
        return
    q = a.quick
    t1 = a.t1 or (0.5 if q else 2.0)
    loops = (a.loops or ("pid,proposed-revised" if q else ",".join(LOOPS))).split(",")
    for name in loops:
        if name not in LOOPS:
            ap.error(f"unknown loop {name!r}; known: {', '.join(LOOPS)}")
    n_batch = a.batch or (16 if q else 64)
    n_big = a.n or (32 if q else 256)
    chunk = min(a.chunk_size, 16 if q else a.chunk_size)
    n_unb = a.unbatched or (2 if q else 8)
    repeat = a.repeat or (1 if q else 3)
    batch_repeat = a.batch_repeat or 1
    fresh_t1 = 1.0 if q and a.fresh_t1 == 4.0 else a.fresh_t1
    search_t1 = a.peer_search_t1 or (0.1 if q else 0.5)
    peer_t1 = a.peer_t1 or t1
    methods = (a.peer_methods or ("LSODA,DOP853" if q else ",".join(PEER_METHODS))).split(",")
    started = time.perf_counter()
    table_t1 = [float(x) for x in a.table_t1.split(",")] if not a.no_table else []
    out = {
        "command": " ".join(["python benchmarks/closed_loop_cost.py", *(sys.argv[1:] if argv is None else argv)]),
        "machine": machine_record(),
        "settings": {"quick": q, "solver": ej.DEFAULT_SOLVER.describe(), "metric_dt": ej.DEFAULT_OPTIONS.metric_dt,
                     "loops": {n: LOOPS[n] for n in loops}, "t1": t1, "batch": n_batch, "sweep_n": n_big,
                     "chunk_size": chunk, "unbatched_configs": n_unb, "repeat": repeat, "batch_repeat": batch_repeat,
                     "fresh_process_t1": fresh_t1, "peer_search_t1": search_t1, "peer_t1": peer_t1,
                     "peer_methods": methods, "peer_rtols": list(PEER_RTOLS), "peer_budget_s": a.peer_budget,
                     "peer_search_budget_s": a.peer_search_budget, "within_m": WITHIN, "seed": a.seed,
                     "gains": "uniform +-20 % around each loop's defaults (_common.SWEPT)",
                     "statistic": "median of the warm rounds; wall = perf_counter, cpu = process_time (all threads)"},
    }
    if table_t1:
        out["table"] = []
        for tt in table_t1:
            tab = summary_table(tt, n_batch, repeat, a.seed, with_compiled=not a.no_compiled_peer,
                                with_scipy=not a.no_peers)
            tab["ratios"] = summary_ratios(tab)
            log(f"[table t1={tt:g}] " + json.dumps(strict(tab)))
            out["table"].append(tab)
    if a.table_only:
        out["total_wall_s"] = time.perf_counter() - started
        text = write_json(a.json, out) if a.json else json.dumps(strict(out), indent=2, allow_nan=False)
        print(text)
        return
    out["fresh_process"] = fresh_process(fresh_t1, 3 if not q else 1)
    out["loops"] = {name: loop_costs(name, t1, n_batch, repeat, batch_repeat, a.seed) for name in loops}
    out["sweep"], out["unbatched"] = big_sweep(n_big, t1, chunk, batch_repeat, a.seed, n_unb, repeat, a.one_chunk)
    if not a.no_peers or not a.no_compiled_peer:
        ref_long = reference_error(peer_t1)
        out["reference"] = {"long": ref_long[2]}
    if not a.no_peers:
        ref_short = reference_error(search_t1)
        out["reference"]["short"] = ref_short[2]
        out["scipy"] = scipy_peers(search_t1, peer_t1, methods, PEER_RTOLS, a.peer_search_budget, a.peer_budget,
                                   ref_short, ref_long)
    if not a.no_compiled_peer:
        out["compiled_peer"] = compiled_peer(peer_t1, ref_long[0], ref_long[1], PEER_RTOLS)
    ratios_and_headline(out)
    out["total_wall_s"] = time.perf_counter() - started
    text = write_json(a.json, out) if a.json else json.dumps(strict(out), indent=2, allow_nan=False)
    print(text)
    log("headline: " + json.dumps(out["headline"]))


if __name__ == "__main__":
    main()
