"""The measurements behind the design rule's reasons (docs/own-plant.md, "The rule, step by step").

Usage:

    python benchmarks/design_rule.py --json docs/design_rule.json [--sections step1 pid slope]

Every run is one `ej.simulate` call with the default options (`ej.DEFAULT_SOLVER`,
metrics every 1e-4 s, steady window from 2 s to the horizon), 4 s horizons.

- `step1`: why step 1 gets no network and no disturbance estimate. `ChainPlant((1, 2, 3))`
  (its default `f`, `d = 0`, `x0 = 0`) with `ej.design(plant, "proposed", bandwidth=20)`
  on the plant's `default_reference()`, against the same controller given step-1
  estimates as the rule gives every other unknown step: a network on `y` (the rule's
  `nodes` centres over the range of `x1`, input scaled by `r_1`, width half the centre
  spacing) and `theta0_1 = 0.1 w_c r_1`, `gamma_1 = 0.2 theta0_1 w_c / r_1`,
  `lambda_1 = 1e-6 w_c`, `omega_1 = max(0.1 w_c, 4)` (set by `with_gains`, the basis
  by `equinox.tree_at`); and with the disturbance estimate alone (the gains, no
  network). Each with the rule's virtual-control limits (3x the range) and with limits
  equal to the range itself (1x, the rule's first version).
- `pid`: why the PID rule asks for a gain margin of 3. The EHS (`paper` preset, the
  paper's 4 s reference): the linearised loop's stability limit (`ej.linearise` at the
  centre of the output range; closed-loop eigenvalues of plant + PID with the ideal
  derivative the PID uses), bisected in the gain, against simulations of the
  nonlinear loop on a grid of gains: the paper's PID (`Ki = 1e4`, `Kd = 0.01`) with
  `Kp` raised, and the rule's PID (`rule-pid`) with its three gains scaled together.
  A run is called a limit cycle when the error's content above 20 Hz (the reference
  is 0.5 Hz; FFT of the error on the metric grid over the steady window) reaches 10 %
  of its steady max |e|.
- `slope`: the largest slope of the network term `0.5 theta0_k phi_k^T phi_k` in
  `xhat_k` on the range, for the rule's proposed design on `ChainPlant((1, 2, 3))` at
  20 rad/s, over 200 000 seeded uniform points of the box and fine lines through every
  centre along `xhat_k`; the page's estimate `0.3 theta0_k / (mu r_k)` (0.18 w_c) is kept
  beside it as `estimate_over_bandwidth`.

Public `ehsjax` names only. The JSON is strict (a non-finite number is written as null
with a note naming it) and written atomically after every section.
"""

from __future__ import annotations

import argparse
import os
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from _common import check_json_path, emit, log, machine_record

import ehsjax as ej

SECTIONS = ("step1", "pid", "slope")
T1 = 4.0
CHAIN_G = (1.0, 2.0, 3.0)
CHAIN_BANDWIDTH = 20.0
HF_CUTOFF_HZ = 20.0
LIMIT_CYCLE_FRACTION = 0.1
PAPER_PID_KP = [float(k) for k in range(450, 640, 10)]
RULE_PID_SCALES = [round(1.0 + 0.05 * i, 2) for i in range(11)]


def _num(v):
    v = float(v)
    return v if np.isfinite(v) else None


def _run(plant, controller, reference) -> tuple[dict, object]:
    t0 = time.perf_counter()
    sim = ej.simulate(plant, controller, reference, T1)
    wall = time.perf_counter() - t0
    m = sim.metrics
    rec = {"result": int(sim.result), "result_text": sim.meta["result_text"],
           "max_abs_error_steady": _num(m["max_abs_error_steady"]), "rms_error_steady": _num(m["rms_error_steady"]),
           "max_abs_u": _num(m["max_abs_u"]), "num_steps": int(sim.stats["num_steps"]),
           "wall_s_including_any_compile": wall}
    return rec, sim


def _how(sim) -> dict:
    return {"solver": sim.meta["solver"], "metric_dt_s": sim.meta["metric_dt"], "t1_s": T1,
            "steady_window_s": sim.meta["steady_window"], "error_bound": sim.meta["error_bound"]}


