"""Gradients of a loop's metric-grid samples by its continuous adjoint.

Reverse mode through an adaptive solve retraces every stage of every step backwards.
`ExponentialAdjoint` instead takes the forward solve's states at the metric grid and at
the two Gauss points of each interval of a node grid no coarser than `dt` between them,
and solves the loop's adjoint equations backwards on that grid, linearised along the
forward trajectory:

    lambda' = -(df/dz)^T lambda,   mu' = -(df/dtheta)^T lambda,

with `df/dz` and `df/dtheta` averaged over each interval by the two-point Gauss rule
and the average frozen there: each interval's propagator is one matrix exponential, so
the loop's stiff modes decay as they do, at any step. The cost's sensitivity to each
sample is added to `lambda` as a jump where the sample was taken. The gradient is
`mu(0) + lambda(0)^T dz0/dtheta` plus the samples' direct dependence on `theta`.

The Jacobians at the Gauss points and the exponentials of the intervals are computed as
one batch per block of `block` intervals, the blocks in sequence from the end, so that
their memory does not grow with the horizon; within a block only the matrix-vector
products run in sequence. The answer
approximates the exact gradient of the loop, not the gradient of the solver's
arithmetic: its error falls with `dt` (where the Jacobians vary smoothly, as its square)
and is checked against central differences and reverse mode in the tests.
"""

from __future__ import annotations

import math
from typing import Any

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._loop._continuous import loop_code, scaled_terms, solve_loop
from .._loop._options import Options
from .._loop._state import initial, packing
from ._params import configure


class ExponentialAdjoint(eqx.Module):
    """Gradient of a rollout's metric-grid samples by the loop's continuous adjoint,
    solved backwards by exponential steps of at most `dt` seconds between the samples,
    each with the Jacobians averaged over its two Gauss points
    (see [Benchmarks](benchmarks.md#the-loops-continuous-adjoint)). [`tune`][ehsjax.tune]'s
    default gradient; pass it as `adjoint=` to `tune` (another `dt` or `block`) or to
    `ehsjax.lowlevel.rollout_terms`.

    - `dt`: the longest adjoint step [s] (default 2.5e-4; the error of the gradient
      falls as `dt^2`).
    - `block`: how many adjoint steps have their Jacobians and exponentials computed at
      once in the backward pass (default 64). Their memory grows with it, not with the
      horizon (the states kept at the Gauss points still do); the gradient does not
      depend on it.
    """

    dt: float = 2.5e-4
    block: int = eqx.field(static=True, default=64)

    def __check_init__(self):
        if isinstance(self.dt, bool) or not isinstance(self.dt, int | float) or not (
                math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"ExponentialAdjoint dt must be a finite number > 0 [s]; got dt={self.dt!r}")
        if isinstance(self.block, bool) or not isinstance(self.block, int | np.integer) or self.block < 1:
            raise ValueError(f"ExponentialAdjoint block must be an integer >= 1; got block={self.block!r}")

    def describe(self) -> str:
        return (f"continuous adjoint linearised along the forward solve, exponential steps of at most {self.dt:g} s "
                "between the metric samples (Jacobians averaged over two Gauss points each), "
                f"backward in blocks of {self.block}")


def _nodes(ts, dt: float):
    """The adjoint's node grid: 0, every sample time and an even split of each gap into
    steps no longer than `dt`. Returns `(nodes, the two Gauss points of each interval,
    index of each sample)`."""
    try:
        ts = np.asarray(ts, dtype=np.float64)
    except (TypeError, jax.errors.ConcretizationTypeError) as err:
        raise ValueError("ExponentialAdjoint needs the sample times as concrete values, not traced ones") from err
    if ts.ndim != 1 or ts.size == 0 or ts[0] < 0 or np.any(np.diff(ts) <= 0):
        raise ValueError("ExponentialAdjoint needs increasing sample times >= 0")
    edges = np.concatenate([[0.0], ts]) if ts[0] > 0 else ts
    pieces = [edges[:1]]
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        m = max(1, math.ceil((b - a) / dt - 1e-9))
        pieces.append(np.linspace(a, b, m + 1)[1:])
    nodes = np.concatenate(pieces)
    idx = np.searchsorted(nodes, ts)
    mid, half = 0.5 * (nodes[1:] + nodes[:-1]), 0.5 * np.diff(nodes)
    gauss = np.stack([mid - half / math.sqrt(3.0), mid + half / math.sqrt(3.0)], axis=1).ravel()
    return nodes, gauss, idx


