"""Sampled-data control: tracking error vs sampling period Ts and vs measurement noise;
and (`tune-at-ts`) the proposed controller's filter constant and observer bandwidth
retuned for a sample rate through the digital loop.

    python benchmarks/sampling.py tune-at-ts [--rates 1000,2000] [--t1 1] [--delay 1] [--bits 16|none] [--y-range LO,HI]
        [--tau-over-ts 0.1,1,3] [--delta 500,1000,2000] [--kappa-scale 1] --json OUT
    python benchmarks/sampling.py euler-margin [--delta 300,...] [--rates 10000,...] --json OUT
    python benchmarks/sampling.py export-check [--controller proposed-revised] [--ts 1e-3] --out DIR --json OUT

    python benchmarks/sampling.py [--t1 3] [--controllers pid,bsc,proposed-revised]
        [--ts 1e-5,1e-4,1e-3] [--noise 0,1e-6,1e-5] [--noise-ts 1e-4] [--updates continuous,euler]
        [--no-continuous] --json OUT

For each controller on preset `paper` (reference 0.25 + 0.2 sin(pi t)):

- the continuous-time loop (`ehsjax.simulate`) as the Ts -> 0 baseline;
- `ehsjax.simulate_sampled` with a zero-order hold at each `Ts` (no noise),
  for each way of updating the controller's internal states (`continuous`:
  integrated between samples on the held sample and held u; `euler`: once per sample);
- at `--noise-ts`, the noise bounds (uniform on [-noise, noise] m added to the
  sampled y, seed 0) in one vmapped call (`sampled_batch`).

A run that leaves the model's valid region, becomes non-finite or exceeds the
error bound (1 m) is reported as diverged (result code 1) with its time of
failure unknown to the metrics (they are inf); code 2 is a solver step budget.
Metrics: steady window [2, t1] (t1 > 2) or [t1/2, t1], transient [0, 1].
"""

import argparse
import json
import platform
import time

import jax
import numpy as np
from _common import emit

import ehsjax as ej


def _row(controller, kind, Ts, noise, metrics, code, steps, wall, update=None):
    ok = code == 0
    return {
        "controller": controller, "kind": kind, "update": update, "Ts": Ts, "noise": noise, "result": int(code),
        "status": "ok" if ok else ("diverged" if code == 1 else ej.RESULT_CODES[int(code)]),
        "max_abs_error_steady": float(metrics["max_abs_error_steady"]) if ok else None,
        "rms_error_steady": float(metrics["rms_error_steady"]) if ok else None,
        "peak_abs_error_transient": float(metrics["peak_abs_error_transient"]) if ok else None,
        "max_abs_u": float(metrics["max_abs_u"]) if ok else None,
        "num_steps": int(steps), "wall_s_including_compile": wall,
    }


def _probe(s):
    """What a failed or degraded run did: u at the first samples, velocity at 10 ms
    and 0.3 s (the continuous loops are at the 1 m/s limit then), and for a failed
    run the end of the interval it failed in (after a failure the state is frozen
    and the applied u on the metric grid is NaN)."""
    t, x, u = s.samples["t"], s.samples["x"], s.samples["u"]
    alive_until = np.inf
    bad = ~np.isfinite(s.u_metric)
    if bad.any():
        alive_until = float(s.t_metric[np.argmax(bad)])
    out = {"u_first_samples": [float(v) for v in u[:3]]}
    for tq in (0.01, 0.3):
        k = int(np.searchsorted(t, tq - 1e-12))
        out[f"v_at_{tq:g}s"] = float(x[k, 1]) if k < len(t) and t[k] < alive_until else None
    if s.result != 0:
        out["failed_in_interval_ending_t"] = alive_until if np.isfinite(alive_until) else None
    return out


def _fmt(v):
    return f"{v:10.3e}" if isinstance(v, float) else f"{str(v):>10s}"


def _cell(rows, **match):
    r = [x for x in rows if all(x.get(k) == v for k, v in match.items())]
    if not r:
        return "-"
    r = r[0]
    return r["max_abs_error_steady"] if r["result"] == 0 else ("div" if r["result"] == 1 else f"code{r['result']}")