# ---- step 1 ---------------------------------------------------------------------------------
def _step1_estimates(plant, c, bandwidth):
    """The rule's formulas for an unknown step, applied to step 1, and its basis on `y`."""
    lo, hi = (np.asarray(v, dtype=np.float64) for v in plant.operating_range())
    half, centre = 0.5 * (hi - lo), 0.5 * (hi + lo)
    theta0 = 0.1 * bandwidth * half[0]
    gains = {"theta01": theta0, "gamma1": 0.2 * theta0 * bandwidth / half[0], "lambda1": 1e-6 * bandwidth,
             "omega1": max(0.1 * bandwidth, 4.0)}
    nodes = c.bases[1].n_nodes
    basis = ej.GaussianRBF((0,), centre[0] + half[0] * np.linspace(-1.0, 1.0, nodes)[None, :], 1.0 / (nodes - 1),
                           scale=half[:1])
    return gains, basis, nodes


def section_step1() -> dict:
    plant = ej.ChainPlant(CHAIN_G)
    ref = plant.default_reference()
    rule = ej.design(plant, "proposed", bandwidth=CHAIN_BANDWIDTH)
    gains, basis, nodes = _step1_estimates(plant, rule, CHAIN_BANDWIDTH)
    with_net = eqx.tree_at(lambda m: m.bases, rule.with_gains(gains), (basis,) + tuple(rule.bases[1:]))
    lo, hi = (np.asarray(v, dtype=np.float64) for v in plant.operating_range())
    range_limits = np.maximum(np.abs(lo[1:]), np.abs(hi[1:]))
    rule_limits = np.asarray(rule.vlimit, dtype=np.float64)
    g2 = rule.gains()
    variants = {"rule": rule, "step1_disturbance_estimate_only": rule.with_gains(gains),
                "step1_network_and_disturbance_estimate": with_net}
    runs, how = {}, None
    for vname, limits in (("vlimit_rule", rule_limits), ("vlimit_range", range_limits)):
        for name, c in variants.items():
            c = c.with_gains({f"vlimit{k + 2}": float(v) for k, v in enumerate(limits)})
            rec, sim = _run(plant, c, ref)
            how = how or _how(sim)
            runs.setdefault(vname, {})[name] = rec
            log(f"[step1] {vname} {name}: code {rec['result']}, max|e| {rec['max_abs_error_steady']}, "
                f"max|u| {rec['max_abs_u']}, {rec['num_steps']} steps")
    return {
        "plant": f"ChainPlant({CHAIN_G}) (default f, d = 0, x0 = 0)",
        "operating_range": [lo.tolist(), hi.tolist()], "input_range": list(plant.input_range()),
        "bandwidth_rad_s": CHAIN_BANDWIDTH, "observer_bandwidth_rad_s": float(rule.delta),
        "reference": ref.to_dict(), **how,
        "step1_gains_given": gains, "step1_basis": {"inputs": [0], "nodes": nodes, "width_scaled": 1.0 / (nodes - 1),
                                                    "scale": float(basis.scale[0])},
        "step2_gains_of_the_rule": {k: g2[k] for k in ("theta02", "gamma2", "lambda2", "omega2")},
        "vlimit": {"vlimit_rule": rule_limits.tolist(), "vlimit_range": range_limits.tolist(),
                   "rule_over_range": (rule_limits / range_limits).tolist()},
        "runs": runs,
    }


# ---- PID ------------------------------------------------------------------------------------
def _closed_loop_eigs(lin, Kp, Ki, Kd):
    # u = Kp e + Ki q + Kd e', q' = e, e = -dy; the PID's derivative reads dy' = C A dx
    A, B, C = lin.A, lin.B, lin.C
    K = -(Kp * C + Kd * C @ A)
    top = np.concatenate([A + B @ K, Ki * B], axis=1)
    bottom = np.concatenate([-C, np.zeros((1, 1))], axis=1)
    return np.linalg.eigvals(np.concatenate([top, bottom], axis=0))


def _stable(eig) -> bool:
    # modes the output cannot see (the pressure level with the valve closed) sit on the axis
    return bool(np.all(eig.real < 1e-9 * max(1.0, float(np.max(np.abs(eig))))))


def _linear_limit(lin, gains_at) -> dict:
    """The largest factor `s` with `gains_at(s)` stable, by bisection (stable at 1, not at 64)."""
    lo, hi = 1.0, 64.0
    if not _stable(_closed_loop_eigs(lin, *gains_at(lo))) or _stable(_closed_loop_eigs(lin, *gains_at(hi))):
        raise RuntimeError("the linearised loop is not stable at the nominal gains, or still stable at 64x")
    while hi - lo > 1e-10 * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _stable(_closed_loop_eigs(lin, *gains_at(mid))) else (lo, mid)
    eig = _closed_loop_eigs(lin, *gains_at(hi))
    w = float(np.max(np.abs(eig[eig.real >= -1e-6 * np.max(np.abs(eig))].imag)))
    return {"factor": lo, "gains": list(gains_at(lo)), "crossing_frequency_rad_s": w,
            "crossing_frequency_hz": w / (2.0 * np.pi)}