def _balancing(m, sweeps: int = 8):
    """A diagonal `d` (powers of 2, so that scaling by it is exact) shared by the batch
    `m` (K, n, n), such that `m_ij d_j / d_i` has about equal off-diagonal row and column
    sums in `max_K |m|`: Osborne's balancing, all indices updated at once in each sweep.
    The loop's Jacobians in the scaled state are far from balanced (1-norm ~3e4 times
    their spectral radius); balanced, their exponentials need fewer squarings (17 -> 4 for
    `proposed-revised`)."""
    n = m.shape[-1]
    a0 = jnp.max(jnp.abs(m), axis=0) * (1.0 - jnp.eye(n, dtype=m.dtype))
    log_d = jnp.zeros(n, m.dtype)
    for _ in range(sweeps):
        d = 2.0 ** log_d
        a = a0 * d[None, :] / d[:, None]
        col, row = jnp.sum(a, axis=0), jnp.sum(a, axis=1)
        ok = (col > 0) & (row > 0)
        step = jnp.round(0.5 * jnp.log2(jnp.where(ok, row, 1.0) / jnp.where(ok, col, 1.0)))
        log_d = log_d + jnp.where(ok & jnp.isfinite(step), step, 0.0)
    return 2.0 ** log_d


def _expm(m, c):
    """`exp([[m, 0], [c, 0]]) = [[e, 0], [f, I]]` for batches `m` (K, n, n) and `c` (K, k, n):
    `(e, f)`. The augmented matrix is first balanced by the similarity `diag(1/d, g)`
    (`_balancing`'s `d` for `m`, `g` scaling each row of `c` to about `1/n`), then scaled
    to 1-norm <= 1; there a degree-12 Taylor polynomial (Paterson-Stockmeyer) gives
    `phi = (exp(m) - I) / m`, with `e = I + m phi` and `f = c phi`, which are then squared
    back (`[[e, 0], [f, I]]^2 = [[e^2, 0], [f e + f, I]]`), each as often as it needs,
    and the balancing undone."""
    d = _balancing(m)
    m = m * d[None, None, :] / d[None, :, None]
    c = c * d[None, None, :]
    big = jnp.max(jnp.abs(c), axis=(0, 2))
    g = jnp.where(big > 0, 2.0 ** -jnp.round(jnp.log2(jnp.where(big > 0, big, 1.0) * m.shape[-1])), 1.0)
    c = c * g[None, :, None]
    norm = jnp.maximum(jnp.max(jnp.sum(jnp.abs(m), axis=-2), axis=-1), jnp.max(jnp.sum(jnp.abs(c), axis=-2), axis=-1))
    squarings = jnp.maximum(0.0, jnp.ceil(jnp.log2(jnp.maximum(norm, 1e-300))))
    squarings = jnp.where(jnp.isfinite(squarings), squarings, 0.0)
    scale = (2.0 ** -squarings)[:, None, None]
    m, c = m * scale, c * scale
    eye = jnp.eye(m.shape[-1], dtype=m.dtype)
    m2 = m @ m
    m3 = m2 @ m
    m4 = m2 @ m2
    coef = [1.0 / math.factorial(j + 1) for j in range(13)]

    def block(k):
        return coef[k] * eye + coef[k + 1] * m + coef[k + 2] * m2 + coef[k + 3] * m3

    phi = block(0) + m4 @ (block(4) + m4 @ (block(8) + coef[12] * m4))
    e, f = eye + m @ phi, c @ phi

    def square(carry):
        i, e, f = carry
        on = (i < squarings)[:, None, None]
        return i + 1.0, jnp.where(on, e @ e, e), jnp.where(on, f @ e + f, f)

    _, e, f = jax.lax.while_loop(lambda carry: carry[0] < jnp.max(squarings), square, (0.0, e, f))
    return e * d[None, :, None] / d[None, None, :], f / g[None, :, None] / d[None, None, :]


def adjoint_rollout(plant, controller, addresses, values, reference, t1, ts, options: Options,
                    adjoint: ExponentialAdjoint):
    """`(em, code)` of one rollout with `values` set at `addresses`, as `rollout` gives
    them on the sample times `ts` (concrete), differentiable in `values` by
    `adjoint`'s continuous adjoint."""
    nodes, gauss, idx = _nodes(ts, adjoint.dt)
    ts, nodes_j, gauss_j = (jnp.asarray(a) for a in (np.asarray(ts, np.float64), nodes, gauss))
    h = jnp.diff(nodes_j)
    return _samples(values, (plant, controller, addresses, reference, t1, ts, gauss_j, h, idx, adjoint.block, options))


def _parts(values, rest):
    plant, controller, addresses, reference, *_, options = rest
    p, c = configure(plant, controller, addresses, values)
    pack = packing(p, c, reference, options.solver.scaled)
    args = (p, c, reference, pack.S)
    field, error_and_u, _ = scaled_terms(pack)
    return p, c, pack, args, field, error_and_u


