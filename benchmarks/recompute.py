"""Why the batch-of-one form of the loop's field gave wrong reverse-mode gradients, and
what it costs once made safe.

    python benchmarks/recompute.py [--repeat 3] [--batch 16] --json OUT

Reverse mode through an adaptive `diffrax.diffeqsolve` (`RecursiveCheckpointAdjoint`)
stores some steps and recomputes the others from them in the backward pass. The
adaptive step-size controller turns the last bit of a state into an accept or reject
decision, so the gradient is that of the forward run only when the recomputed steps
are bit-equal to the forward ones. The script checks this for six forms of the same
field (`step_cost.flat_loop`, public names only):

- `as is`: the flat scaled field on the bare state (rank-0 scalars);
- `batch of one`: the same, evaluated as a vmapped batch of one state (fewer fused
  kernels for one configuration, see `rhs_cost.py`);
- `batch of one + barriers`: the same behind `jax.lax.optimization_barrier` on its
  inputs and output, so that XLA cannot fuse it differently into the different
  programs (the forward solve, the value-and-gradient solve, the recomputation);
- `batch of one, JVP as is`: the batch of one, with a custom JVP that differentiates
  the field as it is (so that only undifferentiated evaluations take the batch form);
- `batch of one, tanh through exp` and `as is, tanh through exp`: both forms with
  `jax.numpy.tanh` (the plant's friction `b2 tanh(b3 v)`) written as
  `1 - 2 / (exp(2x) + 1)` while they are traced: which operation's bits change
  between the programs.

Part 1, PID on preset `paper` over 0.5 s (Dopri8, PID step-size control at
rtol = atol = 1e-11 on the scaled states, max_steps 525 000 as `simulate` sets for
0.5 s): the tuning cost `log(mean e^2 over [0.25, 0.5] s)` on a 5e-4 s grid, in the
gains (Kp, Ki, Kd). For each form: the cost from the forward program and from the
value-and-gradient program (equal bits or not), the steps, the reverse-mode gradient
with the default checkpoints and with 20 and 4096, and its largest relative error
against central differences (relative step 1e-4) of that form's forward program.

Part 2, `proposed-revised` over 1 s (Dopri8 at the default rtol = atol = 1e-9, no
step cap or stall check): CPU seconds of one forward run, of the reverse-mode
gradient in the 7 gains, and per configuration of a vmapped batch of `--batch` on one
device, for each form, best of `--repeat` interleaved rounds.
"""

from __future__ import annotations

import argparse
import contextlib
import time

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from _common import SWEPT, check_json_path, emit, machine_record, make_loop, sample_gains
from step_cost import flat_loop

from ehsjax.lowlevel import configure, resolve


# Each form maps the field `f(t, z, v)` (`v`: the gains) to another of the same signature.
def _batch_of_one(field):
    return lambda t, z, v: jax.vmap(lambda zz: field(t, zz, v))(z[None])[0]


def _with_barriers(field):
    def fenced(t, z, v):
        t, z = jax.lax.optimization_barrier((t, z))
        return jax.lax.optimization_barrier(field(t, z, v))

    return fenced


def _batch_of_one_undifferentiated(field):
    """The batch of one where it is not differentiated; its derivatives (a custom JVP)
    those of the field as it is."""
    fast = _batch_of_one(field)

    @jax.custom_jvp
    def g(t, z, v):
        return fast(t, z, v)

    @g.defjvp
    def g_jvp(primals, tangents):
        return jax.jvp(field, primals, tangents)

    return g


FORMS = {
    "as is": lambda f: f,
    "batch of one": _batch_of_one,
    "batch of one + barriers": lambda f: _with_barriers(_batch_of_one(f)),
    "batch of one, JVP as is": _batch_of_one_undifferentiated,
    "batch of one, tanh through exp": _batch_of_one,
    "as is, tanh through exp": lambda f: f,
}
TANH_THROUGH_EXP = ("batch of one, tanh through exp", "as is, tanh through exp")


def _tanh_through_exp(x):
    """`tanh x = 1 - 2 / (exp(2x) + 1)`; beyond |x| = 20 it is +-1 to the last bit."""
    return 1.0 - 2.0 / (jnp.exp(2.0 * jnp.clip(x, -20.0, 20.0)) + 1.0)


@contextlib.contextmanager
def _traced_as(form):
    """While `form`'s functions are traced: for the forms that ask for it, `jax.numpy.tanh`
    (the plant's friction `b2 tanh(b3 v)` looks it up then) written through `exp`."""
    if form not in TANH_THROUGH_EXP:
        yield
        return
    saved = jnp.tanh
    jnp.tanh = _tanh_through_exp
    try:
        yield
    finally:
        jnp.tanh = saved


def _cost_fn(loop, names, t1, rtol, form, max_steps, checkpoints=None):
    """`v -> (log mean e^2 over [t1/2, t1], steps)` of `loop` with gains `names = v`."""
    plant, controller, reference = make_loop(loop)
    ts = jnp.linspace(0.0, t1, int(round(t1 / 5e-4)) + 1)
    steady = ts >= t1 / 2

    where = resolve(plant, controller, names)

    def field(t, z, v):  # the gains as an explicit argument (a custom JVP cannot close over them)
        return flat_loop(*configure(plant, controller, where, v), reference)[1](t, z)

    f = FORMS[form](field)

    def cost(v):
        z0, _, e_and_u, _ = flat_loop(*configure(plant, controller, where, v), reference)
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(f), diffrax.Dopri8(), 0.0, t1, 1e-7, z0, args=v,
            saveat=diffrax.SaveAt(ts=ts, fn=lambda t, z, args: e_and_u(t, z)),
            stepsize_controller=diffrax.PIDController(rtol=rtol, atol=rtol), max_steps=max_steps, throw=False,
            adjoint=diffrax.RecursiveCheckpointAdjoint(checkpoints=checkpoints))
        e = sol.ys[:, 0]
        return jnp.log(jnp.sum(jnp.where(steady, e * e, 0.0)) / jnp.sum(steady)), sol.stats["num_steps"]

    return cost, controller


