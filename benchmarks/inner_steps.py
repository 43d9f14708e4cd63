"""Does moving the adaptive stepping inside a diffrax solver pay? `BlockDopri8` against `diffrax.Dopri8`.

    python benchmarks/inner_steps.py [--t1 1.0] [--batch 64] [--repeat 3] [--json docs/inner_steps.json]

`diffrax.diffeqsolve` does bookkeeping per step (step-size control, saving, the
event, statistics). `BlockDopri8` below is a diffrax solver (a subclass of
`diffrax.AbstractSolver`, usable in any `diffeqsolve`) whose one step advances a
fixed block of time (1 ms) by a lean, error-controlled Dopri8 loop on the flat
state: diffrax's tableau, embedded error estimate and dense output, and the
integral step-size rule of `diffrax.PIDController` (safety 0.9, factors 0.2..10),
so the internal steps are the ones `Dopri8` + `PIDController` take, up to where a
block ends; save times on the block's nodes come from Dopri8's dense output.

Measured here, in one process, on `proposed-revised` (preset `paper`, the paper's
reference), the closed loop as one flat vector `z = y / S` (the package's own scales),
rtol = atol = 1e-9, the step capped at 4.6e-4 s (the package's stability cap for the
command filters), `(e, u)` saved every 1e-4 s: CPU microseconds per step of one
configuration and per configuration-step of a vmapped batch (gains kappa +-20 %,
seeded), for `diffrax.Dopri8` + `PIDController` and for `BlockDopri8` with its stages
in a `fori_loop` and written out (unrolled), plus the largest difference of the error
signal between the two solvers.
"""

from __future__ import annotations

import argparse
import time
from typing import ClassVar

import diffrax
import equinox as eqx
import equinox.internal as eqxi
import jax
import jax.numpy as jnp
import numpy as np
from _common import check_json_path, emit, log, machine_record
from diffrax._solver.dopri8 import _Dopri8Interpolation
from jax.flatten_util import ravel_pytree

import ehsjax as ej

_TABLEAU = diffrax.Dopri8.tableau
_STAGES = len(_TABLEAU.c) + 1  # 13 stages, the 14th is f(t1, y1) (first stage of the next step)


def _tableau_arrays():
    a = np.zeros((_STAGES, _STAGES))
    for i, row in enumerate(_TABLEAU.a_lower):
        a[i + 1, : len(row)] = row
    c = np.concatenate([[0.0], np.asarray(_TABLEAU.c)])
    b = np.zeros(_STAGES)
    b[: len(_TABLEAU.b_sol)] = _TABLEAU.b_sol
    e = np.zeros(_STAGES)
    e[: len(_TABLEAU.b_error)] = _TABLEAU.b_error
    dense = np.asarray(_Dopri8Interpolation.eval_coeffs)  # (14, 6): polynomial in theta per stage
    return a, c, b, e, dense


_A, _C, _B, _E, _DENSE = _tableau_arrays()
_DENSE_DERIV = np.stack([np.polyder(np.concatenate([row, [0.0]])) for row in _DENSE])  # d/dtheta of theta*p(theta)


def _dense_weights(theta):
    """Weights `w` (len(theta) x 14) with `y(t0 + theta h) = y0 + w @ K` (K = h f per stage)."""
    powers = theta[:, None] ** jnp.arange(_DENSE.shape[1] - 1, -1, -1)
    return (powers @ jnp.asarray(_DENSE).T) * theta[:, None]


def _dense_slopes(theta):
    """Weights `v` with `h y'(t0 + theta h) = v @ K`."""
    powers = theta[:, None] ** jnp.arange(_DENSE_DERIV.shape[1] - 1, -1, -1)
    return powers @ jnp.asarray(_DENSE_DERIV).T


def _combine(weights, ks):
    out = None
    for w, k in zip(weights, ks):
        if w != 0.0:
            out = float(w) * k if out is None else out + float(w) * k
    return out


