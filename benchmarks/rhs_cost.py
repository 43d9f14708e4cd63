"""What one evaluation of the closed loop's right-hand side costs, and what its powers cost.

    python benchmarks/rhs_cost.py [--controller proposed-revised] [--repeat 5] --json OUT

The right-hand side of `proposed-revised` on preset `paper` (the scaled, flat field
that `simulate` integrates) is evaluated in a `lax.fori_loop` (20 000 evaluations; 2 000 of the batch),
for one configuration (as `simulate` calls it) and vmapped over 64 (as `sweep`
does), in four forms of the same mathematics:

- `package`: the package as it is: the regularised odd power `z (z^2 + eps^2)^a`
  as `z exp(a log(z^2 + eps^2))`, the orifice's `dp (dp^2 + lam^2)^(-1/4)` as
  `dp rsqrt(sqrt(.))`, the observer's `delta^k` by multiplication;
- `pow`: the same three written with the general `pow` (`x ** a`), patched in;
- `batch of one`: the package's field evaluated as a vmapped batch of one state
  (not in the package: see `docs/benchmarks.md`);
- `pow, batch of one`: both.

The forms are compiled in this process and timed in turn (`--repeat` rounds, the
order alternating; CPU seconds of the process), with the count of `power`
operations and of fused kernels in each compiled field, and the largest relative
difference between the forms' values. A micro-benchmark of `pow`, `exp`, `log` and
a multiplication on f64[64] gives the cost per element.
"""

from __future__ import annotations

import argparse
import re
import time

import jax
import jax.numpy as jnp
import numpy as np
from _common import check_json_path, emit, machine_record

import ehsjax as ej
from ehsjax._core import _filter, _math, _observer
from ehsjax._loop import _continuous, _state
from ehsjax._plant import _ehs

N_EVAL = {1: 20000, 64: 2000}  # evaluations per timing, by batch size
BATCH = 64


def _pow_forms():
    """The three functions in their `pow` form (the form before the package's)."""

    def odd_power(z, iota, eps):
        return z * (z * z + eps * eps) ** (0.5 * (iota - 1.0))

    def signed_sqrt(dp, dp_lam):
        return dp * (dp * dp + dp_lam * dp_lam) ** (-0.25)

    def delta_powers(delta, n):
        return delta ** jnp.arange(1, n + 1, dtype=jnp.float64)

    return {(_filter, "odd_power"): odd_power, (_ehs, "signed_sqrt"): signed_sqrt,
            (_math, "odd_power"): odd_power, (_math, "signed_sqrt"): signed_sqrt,
            (_observer, "_delta_powers"): delta_powers}


def _as_batch_of_one(f):
    """`f(t, z, args)` evaluated as a vmapped batch of one `z`."""

    def batched(t, z, args):
        return jax.vmap(lambda zz: f(t, zz, args))(z[None])[0]

    return batched


def _batch_of_one_terms(pack):
    field, error_and_u, state = _SCALED_TERMS(pack)
    return _as_batch_of_one(field), _as_batch_of_one(error_and_u), state


_SCALED_TERMS = _continuous._scaled_terms
BATCH_OF_ONE = {(_continuous, "_scaled_terms"): _batch_of_one_terms}
"""The field evaluated as a vmapped batch of one state."""


def _loop(controller_name):
    plant = ej.ehs_preset("paper")
    ctrl = ej.make_controller(controller_name, plant)
    ref = ej.paper_reference()
    pack = _state.packing(plant, ctrl, ref, True)
    z0 = pack.scale(_state.initial(plant, ctrl, ref))
    field = _continuous._scaled_terms(pack)[0]
    return field, z0, (plant, ctrl, ref, pack.S)


