"""ADRC against the paper's controller (proposed-revised) on the same bench.

Usage:

    python benchmarks/adrc_comparison.py [--quick] [--json OUT] [--no-pid]

Both controllers get the same information (the measured output, the reference and
its derivatives, the known `g_k` of the nominal `paper` preset) and are compared

- at their documented gains (`ej.make_controller(name, plant)`), and
- at gradient-tuned gains: `ej.tune` from the documented gains, the same cost
  (`ej.CostWeights()`: steady mean e^2 + 0.01 x total variation of u over the steady
  window, both normalised at the start, + the observer-margin hinge, which is zero
  for ADRC), the same steps, learning rate and horizon; ADRC tunes
  `omega_o, omega_c`, proposed-revised `ej.DEFAULT_TUNE_PARAMS`;

on: steady max / RMS error, transient errors, peak |u|, total variation of u over the
steady window, estimation errors, a +-20 % Monte Carlo box (`ej.montecarlo`), the
held-out references (`ej.HELD_OUT_REFERENCES`) and the cost per simulated second
(solver steps and warm wall time of one `ej.simulate`, measured in this run). The
PID of Section 5 is shown beside them at its documented gains (`--no-pid` drops it).

Estimation. `ej.estimation_errors` for the controllers with state estimates. The
ESO estimates output derivatives instead (`z = (y, y', y'', total disturbance)`);
their true values are the Lie derivatives of `y = x` along the simulated plant's own
vector field `plant.dynamics` with the applied `u` held (`y, y', y''` do not depend
on `u`, relative degree 3), `F = y''' - b0 u`. `F` is split into the plant's terms
(the hydraulic stiffness `f3/m`, friction, leakage `d3/m`, the `g3` mismatch
`(g3 - g3_nominal) u/m`) and the split is checked to add up. The steady error of
ADRC is then compared with the linear prediction: the true `F` of the run filtered
through the ideal linear ADRC loop (`b = b0`, gains of the controller), which is what
pure ESO lag gives; and the same with the stiffness term removed (what an ESO that
knew `f3` would be left with; a linear prediction, not a simulation).

`--quick` runs a small version (short horizons, 2 tuning steps, 4 Monte Carlo
samples) for development; its numbers are not results. Everything is printed as JSON
(and written to `--json`, after every section, so an interrupted run keeps what it
had). Wall times are on whatever else the machine is doing: the load average is
recorded at the start and at the end.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import scipy.signal
from _common import check_json_path, emit, machine_record

import ehsjax as ej

FULL = {"t1": 4.0, "save_dt": 1e-4, "tune_t1": 2.0, "tune_steps": 12, "tune_lr": 0.1,
        "mc_samples": 64, "mc_spread": 0.2, "mc_t1": 3.0, "mc_seed": 0, "mc_chunk": 16}
QUICK = {"t1": 1.0, "save_dt": 1e-4, "tune_t1": 0.2, "tune_steps": 2, "tune_lr": 0.1,
         "mc_samples": 4, "mc_spread": 0.2, "mc_t1": 0.5, "mc_seed": 0, "mc_chunk": 4}
SETTLE_TOLERANCES = (1e-3, 1e-4, 1e-5)  # m


def _f(v):
    """A float for the record (inf stays a float; the JSON writer writes it as null, with a note)."""
    return None if v is None else float(v)


# ---- per-run measures ------------------------------------------------------------------------
def settling_time(t, e, tol):
    """First time after which |e| stays below `tol` (None if it never does)."""
    bad = np.nonzero(~(np.abs(e) < tol))[0]
    if bad.size == 0:
        return float(t[0])
    if bad[-1] == t.size - 1:
        return None
    return float(t[bad[-1] + 1])


def run_measures(sim, transient_end) -> dict:
    t, e, u = sim.t_metric, sim.error_metric, sim.u_metric
    st0, st1 = sim.meta["steady_window"]
    sel = (t >= st0 - 1e-12) & (t <= st1 + 1e-12)
    tv = float(np.sum(np.abs(np.diff(u[sel])))) if sim.metrics["success"] else float("inf")
    after = (t >= 0.1) & (t <= transient_end + 1e-12)
    return {
        **{k: _f(v) if k != "success" else bool(v) for k, v in sim.metrics.items()},
        "result": sim.result,
        "peak_abs_error_0.1s_to_transient_end": float(np.max(np.abs(e[after]))) if sim.metrics["success"] else None,
        "settling_time_s": {f"{tol:g}": settling_time(t, e, tol) for tol in SETTLE_TOLERANCES},
        "total_variation_u_steady_V": tv,
        "total_variation_u_steady_V_per_s": tv / (st1 - st0),
        "max_abs_u_steady_V": float(np.max(np.abs(u[sel]))),
    }


def timed_simulate(plant, c, reference, t1, options, save_dt):
    t0 = time.perf_counter()
    ej.simulate(plant, c, reference, t1, options=options, save_dt=save_dt)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    sim = ej.simulate(plant, c, reference, t1, options=options, save_dt=save_dt)
    warm = time.perf_counter() - t0
    n = sim.stats["num_steps"]
    cost = {"first_call_wall_s": first, "warm_wall_s": warm, "compile_s_estimate": first - warm,
            "num_steps": n, "num_rejected_steps": sim.stats["num_rejected_steps"],
            "steps_per_simulated_s": n / t1, "warm_wall_s_per_simulated_s": warm / t1,
            "warm_us_per_step": warm / n * 1e6}
    return sim, cost


# ---- the ESO against the true output derivatives ----------------------------------------------
def true_output_derivatives(plant, sim):
    """`(y, y', y'', y''')` on the save grid: Lie derivatives of `y` along `plant.dynamics`
    with the applied `u` held (exact for relative degree 3: only `y'''` depends on `u`),
    and the parts of `F = y''' - b0 u` (see the module docstring)."""

    def one(t, x, u, b0):
        def f(t_, x_):
            return plant.dynamics(t_, x_, u)

        def lie(h):
            return lambda t_, x_: jax.jvp(h, (t_, x_), (jnp.ones_like(t_), f(t_, x_)))[1]

        h0 = lambda t_, x_: plant.to_strict_feedback(x_)[0]  # noqa: E731
        h1 = lie(h0)
        h2 = lie(h1)
        h3 = lie(h2)
        fk, gk, dk = plant.true_terms(t, x, u)
        xs = plant.to_strict_feedback(x)
        gn = plant.known_g(xs[0], xs)
        # y'' = f2 + d2 + g2 x3 (g1 = 1, f1 = d1 = 0); friction and load part of y''':
        drift2 = lambda t_, x_: jnp.sum(plant.true_terms(t_, x_, u)[0][1] + plant.true_terms(t_, x_, u)[2][1])  # noqa: E731
        friction = lie(drift2)(t, x)
        parts = {"stiffness_f3_over_m": gk[0] * gk[1] * fk[2],
                 "leakage_d3_over_m": gk[0] * gk[1] * dk[2],
                 "g3_mismatch_u_over_m": gk[0] * gk[1] * (gk[2] - gn[2]) * u,
                 "friction_derivative": friction,
                 "b_minus_b0_u": (jnp.prod(gn) - b0) * u}
        y = jnp.stack([h0(t, x), h1(t, x), h2(t, x), h3(t, x)])
        return y, parts

    x, u = jnp.asarray(sim.x), jnp.asarray(sim.diagnostics["u"])
    b0 = jnp.asarray(sim.diagnostics["b0"])
    y, parts = jax.jit(jax.vmap(one))(jnp.asarray(sim.t), x, u, b0)
    y = np.asarray(y)
    F = y[:, 3] - np.asarray(b0) * np.asarray(u)
    return y, F, {k: np.asarray(v) for k, v in parts.items()}


def ideal_linear_loop(c):
    """The linear ADRC loop on `y''' = F + b0 u` with exact `b0`, input `F`, output the
    tracking error (reference terms cancel exactly in this ideal loop)."""
    beta, k = np.asarray(c.eso_gains()), np.asarray(c.feedback_gains())
    A, B = np.zeros((7, 7)), np.zeros((7, 1))
    A[0, 1] = A[1, 2] = 1.0
    B[2, 0] = 1.0
    bu = np.zeros(7)
    bu[3:6], bu[6] = -k, -1.0  # b0 u = -k . z[:3] - z4
    A[2] += bu
    A[3, 4] = A[4, 5] = A[5, 6] = 1.0
    A[5] += bu
    A[3:7, 0] += beta
    A[3:7, 3] -= beta
    C = np.zeros((1, 7))
    C[0, 0] = 1.0
    return A, B, C


def low_frequency_gain(c):
    """`c_lf` in `e ~ c_lf F' / (omega_o omega_c^3)`: the ideal loop's |G(jw)|/w at w -> 0."""
    A, B, C = ideal_linear_loop(c)
    w = 1e-3
    g = (C @ np.linalg.solve(1j * w * np.eye(7) - A, B))[0, 0]
    return float(abs(g) / w * float(c.omega_o) * float(c.omega_c) ** 3)