class BlockInterpolation(diffrax.AbstractLocalInterpolation):
    """Dense output of one block: values and slopes at the block's nodes (each from the
    Dopri8 dense output of the internal step holding it), cubic Hermite in between."""

    t0: diffrax._custom_types.RealScalarLike
    t1: diffrax._custom_types.RealScalarLike
    ts: jax.Array
    ys: jax.Array
    fs: jax.Array

    def evaluate(self, t0, t1=None, left=True):
        del left
        if t1 is not None:
            return self.evaluate(t1) - self.evaluate(t0)
        return self._at(t0)

    def _at(self, t):
        m = self.ts.shape[0] - 1
        j = jnp.clip(jnp.searchsorted(self.ts, t, side="right") - 1, 0, m - 1)
        ta, tb = self.ts[j], self.ts[j + 1]
        h = tb - ta
        s = jnp.where(h > 0, (t - ta) / jnp.where(h > 0, h, 1.0), 0.0)
        h00 = (1 + 2 * s) * (1 - s) ** 2
        h10 = s * (1 - s) ** 2
        h01 = s**2 * (3 - 2 * s)
        h11 = s**2 * (s - 1)
        return h00 * self.ys[j] + h10 * h * self.fs[j] + h01 * self.ys[j + 1] + h11 * h * self.fs[j + 1]