def tune_at_ts(argv):
    """Gains for a chosen Ts through the sampled loop: a batched grid over the command-filter
    constant tau (both filters) and the observer bandwidth delta, every lane the digital
    controller's step in one vmapped sampled-loop call per rate (see --help)."""
    import dataclasses
    import itertools


    ap = argparse.ArgumentParser(prog="sampling.py tune-at-ts")
    ap.add_argument("--rates", default="1000,2000")
    ap.add_argument("--t1", type=float, default=1.0)
    ap.add_argument("--delay", type=int, default=1)
    ap.add_argument("--bits", default="16", help="position-sensor bits, or none (exact y)")
    ap.add_argument("--y-range", default=None, help="LO,HI of the quantiser [m] (default the stroke 0,L)")
    ap.add_argument("--tau-over-ts", default="0.1,1,3")
    ap.add_argument("--delta", default="500,1000,2000")
    ap.add_argument("--methods", default="zoh,zoh[chi+zeta+theta]", help="euler, zoh or zoh[block+block]")
    ap.add_argument("--kappa-scale", default="1", help="factors on (kappa1, kappa2, kappa3)")
    ap.add_argument("--interval-steps", type=int, default=2000)
    ap.add_argument("--json", required=True)
    a = ap.parse_args(argv)
    a.bits = None if a.bits.strip().lower() == "none" else int(a.bits)
    plant = ej.ehs_preset("paper")
    ref = ej.paper_reference()
    y_range = None
    if a.bits is not None:
        y_range = (0.0, float(plant.L)) if a.y_range is None else tuple(float(v) for v in a.y_range.split(","))
    base = ej.make_controller("proposed-revised", plant)
    solver = dataclasses.replace(ej.DEFAULT_OPTIONS.solver, max_steps=a.interval_steps)
    opt = dataclasses.replace(ej.DEFAULT_OPTIONS, solver=solver, bounds=ej.Bounds(u_bound=1e4))
    cont = ej.simulate(plant, base, ref, a.t1)
    rows = []
    t_all = time.perf_counter()
    for rate in [float(v) for v in a.rates.split(",")]:
        Ts = 1.0 / rate
        lanes, meta = [], []
        for m, r, dl, ks in itertools.product(a.methods.split(","), [float(v) for v in a.tau_over_ts.split(",")],
                                              [float(v) for v in a.delta.split(",")],
                                              [float(v) for v in a.kappa_scale.split(",")]):
            g = {"tau2": r * Ts if r * Ts >= 1e-4 else 1e-4, "tau3": r * Ts if r * Ts >= 1e-4 else 1e-4, "delta": dl}
            g.update({f"kappa{i + 1}": float(base.kappa[i]) * ks for i in range(3)})
            c = base.with_gains(g)
            if m == "euler":
                lanes.append(ej.discretize(c, plant, ref, Ts, method="euler", delay=a.delay))
            else:
                exact = None if m == "zoh" else tuple(m[4:-1].split("+"))
                lanes.append(ej.discretize(c, plant, ref, Ts, method="zoh", delay=a.delay, exact=exact))
            meta.append({"method": m, "tau2": g["tau2"], "tau3": g["tau3"], "delta": dl,
                         "kappa": [g["kappa1"], g["kappa2"], g["kappa3"]]})
        t0 = time.perf_counter()
        b = ej.digital_batch(plant, lanes, ref, a.t1, bits=a.bits,
                             y_range=y_range, options=opt)
        mm, code = b["metrics"], b["result"]
        wall = time.perf_counter() - t0
        for i, md in enumerate(meta):
            ok = int(code[i]) == 0
            rows.append({"rate_hz": rate, "Ts": Ts, **md, "result": int(code[i]),
                         "max_abs_error_steady": float(mm["max_abs_error_steady"][i]) if ok else None,
                         "max_abs_u": float(mm["max_abs_u"][i]) if ok else None})
            print(json.dumps(rows[-1]), flush=True)
        print(f"rate {rate:g} Hz: {len(lanes)} lanes in one vmapped call, {wall:.0f} s wall", flush=True)
    best = {}
    for r in rows:
        if r["max_abs_error_steady"] is not None:
            k = r["rate_hz"]
            if k not in best or r["max_abs_error_steady"] < best[k]["max_abs_error_steady"]:
                best[k] = r
    out = {"what": "proposed-revised retuned for a sample rate: batched grid over tau2 = tau3, delta and a common "
                   "factor on kappa through the sampled loop (digital step, ZOH on u), other gains as designed",
           "command": "python benchmarks/sampling.py tune-at-ts " + " ".join(argv),
           "preset": "paper", "t1": a.t1, "steady_window": list(ej.DEFAULT_OPTIONS.windows(a.t1)[0]),
           "delay_samples": a.delay, "sensor_bits": a.bits,
           "sensor_range_m": None if a.bits is None else list(y_range),
           "sensor_lsb_m": None if a.bits is None else (y_range[1] - y_range[0]) / (2**a.bits - 1),
           "continuous_designed": float(cont.metrics["max_abs_error_steady"]),
           "interval_step_budget": a.interval_steps, "u_bound": 1e4, "solver": opt.describe(a.t1)["solver"],
           "rows": rows, "best_per_rate": best, "total_wall_s": time.perf_counter() - t_all,
           "machine": {"platform": platform.platform(), "note": "2 CPU cores shared with other work"}}
    emit(out, a.json, show=False)
    print(f"wrote {a.json}")