def adrc_estimation(plant, c, sim) -> dict:
    st0, st1 = sim.meta["steady_window"]
    y, F, parts = true_output_derivatives(plant, sim)
    sel = (sim.t >= st0 - 1e-12) & (sim.t <= st1 + 1e-12)
    z = np.asarray(sim.diagnostics["eso"])
    err = np.abs(y[:, :3] - z[:, :3])[sel].max(axis=0)
    ferr = np.abs(F - z[:, 3])[sel]
    m = float(plant.parameters()["m"])
    parts_sum = sum(parts[k] for k in ("stiffness_f3_over_m", "leakage_d3_over_m", "g3_mismatch_u_over_m",
                                       "friction_derivative", "b_minus_b0_u"))
    # Linear prediction: the run's true F through the ideal loop (pure ESO lag).
    A, B, C = ideal_linear_loop(c)
    sys_ = scipy.signal.StateSpace(A, B, C, np.zeros((1, 1)))
    _, e_lin, _ = scipy.signal.lsim(sys_, F, sim.t)
    _, e_lin_res, _ = scipy.signal.lsim(sys_, F - parts["stiffness_f3_over_m"], sim.t)
    e_true = sim.x[:, 0] - sim.x1d
    dF = np.gradient(F, sim.t)
    return {
        "window": [st0, st1],
        "save_dt": float(sim.t[1] - sim.t[0]),
        "max_abs_error_y_m": float(err[0]),
        "max_abs_error_y_dot_m_per_s": float(err[1]),
        "max_abs_error_y_ddot_m_per_s2": float(err[2]),
        "max_abs_error_y_ddot_times_m_N": float(err[2] * m),
        "max_abs_error_total_disturbance_m_per_s3": float(ferr.max()),
        "max_abs_total_disturbance_m_per_s3": float(np.abs(F[sel]).max()),
        "relative_total_disturbance_error": float(ferr.max() / np.abs(F[sel]).max()),
        "max_abs_dF_dt_m_per_s4": float(np.abs(dF[sel]).max()),
        "max_abs_part_of_F_m_per_s3": {k: float(np.abs(v[sel]).max()) for k, v in parts.items()},
        "max_abs_F_minus_sum_of_parts": float(np.abs(F - parts_sum)[sel].max()),
        "linear_prediction": {
            "what": ("tracking error of the ideal linear ADRC loop (b = b0) driven by this run's true F: "
                     "what pure ESO lag gives"),
            "low_frequency_gain_c": low_frequency_gain(c),
            "max_abs_error_steady_predicted_m": float(np.abs(e_lin[sel]).max()),
            "max_abs_error_steady_measured_m": float(np.abs(e_true[sel]).max()),
            "rms_of_measured_minus_predicted_m": float(np.sqrt(np.mean((e_true - e_lin)[sel] ** 2))),
            "max_abs_error_steady_predicted_without_stiffness_m": float(np.abs(e_lin_res[sel]).max()),
        },
    }


