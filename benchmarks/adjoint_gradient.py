"""The tuning gradient by `ehsjax.ExponentialAdjoint` against reverse mode through the
solver and the compiled peer's finite differences, in one run: `proposed-revised` on
preset `paper`, the tuning cost of `closed_loop_cost.py` (`log(mean e^2 over [t1/2,
t1])` on a 5e-4 s grid, no divergence bounds, the default solver) in the 7 gains
kappa1..3, omega2..3, gamma2..3. For each horizon: the forward cost, reverse mode
(recursive checkpointing), the adjoint at each `--dt`, both vmapped over `--starts`
starts (per start), the compiled peer's one-sided finite differences (8 numbalsoda
LSODA solves; skipped with a message without the `peers` extra), and each gradient's
largest difference from central differences of the forward cost (relative step 1e-4,
relative to the largest sensitivity). Times: best of `--repeat` warm rounds, the calls
interleaved; CPU seconds of the whole process. Each row also gives XLA's temporary
memory of its compiled program. `--one-block` adds the adjoint at the first `--dt` with
its whole backward pass in one block (`block` = every interval), to show what the
blocks save.

    python benchmarks/adjoint_gradient.py --t1 1,2 --repeat 3 --json docs/adjoint_gradient.json

`--accuracy` instead compares the adjoint's gradient with reverse mode's at several steps
on loops where it is least accurate: PID over 0.4 s and 0.7 s (the piston reverses at
0.5 s) and proposed-revised over 0.3 s (the step-2 command filter saturated in the
transient), each at tight tolerances (Dopri8, rtol = atol = 1e-11), the cost above.

    python benchmarks/adjoint_gradient.py --accuracy --json docs/adjoint_accuracy.json
"""

from __future__ import annotations

import argparse
import os

import jax
import jax.numpy as jnp
import numpy as np
from _common import check_json_path, emit, interleaved, log, machine_record, make_loop

import ehsjax as ej
from ehsjax.lowlevel import resolve, rollout_terms

NAMES = ("kappa1", "kappa2", "kappa3", "omega2", "omega3", "gamma2", "gamma3")


def gradients(t1: float, dts, starts: int, seed: int, one_block: bool):
    """The functions to time, `v0` and the batch of starts."""
    plant, controller, reference = make_loop("proposed-revised")
    spec = tuple(resolve(plant, controller, list(NAMES)))
    v0 = jnp.array([float(controller.gains()[n]) for n in NAMES])
    ts = jnp.asarray(ej.metric_grid(t1, 5e-4))
    opts = ej.Options(bounds=ej.Bounds(enabled=False), metric_dt=5e-4)

    def cost(v, adjoint=None):
        tr, *_ = rollout_terms(plant, controller, spec, v, reference, t1, ts, opts, (t1 / 2, t1), adjoint=adjoint)
        return jnp.log(tr)

    vb = jnp.asarray(np.asarray(v0) * np.random.default_rng(seed).uniform(0.9, 1.1, size=(starts, len(NAMES))))
    fwd = jax.jit(cost)
    fns = {"forward": fwd, "reverse": jax.jit(jax.value_and_grad(cost))}
    settings = [(dt, ej.ExponentialAdjoint(dt), "") for dt in dts]
    if one_block:
        settings.append((dts[0], ej.ExponentialAdjoint(dts[0], block=10**9), ", one block"))
    for dt, adjoint, label in settings:
        fns[f"adjoint, dt {dt * 1e6:g} us{label}"] = jax.jit(jax.value_and_grad(lambda v, a=adjoint: cost(v, a)))
    batched = {f"{k}, {starts} starts": jax.jit(jax.vmap(f)) for k, f in fns.items() if k != "forward"}
    return fwd, v0, vb, fns, batched


def central(fwd, v0):
    h = 1e-4 * np.abs(np.asarray(v0))
    return np.array([(float(fwd(v0.at[i].add(h[i]))) - float(fwd(v0.at[i].add(-h[i])))) / (2 * h[i])
                     for i in range(v0.shape[0])])


def compiled_fd(t1: float, repeat: int):
    """The compiled peer's finite-difference gradient row of `closed_loop_cost.py`."""
    import closed_loop_cost as clc

    plant, controller, reference = make_loop("proposed-revised")
    ts_m, ts_fd = ej.metric_grid(t1, ej.DEFAULT_OPTIONS.metric_dt), ej.metric_grid(t1, 5e-4)
    ref = ej.simulate(plant, controller, reference, t1=t1, options=ej.Options(solver=ej.REFERENCE_SOLVER), save_dt=t1)
    rows = clc._compiled_rows(t1, ts_m, ref.error_metric, ts_fd, list(NAMES), repeat)
    return {k: v for k, v in rows.items() if "finite-difference" in k or "status" in v}


