"""The best `Q` of the observer condition (72) and the diagonal state rescaling.

`lambda_min(cQ)/sigma - (2+iota)||P(cQ)||^2` is maximised over the scale `c` in
closed form; the direction of `Q` (a trace-normalised Cholesky factor) and, with the
rescaling, `log s` are searched by Adam from deterministic starts, all starts in one
vmapped, jitted run; the best iterate is kept (module docstring of `ehsjax._certificate`).
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import optax

from ._conditions import lyapunov_solve, observer_margin, omega_term, spectral_norm_sym

# Bound on |log(s_k/s_1)| in the rescaling search (e^50 ~ 5e21).
_LOG_SCALE_MAX = 50.0


# --------------------------------------------------------------------------------------
# Parametrisation and objective
# --------------------------------------------------------------------------------------


def _scaled_matrix(A, u):
    """`S A S^-1`, `S = diag(s)`, `s_1 = 1`, `log s_k = U tanh(u_k/U)` (`u = 0`: `S = I` exactly)."""
    logs = jnp.concatenate(
        [jnp.zeros(1), _LOG_SCALE_MAX * jnp.tanh(u / _LOG_SCALE_MAX)]
    )
    s = jnp.exp(logs)
    return s[:, None] * A / s[None, :], s


def _cholesky_q(d, B):
    n = d.shape[0]
    L = jnp.exp(d)[:, None] * (jnp.eye(n) + jnp.tril(B, -1))
    Q = L @ L.T
    return Q / jnp.trace(Q)


def _pieces(theta, A, sigma, iota, omega_bar):
    """`log r` (`r = lambda_min(Q)^2/||P||^2`, scale-free) and the margin at the optimal
    scale of `Q`, for the scaled matrix `S A S^-1`."""
    d, B, u = theta
    At, _ = _scaled_matrix(A, u)
    Q0 = _cholesky_q(d, B)
    P0 = lyapunov_solve(At, Q0)
    lq = jnp.linalg.eigvalsh(Q0)[0]
    pn = spectral_norm_sym(P0)
    logr = 2.0 * jnp.log(lq) - 2.0 * jnp.log(pn)
    g_scaled = jnp.diagonal(At, 1) / sigma
    margin = jnp.exp(logr) / (4.0 * sigma**2 * (2.0 + iota)) - omega_term(
        omega_bar, jnp.max(g_scaled)
    )
    return logr, margin


def _finite_or_zero(t):
    return jax.tree.map(lambda x: jnp.where(jnp.isfinite(x), x, 0.0), t)


# --------------------------------------------------------------------------------------
# Adam from the starts
# --------------------------------------------------------------------------------------


def _optimise_one(theta0, free, A, sigma, iota, omega_bar, steps: int):
    """Adam from one start. `free` (bool): whether the scaling `u` moves (and the
    margin, not `log r`, ranks the iterates)."""
    sched = optax.cosine_decay_schedule(init_value=0.1, decay_steps=steps, alpha=0.02)
    opt = optax.adam(sched)

    def objective(theta):
        return _pieces(theta, A, sigma, iota, omega_bar)

    def key(logr, margin):
        k = jnp.where(free, margin, logr)
        return jnp.where(jnp.isfinite(k), k, -jnp.inf)

    def body(carry, _):
        theta, state, best_key, best_theta = carry
        # Q enters the margin only through r (monotonically): ascend log r in the Q
        # parameters (well scaled) and the margin itself in the scaling.
        (logr, margin), vjp = jax.vjp(objective, theta)
        g_logr = vjp((jnp.ones(()), jnp.zeros(())))[0]
        g_marg = vjp((jnp.zeros(()), jnp.ones(())))[0]
        g = _finite_or_zero((g_logr[0], g_logr[1], jnp.where(free, g_marg[2], 0.0)))
        k = key(logr, margin)
        better = k > best_key
        best_key = jnp.where(better, k, best_key)
        best_theta = jax.tree.map(
            lambda a, b: jnp.where(better, a, b), theta, best_theta
        )
        upd, state = opt.update(jax.tree.map(jnp.negative, g), state, theta)
        return (optax.apply_updates(theta, upd), state, best_key, best_theta), None

    carry = (theta0, opt.init(theta0), -jnp.inf, theta0)
    (theta, _, best_key, best_theta), _ = jax.lax.scan(body, carry, None, length=steps)
    logr, margin = objective(theta)  # the final iterate too
    better = key(logr, margin) > best_key
    best_theta = jax.tree.map(lambda a, b: jnp.where(better, a, b), theta, best_theta)
    logr, margin = objective(best_theta)
    return logr, margin, best_theta


@functools.partial(jax.jit, static_argnames=("steps",))
def _optimise(theta0, free, A, sigma, iota, omega_bar, steps: int):
    """`_optimise_one` vmapped over the starts (leading axis of `theta0` and `free`)."""
    return jax.vmap(
        lambda th, fr: _optimise_one(th, fr, A, sigma, iota, omega_bar, steps)
    )(theta0, free)


@jax.jit
def _finalise(theta, A, sigma, iota, omega_bar):
    """Optimal scale of `Q` (closed form) and the margin evaluated directly there."""
    d, B, u = theta
    At, s = _scaled_matrix(A, u)
    Q0 = _cholesky_q(d, B)
    P0 = lyapunov_solve(At, Q0)
    lq = jnp.linalg.eigvalsh(Q0)[0]
    pn = spectral_norm_sym(P0)
    c = lq / (2.0 * sigma * (2.0 + iota) * pn**2)
    Q = c * Q0
    g_scaled = jnp.diagonal(At, 1) / sigma
    margin, P, _, _ = observer_margin(At, Q, sigma, iota, omega_bar, jnp.max(g_scaled))
    logr = 2.0 * jnp.log(lq) - 2.0 * jnp.log(pn)
    return {
        "margin": margin,
        "Q": Q,
        "P": P,
        "scaling": s,
        "A_scaled": At,
        "g_scaled": g_scaled,
        "log_ratio": logr,
    }


# --------------------------------------------------------------------------------------
# Deterministic starts
# --------------------------------------------------------------------------------------


def _root_radius(A, sigma):
    """`max_k |a_k|^(1/k)` for the characteristic polynomial `s^n + a_1 s^(n-1) + ...` of
    `A/sigma` (`a_k = (l_k/sigma) g_1 ... g_{k-1}`), a scale of its roots."""
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    l = -A[:, 0] / sigma
    g = np.diagonal(A, 1) / sigma
    a = l * np.concatenate([[1.0], np.cumprod(g)])
    with np.errstate(divide="ignore", invalid="ignore"):
        rad = np.abs(a) ** (1.0 / np.arange(1, n + 1))
    rho = float(np.nanmax(rad)) if np.any(np.isfinite(rad)) else 1.0
    return rho if math.isfinite(rho) and rho > 0 else 1.0


def _starts(A, sigma):
    """Deterministic starts `(d, B, u)` and `free` flags.

    Natural scalings `s_{k+1} = s_k g_k / c` (so `g_k s_k/s_{k+1} = c`) for
    `c = rho, sqrt(rho), 1, 1/rho` (`rho` = root radius; with `c = rho` the scaled
    matrix has entries of order rho). Unscaled starts (`u` frozen at 0): `Q = I`,
    `Q = diag(s^2)`, `Q = diag(s)` for `c = rho, sqrt(rho)`. Rescaled starts (`u` free,
    `Q = I` in the scaled coordinates): `s = 1` and the four natural scalings.
    """
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    g = np.abs(np.diagonal(A, 1) / sigma)
    rho = _root_radius(A, sigma)
    lim = _LOG_SCALE_MAX - 1.0
    scal = [
        np.clip(np.cumsum(np.log(g) - math.log(c)), -lim, lim)
        for c in (rho, math.sqrt(rho), 1.0, 1.0 / rho)
    ]
    z_d, z_B, z_u = np.zeros(n), np.zeros((n, n)), np.zeros(n - 1)
    starts, free = [(z_d, z_B, z_u)], [False]
    for u in scal[:2]:
        logs = np.concatenate([[0.0], u])
        starts += [(logs, z_B, z_u), (0.5 * logs, z_B, z_u)]
        free += [False, False]
    for u in [z_u] + scal:
        raw = _LOG_SCALE_MAX * np.arctanh(u / _LOG_SCALE_MAX)
        starts.append((z_d, z_B, raw))
        free.append(True)
    theta0 = tuple(
        jnp.asarray(np.stack([st[i] for st in starts]), dtype=jnp.float64)
        for i in range(3)
    )
    return theta0, jnp.asarray(free)


# --------------------------------------------------------------------------------------
# The search
# --------------------------------------------------------------------------------------


def search_observer_q(A, sigma, iota, omega_bar, steps):
    """Run all starts at once (one compilation); return the best unscaled and the best
    rescaled result (the rescaled one ranges over every start, unscaled ones included)."""
    theta0, free = _starts(A, float(sigma))
    args = (
        jnp.asarray(float(sigma)),
        jnp.asarray(float(iota)),
        jnp.asarray(float(omega_bar)),
    )
    A = jnp.asarray(A, dtype=jnp.float64)
    logr, margin, thetas = _optimise(theta0, free, A, *args, steps=int(steps))
    logr, margin, free = np.asarray(logr), np.asarray(margin), np.asarray(free)
    logr = np.where(np.isfinite(logr), logr, -np.inf)
    margin = np.where(np.isfinite(margin), margin, -np.inf)
    i_un = int(np.argmax(np.where(free, -np.inf, logr)))
    i_re = int(np.argmax(margin))
    out = {}
    for name, i in (("unscaled", i_un), ("rescaled", i_re)):
        th = tuple(t[i] for t in thetas)
        r = {k: np.asarray(v) for k, v in _finalise(th, A, *args).items()}
        r["margin"] = float(r["margin"])
        r["log_ratio"] = float(r["log_ratio"])
        out[name] = r
    return out


def best_observer_q(
    A, sigma, iota, omega_bar, *, steps: int = 500, rescale: bool = False
) -> dict:
    """Maximise the observer margin of (72) over `Q > 0` (and, with `rescale`, over the
    diagonal state scaling `s`, `s_1 = 1`; see `certify`).

    Deterministic: Adam (cosine-decayed step 0.1, `steps` iterations) over a
    trace-normalised Cholesky factor of `Q` (and `log s`) from fixed starts (`_starts`),
    the best iterate kept; the scale of `Q` is optimal in closed form (module
    docstring). `A` (of (25)) must be Hurwitz. Returns numpy values: `margin`
    (evaluated directly at the returned `Q`), `Q`, `P`, `scaling`, `A_scaled`,
    `g_scaled`, `log_ratio` (`log r`).
    """
    return search_observer_q(A, sigma, iota, omega_bar, steps)[
        "rescaled" if rescale else "unscaled"
    ]
