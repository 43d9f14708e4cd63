"""Gradient tuning of proposed-revised for a sample period, through the sampled loop.

    python benchmarks/tune_sampled.py --rates 1000,2000 --t1 0.2 --steps 15 --out docs/digital/tuned_by_gradient.json

For each rate: a starting design that runs at that rate (kappa x --kappa-scale, observer
bandwidth --delta, tau2 = tau3 = Ts; the designed gains exhaust the step budget there),
then `ej.tune(..., sampled=ej.SampledLoop(Ts, "euler"))` on kappa1-3, delta, tau2, tau3
(Adam, reverse-mode gradients through the sample scan), then both designs re-simulated by
`ej.simulate_sampled` (Euler digital controller) on the tuning horizon and on --t1-check.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np
from _common import emit

import ehsjax as ej


def _run(plant, c, t1, Ts):
    s = ej.simulate_sampled(plant, c, None, t1, Ts, controller_update="euler", save_samples=False)
    ok = s.result == 0
    return {"result": int(s.result),
            "rms_error_steady": float(s.metrics["rms_error_steady"]) if ok else None,
            "max_abs_error_steady": float(s.metrics["max_abs_error_steady"]) if ok else None,
            "max_abs_u": float(s.metrics["max_abs_u"]) if ok else None}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--rates", default="1000,2000")
    ap.add_argument("--t1", type=float, default=0.2)
    ap.add_argument("--t1-check", type=float, default=1.0)
    ap.add_argument("--steps", type=int, default=15)
    ap.add_argument("--learning-rate", type=float, default=0.05)
    ap.add_argument("--kappa-scale", type=float, default=0.3)
    ap.add_argument("--delta", type=float, default=300.0)
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    if not a.out.endswith(".json"):
        raise SystemExit(f"--out must end in .json; got {a.out!r}")
    plant = ej.ehs_preset("paper")
    base = ej.make_controller("proposed-revised", plant)
    names = ["kappa1", "kappa2", "kappa3", "delta", "tau2", "tau3"]
    rows, tune_solver = [], None
    t_all = time.perf_counter()
    for rate in [float(v) for v in a.rates.split(",")]:
        Ts = 1.0 / rate
        g = {"tau2": Ts, "tau3": Ts, "delta": a.delta}
        g.update({f"kappa{i + 1}": float(base.kappa[i]) * a.kappa_scale for i in range(3)})
        start = base.with_gains(g)
        t0 = time.perf_counter()
        r = ej.tune(plant, start, names, t1=a.t1, steps=a.steps, learning_rate=a.learning_rate,
                    sampled=ej.SampledLoop(Ts=Ts, method="euler"),
                    log=lambda m: print(f"  {rate:g} Hz: {m}", flush=True))
        wall = time.perf_counter() - t0
        tune_solver = r.meta["solver"]
        tuned = start.with_gains(r.best_gains)
        row = {"rate_hz": rate, "Ts": Ts, "start_gains": {n: float(start.gains()[n]) for n in names},
               "tuned_gains": r.best_gains, "initial_cost": r.meta["initial_cost"], "best_cost": r.meta["best_cost"],
               "cost_history": [float(v) if np.isfinite(v) else None for v in np.asarray(r.history["cost"])[:, 0]],
               "rejected_steps": int(np.sum(r.history["rejected"])), "nonfinite_gradients": r.meta["nonfinite_gradients"],
               "stopped": r.meta["stopped"], "tune_wall_s_including_compile": wall,
               "designed_gains_at_tuning_horizon": _run(plant, base, a.t1, Ts),
               "start_at_tuning_horizon": _run(plant, start, a.t1, Ts),
               "tuned_at_tuning_horizon": _run(plant, tuned, a.t1, Ts),
               "start_at_check_horizon": _run(plant, start, a.t1_check, Ts),
               "tuned_at_check_horizon": _run(plant, tuned, a.t1_check, Ts)}
        rows.append(row)
        print(json.dumps({k: v for k, v in row.items() if k != "cost_history"}), flush=True)
    out = {"what": "proposed-revised tuned for a sample period by gradients through the sampled loop "
                   "(ej.tune with sampled=ej.SampledLoop(Ts, method='euler'): ZOH on u, Euler digital controller, "
                   "delay 0, exact y), from a start that runs at that rate",
           "command": "python benchmarks/tune_sampled.py " + " ".join(argv if argv is not None else os.sys.argv[1:]),
           "preset": "paper", "reference": "paper", "t1_tuning": a.t1, "t1_check": a.t1_check,
           "tuned": names, "steps": a.steps, "learning_rate": a.learning_rate,
           "start": f"designed gains with kappa x {a.kappa_scale}, delta = {a.delta}, tau2 = tau3 = Ts",
           "cost": "ej.CostWeights() defaults: steady-window mean e^2 + 0.01 x total variation of u + observer-margin "
                   "hinge, each normalised at the start; tuning solver " + str(tune_solver),
           "checks": "ej.simulate_sampled(..., controller_update='euler') with DEFAULT_OPTIONS (divergence bounds on)",
           "rows": rows, "total_wall_s": time.perf_counter() - t_all,
           "machine": {"platform": platform.platform(), "note": "2 CPU cores shared with other work"}}
    emit(out, a.out, show=False)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
