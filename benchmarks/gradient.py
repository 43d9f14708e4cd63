"""Cost of a gradient through the rollout against a forward rollout.

    python benchmarks/gradient.py [--batch 4] [--t1 1.0] [--controller proposed-revised]
        [--checkpoints default,4000,16000] [--repeat 1] --json OUT

Times (compile apart from run) the forward cost and the forward+gradient of the
tuning cost with respect to kappa1..3, omega2..3, gamma2..3, vmapped over a batch of
gain sets; reports the ratio, the peak resident memory of the process, and the
agreement of the gradient with central finite differences (relative sensitivities).

`--checkpoints` compares the reverse pass's checkpoint counts of
`diffrax.RecursiveCheckpointAdjoint` (`default`: diffrax's own choice from the step
budget) in one process: each setting's gradient is compiled once, then the settings
are timed in turn `--repeat` times (CPU and wall seconds; the order alternates
between repeats), with XLA's own estimate of each compiled gradient's temporary memory.
"""

import argparse
import resource
import time

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
from _common import check_json_path, emit, machine_record

import ehsjax as ej
import ehsjax.lowlevel as lowlevel


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--t1", type=float, default=1.0)
    ap.add_argument("--controller", default="proposed-revised")
    ap.add_argument("--json", default=None)
    ap.add_argument("--checkpoints", default="default")
    ap.add_argument("--repeat", type=int, default=1)
    a = ap.parse_args()
    settings = [None if x == "default" else int(x) for x in a.checkpoints.split(",")]
    check_json_path(a.json)
    machine = machine_record()
    plant = ej.ehs_preset("paper")
    c = ej.make_controller(a.controller, plant)
    names = list(ej.DEFAULT_TUNE_PARAMS)
    spec = tuple(lowlevel.resolve(plant, c, names))
    ts = jnp.asarray(ej.metric_grid(a.t1, 5e-4))
    ref = ej.paper_reference()
    g = c.gains()
    v0 = jnp.array([g[n] for n in names])
    rng = np.random.default_rng(0)
    vs = jnp.asarray(np.asarray(v0) * rng.uniform(0.9, 1.1, size=(a.batch, len(names))))

    def cost(v, checkpoints=None):
        opts = ej.Options(bounds=ej.Bounds(enabled=False))
        adjoint = diffrax.RecursiveCheckpointAdjoint(checkpoints=checkpoints)
        tr, *_ = lowlevel.rollout_terms(plant, c, spec, v, ref, a.t1, ts, opts, (a.t1 / 2, a.t1), adjoint=adjoint)
        return jnp.log(tr)

    fwd = jax.jit(jax.vmap(cost))
    grad = jax.jit(jax.vmap(jax.value_and_grad(cost)))

    def timed(f, x):
        t0 = time.perf_counter()
        jax.block_until_ready(f(x))
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        out = jax.block_until_ready(f(x))
        return first, time.perf_counter() - t0, out

    f_first, f_warm, _ = timed(fwd, vs)
    g_first, g_warm, (val, gr) = timed(grad, vs)
    f1 = jax.jit(cost)
    fd = []
    for i in range(len(names)):
        h = 1e-3 * float(v0[i])
        e = jnp.zeros(len(names)).at[i].set(h)
        fd.append(float((f1(v0 + e) - f1(v0 - e)) / (2 * h)))
    g0 = np.asarray(jax.jit(jax.grad(cost))(v0))
    sens_ad = g0 * np.asarray(v0)
    sens_fd = np.asarray(fd) * np.asarray(v0)
    out = {
        "controller": a.controller, "batch": a.batch, "t1": a.t1, "params": names,
        "solver": ej.DEFAULT_SOLVER.describe(), "adjoint": "diffrax RecursiveCheckpointAdjoint",
        "forward_compile_s": f_first - f_warm, "forward_run_s": f_warm,
        "grad_first_call_s_including_compile": g_first,
        # the compile time is the difference only where it is positive (a shared machine can
        # make a later call slower than the first): else it cannot be separated (null)
        "grad_compile_s": (g_first - g_warm) if g_first > g_warm else None, "forward_plus_grad_run_s": g_warm,
        "grad_over_forward": g_warm / f_warm,
        "peak_rss_gib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20,
        "relative_sensitivity_ad": sens_ad.tolist(), "relative_sensitivity_fd": sens_fd.tolist(),
        "max_abs_sensitivity_diff": float(np.max(np.abs(sens_ad - sens_fd))),
        "all_finite": bool(np.all(np.isfinite(np.asarray(gr)))),
        "device": str(jax.devices()[0]),
        "machine": machine,
    }
    if settings != [None]:
        out["checkpoints"] = _checkpoint_rows(cost, vs, settings, a.repeat, fwd)
    emit(out, a.json)


def _checkpoint_rows(cost, vs, settings, repeat, fwd):
    """Per checkpoint setting: compile, XLA's temporary memory, CPU/wall seconds of the
    forward+gradient (median over `repeat`, the order alternating), and the gradient's
    largest relative difference from the first setting's."""
    fns, rows, ref = {}, [], None
    for k in settings:
        f = jax.jit(jax.vmap(jax.value_and_grad(lambda v, k=k: cost(v, k))))
        t0 = time.perf_counter()
        compiled = f.lower(vs).compile()
        mem = compiled.memory_analysis()
        fns[k] = compiled
        rows.append({"checkpoints": "default" if k is None else k, "compile_s": time.perf_counter() - t0,
                     "temp_bytes": None if mem is None else int(mem.temp_size_in_bytes), "cpu_s": [], "wall_s": [],
                     "forward_cpu_s": []})
        jax.block_until_ready(compiled(vs))
    for r in range(repeat):
        order = list(range(len(settings)))[:: 1 if r % 2 == 0 else -1]
        for i in order:
            c0, w0 = time.process_time(), time.perf_counter()
            val, gr = jax.block_until_ready(fns[settings[i]](vs))
            rows[i]["cpu_s"].append(time.process_time() - c0)
            rows[i]["wall_s"].append(time.perf_counter() - w0)
            c0 = time.process_time()
            jax.block_until_ready(fwd(vs))
            rows[i]["forward_cpu_s"].append(time.process_time() - c0)
            g = np.asarray(gr)
            if i == 0:
                ref = g
            elif ref is not None:
                rows[i]["max_rel_diff_from_first"] = float(np.max(np.abs(g - ref) / np.maximum(np.abs(ref), 1e-300)))
    for row in rows:
        row["median_cpu_s"] = float(np.median(row["cpu_s"]))
        row["grad_over_forward_cpu"] = float(np.median(np.asarray(row["cpu_s"]) / np.asarray(row["forward_cpu_s"])))
    return rows


if __name__ == "__main__":
    main()