def export_check(argv):
    """Export a digital controller, compile the generated C with the system compiler, feed
    it the measurements recorded from a sampled-loop run and compare u_k with the JAX step
    and with the deserialized StableHLO."""
    import os
    import shutil
    import subprocess
    import tempfile

    import equinox as eqx
    import jax.numpy as jnp

    ap = argparse.ArgumentParser(prog="sampling.py export-check")
    ap.add_argument("--controller", default="proposed-revised")
    ap.add_argument("--ts", type=float, default=1e-3)
    ap.add_argument("--t1", type=float, default=0.2)
    ap.add_argument("--delay", type=int, default=1)
    ap.add_argument("--bits", type=int, default=16)
    ap.add_argument("--u-limit", type=float, default=150.0)
    ap.add_argument("--out", required=True, help="export folder")
    ap.add_argument("--json", required=True)
    a = ap.parse_args(argv)
    plant = ej.ehs_preset("paper")
    c = ej.make_controller(a.controller, plant)
    s = ej.simulate_sampled(plant, c, None, a.t1, a.ts, controller_update="zoh", delay=a.delay, bits=a.bits,
                            u_limit=a.u_limit)
    ys = np.asarray(s.samples["y_meas"])
    d = ej.discretize(c, plant, None, a.ts, method="zoh", delay=a.delay, u_limit=a.u_limit)
    t0 = time.perf_counter()
    man = ej.export_controller(d, a.out)
    t_export = time.perf_counter() - t0
    step = eqx.filter_jit(lambda d_, c_, y_, k_: d_.step(c_, y_, k_))
    cs, u_jax = d.init(), []
    for k, y in enumerate(ys):
        u, cs = step(d, cs, jnp.asarray(y), k)
        u_jax.append(float(u))
    u_jax = np.asarray(u_jax)
    art = ej.load_controller(a.out)
    cf, u_hlo = art.init(), []
    for k, y in enumerate(ys):
        u, cf = art.step(cf, y, k)
        u_hlo.append(float(u))
    main_c = (
        '#include <stdio.h>\n#include "ehsjax_ctrl.h"\n'
        "int main(void) {\n    double c[EHSJAX_CTRL_NX], y[EHSJAX_CTRL_NY];\n    ehsjax_ctrl_init(c);\n"
        "    for (int64_t k = 0;; k++) {\n        if (scanf(\"%lf\", &y[0]) != 1) return 0;\n"
        '        printf("%.17g\\n", ehsjax_ctrl_step(c, y, k));\n    }\n}\n')
    cc = shutil.which("cc") or shutil.which("gcc")
    work = tempfile.mkdtemp()
    with open(os.path.join(work, "main.c"), "w") as f:
        f.write(main_c)
    cmd = [cc, "-std=c99", "-O2", "-Wall", "-Werror", "-o", os.path.join(work, "prog"), os.path.join(work, "main.c"),
           os.path.join(a.out, "ehsjax_ctrl.c"), f"-I{a.out}", "-lm"]
    subprocess.run(cmd, check=True)
    run = subprocess.run([os.path.join(work, "prog")], input="\n".join(f"{v:.17g}" for v in ys), text=True,
                         capture_output=True, check=True)
    u_c = np.asarray([float(v) for v in run.stdout.split()])
    cc_version = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    shutil.rmtree(work)

    def rel(a_, b_):
        return float(np.max(np.abs(a_ - b_) / np.maximum(np.abs(b_), 1e-300)))

    src_lines = sum(1 for _ in open(os.path.join(a.out, "ehsjax_ctrl.c")))
    out = {"command": "python benchmarks/sampling.py export-check " + " ".join(argv),
           "controller": a.controller, "Ts": a.ts, "delay": a.delay, "bits": a.bits, "u_limit": a.u_limit,
           "recorded_from": f"simulate_sampled(paper preset, t1={a.t1}, zoh, delay {a.delay}, {a.bits}-bit y over "
                            f"[0, L]); the loop result code {s.result}",
           "n_samples": int(len(ys)), "u_saturated_samples": int(np.sum(np.abs(u_jax) >= a.u_limit)),
           "max_rel_diff_c_vs_jax": rel(u_c, u_jax), "max_rel_diff_stablehlo_vs_jax": rel(np.asarray(u_hlo), u_jax),
           "c_source_lines": src_lines, "state_size": man["design"]["state_size"], "export_wall_s": t_export,
           "compile_command": " ".join(cmd[:1] + ["-std=c99", "-O2", "-Wall", "-Werror", "main.c", "ehsjax_ctrl.c",
                                                   "-lm"]),
           "compiler": cc_version, "manifest_files": sorted(man["sha256"])}
    emit(out, a.json)