def _scalar_gains(controller, names):
    return jnp.array([float(controller.gains()[n]) for n in names])


def part1(checkpoint_settings):
    names, t1 = SWEPT["pid"], 0.5
    rows = {}
    for form in FORMS:
        with _traced_as(form):
            rows[form] = _part1_form(form, names, t1, checkpoint_settings)
        log_rows(form, rows[form])
    return {"loop": "pid", "preset": "paper", "t1": t1, "gains": names,
            "solver": "dopri8, PIDController rtol = atol = 1e-11 on scaled states, max_steps 525000",
            "cost": "log(mean e^2 over [t1/2, t1]) on a 5e-4 s grid", "forms": rows}


def _part1_form(form, names, t1, checkpoint_settings):
    """One form's row of part 1: the forward value and steps, central differences, and the gradient and its
    value at each checkpoint setting."""
    cost, controller = _cost_fn("pid", names, t1, 1e-11, form, 525_000)
    v = _scalar_gains(controller, names)
    forward = jax.jit(cost)
    value, steps = forward(v)
    fd = []
    for i in range(len(names)):
        h = 1e-4 * abs(float(v[i]))
        dv = jnp.zeros_like(v).at[i].set(h)
        fd.append(float((forward(v + dv)[0] - forward(v - dv)[0]) / (2 * h)))
    fd = np.array(fd)
    grads = {}
    for k in checkpoint_settings:
        ck = None if k == "default" else int(k)
        ck_cost, _ = _cost_fn("pid", names, t1, 1e-11, form, 525_000, ck)
        (val_in_grad, _), g = jax.jit(jax.value_and_grad(ck_cost, has_aux=True))(v)
        g = np.asarray(g)
        grads[k] = {"gradient": g.tolist(), "value": float(val_in_grad),
                    "max_rel_error_vs_fd": float(np.max(np.abs(g - fd) / np.abs(fd)))}
    return {"value_forward": float(value), "steps": int(steps), "central_differences": fd.tolist(),
            "value_in_value_and_grad_equal_bits": all(grads[k]["value"] == float(value) for k in grads),
            "gradients": grads}


def log_rows(form, row):
    print(f"{form}: value {row['value_forward']:.17g}, {row['steps']} steps, value in value_and_grad equal bits: "
          f"{row['value_in_value_and_grad_equal_bits']}", flush=True)
    for k, g in row["gradients"].items():
        print(f"   checkpoints {k}: gradient {np.array(g['gradient'])}, max rel error vs FD "
              f"{g['max_rel_error_vs_fd']:.2e}", flush=True)


def part2(repeat, batch):
    names, t1 = SWEPT["proposed-revised"], 1.0
    fns = {}
    for form in FORMS:
        cost, controller = _cost_fn("proposed-revised", names, t1, 1e-9, form, 650_000)
        v = _scalar_gains(controller, names)
        gains = sample_gains(controller, names, batch, seed=0)
        vb = jnp.stack([jnp.asarray(gains[n]) for n in names], axis=1)
        single = jax.jit(lambda v, cost=cost: cost(v)[0])
        grad = jax.jit(jax.grad(lambda v, cost=cost: cost(v)[0]))
        batched = jax.jit(jax.vmap(lambda v, cost=cost: cost(v)[0]))
        t = time.perf_counter()
        with _traced_as(form):  # compiled here; the timed calls below reuse the compiled code
            jax.block_until_ready((single(v), grad(v), batched(vb)))
        print(f"{form}: compiled and first calls in {time.perf_counter() - t:.1f} s", flush=True)
        fns[form] = [(single, v, 1), (grad, v, 1), (batched, vb, batch)]
    cpu = {form: [[], [], []] for form in fns}
    for r in range(repeat):
        order = list(fns) if r % 2 == 0 else list(reversed(fns))
        for form in order:
            for j, (fn, arg, n) in enumerate(fns[form]):
                c = time.process_time()
                jax.block_until_ready(fn(arg))
                cpu[form][j].append((time.process_time() - c) / n)
    rows = {}
    for form in fns:
        best = [min(x) for x in cpu[form]]
        rows[form] = {"forward_cpu_s": best[0], "gradient_cpu_s": best[1], "batched_per_config_cpu_s": best[2],
                      "rounds": cpu[form]}
        print(f"{form}: forward {best[0]:.3f}, reverse gradient {best[1]:.3f}, per configuration of {batch} "
              f"{best[2]:.4f} CPU s", flush=True)
    return {"loop": "proposed-revised", "preset": "paper", "t1": t1, "gains": names, "batch": batch,
            "solver": "dopri8, PIDController rtol = atol = 1e-9 on scaled states (no step cap, no stall check)",
            "timing": f"CPU seconds (process_time), best of {repeat} interleaved rounds", "forms": rows}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    check_json_path(a.json)
    out = {"machine": machine_record()}
    t = time.perf_counter()
    out["recomputation"] = part1(["default", "20", "4096"])
    out["cost"] = part2(a.repeat, a.batch)
    out["wall_s"] = time.perf_counter() - t
    emit(out, a.json)


if __name__ == "__main__":
    main()