# ---- sections ---------------------------------------------------------------------------------------
def evaluate(plant, c, reference, cfg, options, estimation=True) -> dict:
    sim, cost = timed_simulate(plant, c, reference, cfg["t1"], options, cfg["save_dt"])
    row = {"controller": c.display_name(), "gains": {k: _f(v) if not isinstance(v, str) else v
                                                     for k, v in c.gains().items()},
           "metrics": run_measures(sim, options.transient_end), "cost": cost}
    if estimation and sim.metrics["success"]:
        if c.estimates_state:
            row["estimation"] = {
                "window": sim.meta["steady_window"],
                "max_abs_error_x1_m_x2_m_per_s_x3_N": ej.estimation_errors(plant, c, sim, sim.meta["steady_window"]),
                "note": "x3 = A1 P1 - A2 P2 [N]; its split from phi_hat_2 is unobservable (docs/results.md)",
            }
        elif "eso" in sim.diagnostics:
            row["estimation"] = adrc_estimation(plant, c, sim)
    return row


def held_out(plant, c, cfg, options) -> list:
    rows = []
    for i, rd in enumerate(ej.HELD_OUT_REFERENCES):
        ref = ej.SineSumReference.from_dict(rd)
        t0 = time.perf_counter()
        sim = ej.simulate(plant, c, ref, cfg["t1"], options=options)
        rows.append({"reference": f"ref{i + 1}", "definition": rd,
                     **{k: _f(sim.metrics[k]) for k in ("max_abs_error_steady", "rms_error_steady", "max_abs_u")},
                     "success": bool(sim.metrics["success"]), "result": sim.result,
                     "steps_per_simulated_s": sim.stats["num_steps"] / cfg["t1"],
                     "wall_s_including_any_compile": time.perf_counter() - t0})
    return rows