def euler_margin(argv):
    """Forward Euler's amplification of each linear block of proposed-revised: the largest
    `|1 + Ts lambda|` over the eigenvalues `lambda` of the block's matrix (`linear_parts`),
    per observer bandwidth `delta` and sample period (above 1: the block's Euler update is
    unstable on its own)."""

    ap = argparse.ArgumentParser(prog="sampling.py euler-margin")
    ap.add_argument("--delta", default="300,500,700,1000,1400,2000")
    ap.add_argument("--rates", default="10000,5000,2000,1000")
    ap.add_argument("--json", required=True)
    a = ap.parse_args(argv)
    plant = ej.ehs_preset("paper")
    base = ej.make_controller("proposed-revised", plant)
    rows = []
    for dl in [float(v) for v in a.delta.split(",")]:
        c = base.with_gains({"delta": dl})
        lam = {k: np.linalg.eigvals(np.asarray(A)) for k, A in c.linear_parts(plant, None).items()}
        row = {"delta": dl, "eigenvalue_magnitudes": {k: sorted(float(x) for x in np.abs(v)) for k, v in lam.items()},
               # the continuous block's stability: the largest real part among its nonzero eigenvalues
               "max_real_part_nonzero": {k: max((float(x.real) for x in v if abs(x) > 1e-9), default=None)
                                         for k, v in lam.items()},
               "euler_amplification": {}}
        for rate in [float(v) for v in a.rates.split(",")]:
            row["euler_amplification"][f"{rate:g}"] = {k: float(np.max(np.abs(1 + v / rate))) for k, v in lam.items()}
        rows.append(row)
        print(json.dumps(row), flush=True)
    out = {"what": "forward Euler's amplification max |1 + Ts lambda| of each linear block of proposed-revised "
                   "(eigenvalues of linear_parts), designed gains except delta; above 1: unstable on its own",
           "command": "python benchmarks/sampling.py euler-margin " + " ".join(argv),
           "note": "chi uses the designed tau = 1e-4 s (the grids set tau2 = tau3 >= Ts, which keeps chi stable)",
           "rows": rows}
    emit(out, a.json, show=False)
    print(f"wrote {a.json}")


