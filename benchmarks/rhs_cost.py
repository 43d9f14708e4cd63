"""What one evaluation of the closed loop's right-hand side costs, and what its powers cost.

    python benchmarks/rhs_cost.py [--controller proposed-revised] [--repeat 5] --json OUT

The right-hand side of `proposed-revised` on preset `paper` in flat scaled
coordinates (built from public names, as in `step_cost.py`) is evaluated in a
`lax.fori_loop` (20 000 evaluations; 2 000 of a batch), for one configuration and
vmapped over 64, in two forms: as it is, and evaluated as a vmapped batch of one
state (fewer fused kernels; not in the package, see `docs/benchmarks.md`). Both are
compiled in this process and timed in turn (`--repeat` rounds, the order
alternating; CPU seconds of the process), with the count of `power` operations and
of fused kernels in each compiled field.

The three powers of the loop are timed as functions on f64[64], in the general
`pow` form and in the form the package uses (same mathematics): the regularised odd
power `z (z^2 + eps^2)^a` against `z exp(a log(z^2 + eps^2))`, the orifice's
`dp (dp^2 + lam^2)^(-1/4)` against `dp rsqrt(sqrt(.))`, and `delta^(1, 2, 3)` by `pow`
against products; with `pow`, `exp`, `log` and a multiplication per element.
"""

from __future__ import annotations

import argparse
import re
import time

import jax
import jax.numpy as jnp
import numpy as np
from _common import check_json_path, emit, machine_record
from step_cost import flat_loop

import ehsjax as ej

N_EVAL = {1: 20000, 64: 2000}  # evaluations per timing, by batch size
BATCH = 64


def _batch_of_one(field):
    return lambda t, z: jax.vmap(lambda zz: field(t, zz))(z[None])[0]


def _compiled(field, z0, batch):
    """`(evaluate N_EVAL times, its input, op counts)`, compiled: the bare state for one
    configuration, a vmapped batch otherwise."""
    if batch == 1:
        zs, one = z0, (lambda z: field(0.3, z))
    else:
        zs = jnp.tile(z0[None], (batch, 1)) * (1.0 + 0.01 * jnp.arange(batch)[:, None] / batch)
        one = jax.vmap(lambda z: field(0.3, z))
    hlo = jax.jit(one).lower(zs).compile().as_text()
    counts = {"power_ops": len(re.findall(r" power\(", hlo)),
              "fused_kernels": len(re.findall(r"= \S+ fusion\(", hlo[hlo.index("ENTRY"):]))}
    many = jax.jit(lambda zs: jax.lax.fori_loop(0, N_EVAL[batch], lambda i, zs: zs + 1e-9 * one(zs), zs))
    return many.lower(zs).compile(), zs, counts


def _time_rounds(fns, repeat):
    cpu = {k: [] for k in fns}
    for r in range(repeat):
        for k in (list(fns) if r % 2 == 0 else list(fns)[::-1]):
            f, x = fns[k]
            jax.block_until_ready(f(x))
            t0 = time.process_time()
            jax.block_until_ready(f(x))
            cpu[k].append(time.process_time() - t0)
    return cpu


def _field_rows(controller_name, repeat):
    plant = ej.ehs_preset("paper")
    controller = ej.make_controller(controller_name, plant)
    z0, field, _, _ = flat_loop(plant, controller, ej.paper_reference())
    rows = {}
    for batch in (1, BATCH):
        builds = {"package": _compiled(field, z0, batch), "batch of one": _compiled(_batch_of_one(field), z0, batch)}
        cpu = _time_rounds({k: (b[0], b[1]) for k, b in builds.items()}, repeat)
        rows[f"batch_{batch}"] = {k: {**builds[k][2], "cpu_s": cpu[k], "cpu_us_per_config_eval":
                                      float(np.median(cpu[k])) / N_EVAL[batch] / batch * 1e6} for k in builds}
    return rows


def _forms():
    a, lam = jnp.asarray(-1.0 / 9.0), jnp.asarray(1e3)
    return {
        "odd power, pow": lambda z: z * (z * z + 1e-6) ** a,
        "odd power, exp(a log)": lambda z: z * jnp.exp(a * jnp.log(z * z + 1e-6)),
        "orifice, pow": lambda d: d * (d * d + lam * lam) ** (-0.25),
        "orifice, rsqrt(sqrt)": lambda d: d * jax.lax.rsqrt(jnp.sqrt(d * d + lam * lam)),
        "delta^(1,2,3), pow": lambda d: jnp.sum(d[:, None] ** jnp.arange(1.0, 4.0), axis=1) * 1e-9,
        "delta^(1,2,3), products": lambda d: (d + d * d + d * d * d) * 1e-9,
        "multiply": lambda x: x * a, "pow": lambda x: jnp.abs(x) ** a, "exp": lambda x: jnp.exp(a * x),
        "log": lambda x: jnp.log(jnp.abs(x)) + a,
    }


def _elementwise(repeat):
    x = jnp.linspace(0.1, 2.0, BATCH)
    fns = {name: (jax.jit(lambda x, f=f: jax.lax.fori_loop(0, 20000, lambda i, x: 0.5 * x + 0.5 * f(x) + 1e-3, x)),
                  x) for name, f in _forms().items()}
    cpu = _time_rounds(fns, repeat)
    return {name: float(np.median(v)) / 20000 / BATCH * 1e9 for name, v in cpu.items()}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--controller", default="proposed-revised")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    check_json_path(a.json)
    machine = machine_record()
    out = {"controller": a.controller, "preset": "paper",
           "evaluations_per_timing": {str(k): v for k, v in N_EVAL.items()}, "repeat": a.repeat,
           "statistic": "median of the rounds; cpu = process_time (all threads)",
           "rows": _field_rows(a.controller, a.repeat), "ns_per_f64_element": _elementwise(a.repeat),
           "machine": machine}
    emit(out, a.json)


if __name__ == "__main__":
    main()