def monte_carlo(plant, c, cfg, options) -> dict:
    t0 = time.perf_counter()
    mc = ej.montecarlo(plant, c, cfg["mc_samples"], cfg["mc_spread"], cfg["mc_seed"], cfg["mc_t1"],
                       options=options, chunk_size=cfg["mc_chunk"])
    wall = time.perf_counter() - t0
    ok = mc.sweep.result == 0
    err = mc.sweep.metrics["max_abs_error_steady"]
    base = plant.parameters()
    failed = [{"index": int(i), "result": int(mc.sweep.result[i]),
               "relative_to_nominal": {k: float(v[i]) / base[k] for k, v in mc.sweep.params.items()}}
              for i in np.nonzero(~ok)[0]]
    return {"table": mc.table, "fraction_stable": float(ok.mean()),
            "median_max_abs_error_steady_m": float(np.median(err[ok])) if ok.any() else None,
            "worst_max_abs_error_steady_m": float(np.max(err[ok])) if ok.any() else None,
            "worst_including_failures_m": float(np.max(err)),
            "failed_samples": failed, "box": mc.sweep.meta.get("montecarlo_box"), "wall_s_including_compile": wall,
            "num_steps_per_config": mc.sweep.meta.get("num_steps_per_config")}


def tune_one(plant, c, params, cfg) -> tuple:
    lines = []

    def log(s):
        lines.append(s)
        print(f"[tune {c.display_name()}] {s}", file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    res = ej.tune(plant, c, params, None, cfg["tune_t1"], steps=cfg["tune_steps"], starts=1,
                  learning_rate=cfg["tune_lr"], weights=ej.CostWeights(), log=log)
    wall = time.perf_counter() - t0
    h = res.history
    rec = {"params": list(params), "initial": dict(zip(res.names, map(float, res.initial[0]), strict=True)),
           "best_gains": res.best_gains, "wall_s_including_compile": wall,
           "wall_s_per_step": wall / (cfg["tune_steps"] + 1),
           "history_cost": [float(v) for v in h["cost"][:, 0]],
           "history_rms_error_steady_m": [float(v) for v in h["rms_error_steady"][:, 0]],
           "rejected_steps": int(np.sum(h["rejected"][:, 0])),
           "best_iteration": int(np.argmin(np.where(np.isfinite(h["cost"][:, 0]), h["cost"][:, 0], np.inf))),
           "history_params": [[float(v) for v in row] for row in h["params"][:, 0]],
           "log": lines,
           "meta": res.meta}
    return c.with_gains(res.best_gains), rec


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small version for development (numbers are not results)")
    ap.add_argument("--json", default=None)
    ap.add_argument("--no-pid", action="store_true")
    ap.add_argument("--preset", default="paper")
    args = ap.parse_args(argv)
    check_json_path(args.json)
    cfg = dict(QUICK if args.quick else FULL)
    options = ej.Options()  # the default solver, bounds, 1e-4 s metric grid, windows
    plant = ej.ehs_preset(args.preset)
    out = {
        "benchmark": "adrc_comparison", "mode": "quick" if args.quick else "full",
        "command": " ".join(["python benchmarks/adrc_comparison.py", *(sys.argv[1:] if argv is None else argv)]),
        "settings": {**cfg, "preset": args.preset, "preset_note": ej.PRESET_NOTES.get(args.preset),
                     "reference": ej.paper_reference().to_dict(), "options": options.describe(cfg["t1"]),
                     "tune_weights": {k: getattr(ej.CostWeights(), k)
                                      for k in ("tracking", "effort", "chattering", "margin", "itae")},
                     "settle_tolerances_m": list(SETTLE_TOLERANCES)},
        "machine": machine_record(), "load_average_start": list(os.getloadavg()),
        "documented": {}, "tuning": {}, "tuned": {}, "held_out": {}, "montecarlo": {},
    }
    t_start = time.perf_counter()

    def dump():
        out["total_wall_s"] = time.perf_counter() - t_start
        out["load_average_now"] = list(os.getloadavg())
        return emit(out, args.json, show=False)

    names = ("adrc", "proposed-revised") + (() if args.no_pid else ("pid",))
    designs = {n: ej.make_controller(n, plant) for n in names}
    tune_params = {"adrc": ("omega_o", "omega_c"), "proposed-revised": tuple(ej.DEFAULT_TUNE_PARAMS)}
    ref = ej.paper_reference()

    for n, c in designs.items():
        out["documented"][n] = evaluate(plant, c, ref, cfg, options)
        print(f"[documented {n}] {json.dumps(out['documented'][n]['metrics'])}", file=sys.stderr, flush=True)
        dump()
    tuned = {}
    for n, params in tune_params.items():
        tuned[n], out["tuning"][n] = tune_one(plant, designs[n], params, cfg)
        dump()
    for n, c in tuned.items():
        out["tuned"][n] = evaluate(plant, c, ref, cfg, options)
        print(f"[tuned {n}] {json.dumps(out['tuned'][n]['metrics'])}", file=sys.stderr, flush=True)
        dump()
    cases = [(f"{n} (documented)", c) for n, c in designs.items()] + [(f"{n} (tuned)", c) for n, c in tuned.items()]
    for label, c in cases:
        out["held_out"][label] = held_out(plant, c, cfg, options)
        dump()
    for label, c in cases:
        out["montecarlo"][label] = monte_carlo(plant, c, cfg, options)
        print(f"[montecarlo {label}] stable {out['montecarlo'][label]['fraction_stable']:.3f}", file=sys.stderr,
              flush=True)
        dump()
    print(dump())


if __name__ == "__main__":
    main()
