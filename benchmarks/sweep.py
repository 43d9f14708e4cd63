"""Batched ehsjax sweep vs. one-at-a-time ehsjax vs. a numpy + scipy peer, in one run.

Usage:

    python benchmarks/sweep.py [--n N] [--t1 T] [--controller NAME] [--chunk-size C]
        [--scipy-subset K] [--unbatched-subset K] [--solver fixed|adaptive] [--dt DT]
        [--scipy-method DOP853] [--scipy-rtol R] [--scipy-atol A] [--seed S]
        [--no-self-check] --json OUT

What is measured, all on this machine in this process:

1. `ehsjax.sweep` over N configurations: gains drawn uniformly in +-20% around the
   paper's (proposed: kappa1..3, omega2..3, gamma2..3; pid: Kp, Ki, Kd; bsc:
   kappa1..3, eta1..3), seeded.
   - `compile_s`: the tracing + lowering + XLA compile durations jax itself reports
     (`jax.monitoring`) during a cold sweep of the first chunk. Beside it,
     `compile_s_cold_minus_warm`: that cold call (compile + run) minus the run of the
     same chunk (same configurations and shapes) inside the following warm sweep;
     on a busy machine the run-time noise can exceed the compile time itself.
   - `run_s`: the wall time of the warm sweep over all N (no compilation: checked
     with `jax.monitoring`, `recompiled_during_warm_run`); `configs_per_s = N / run_s`.
2. The unbatched ehsjax loop: `ehsjax.simulate` one configuration at a time (same
   solver), after one warm-up call that compiles; timed per configuration. It also
   saves the trajectory and diagnostics on a 1 ms grid (what a user calling
   `simulate` gets).
3. The numpy peer (`benchmarks/numpy_peer.py`, `scipy.integrate.solve_ivp`) on a
   subset, timed per configuration; its error signal `x1 - x1d` on the 1e-4 s metric
   grid is compared with the one from step 2 (`max_abs_diff_vs_scipy_m`, with the
   windows where the two differ by more than 1e-7 m located and characterised).

The JSON is written to `--json` and printed.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import numpy_peer as peer  # noqa: E402

SWEPT = {
    "proposed": ["kappa1", "kappa2", "kappa3", "omega2", "omega3", "gamma2", "gamma3"],
    "proposed-limited": ["kappa1", "kappa2", "kappa3", "omega2", "omega3", "gamma2", "gamma3"],
    "proposed-revised": ["kappa1", "kappa2", "kappa3", "omega2", "omega3", "gamma2", "gamma3"],
    "pid": ["Kp", "Ki", "Kd"],
    "bsc": ["kappa1", "kappa2", "kappa3", "eta1", "eta2", "eta3"],
}
DIFF_THRESHOLD = 1e-7  # m


class CompileTimer:
    """Sums the compile-related durations jax reports through `jax.monitoring`."""

    def __init__(self):
        self.events: dict[str, float] = {}
        self.active = False

    def __call__(self, event, duration, **kwargs):
        if self.active and any(w in event for w in ("compile", "trace", "lower", "mlir")):
            self.events[event] = self.events.get(event, 0.0) + float(duration)

    def total(self) -> float:
        # backend compile + jaxpr tracing + lowering to MLIR (the cache-miss costs)
        return float(sum(v for k, v in self.events.items() if "cache" not in k))


def sample_gains(base: dict, names: list[str], n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {k: float(base[k]) * rng.uniform(0.8, 1.2, size=n) for k in names}


def intervals(mask: np.ndarray, t: np.ndarray, merge_gap: float = 0.01) -> list[list[float]]:
    """`[start, end]` of the runs of True in `mask`, merged across gaps < merge_gap."""
    out: list[list[float]] = []
    idx = np.flatnonzero(mask)
    for i in idx:
        if out and t[i] - out[-1][1] <= merge_gap:
            out[-1][1] = float(t[i])
        else:
            out.append([float(t[i]), float(t[i])])
    return out


def oscillation_signature(t, u, a, b) -> dict:
    """Dominant frequency and amplitude of `u` on `[a, b]` after removing a cubic trend."""
    m = (t >= a) & (t <= b)
    if m.sum() < 32:
        return {}
    tt, uu = t[m], u[m]
    r = uu - np.polyval(np.polyfit(tt - tt[0], uu, 3), tt - tt[0])
    spec = np.abs(np.fft.rfft(r * np.hanning(r.size)))
    f = np.fft.rfftfreq(r.size, tt[1] - tt[0])
    k = int(np.argmax(spec[1:]) + 1)
    return {"u_dominant_hz": float(f[k]), "u_detrended_std_V": float(r.std())}


def hf_windows(t, u, block: float = 0.01, threshold: float = 1e-2, merge_gap: float = 0.03) -> list[list[float]]:
    """Windows of high-frequency activity in `u`: 10 ms blocks whose residual after a
    quadratic fit has a std above `threshold` [V], merged across gaps < merge_gap."""
    dt = t[1] - t[0]
    nb = max(int(round(block / dt)), 8)
    active = np.zeros(t.shape, dtype=bool)
    for j in range(0, t.size - nb + 1, nb):
        tt, uu = t[j:j + nb] - t[j], u[j:j + nb]
        r = uu - np.polyval(np.polyfit(tt, uu, 2), tt)
        if r.std() > threshold:
            active[j:j + nb] = True
    return intervals(active, t, merge_gap)


def _inside(t, wins):
    m = np.zeros(t.shape, dtype=bool)
    for a, b in wins:
        m |= (t >= a) & (t <= b)
    return m


def compare(t, e_ref, e_other, u_ref) -> dict:
    """Where and how two error signals on the same grid differ (`u_ref` locates the
    windows of high-frequency oscillation of the control)."""
    d = np.abs(e_other - e_ref)
    i = int(np.argmax(d))
    wins = intervals(d > DIFF_THRESHOLD, t)
    hf = hf_windows(t, u_ref)
    # away from the windows: up to 10 ms before the first, from 10 ms after the last
    before = t < wins[0][0] - 0.01 if wins else np.ones(t.shape, dtype=bool)
    after = t > wins[-1][1] + 0.01 if wins else np.zeros(t.shape, dtype=bool)
    out_hf = ~_inside(t, hf)
    return {
        "max_abs_diff_m": float(d.max()),
        "t_at_max_s": float(t[i]),
        "windows_diff_above_1e-7_s": wins,
        "max_abs_diff_until_10ms_before_first_window_m": float(d[before].max()) if before.any() else None,
        "max_abs_diff_from_10ms_after_last_window_m": float(d[after].max()) if after.any() else None,
        "window_signatures": [dict(window=w, **oscillation_signature(t, u_ref, *w)) for w in wins],
        "u_hf_windows_s": [dict(window=w, max_abs_diff_m=float(d[(t >= w[0]) & (t <= w[1])].max())) for w in hf],
        "max_abs_diff_outside_u_hf_windows_m": float(d[out_hf].max()) if out_hf.any() else None,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=256)
    ap.add_argument("--t1", type=float, default=2.0)
    ap.add_argument("--controller", default="proposed-revised", choices=sorted(SWEPT))
    ap.add_argument("--chunk-size", type=int, default=64)
    ap.add_argument("--scipy-subset", type=int, default=4)
    ap.add_argument("--unbatched-subset", type=int, default=8)
    ap.add_argument("--solver", choices=("adaptive", "fixed"), default="adaptive")
    ap.add_argument("--dt", type=float, default=1e-5, help="fixed step of --solver fixed [s]")
    ap.add_argument("--scipy-method", default="DOP853")
    ap.add_argument("--scipy-rtol", type=float, default=1e-9)
    ap.add_argument("--scipy-atol", type=float, default=1e-11)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-self-check", action="store_true",
                    help="skip re-running config 0 with a tighter ehsjax solver")
    ap.add_argument("--json", required=True)
    args = ap.parse_args(argv)
    if args.n <= 0 or args.t1 <= 0 or args.chunk_size <= 0:
        ap.error("--n, --t1 and --chunk-size must be positive")

    import jax
    import jax.monitoring

    import ehsjax as ej
    
    timer = CompileTimer()
    jax.monitoring.register_event_duration_secs_listener(timer)

    plant = ej.ehs_preset("paper")
    reference = ej.paper_reference()
    base = ej.make_controller(args.controller, plant)
    names = SWEPT[args.controller]
    params = sample_gains(base.gains(), names, args.n, args.seed)
    if args.solver == "adaptive":
        solver = ej.DEFAULT_SOLVER
    else:
        solver = ej.Solver("tsit5", dt=args.dt)
    chunk = min(args.chunk_size, args.n)
    kw = dict(t1=args.t1, options=ej.Options(solver=solver), chunk_size=args.chunk_size, progress=False, with_margins=False)

    def config(i):
        return {k: float(v[i]) for k, v in params.items()}

    # ---- 1. batched sweep: cold first chunk, then warm full run ----------------------------
    print(f"[sweep] cold chunk of {chunk} ({args.controller}, {solver.text()}, t1={args.t1})", file=sys.stderr)
    timer.active = True
    t0 = time.perf_counter()
    ej.sweep(plant, base, {k: v[:chunk] for k, v in params.items()}, **kw)
    cold_chunk_s = time.perf_counter() - t0
    compile_events = dict(timer.events)
    compile_s_jax = timer.total()
    timer.events = {}
    print(f"[sweep] warm run of {args.n}", file=sys.stderr)
    res = ej.sweep(plant, base, params, **kw)
    timer.active = False
    recompiled = timer.total() > 0.0
    run_s = float(res.meta["wall_time_s"])
    warm_first_chunk_s = float(res.meta["first_chunk_s_including_compile"])
    compile_s_cold_minus_warm = cold_chunk_s - warm_first_chunk_s
    compile_s = compile_s_jax
    n_success = int(np.sum(res.result == 0))

    # ---- 2. unbatched ehsjax ---------------------------------------------------------------
    k_unb = min(args.unbatched_subset, args.n)
    k_sci = min(args.scipy_subset, args.n)
    sims = {}
    unbatched_times = []
    if k_unb > 0 or k_sci > 0:
        print("[unbatched] warm-up compile", file=sys.stderr)
        t0 = time.perf_counter()
        sims[0] = ej.simulate(plant, base.with_gains(config(0)), reference, t1=args.t1, options=ej.Options(solver=solver))
        unbatched_warmup_s = time.perf_counter() - t0
        for i in range(k_unb):
            t0 = time.perf_counter()
            sims[i] = ej.simulate(plant, base.with_gains(config(i)), reference, t1=args.t1, options=ej.Options(solver=solver))
            unbatched_times.append(time.perf_counter() - t0)
        print(f"[unbatched] {k_unb} configs: {np.round(unbatched_times, 3).tolist()} s", file=sys.stderr)
    else:
        unbatched_warmup_s = None
    unbatched_per = float(np.mean(unbatched_times)) if unbatched_times else None
    sweep_vs_unbatched = None
    if unbatched_times:
        diffs = [abs(float(res.metrics["rms_error_steady"][i]) - sims[i].metrics["rms_error_steady"])
                 for i in range(k_unb) if sims[i].result == 0 and res.result[i] == 0]
        sweep_vs_unbatched = float(max(diffs)) if diffs else None

    # ---- 3. numpy + scipy peer ---------------------------------------------------------------
    scipy_times, per_config = [], []
    for i in range(k_sci):
        if i not in sims:  # trajectories for the comparison only (not timed)
            sims[i] = ej.simulate(plant, base.with_gains(config(i)), reference, t1=args.t1, options=ej.Options(solver=solver))
        c = base.with_gains(config(i))
        pp, gains = peer.peer_parameters(plant, c, reference)
        s = sims[i]
        print(f"[scipy] config {i} ...", file=sys.stderr, flush=True)
        out = peer.simulate_numpy(args.controller, pp, gains, args.t1, rtol=args.scipy_rtol,
                                  atol=args.scipy_atol, method=args.scipy_method, t_eval=s.t_metric)
        scipy_times.append(out["wall_s"])
        rec = {"config": i, "gains": config(i), "scipy_wall_s": out["wall_s"], "scipy_nfev": out["nfev"],
               "scipy_success": out["success"], "ehsjax_result": s.result, "ehsjax_num_steps": s.stats["num_steps"]}
        if s.result == 0 and out["success"]:
            rec.update(compare(s.t_metric, s.error_metric, out["error"], s.u_metric))
        per_config.append(rec)
        print(f"[scipy] config {i}: {out['wall_s']:.2f} s, max diff {rec.get('max_abs_diff_m')}", file=sys.stderr)
    scipy_per = float(np.mean(scipy_times)) if scipy_times else None
    compared = [r for r in per_config if "max_abs_diff_m" in r]
    max_diff = max((r["max_abs_diff_m"] for r in compared), default=None)
    def _max_of(key):
        vals = [r[key] for r in compared if r.get(key) is not None]
        return max(vals, default=None)

    max_diff_before = _max_of("max_abs_diff_until_10ms_before_first_window_m")
    max_diff_after = _max_of("max_abs_diff_from_10ms_after_last_window_m")
    max_diff_outside_hf = _max_of("max_abs_diff_outside_u_hf_windows_m")

    # ---- 4. self-consistency of ehsjax: config 0 with a much tighter solver -------------------
    self_check = None
    if not args.no_self_check and 0 in sims and sims[0].result == 0:
        tight = ej.Solver("tsit5", dt=1e-7, rtol=1e-11, atol=1e-13)
        print("[self-check] config 0 with", tight.text(), file=sys.stderr)
        st = ej.simulate(plant, base.with_gains(config(0)), reference, t1=args.t1, options=ej.Options(solver=tight))
        if st.result == 0:
            self_check = {"tight_solver": tight.describe(), **compare(st.t_metric, sims[0].error_metric,
                                                                      st.error_metric, st.u_metric)}
            self_check = {k: v for k, v in self_check.items() if k != "window_signatures"}
        else:
            self_check = {"tight_solver": tight.describe(), "result": st.result}

    # ---- notes ------------------------------------------------------------------------------
    notes = [
        f"Everything measured in one process on {platform.node() or 'this machine'} "
        f"({os.cpu_count()} logical CPUs, possibly shared; jax on {jax.devices()[0].platform}).",
        f"compile_s = {compile_s_jax:.2f} s of tracing/lowering/XLA compiling reported by jax.monitoring in a "
        f"cold sweep of the first chunk; that cold call took {cold_chunk_s:.2f} s and the same chunk inside "
        f"the warm sweep {warm_first_chunk_s:.2f} s (difference {compile_s_cold_minus_warm:.2f} s, "
        "subject to run-time noise on a shared machine).",
        f"run_s = warm sweep of all {args.n} configurations (chunks of {chunk}); "
        + ("a recompile was detected during it." if recompiled else "no compilation happened during it."),
    ]
    if args.solver == "adaptive":
        notes.append("Adaptive steps under vmap run in lock step: each chunk takes as many steps as its slowest "
                     f"member (steps per config in the sweep: {res.meta['num_steps_per_config']}).")
    else:
        notes.append(f"Fixed-step Tsit5 dt={args.dt:g} s: no lock-step cost; its accuracy is what the "
                     "self-check and the scipy comparison show.")
    notes.append("The unbatched loop is ehsjax.simulate per configuration (it also saves a 1 ms trajectory and "
                 "diagnostics); the scipy peer runs single-threaded Python/numpy right-hand sides.")
    if compared:
        notes.append(f"scipy {args.scipy_method} rtol={args.scipy_rtol:g} atol={args.scipy_atol:g}: max |diff| of "
                     f"x1 - x1d over the 1e-4 s grid {max_diff:.3g} m over {len(compared)} configs; up to 10 ms "
                     f"before the first window where it exceeds 1e-7 m: {max_diff_before:.3g} m; from 10 ms after "
                     f"the last such window: {max_diff_after}; outside the windows of "
                     f"high-frequency activity of u (10 ms blocks with detrended std > 1e-2 V): "
                     f"{max_diff_outside_hf:.3g} m.")
        for r in compared:
            for w in r["window_signatures"]:
                notes.append(
                    f"config {r['config']}: differs by > 1e-7 m in [{w['window'][0]:.4f}, {w['window'][1]:.4f}] s, "
                    f"where u (cubic trend removed) has its dominant frequency at "
                    f"{w.get('u_dominant_hz', float('nan')):.0f} Hz and a std of "
                    f"{w.get('u_detrended_std_V', float('nan')):.3g} V; u's high-frequency windows: "
                    f"{[[round(a, 3), round(b, 3)] for a, b in (h['window'] for h in r['u_hf_windows_s'])]} s.")
    if self_check and "max_abs_diff_m" in self_check:
        notes.append(f"Self-check: ehsjax config 0 with its own solver vs tight Tsit5 rtol 1e-11 differ by up to "
                     f"{self_check['max_abs_diff_m']:.3g} m (windows > 1e-7 m: "
                     f"{[[round(a, 3), round(b, 3)] for a, b in self_check['windows_diff_above_1e-7_s']]} s; up to "
                     f"10 ms before them: {self_check['max_abs_diff_until_10ms_before_first_window_m']:.3g} m); "
                     "a difference of the size of "
                     "the scipy one in the same window means it is the loop's sensitivity there (the high-frequency "
                     "oscillation), not either integrator's error.")
    if sweep_vs_unbatched is not None:
        notes.append(f"Batched vs unbatched ehsjax: rms_error_steady agrees within {sweep_vs_unbatched:.3g} m "
                     "(vmapped arithmetic rounds differently"
                     + (", and the adaptive step sequences then differ)." if args.solver == "adaptive" else ").")
                     + " The rms is taken over [t1/2, t1] for t1 <= 2 s.")

    dev = jax.devices()[0]
    report = {
        "n_configs": args.n,
        "t1": args.t1,
        "controller": args.controller,
        "swept_gains": names,
        "gain_spread": "uniform +-20% around the paper's values",
        "seed": args.seed,
        "compile_s": compile_s,
        "compile_s_cold_minus_warm": compile_s_cold_minus_warm,
        "compile_events_s": compile_events,
        "cold_first_chunk_s": cold_chunk_s,
        "warm_first_chunk_s": warm_first_chunk_s,
        "run_s": run_s,
        "configs_per_s": args.n / run_s,
        "recompiled_during_warm_run": recompiled,
        "n_success": n_success,
        "chunk_size": chunk,
        "ehsjax_solver": {**solver.describe(), "text": solver.text()},
        "ehsjax_steps_per_config": res.meta["num_steps_per_config"],
        "unbatched_subset": k_unb,
        "unbatched_warmup_s_including_compile": unbatched_warmup_s,
        "unbatched_per_config_s": unbatched_per,
        "unbatched_times_s": unbatched_times,
        "speedup_vs_unbatched": (unbatched_per * args.n / run_s) if unbatched_per else None,
        "sweep_vs_unbatched_max_abs_diff_rms_error_steady_m": sweep_vs_unbatched,
        "scipy_subset": k_sci,
        "scipy_solver": {"library": "scipy.integrate.solve_ivp", "method": args.scipy_method,
                         "rtol": args.scipy_rtol, "atol": args.scipy_atol, "rhs": "numpy_peer.py (Python floats)"},
        "scipy_per_config_s": scipy_per,
        "scipy_times_s": scipy_times,
        "speedup_vs_scipy": (scipy_per * args.n / run_s) if scipy_per else None,
        "max_abs_diff_vs_scipy_m": max_diff,
        "max_abs_diff_vs_scipy_until_10ms_before_first_window_m": max_diff_before,
        "max_abs_diff_vs_scipy_from_10ms_after_last_window_m": max_diff_after,
        "max_abs_diff_vs_scipy_outside_u_hf_windows_m": max_diff_outside_hf,
        "scipy_comparison": per_config,
        "ehsjax_self_check": self_check,
        "device": f"{dev.platform}: {getattr(dev, 'device_kind', str(dev))}; host "
                  f"{platform.processor() or platform.machine()}, {os.cpu_count()} logical CPUs",
        "versions": {"python": platform.python_version(), "jax": jax.__version__, "numpy": np.__version__,
                     "scipy": __import__("scipy").__version__},
        "notes": " ".join(notes),
    }
    text = json.dumps(report, indent=2, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(text + "\n")
    print(text)
    return report


if __name__ == "__main__":
    main()