def _oscillation(sim) -> dict:
    t, e = np.asarray(sim.t_metric), np.asarray(sim.error_metric)
    t0, t1 = sim.meta["steady_window"]
    e = e[(t >= t0 - 1e-12) & (t <= t1 + 1e-12)]
    if not (e.size and np.all(np.isfinite(e))):
        return {"above_cutoff_max_abs": None, "above_cutoff_rms": None, "above_cutoff_peak_frequency_hz": None}
    F = np.fft.rfft(e)
    f = np.fft.rfftfreq(e.size, float(sim.meta["metric_dt"]))
    high = np.where(f > HF_CUTOFF_HZ, F, 0.0)
    e_high = np.fft.irfft(high, e.size)
    return {"above_cutoff_max_abs": _num(np.max(np.abs(e_high))),
            "above_cutoff_rms": _num(np.sqrt(np.mean(e_high ** 2))),
            "above_cutoff_peak_frequency_hz": float(f[int(np.argmax(np.abs(high)))])}


def _scan(plant, ref, c, rows_gains, label) -> list[dict]:
    rows = []
    for key, value, g in rows_gains:
        rec, sim = _run(plant, c.with_gains(g), ref)
        rec.update({key: value, "gains": g, "oscillation": _oscillation(sim)})
        mx = rec["max_abs_error_steady"]
        hf = rec["oscillation"]["above_cutoff_max_abs"]
        rec["limit_cycle"] = None if (mx is None or hf is None) else bool(hf >= LIMIT_CYCLE_FRACTION * mx)
        rec["tracks"] = rec["result"] == 0 and rec["limit_cycle"] is False
        rows.append(rec)
        osc = rec["oscillation"]
        log(f"[pid] {label} {key} {value:g}: code {rec['result']}, max|e| {mx}, >{HF_CUTOFF_HZ:g} Hz "
            f"{osc['above_cutoff_max_abs']} at {osc['above_cutoff_peak_frequency_hz']} Hz, "
            f"limit cycle {rec['limit_cycle']}")
    return rows


def _onset(rows, key) -> dict:
    # on the grid, in increasing order: the first gain that does not track, and the last below it that does
    first = next((r[key] for r in rows if not r["tracks"]), None)
    below = [r[key] for r in rows if r["tracks"] and (first is None or r[key] < first)]
    kind = None if first is None else next(r for r in rows if r[key] == first)["limit_cycle"]
    return {"last_tracking": max(below) if below else None, "first_not_tracking": first,
            "first_not_tracking_is_limit_cycle": kind}


def section_pid() -> dict:
    plant = ej.ehs_preset("paper")
    ref = ej.paper_reference()
    lin = ej.linearise(plant)
    paper = ej.make_controller("pid", plant)
    pg = {k: float(v) for k, v in paper.gains().items()}
    p_lim = _linear_limit(lin, lambda s: (s * pg["Kp"], pg["Ki"], pg["Kd"]))
    p_rows = _scan(plant, ref, paper, [("Kp", kp, {"Kp": kp}) for kp in PAPER_PID_KP], "paper pid")
    p_on = _onset(p_rows, "Kp")
    rule = ej.make_controller("rule-pid", plant)
    rg = {k: float(v) for k, v in rule.gains().items()}
    r_lim = _linear_limit(lin, lambda s: tuple(s * rg[k] for k in ("Kp", "Ki", "Kd")))
    r_rows = _scan(plant, ref, rule, [("scale", s, {k: s * rg[k] for k in ("Kp", "Ki", "Kd")})
                                      for s in RULE_PID_SCALES], "rule pid")
    r_on = _onset(r_rows, "scale")
    how = {"solver": ej.DEFAULT_SOLVER.describe(), "metric_dt_s": ej.DEFAULT_OPTIONS.metric_dt, "t1_s": T1}
    at = {f"at_kp_{int(r['Kp'])}": r for r in p_rows}
    return {
        "plant": "EHS, preset paper", "reference": ref.to_dict(), **how,
        "linearisation": {"y_target_m": lin.y_eq, "u_eq": lin.u_eq, "x_eq": lin.x_eq.tolist(),
                          "residual_per_s": lin.residual},
        "limit_cycle_criterion": (f"the steady error's content above {HF_CUTOFF_HZ:g} Hz reaches "
                                  f"{LIMIT_CYCLE_FRACTION:g} x the steady max |e|"),
        "paper_pid": {
            "gains": pg, "varied": "Kp (Ki, Kd held)",
            "linear_limit": p_lim, "linear_limit_Kp": p_lim["factor"] * pg["Kp"],
            "onset_Kp": p_on,
            "first_not_tracking_over_linear_limit": (None if p_on["first_not_tracking"] is None
                                                     else p_on["first_not_tracking"] / (p_lim["factor"] * pg["Kp"])),
            **at, "scan": p_rows},
        "rule_pid": {
            "gains": rg, "varied": "Kp, Ki, Kd scaled together by `scale` (the gain margin's direction)",
            "linear_limit": r_lim, "linear_gain_margin": r_lim["factor"], "onset_scale": r_on,
            "scan": r_rows},
    }


