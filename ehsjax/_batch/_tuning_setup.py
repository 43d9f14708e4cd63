"""What `tune`, `tune_robust` and `ehsjax tune` share: the gains' constraints, the
optimiser and the rules of an iteration.

Gains are tuned as `gain = bound + exp(w)`, so the box conditions of (72) hold at
every iterate. Adam (optax) moves `w`, with global-norm clipping at 1, and a step
whose cost or gradient is not finite is rejected. After a rejected step a start backs
off halfway towards its best point so far; an update that gives non-finite gains (or
gains on their bound) stops the run, keeping the best finite iterate.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from .._loop._options import Bounds
from ._params import Address, resolve


# ---- constraints by reparametrisation --------------------------------------------------
def lower_bound(name: str, controller) -> tuple[float, str]:
    """The open lower bound the gain `name` of `controller` must keep, and why.

    `kappa_k > 1` and `2 omega_k - 7 - iota > 0` (with the controller's `iota`) are
    conditions of (72) (the second only at steps with an unknown part), `lambda_k > 0`
    too; every other gain (a user's controller's included) is kept positive. The name
    is read by the controller's own gain addressing (`theta02` is `theta0` at step 2).
    Returned as `(bound, reason)`; every iterate is `bound + exp(w)`.
    """
    field, _ = controller.gain_address(name)
    pub = controller.gain_alias.get(field, field)
    if pub == "kappa":
        return 1.0, "kappa_k > 1 (72)"
    if pub == "omega":
        return (7.0 + controller.iota) / 2.0, "2 omega_k - 7 - iota > 0 (72)"
    if pub == "lambda":
        return 0.0, "lambda_k > 0 (72)"
    return 0.0, f"{pub} > 0"


def to_unconstrained(values, lows):
    """`w = log(gain - bound)`."""
    return jnp.log(jnp.asarray(values) - jnp.asarray(lows))


def to_constrained(w, lows):
    """`gain = bound + exp(w)`."""
    return jnp.asarray(lows) + jnp.exp(w)


class TunedGains(NamedTuple):
    """The gains to tune, checked: names, addresses (for `configure`), initial values,
    lower bounds and the constraint each keeps."""

    names: list[str]
    addresses: tuple[Address, ...]
    initial: np.ndarray
    lows: np.ndarray
    constraints: dict[str, str]


def tuned_gains(plant, controller, names, *, what: str = "gain to tune") -> TunedGains:
    """Check the gains to tune before anything is compiled: at least one, each a gain of
    `controller` (never a plant parameter), each initial value strictly inside its
    constraint (the reparametrisation cannot represent a value on or past its bound)."""
    names = list(names)
    if not names:
        raise ValueError("give at least one gain to tune")
    addresses = resolve(plant, controller, names, what=what)
    if any(a.owner != "controller" for a in addresses):
        raise ValueError(f"only controller gains can be tuned; got plant parameter(s) in {names}")
    gains = controller.gains()
    bounds = [lower_bound(n, controller) for n in names]
    x0 = np.array([float(gains[n]) for n in names])
    for n, v, (lo, why) in zip(names, x0, bounds, strict=True):
        if not v > lo:
            raise ValueError(f"initial {n} = {v:g} violates its constraint {why} (needs > {lo:g}); "
                             "the reparametrisation cannot represent it")
    lows = np.array([lo for lo, _ in bounds])
    return TunedGains(names, addresses, x0, lows, {n: why for n, (_, why) in zip(names, bounds, strict=True)})


# ---- the cost's scales ---------------------------------------------------------------------
def normalisations(tracking, effort, chattering, ceiling) -> tuple[float, float, float, float]:
    """The scales that make the cost terms dimensionless: their values at the initial gains
    (floored at 1e-300 where a term may be 0: no effort weight, no observer design)."""
    return (float(tracking), max(float(effort), 1e-300), max(float(chattering), 1e-300),
            max(abs(float(ceiling)), 1e-300))


def weighted_terms(weights, norms, tracking, effort, chattering):
    """The tracking, effort and chattering terms, each over its scale, weighted by
    `weights` (a `CostWeights`)."""
    return (weights.tracking * tracking / norms[0] + weights.effort * effort / norms[1]
            + weights.chattering * chattering / norms[2])


def margin_penalty(weights, norms, ceiling0, ceiling):
    """`weights.margin` times the squared loss of observer-margin ceiling against its
    value `ceiling0` at the initial gains, over its scale (no reward for a gain)."""
    return weights.margin * jnp.maximum((ceiling0 - ceiling) / norms[3], 0.0) ** 2


def without_bounds(options):
    """`options` without the divergence event: inside the differentiated rollout a
    diverging start shows as a non-finite cost, and its step is rejected."""
    return dataclasses.replace(options, bounds=Bounds(enabled=False))


# ---- the optimiser and one iteration -----------------------------------------------------
def optimiser(learning_rate: float) -> optax.GradientTransformation:
    """Adam on the unconstrained gains, clipped, skipping non-finite updates (as
    `describe_optimiser` says in the records)."""
    return optax.apply_if_finite(
        optax.chain(optax.clip_by_global_norm(1.0), optax.adam(learning_rate)), max_consecutive_errors=10**6)


def describe_optimiser(learning_rate: float) -> str:
    """What `optimiser(learning_rate)` is, for a record's `meta`."""
    return f"adam(lr={learning_rate}) + clip_by_global_norm(1) + skip non-finite"


def guarded_update(cost_fn, opt, w, state, *, batched: bool):
    """One optimiser step of `cost_fn` (`w -> (cost, aux)`) from `w`, over a leading axis
    of starts where `batched` (traceable). A start whose cost or gradient is not finite
    keeps its `w` (rejected step). Returns `(w, state, cost, aux, good, gradient_finite)`,
    the last four at the `w` given."""
    value_and_grad = jax.value_and_grad(cost_fn, has_aux=True)
    update = opt.update
    if batched:
        value_and_grad, update = jax.vmap(value_and_grad), jax.vmap(update)
    (j, aux), g = value_and_grad(w)
    grad_finite = jnp.all(jnp.isfinite(g), axis=-1)
    good = jnp.isfinite(j) & grad_finite
    g = jnp.where(good[..., None], g, 0.0)
    updates, state = update(g, state, w)
    updates = jnp.where(good[..., None], updates, 0.0)
    return optax.apply_updates(w, updates), state, j, aux, good, grad_finite


def stop_reason(w, lows, names, it: int, steps: int, learning_rate: float) -> str | None:
    """Why the run stops before iteration `it`, or None: the update of iteration `it - 1`
    sent a gain to inf/NaN or onto its bound (`exp(w)` underflows to 0), a learning rate
    too large for every later rollout to mean anything."""
    x = np.atleast_2d(np.asarray(to_constrained(jnp.asarray(w), lows)))
    bad = ~np.all(np.isfinite(x) & (x > lows), axis=1)
    if not bad.any():
        return None
    k = int(np.nonzero(bad)[0][0])
    vals = ", ".join(f"{n} = {v:g}" for n, v in zip(names, x[k], strict=True))
    return (f"stopped at iteration {it} of {steps}: the update of iteration {it - 1} gave non-finite "
            f"gains (or gains on their constraint bound) for start(s) {np.nonzero(bad)[0].tolist()} "
            f"({vals}); learning_rate={learning_rate:g} is too large. The best finite iterate so far is kept")


def iterate(step, w0, opt, *, lows, names, steps: int, learning_rate: float, record, log=None):
    """Run `step` (a jitted `guarded_update`, `step(w, state)`) from `w0` for `steps + 1` evaluations.

    After each step `record(it, w_prev, cost, aux, good, gradient_finite)` is called
    (numpy values, at the point `w_prev` just evaluated). A start whose step was rejected
    backs off halfway towards its best point so far, instead of retrying the same failing
    point; a `stop_reason` ends the run. **Returns** `(best_w, best_cost, stopped)`,
    the best iterate (lowest finite cost) per start, shaped as `w0`.
    """
    shape = np.shape(w0)
    w = w0
    state = jax.vmap(opt.init)(w) if len(shape) > 1 else opt.init(w)
    best_w = np.atleast_2d(np.asarray(w0)).copy()
    best_j = np.full(best_w.shape[0], np.inf)
    stopped = None
    for it in range(steps + 1):
        w_prev = np.asarray(w)
        stopped = stop_reason(w_prev, lows, names, it, steps, learning_rate) if it > 0 else None
        if stopped is not None:
            if log is not None:
                log(stopped)
            break
        w, state, j, aux, good, grad_finite = step(w, state)
        j, good, grad_finite = (np.asarray(a) for a in (j, good, grad_finite))
        record(it, w_prev, j, jax.tree_util.tree_map(np.asarray, aux), good, grad_finite)
        j2, good2, prev2 = np.atleast_1d(j), np.atleast_1d(good), np.atleast_2d(w_prev)
        improved = np.isfinite(j2) & (j2 < best_j)
        best_j = np.where(improved, j2, best_j)
        best_w[improved] = prev2[improved]
        if not good2.all():
            w_np = np.atleast_2d(np.asarray(w)).copy()
            w_np[~good2] = best_w[~good2] + 0.5 * (prev2[~good2] - best_w[~good2])
            w = jnp.asarray(w_np.reshape(shape))
    return best_w.reshape(shape), best_j, stopped