def _initial_scaled(values, rest):
    p, c, pack, *_ = _parts(values, rest)
    return pack.scale(initial(p, c, rest[3]))


def _forward(values, rest):
    plant, controller, addresses, reference, t1, ts, gauss, h, idx, _, options = rest
    p, c = configure(plant, controller, addresses, values)

    def subs(error_and_u, state):
        keep = lambda t, z, args: z  # noqa: E731  (the flat scaled state itself)
        return [diffrax.SubSaveAt(ts=ts, fn=keep), diffrax.SubSaveAt(ts=gauss, fn=keep)]

    sol, _ = solve_loop(p, c, reference, t1, subs, options)
    zs, zm = sol.ys
    em = _samples_of(values, rest, zs)
    return (em, loop_code(sol, em, options)), (zs, zm)


def _samples_of(values, rest, zs):
    ts = rest[5]
    *_, args, _, error_and_u = _parts(values, rest)
    return jax.vmap(lambda t, z: error_and_u(t, z, args))(ts, zs)


@eqx.filter_custom_vjp
def _samples(values, rest):
    return _forward(values, rest)[0]


@_samples.def_fwd
def _samples_fwd(perturbed, values, rest):
    return _forward(values, rest)


@_samples.def_bwd
def _samples_bwd(residuals, cotangent, perturbed, values, rest):
    zs, zm = residuals
    g_em = cotangent[0]
    g_em = jnp.zeros_like(zs[:, :2]) if g_em is None else g_em
    gauss, h, idx, size = rest[6:10]
    n, k = zs.shape[1], values.shape[0]
    # the samples' own sensitivities: a jump of lambda at each sample, and theta's direct part
    _, vjp = jax.vjp(lambda zz, vv: _samples_of(vv, rest, zz), zs, values)
    jump, direct = vjp(g_em)
    # theta's columns in relative units, so that the augmented matrices are well scaled
    d = jnp.where(values != 0, jnp.abs(values), 1.0)

    def field(z, rel, t):
        *_, args, f, _ = _parts(values + d * rel, rest)
        return f(t, z, args)

    def generator(t, z):
        a = jax.jacfwd(field, argnums=0)(z, jnp.zeros(k), t)
        b = jax.jacfwd(field, argnums=1)(z, jnp.zeros(k), t)
        return a.T, b.T

    # Backwards block by block: each block's Jacobians and exponentials as one batch, so
    # that memory grows with `block`, not with the horizon. The front is padded with empty
    # intervals (h = 0: identity propagators, no jump).
    jumps = jnp.zeros((h.shape[0] + 1, n), zs.dtype).at[idx].set(jump)
    size = min(size, h.shape[0])
    blocks = -(-h.shape[0] // size)
    pad = blocks * size - h.shape[0]
    h_b = jnp.concatenate([jnp.zeros(pad, h.dtype), h]).reshape(blocks, -1)
    t_b = jnp.concatenate([jnp.zeros(2 * pad, gauss.dtype), gauss]).reshape(blocks, -1)
    z_b = jnp.concatenate([jnp.broadcast_to(zm[:1], (2 * pad, n)), zm]).reshape(blocks, -1, n)
    j_b = jnp.concatenate([jnp.zeros((pad, n), zs.dtype), jumps[:-1]]).reshape(blocks, -1, n)

    def block(s, inputs):
        h, t, z, j = inputs
        m, c = jax.vmap(generator)(t, z)
        m = 0.5 * (m[0::2] + m[1::2])  # the two-point Gauss rule over each interval
        c = 0.5 * (c[0::2] + c[1::2])
        e, f = _expm(h[:, None, None] * m, h[:, None, None] * c)
        return jax.lax.scan(back, s, (e, f, j), reverse=True)[0], None

    def back(s, inputs):
        lam, mu = s
        e, f, j = inputs
        return (e @ lam + j, mu + f @ lam), None

    (lam0, mu0), _ = jax.lax.scan(block, (jumps[-1], jnp.zeros(k, zs.dtype)), (h_b, t_b, z_b, j_b), reverse=True)
    mu0 = mu0 / d
    _, vjp0 = jax.vjp(lambda vv: _initial_scaled(vv, rest), values)
    return mu0 + direct + vjp0(lam0)[0]


def describe_adjoint(adjoint: Any) -> str:
    """How a tuning gradient is obtained, for a result's `meta`."""
    if isinstance(adjoint, ExponentialAdjoint):
        return adjoint.describe()
    name = type(adjoint).__name__ if adjoint is not None else "RecursiveCheckpointAdjoint"
    return f"reverse mode through the solver (diffrax.{name})"