def _compiled(field, z0, args, batch):
    """`(evaluate N_EVAL times, one evaluation, its input, op counts)`, compiled: the bare
    state for one configuration, a vmapped batch otherwise."""
    if batch == 1:
        zs, one = z0, (lambda z: field(0.3, z, args))
    else:
        zs = jnp.tile(z0[None], (batch, 1)) * (1.0 + 0.01 * jnp.arange(batch)[:, None] / batch)
        one = jax.vmap(lambda z: field(0.3, z, args))

    def many(zs):
        return jax.lax.fori_loop(0, N_EVAL[batch], lambda i, zs: zs + 1e-9 * one(zs), zs)

    hlo = jax.jit(one).lower(zs).compile().as_text()
    counts = {"power_ops": len(re.findall(r" power\(", hlo)),
              "fused_kernels": len(re.findall(r"= \S+ fusion\(", hlo[hlo.index("ENTRY"):]))}
    return jax.jit(many).lower(zs).compile(), jax.jit(one), zs, counts


def _build(forms, controller_name, batch):
    """Compile the field with `forms` patched in (empty: the package as it is)."""
    saved = {key: getattr(*key) for key in forms}
    try:
        for (mod, name), fn in forms.items():
            setattr(mod, name, fn)
        field, z0, args = _loop(controller_name)
        return _compiled(field, z0, args, batch)
    finally:
        for (mod, name), fn in saved.items():
            setattr(mod, name, fn)


def _time_rounds(builds, repeat):
    cpu = {k: [] for k in builds}
    for r in range(repeat):
        for k in (list(builds) if r % 2 == 0 else list(builds)[::-1]):
            many, _, zs, _ = builds[k]
            t0 = time.process_time()
            jax.block_until_ready(many(zs))
            cpu[k].append(time.process_time() - t0)
    return cpu


def _elementwise(repeat):
    x = jnp.linspace(0.1, 2.0, BATCH)
    a = jnp.asarray(0.777)
    fs = {"multiply": lambda x: x * a, "pow": lambda x: x**a, "exp(a log x)": lambda x: jnp.exp(a * jnp.log(x)),
          "exp": lambda x: jnp.exp(a * x), "log": lambda x: jnp.log(x) + a}
    out = {}
    for name, f in fs.items():
        g = jax.jit(lambda x, f=f: jax.lax.fori_loop(0, 20000, lambda i, x: 0.5 * x + 0.5 * f(x) + 1e-3, x))
        jax.block_until_ready(g(x))
        times = []
        for _ in range(repeat):
            t0 = time.process_time()
            jax.block_until_ready(g(x))
            times.append(time.process_time() - t0)
        out[name] = float(np.median(times)) / 20000 / BATCH * 1e9
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--controller", default="proposed-revised")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    check_json_path(a.json)
    machine = machine_record()
    rows = {}
    for batch in (1, BATCH):
        forms = {"package": {}, "pow": _pow_forms(), "batch of one": BATCH_OF_ONE,
                 "pow, batch of one": {**_pow_forms(), **BATCH_OF_ONE}}
        builds = {k: _build(f, a.controller, batch) for k, f in forms.items()}
        vals = {k: np.asarray(b[1](b[2])) for k, b in builds.items()}
        cpu = _time_rounds(builds, a.repeat)
        row = {k: {**builds[k][3], "cpu_s": cpu[k],
                   "cpu_us_per_config_eval": float(np.median(cpu[k])) / N_EVAL[batch] / batch * 1e6} for k in builds}
        row["max_rel_diff_from_pow"] = {k: float(np.max(np.abs(vals[k] - vals["pow"])
                                                       / np.maximum(np.abs(vals["pow"]), 1e-300))) for k in builds}
        row["over_pow"] = {k: row[k]["cpu_us_per_config_eval"] / row["pow"]["cpu_us_per_config_eval"] for k in builds}
        rows[f"batch_{batch}"] = row
    out = {"controller": a.controller, "preset": "paper",
           "evaluations_per_timing": {str(k): v for k, v in N_EVAL.items()}, "repeat": a.repeat,
           "statistic": "median of the rounds; cpu = process_time (all threads)", "rows": rows,
           "ns_per_f64_element": _elementwise(a.repeat), "machine": machine}
    emit(out, a.json)


if __name__ == "__main__":
    main()