# ---- slope of the network term ----------------------------------------------------------------
def section_slope(points: int = 200_000, seed: int = 0) -> dict:
    plant = ej.ChainPlant(CHAIN_G)
    c = ej.design(plant, "proposed", bandwidth=CHAIN_BANDWIDTH)
    lo, hi = (np.asarray(v, dtype=np.float64) for v in plant.operating_range())
    rng = np.random.default_rng(seed)
    steps = {}
    for k, b in enumerate(c.bases):
        if b is None:
            continue
        th = float(c.theta0[k])
        grad_k = jax.jit(jax.vmap(lambda v, b=b, th=th, k=k: jax.grad(lambda w: 0.5 * th * b.phi_sq(w))(v)[k]))
        pts = [lo + (hi - lo) * rng.uniform(size=(points, plant.order))]
        s = np.linspace(lo[k], hi[k], 4001)
        for cj in np.asarray(b.centres).T:  # along xhat_k through every centre
            p = np.zeros((s.size, plant.order))
            p[:, : cj.size] = cj
            p[:, k] = s
            pts.append(p)
        slope = float(np.max(np.abs(np.asarray(grad_k(jnp.asarray(np.concatenate(pts)))))))
        mu, r = float(b.widths[0]), 0.5 * float(hi[k] - lo[k])
        steps[f"step{k + 1}"] = {"theta0": th, "mu_scaled": mu, "r": r, "nodes": b.n_nodes, "max_slope": slope,
                                 "max_slope_over_bandwidth": slope / CHAIN_BANDWIDTH,
                                 "estimate_over_bandwidth": 0.3 * th / (mu * r) / CHAIN_BANDWIDTH}
        log(f"[slope] step {k + 1}: max slope {slope:.4g} = {slope / CHAIN_BANDWIDTH:.3f} w_c")
    return {"plant": f"ChainPlant({CHAIN_G})", "bandwidth_rad_s": CHAIN_BANDWIDTH,
            "points": f"{points} uniform in the box (seed {seed}) + 4001 along xhat_k through every centre",
            "steps": steps}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", default=None, help="write the results here (strict JSON, atomically)")
    ap.add_argument("--sections", nargs="+", default=list(SECTIONS), choices=SECTIONS)
    a = ap.parse_args()
    check_json_path(a.json)
    doc = {
        "what": "the measurements behind the design rule's reasons (docs/own-plant.md, 'The rule, step by step')",
        "command": "python benchmarks/design_rule.py" + (f" --json {a.json}" if a.json else "")
        + (f" --sections {' '.join(a.sections)}" if a.sections != list(SECTIONS) else ""),
        "machine": machine_record(),
        "ehsjax_imported_from": ej.__file__,
    }
    t_all = time.perf_counter()
    for name in a.sections:
        t0 = time.perf_counter()
        doc[name] = {"step1": section_step1, "pid": section_pid, "slope": section_slope}[name]()
        doc[name]["wall_s"] = time.perf_counter() - t0
        if a.json:
            emit(doc, a.json, show=False)
    doc["total_wall_s"] = time.perf_counter() - t_all
    try:
        doc["machine"]["load_average_1_5_15_min_at_end"] = list(os.getloadavg())
    except OSError:
        doc["machine"]["load_average_1_5_15_min_at_end"] = None
    emit(doc, a.json)


if __name__ == "__main__":
    main()