def horizon(t1: float, dts, starts: int, repeat: int, seed: int, one_block: bool) -> dict:
    fwd, v0, vb, fns, batched = gradients(t1, dts, starts, seed, one_block)
    calls = {k: (lambda f=f: f(v0)) for k, f in fns.items()}
    calls.update({k: (lambda f=f: f(vb)) for k, f in batched.items()})
    res = interleaved(calls, repeat, f"t1={t1:g}")
    cpu = {k: min(r["cpu_s"]) for k, r in res.items()}
    wall = {k: min(r["wall_s"]) for k, r in res.items()}
    g_cd = central(fwd, v0)
    rows = {}
    for k in calls:
        row = {"cpu_s": cpu[k], "wall_s": wall[k], "first_call_s": res[k]["first_s"],
               "xla_temp_bytes": _temp_bytes(fns.get(k, batched.get(k)), vb if "starts" in k else v0)}
        if "starts" in k:
            row.update(cpu_s_per_start=cpu[k] / starts, wall_s_per_start=wall[k] / starts)
        elif k != "forward":
            g = np.asarray(res[k]["out"][1])
            row.update(over_forward_cpu=cpu[k] / cpu["forward"],
                       max_diff_vs_central_differences_relative_to_largest=float(
                           np.max(np.abs(g - g_cd)) / np.max(np.abs(g_cd))),
                       relative_sensitivities=(g * np.asarray(v0)).tolist())
        rows[k] = row
        log(f"t1={t1:g} {k}: {cpu[k]:.3f} s CPU")
    rows.update(compiled_fd(t1, repeat))
    return {"t1": t1, "rows": rows, "central_differences_relative_sensitivities": (g_cd * np.asarray(v0)).tolist()}


def _temp_bytes(f, arg) -> int:
    """XLA's temporary memory of `f`'s compiled program for `arg`."""
    return int(f.lower(arg).compile().memory_analysis().temp_size_in_bytes)


ACCURACY_CASES = {"pid": (("Kp", "Ki", "Kd"), (0.4, 0.7)),
                  "proposed-revised": (("kappa1", "kappa2", "omega2", "omega3", "gamma2"), (0.3, 1.0))}


def accuracy(dts) -> dict:
    """Largest difference of the adjoint's relative sensitivities from reverse mode's, per
    loop, horizon and step, relative to the largest of reverse mode's."""
    opts = ej.Options(solver=ej.Solver("dopri8", dt=1e-7, rtol=1e-11, atol=1e-11), bounds=ej.Bounds(enabled=False),
                      metric_dt=5e-4)
    out = {}
    for loop, (names, horizons) in ACCURACY_CASES.items():
        plant, controller, reference = make_loop(loop)
        spec = tuple(resolve(plant, controller, list(names)))
        v0 = jnp.array([float(controller.gains()[n]) for n in names])
        for t1 in horizons:
            ts = jnp.asarray(ej.metric_grid(t1, 5e-4))

            def cost(v, adjoint=None, t1=t1, ts=ts):
                tr, *_ = rollout_terms(plant, controller, spec, v, reference, t1, ts, opts, (t1 / 2, t1),
                                       adjoint=adjoint)
                return jnp.log(tr)

            g_rev = np.asarray(jax.jit(jax.grad(cost))(v0)) * np.asarray(v0)
            row = {"gains": list(names), "reverse_mode_relative_sensitivities": g_rev.tolist(), "by_step": {}}
            for dt in dts:
                g = np.asarray(jax.jit(jax.grad(lambda v, a=ej.ExponentialAdjoint(dt): cost(v, a)))(v0))
                g = g * np.asarray(v0)
                row["by_step"][f"{dt * 1e9:.0f} ns"] = {
                    "max_diff_relative_to_largest": float(np.max(np.abs(g - g_rev)) / np.max(np.abs(g_rev))),
                    "worst_gain": names[int(np.argmax(np.abs(g - g_rev)))], "relative_sensitivities": g.tolist()}
                worst = row["by_step"][f"{dt * 1e9:.0f} ns"]["max_diff_relative_to_largest"]
                log(f"{loop} t1={t1:g} dt={dt:g}: {worst:.2e}")
            out[f"{loop}, {t1 * 1e3:.0f} ms"] = row
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t1", default="1,2")
    ap.add_argument("--dt", default="2.5e-4,1.25e-4", help="adjoint steps to time")
    ap.add_argument("--starts", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--one-block", action="store_true", help="add the adjoint with one backward block")
    ap.add_argument("--accuracy", action="store_true", help="the accuracy study instead of the timings")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    check_json_path(args.json)
    if args.accuracy:
        emit({"machine": machine_record(), "what": " ".join(accuracy.__doc__.split()),
              "tolerances": "Dopri8, rtol = atol = 1e-11, scaled states; cost log(mean e^2 over [t1/2, t1]) on a "
                            "5e-4 s grid", "cases": accuracy([2.5e-4, 6.25e-5, 1.5625e-5])}, args.json)
        return
    dts = [float(x) for x in args.dt.split(",")]
    doc = {"machine": machine_record(), "loop": "proposed-revised", "preset": "paper", "gains": list(NAMES),
           "solver": ej.DEFAULT_SOLVER.describe(), "cores": os.cpu_count(),
           "tuning_cost": "log(mean e^2 over [t1/2, t1]) on a 5e-4 s grid, no divergence bounds",
           "timing": f"best of {args.repeat} warm rounds, the calls interleaved; CPU seconds of the whole process",
           "horizons": {}}
    for t1 in (float(x) for x in args.t1.split(",")):
        doc["horizons"][f"{t1:g} s"] = horizon(t1, dts, args.starts, args.repeat, args.seed,
                                                     args.one_block)
    emit(doc, args.json)


if __name__ == "__main__":
    main()