class BlockDopri8(diffrax.AbstractSolver):
    """Dopri8 with error control inside each step: a diffrax solver for fixed outer steps.

    Use it with `diffrax.ConstantStepSize()` and `dt0` = the block length (e.g. 1e-3 s);
    every block `[t0, t1]` is integrated by adaptive Dopri8 steps (diffrax's tableau,
    embedded error estimate and dense output; integral step-size control on the RMS of
    `error / (atol + rtol max(|y0|, |y1|))`, exactly like `diffrax.PIDController`'s
    default), the last one shortened to end on `t1`; the step size carries over from
    block to block. Any `diffrax.SaveAt` works: values at `nodes + 1` equally spaced
    points per block come from Dopri8's 8th-order dense output of the internal step
    holding them, with cubic Hermite interpolation in between (choose the block length
    so that save times fall on nodes).

    **Arguments:**

    - `rtol`, `atol`: tolerances of the internal error control.
    - `dt0`: the first internal step [s].
    - `dtmax`: the largest internal step [s] (may be a traced scalar), or None.
    - `nodes`: dense-output intervals per block.
    - `block_steps`: internal steps (accepted and rejected) a block may take; a block
      that needs more ends the solve with `diffrax.RESULTS.dt_min_reached` (a stall),
      except before `stall_after` [s], where the solve needs them anyway and the
      budget is `max_steps` for the whole solve.
    - `max_steps`: internal steps of the whole solve; beyond, `max_steps_reached`.
    - `reverse`: "checkpointed" (default: reverse-mode differentiable, as diffrax's
      own loop) or "lax" (forward-mode only, e.g. `diffrax.ForwardMode`).

    The state is one flat floating vector (ehsjax's loops integrate `z = y / S` so).
    `diffeqsolve(...).stats` counts blocks; the internal steps are in the solver state
    (`SaveAt(solver_state=True)`: `(dt, internal steps, rejected steps)`).
    """

    rtol: float = eqx.field(static=True, default=1e-9)
    atol: float = eqx.field(static=True, default=1e-9)
    dt0: float = eqx.field(static=True, default=1e-7)
    dtmax: object = None
    nodes: int = eqx.field(static=True, default=10)
    block_steps: int = eqx.field(static=True, default=15_000)
    stall_after: float = eqx.field(static=True, default=1e-3)
    max_steps: int = eqx.field(static=True, default=4_096 * 1_024)
    reverse: str = eqx.field(static=True, default="checkpointed")
    unroll: bool = eqx.field(static=True, default=False)

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar = BlockInterpolation

    def __check_init__(self):
        for name in ("rtol", "atol", "dt0"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (0 < v < float("inf")):
                raise ValueError(f"BlockDopri8 {name} must be a finite number > 0; got {v!r}")
        for name in ("nodes", "block_steps", "max_steps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"BlockDopri8 {name} must be a positive integer; got {v!r}")
        if self.reverse not in ("checkpointed", "lax"):
            raise ValueError(f"BlockDopri8 reverse must be 'checkpointed' or 'lax'; got {self.reverse!r}")

    def order(self, terms):
        return 8

    def init(self, terms, t0, t1, y0, args):
        dtype = jnp.result_type(*jax.tree_util.tree_leaves(y0), float)
        return (jnp.asarray(self.dt0, dtype), jnp.asarray(0, jnp.int32), jnp.asarray(0, jnp.int32))

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        del made_jump
        z0 = y0
        if not (isinstance(z0, jax.Array) and z0.ndim == 1 and jnp.issubdtype(z0.dtype, jnp.floating)):
            raise ValueError(f"BlockDopri8 integrates one flat floating vector; got a state of type {type(y0)}"
                             f" with shape {getattr(y0, 'shape', None)}")
        dtype = z0.dtype

        def f(t, z):
            return terms.vf(t, z, args)

        node_t = t0 + (t1 - t0) * jnp.linspace(0.0, 1.0, self.nodes + 1, dtype=dtype)
        f0 = f(t0, z0)
        ys = jnp.zeros((self.nodes + 1, z0.shape[0]), dtype).at[0].set(z0)
        fs = jnp.zeros_like(ys).at[0].set(f0)
        h_cap = jnp.inf if self.dtmax is None else jnp.asarray(self.dtmax, dtype)
        h0, total0, rejected0 = solver_state
        count_limit = jnp.where(t0 < self.stall_after, self.max_steps, self.block_steps)

        def cond(carry):
            t, z, _, _, count, total, _, _, _, bad = carry
            return (t < t1) & (count < count_limit) & (total < self.max_steps) & ~bad

        def body(carry):
            t, z, fz, h, count, total, rejected, ys, fs, bad = carry
            h_full = jnp.minimum(h, h_cap)
            remaining = t1 - t
            clipped = h_full >= remaining
            dt = jnp.where(clipped, remaining, h_full)
            if self.unroll:
                ks = [dt * fz]
                for i in range(1, _STAGES - 1):
                    zi = z
                    for j in range(i):
                        if _A[i, j] != 0.0:
                            zi = zi + float(_A[i, j]) * ks[j]
                    ks.append(dt * f(t + float(_C[i]) * dt, zi))
                K = jnp.stack(ks + [jnp.zeros_like(z)])
            else:
                A = jnp.asarray(_A, dtype)
                C = jnp.asarray(_C, dtype)
                K0 = jnp.zeros((_STAGES, z.shape[0]), dtype).at[0].set(dt * fz)

                def stage(i, K):
                    return K.at[i].set(dt * f(t + C[i] * dt, z + A[i] @ K))

                K = jax.lax.fori_loop(1, _STAGES - 1, stage, K0)
            z1 = z + jnp.asarray(_B, dtype) @ K
            err = jnp.asarray(_E, dtype) @ K
            f1 = f(t + dt, z1)
            K = K.at[_STAGES - 1].set(dt * f1)
            nan = ~jnp.all(jnp.isfinite(z1))
            scale = self.atol + self.rtol * jnp.maximum(jnp.abs(z), jnp.abs(jnp.where(nan, z, z1)))
            ratio = jnp.sqrt(jnp.mean((err / scale) ** 2))
            accept = (ratio < 1) & ~nan
            inv = jnp.where(jnp.isfinite(ratio) & (ratio > 0), 1 / ratio, jnp.where(ratio == 0, jnp.inf, 0.0))
            factor = jnp.clip(0.9 * inv ** (1 / 8), jnp.where(accept, 1.0, 0.2), jnp.where(accept, 10.0, 0.9))
            factor = jnp.where(jnp.isnan(factor), 0.2, factor)
            h_next = dt * factor
            h_next = jnp.where(accept & clipped, jnp.maximum(h_next, h_full), h_next)
            # Nodes inside this step: Dopri8's dense output.
            theta = (node_t - t) / dt
            inside = accept & (node_t > t) & ((node_t <= t + dt) | (clipped & (node_t <= t1)))
            theta = jnp.clip(theta, 0.0, 1.0)
            ys = jnp.where(inside[:, None], z + _dense_weights(theta) @ K, ys)
            fs = jnp.where(inside[:, None], (_dense_slopes(theta) @ K) / dt, fs)
            t_new = jnp.where(accept, jnp.where(clipped, t1, t + dt), t)
            z = jnp.where(accept, z1, z)
            fz = jnp.where(accept, f1, fz)
            h_next = jax.lax.stop_gradient(h_next)
            bad = ~jnp.isfinite(h_next) | (h_next <= 0)
            return (t_new, z, fz, h_next, count + 1, total + 1, rejected + jnp.where(accept, 0, 1), ys, fs, bad)

        init = (jnp.asarray(t0, dtype), z0, f0, h0, jnp.asarray(0, jnp.int32), total0, rejected0, ys, fs,
                jnp.asarray(False))
        if self.reverse == "lax":
            out = jax.lax.while_loop(cond, body, init)
        else:
            out = eqxi.while_loop(cond, body, init, max_steps=self.max_steps, kind="checkpointed",
                                  checkpoints=64)
        t_end, z1, _, h1, count, total, rejected, ys, fs, bad = out
        ys = ys.at[-1].set(z1)
        done = t_end >= t1
        R = diffrax.RESULTS
        result = R.where(done, R.successful,
                         R.where(total >= self.max_steps, R.max_steps_reached,
                                 R.where(bad, R.internal_error, R.dt_min_reached)))
        dense_info = dict(ts=node_t, ys=ys, fs=fs)
        return z1, None, dense_info, (h1, total, rejected), result


# ---- the measurement ---------------------------------------------------------------------
CAP = 4.6e-4  # s: 0.9 x Dopri8's real-axis stability limit 5.16 / the command filters' 1e4 1/s
METRIC_DT = 1e-4
BLOCK = 1e-3


def loop_problem(t1):
    plant, ctrl, ref = ej.ehs_preset("paper"), ej.make_controller("proposed-revised"), ej.paper_reference()
    y0 = (plant.initial_state(), ctrl.init(plant, ref))
    S = ravel_pytree((plant.state_scale(), ctrl.state_scale(plant, ref)))[0]
    unravel = ravel_pytree(y0)[1]

    def field(t, z, args):
        c = args
        return ravel_pytree(ej.vector_field(t, unravel(z * S), (plant, c, ref)))[0] / S

    def error_and_u(t, z, args):
        c = args
        xp, cs = unravel(z * S)
        u, _ = c(t, xp, cs, plant, ref)
        return jnp.stack([plant.to_strict_feedback(xp)[0] - ref(t)[0], u])

    def z0_of(c):
        return ravel_pytree((plant.initial_state(), c.init(plant, ref)))[0] / S

    ts = jnp.asarray(np.round(np.arange(0.0, t1 + METRIC_DT / 2, METRIC_DT), 12))
    return ctrl, field, error_and_u, z0_of, ts


def runner(variant, t1, batch):
    ctrl, field, error_and_u, z0_of, ts = loop_problem(t1)
    if variant == "diffrax Dopri8 + PIDController":
        solver, ssc, dt0, max_steps = diffrax.Dopri8(), diffrax.PIDController(rtol=1e-9, atol=1e-9, dtmax=CAP), 1e-7, \
            int(250_000 * t1) + 400_000
    else:
        solver = BlockDopri8(rtol=1e-9, atol=1e-9, dtmax=CAP, nodes=int(round(BLOCK / METRIC_DT)), reverse="lax",
                             unroll=variant.endswith("unrolled"))
        ssc, dt0, max_steps = diffrax.ConstantStepSize(), BLOCK, int(np.ceil(t1 / BLOCK)) + 4
    blocks = isinstance(solver, BlockDopri8)
    saveat = diffrax.SaveAt(subs=[diffrax.SubSaveAt(ts=ts, fn=error_and_u)], solver_state=blocks)

    def one(kappa):
        c = eqx.tree_at(lambda c: c.kappa, ctrl, kappa)
        sol = diffrax.diffeqsolve(diffrax.ODETerm(field), solver, 0.0, t1, dt0, z0_of(c), c, saveat=saveat,
                                  stepsize_controller=ssc, max_steps=max_steps, throw=False)
        steps = sol.solver_state[1] if blocks else sol.stats["num_steps"]
        return sol.ys[0], steps, sol.result == diffrax.RESULTS.successful

    rng = np.random.default_rng(0)
    kappas = jnp.asarray(np.asarray(ctrl.kappa) * rng.uniform(0.8, 1.2, size=(batch, len(ctrl.kappa))))
    f = jax.jit(jax.vmap(one)) if batch > 1 else jax.jit(one)
    arg = kappas if batch > 1 else jnp.asarray(ctrl.kappa)
    return lambda: f(arg)


def measure(t1, batch, repeat):
    variants = ["diffrax Dopri8 + PIDController", "BlockDopri8, stages in a fori_loop", "BlockDopri8, stages unrolled"]
    fns = {v: runner(v, t1, batch) for v in variants}
    first, cpu, out = {}, {v: [] for v in variants}, {}
    for v, f in fns.items():
        t = time.perf_counter()
        out[v] = jax.block_until_ready(f())
        first[v] = time.perf_counter() - t
        log(f"  batch {batch}: {v}: first call {first[v]:.1f} s")
    for _ in range(repeat):
        for v, f in fns.items():
            c = time.process_time()
            jax.block_until_ready(f())
            cpu[v].append(time.process_time() - c)
    base = np.asarray(out[variants[0]][0])
    rows = {}
    for v in variants:
        em, steps, ok = (np.asarray(a) for a in out[v])
        n_steps = int(np.sum(steps))
        best = min(cpu[v])
        rows[v] = {"steps_total": n_steps, "all_successful": bool(np.all(ok)), "cpu_s_best": best,
                   "first_call_s": first[v], "cpu_us_per_config_step": 1e6 * best / n_steps,
                   "cpu_ms_per_config": 1e3 * best / batch,
                   "max_abs_error_signal_difference_m": float(np.max(np.abs(em[..., 0] - base[..., 0])))}
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--t1", type=float, default=1.0)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    check_json_path(a.json)
    doc = {"what": "BlockDopri8 (adaptive Dopri8 inside fixed 1 ms diffrax steps) against diffrax.Dopri8 + "
                   "PIDController on the same flat scaled closed loop",
           "loop": "proposed-revised, preset paper, paper reference", "t1_s": a.t1, "rtol": 1e-9, "atol": 1e-9,
           "step_cap_s": CAP, "metric_dt_s": METRIC_DT, "block_s": BLOCK,
           "timing": f"CPU seconds (process_time, all threads), best of {a.repeat} interleaved warm rounds",
           "machine": machine_record()}
    log("one configuration")
    doc["one_configuration"] = measure(a.t1, 1, a.repeat)
    log(f"batch of {a.batch}")
    doc[f"batch_{a.batch}"] = measure(a.t1, a.batch, a.repeat)
    emit(doc, a.json)


if __name__ == "__main__":
    main()