def main():
    import sys

    if len(sys.argv) > 1 and sys.argv[1] == "euler-margin":
        return euler_margin(sys.argv[2:])
    if len(sys.argv) > 1 and sys.argv[1] == "tune-at-ts":
        return tune_at_ts(sys.argv[2:])
    if len(sys.argv) > 1 and sys.argv[1] == "export-check":
        return export_check(sys.argv[2:])
    ap = argparse.ArgumentParser()
    ap.add_argument("--t1", type=float, default=3.0)
    ap.add_argument("--controllers", default="pid,bsc,proposed-revised")
    ap.add_argument("--ts", default="1e-5,1e-4,1e-3")
    ap.add_argument("--noise", default="0,1e-6,1e-5")
    ap.add_argument("--noise-ts", type=float, default=1e-4)
    ap.add_argument("--updates", default="continuous,euler",
                    help="controller-state updates (see ehsjax.simulate_sampled)")
    ap.add_argument("--no-continuous", action="store_true")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    plant = ej.ehs_preset("paper")
    ts_list = [float(v) for v in a.ts.split(",") if v.strip()]
    noise_list = [float(v) for v in a.noise.split(",") if v.strip()]
    updates = [v for v in a.updates.split(",") if v.strip()]
    names = a.controllers.split(",")
    rows = []
    t_all = time.perf_counter()
    for name in names:
        c = ej.make_controller(name, plant)
        if not a.no_continuous:
            t0 = time.perf_counter()
            s = ej.simulate(plant, c, t1=a.t1)
            rows.append(_row(name, "continuous", 0.0, 0.0, s.metrics, s.result, s.stats["num_steps"],
                             time.perf_counter() - t0))
            print(json.dumps(rows[-1]), flush=True)
        for upd in updates:
            for Ts in ts_list:
                t0 = time.perf_counter()
                s = ej.simulate_sampled(plant, c, t1=a.t1, Ts=Ts, controller_update=upd)
                rows.append(_row(name, "sampled", Ts, 0.0, s.metrics, s.result, s.stats["num_steps"],
                                 time.perf_counter() - t0, upd))
                rows[-1].update(_probe(s))
                print(json.dumps(rows[-1]), flush=True)
            noisy = [v for v in noise_list if v > 0]
            if noisy:
                t0 = time.perf_counter()
                b = ej.sampled_batch(plant, c, t1=a.t1, Ts=a.noise_ts, noises=noisy, controller_update=upd)
                wall = time.perf_counter() - t0
                for i, nz in enumerate(noisy):
                    m = {k: v[i] for k, v in b["metrics"].items()}
                    rows.append(_row(name, "sampled", a.noise_ts, nz, m, b["result"][i], b["num_steps"][i], wall, upd))
                    print(json.dumps(rows[-1]), flush=True)
    total = time.perf_counter() - t_all

    for upd in updates:
        print(f"\nsteady max |e| [m] over [2, {a.t1:g}] s vs Ts (preset paper, ZOH, controller states: {upd}; "
              "div = diverged, code2 = step budget)")
        print(f"{'controller':18s} {'continuous':>10s}" + "".join(f" {'Ts=' + format(t, 'g'):>10s}" for t in ts_list))
        for name in names:
            cells = [_cell(rows, controller=name, kind="continuous")]
            cells += [_cell(rows, controller=name, kind="sampled", update=upd, Ts=t, noise=0.0) for t in ts_list]
            print(f"{name:18s}" + "".join(f" {_fmt(v)}" for v in cells))
        print(f"steady max |e| [m] vs noise bound at Ts = {a.noise_ts:g} s (controller states: {upd})")
        print(f"{'controller':18s}" + "".join(f" {'noise=' + format(v, 'g'):>10s}" for v in noise_list))
        for name in names:
            cells = [_cell(rows, controller=name, kind="sampled", update=upd, Ts=a.noise_ts, noise=nz)
                     for nz in noise_list]
            print(f"{name:18s}" + "".join(f" {_fmt(v)}" for v in cells))
    print(f"\ntotal wall {total:.0f} s")
    if a.json:
        out = {"t1": a.t1, "preset": "paper", "solver": ej.DEFAULT_SOLVER.describe(), "rows": rows,
               "total_wall_s": total,
               "machine": {"platform": platform.platform(), "jax_devices": [str(d) for d in jax.devices()]},
               "notes": "ZOH on u; noise uniform on [-noise, noise] m on the sampled y, seed 0; controller states "
                        "'continuous' (integrated on the held sample and held u) or 'euler' (updated once per "
                        "sample); see ehsjax.simulate_sampled (ehsjax/_loop/_sampled.py)"}
        emit(out, a.json, show=False)
        print(f"wrote {a.json}")


if __name__ == "__main__":
    main()
