"""Stability certificate of Theorem 2: conditions (72), rates (69), time (70), bound (71).

Theorem 2 of the paper closes the loop with the Lyapunov function
`W_n = W_0 + sum_k (z_k^2/2 + theta_tilde_k^2/(2 gamma_k) + zeta_k^2/2)`,
`W_0 = sum_k eps_tilde_k^2/2 + e^T P e / 2` (27), and arrives at (67),
`W_n' <= -Gamma1 W_n - Gamma2 W_n^((iota+1)/2) + C` (69). The closed loop is
semi-globally practically finite-time stable (Lemma 3) when the five conditions of
(72) hold:

| name         | (72) left-hand side, must be `> 0`                                  | per step |
|--------------|---------------------------------------------------------------------|----------|
| `omega`      | `2 omega_k - 7 - iota`                                               | yes      |
| `lambda`     | `lambda_k (1 - iota)`                                                | yes      |
| `observer`   | `lambda_min(Q)/sigma - ||P||^2 - (iota+1)||P||^2 - (omega_bar^2 (2 + g_bar^2) + omega_bar^4)` | no |
| `kappa`      | `2 (kappa_k - 1)`                                                    | yes      |
| `kappa_iota` | `2 kappa_k - 1 - iota`                                               | yes      |

with `A^T P + P A = -Q` for some `Q > 0` and `A` of (25), `omega_bar = max_k omega_k`,
`g_bar = max_{k<n} g_k`. This module computes every left-hand side as a signed
**margin** (never only a pass/fail), as a pure, differentiable JAX function
(`margins`), and wraps it in a report (`certify` -> `Certificate`).

Conventions and decisions (the paper leaves them open):

- `||P||` is the **spectral norm** (largest singular value; `P` is symmetric, so
  the largest `|eigenvalue|`). It is what (32) needs:
  `e^T P Phi <= ||P e||^2/2 + |Phi|^2/2 <= ||P||_2^2 |e|^2/2 + ...`.
- The observer entry follows (72) as printed, `(2 + iota) ||P||^2`. The step (34)
  that produces the `(iota+1)` term actually yields `(iota+1) P` (a matrix, at most
  `(iota+1) lambda_max(P)`), and (61) prints it that way; (63)-(72) square it.
- **How sigma enters.** The error dynamics are `e' = (1/sigma) A e + Phi` (25), i.e.
  `e' = M e + Phi` with `M = A/sigma` (first column `-l_k/sigma`, superdiagonal
  `g_k`), the matrix the NDSO (18) actually realises. For any `t > 0`,
  `A(l, sigma) = (sigma/t) A(l t/sigma, t)`, so `P(A(l,sigma), Q) = P(A(l t/sigma, t), Q t/sigma)`
  and the observer margin at `(l, sigma, Q)` equals the margin at
  `(l t/sigma, t, Q t/sigma)`. Hence: the margin at the best `Q` depends on sigma
  only through the implemented gains `l_k(delta)/sigma`; sigma is **not an
  independent degree of freedom** of (72) ("sigma cancels" in this sense). It is
  **not neutral** at fixed `(l_coeff, delta)`: there it divides the implemented
  gains and so changes the observer and its margin; and at a fixed `Q` (such as
  `Q = I`) the margin depends on sigma (it equals the margin at `Q/sigma`,
  `sigma = 1`). `certify` checks the identity numerically and reports it.
- **Steps with no unknown part.** A step configured with `omega_k = 0`,
  `gamma_k = lambda_k = 0` and no network (the EHS's step 1: `f1 = 0`, `g1 = 1`) has
  nothing to estimate: `phi_k = 0` and `phi_hat_k` stays 0, so `eps_tilde_k = 0` and
  there is no `theta_tilde_k` in `W_n`. Its `omega` and `lambda` conditions are
  reported honestly (they fail: `-7 - iota` and `0`) but marked
  `applicable: false`, and excluded from `all_hold`, from `Gamma1`, `Gamma2` and
  from `C`. A step with an unknown part but `omega_k = 0` is applicable (and fails).
- **Non-Hurwitz `A`** is a result: `hurwitz = False`, the eigenvalues are reported,
  the observer margin is `-inf` (no `P > 0` solves the Lyapunov equation for any
  `Q > 0`); inside `margins` the Lyapunov solve then runs on a dummy Hurwitz matrix
  so values and gradients stay NaN-free (the observer-margin gradient is zero; use
  `spectral_abscissa` to steer back). `Certificate.to_dict` writes `-inf` as `None`
  with a note.
- **An upper bound no `Q` can beat.** For an eigenpair `(mu, v)` of `A`,
  `v^* Q v = -2 Re(mu) v^* P v`, so `lambda_min(Q) <= 2 a ||P||` with
  `a = -max Re mu(A)`; maximising `2 a p/sigma - (2+iota) p^2` over `p` gives
  `observer margin <= a^2 / (sigma^2 (2+iota)) - (omega_bar^2 (2+g_bar^2) + omega_bar^4)`
  for every `Q` (`observer_upper_bound_spectral`).
- **(72) is infeasible as printed.** The last column of `A` (25) has a single
  non-zero entry, `A_{n-1,n} = sigma g_{n-1}` (n >= 2), so
  `Q_nn = -2 (P A)_nn = -2 sigma g_{n-1} P_{n-1,n}` and
  `lambda_min(Q) <= Q_nn <= 2 sigma g_{n-1} ||P||`. Maximising over `||P||` as above:
  `observer margin <= g_{n-1}^2/(2+iota) - K` for every `Q`, every gain `l_k`, every
  `delta` and `sigma` (`observer_upper_bound_structural`). With
  `K >= omega_bar^2 g_{n-1}^2 + 2 omega_bar^2 + omega_bar^4` this is
  `<= g_{n-1}^2 (1/(2+iota) - omega_bar^2) - 2 omega_bar^2 - omega_bar^4 < 0` as soon
  as `omega_bar^2 >= 1/(2+iota)`; the `omega` condition needs `omega_k > (7+iota)/2`
  (3.8 at `iota = 3/5`) at every step with an unknown part. So the observer and
  `omega` conditions of (72) cannot hold together, whatever the gains, `Q` or the
  diagonal rescaling (which only changes `g`): `certify` reports this in `notes`.
  The same holds with the `(iota+1) lambda_max(P)` reading of (34): then the bound
  is `max(0, 2 g_{n-1} - 1 - iota)^2/4 - K < 0`.
  Under rescaling the bound is `-2 omega_bar^2 - omega_bar^4` (approached as
  `g~_{n-1} -> 0`) when `omega_bar^2 >= 1/(2+iota)`, else
  `a^2/(sigma^2 (2+iota)) - 2 omega_bar^2 - omega_bar^4`.
- **Best Q.** `lambda_min(cQ)/sigma - (2+iota)||P(cQ)||^2 = c l/sigma - c^2 (2+iota) p^2`
  is maximised over the scale `c` in closed form, at `c* = l/(2 sigma (2+iota) p^2)`,
  giving `r/(4 sigma^2 (2+iota)) - K` with the scale-free ratio
  `r = lambda_min(Q)^2/||P||^2`. The direction is searched by Adam over a
  trace-normalised Cholesky factor `L = diag(exp d)(I + strictly-lower B)`,
  ascending `log r`, from a few deterministic starts (`I` and diagonal `Q`s from
  the natural state scaling); the best iterate is kept, so the best-`Q` margin is
  never below the one at `Q = I`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

from ._math import parse_iota
from ._observer import observer_matrix
from ._validate import concrete

CONDITION_NAMES = ("omega", "lambda", "observer", "kappa", "kappa_iota")

# Bound on |log(s_k/s_1)| in the rescaling search (e^50 ~ 5e21).
_LOG_SCALE_MAX = 50.0


# --------------------------------------------------------------------------------------
# Input validation (before any computation)
# --------------------------------------------------------------------------------------


def _iota_value(iota) -> float:
    """`iota` as a float after `parse_iota`/`check_iota` (`p/q`, p, q odd, in (1/2, 1))."""
    if isinstance(iota, jax.core.Tracer):
        raise ValueError(
            "iota is a rational exponent p/q and must be static (not traced)"
        )
    try:
        p, q = parse_iota(iota)
    except ValueError as err:
        raise ValueError(f"iota: {err}") from None
    return p / q


def _check_values(name: str, a, *, lower=None, strict=False) -> None:
    v = concrete(a)
    if v is None:
        return
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be finite; got {np.asarray(v).tolist()}")
    if lower is not None:
        bad = v <= lower if strict else v < lower
        if np.any(bad):
            rel = ">" if strict else ">="
            raise ValueError(
                f"{name} must be {rel} {lower}; got {np.asarray(v).tolist()}"
            )


def _vector(name: str, x, n: int | None, *, lower=None, strict=False):
    a = jnp.asarray(x, dtype=jnp.float64)
    if a.ndim != 1:
        raise ValueError(
            f"{name} must be a vector with one entry per step; got shape {a.shape}"
        )
    if n is not None and a.shape[0] != n:
        raise ValueError(
            f"{name} must have {n} entries; got {a.shape[0]} (shape {a.shape})"
        )
    _check_values(name, a, lower=lower, strict=strict)
    return a


def _scalar(name: str, x, *, lower=None, strict=False):
    a = jnp.asarray(x, dtype=jnp.float64)
    if a.ndim != 0:
        raise ValueError(f"{name} must be a scalar; got shape {a.shape}")
    _check_values(name, a, lower=lower, strict=strict)
    return a


def _validate(
    kappa, eta, iota, gamma, lam, omega, l_coeff, delta, sigma, g_bar, Q_chol
):
    kappa = _vector("kappa", kappa, None)
    n = kappa.shape[0]
    if n < 2:
        raise ValueError(
            f"kappa must have one entry per step, n >= 2; got shape {kappa.shape}"
        )
    iota_f = _iota_value(iota)
    out = dict(
        kappa=kappa,
        eta=_vector("eta", eta, n, lower=0.0),
        gamma=_vector("gamma", gamma, n, lower=0.0),
        lam=_vector("lambda (lam)", lam, n, lower=0.0),
        omega=_vector("omega", omega, n, lower=0.0),
        l_coeff=_vector("l_coeff", l_coeff, n),
        delta=_scalar("delta", delta, lower=0.0, strict=True),
        sigma=_scalar("sigma", sigma, lower=0.0, strict=True),
        g_bar=_vector(
            "g_bar (bounds of g_1..g_{n-1})", g_bar, n - 1, lower=0.0, strict=True
        ),
    )
    if Q_chol is not None:
        L = jnp.asarray(Q_chol, dtype=jnp.float64)
        if L.shape != (n, n):
            raise ValueError(f"Q_chol must have shape ({n}, {n}); got {L.shape}")
        _check_values("Q_chol", L)
        out["Q_chol"] = L
    else:
        out["Q_chol"] = None
    return out, iota_f


# --------------------------------------------------------------------------------------
# Lyapunov equation and the observer margin
# --------------------------------------------------------------------------------------


def lyapunov_solve(A, Q):
    """Solve `A^T P + P A = -Q` for `P` (any real `A`, symmetric or not).

    Vectorised: with row-major `vec`, `vec(A^T P) = (A^T kron I) vec(P)` and
    `vec(P A) = (I kron A^T) vec(P)`, so `(A^T kron I + I kron A^T) vec(P) = -vec(Q)`,
    an `n^2 x n^2` dense solve (n is small). Unique when no two eigenvalues of `A`
    sum to zero (true for Hurwitz `A`). Differentiable in `A` and `Q`; the result is
    symmetrised (exact for symmetric `Q`).
    """
    A = jnp.asarray(A, dtype=jnp.float64)
    Q = jnp.asarray(Q, dtype=jnp.float64)
    n = A.shape[0]
    eye = jnp.eye(n, dtype=A.dtype)
    K = jnp.kron(A.T, eye) + jnp.kron(eye, A.T)
    P = jnp.linalg.solve(K, -Q.reshape(-1)).reshape(n, n)
    return 0.5 * (P + P.T)


def _spectral_norm_sym(P):
    return jnp.max(jnp.abs(jnp.linalg.eigvalsh(P)))


def _omega_term(omega_bar, g_max):
    """`omega_bar^2 (2 + g_bar^2) + omega_bar^4` of (72)."""
    return omega_bar**2 * (2.0 + g_max**2) + omega_bar**4


def _observer_margin(A, Q, sigma, iota, omega_bar, g_max):
    Q = 0.5 * (Q + Q.T)
    P = lyapunov_solve(A, Q)
    pn = _spectral_norm_sym(P)
    lq = jnp.linalg.eigvalsh(Q)[0]
    return (
        lq / sigma - pn**2 - (iota + 1.0) * pn**2 - _omega_term(omega_bar, g_max),
        P,
        pn,
        lq,
    )


def _known_mask(omega, gamma, lam):
    return (omega == 0) & (gamma == 0) & (lam == 0)


def margins(
    kappa,
    eta,
    iota,
    gamma,
    lam,
    omega,
    l_coeff,
    delta,
    sigma,
    g_bar,
    Q_chol=None,
    known=None,
) -> dict:
    """Signed margins (left-hand sides) of the five conditions (72), differentiable.

    Arguments (arrays; `n` steps): `kappa, eta, gamma, lam, omega, l_coeff` of shape
    `(n,)`, scalars `delta, sigma > 0`, `g_bar` the bounds of `g_1..g_{n-1}`
    (shape `(n-1,)`), `iota` as `(p, q)`, `"p/q"` or a float equal to `p/q` (static),
    `Q_chol` an `(n, n)` factor `L` with `Q = tril(L) tril(L)^T` (default `Q = I`),
    `known` an optional boolean `(n,)` mask of steps with no unknown part (default
    `omega_k = gamma_k = lambda_k = 0`). Observer gains `l_k = l_coeff_k delta^k`;
    `A` is (25), built by `ehsjax._observer.observer_matrix`.

    Returns a dict of JAX arrays:

    - `omega` `(n,)`: `2 omega_k - 7 - iota`; `lambda` `(n,)`: `lambda_k (1 - iota)`;
      `kappa` `(n,)`: `2 (kappa_k - 1)`; `kappa_iota` `(n,)`: `2 kappa_k - 1 - iota`;
    - `observer` (scalar): `lambda_min(Q)/sigma - (2+iota) ||P||_2^2 - K`,
      `K = omega_bar^2 (2 + g_bar^2) + omega_bar^4` (`-inf` when `A` is not Hurwitz);
    - `observer_upper_bound` = min of `observer_upper_bound_spectral`
      (`a^2/(sigma^2 (2+iota)) - K`, `a = -max Re eig(A)`) and
      `observer_upper_bound_structural` (`g_{n-1}^2/(2+iota) - K`): bounds no `Q` can
      exceed (module docstring);
    - `applicable` `(n,)`: `~known` (for the per-step `omega` and `lambda` entries);
    - `Gamma1`, `Gamma2` of (69) at this `Q` (non-applicable entries excluded);
    - diagnostics: `A`, `Q`, `P`, `P_norm`, `lambda_min_Q`, `omega_term` (`K`),
      `eigenvalues` (complex, of `A`), `spectral_abscissa`, `hurwitz`.

    Validation (shapes, finiteness, signs, `iota`) runs on concrete values before any
    computation and raises `ValueError` naming the value; under `jit`/`grad` only
    shapes and `iota` are checked. The computation itself is jitted (`iota` static).
    """
    v, iota_f = _validate(
        kappa, eta, iota, gamma, lam, omega, l_coeff, delta, sigma, g_bar, Q_chol
    )
    n = v["kappa"].shape[0]
    if known is None:
        known = _known_mask(v["omega"], v["gamma"], v["lam"])
    else:
        known = jnp.asarray(known, dtype=bool)
        if known.shape != (n,):
            raise ValueError(f"known must have shape ({n},); got {known.shape}")
    L = jnp.eye(n) if v["Q_chol"] is None else v["Q_chol"]
    return _margins_core(
        v["kappa"],
        v["eta"],
        v["gamma"],
        v["lam"],
        v["omega"],
        v["l_coeff"],
        v["delta"],
        v["sigma"],
        v["g_bar"],
        L,
        known,
        iota=iota_f,
    )


@functools.partial(jax.jit, static_argnames=("iota",))
def _margins_core(
    kappa, eta, gamma, lam, omega, l_coeff, delta, sigma, g_bar, L, known, *, iota
):
    n = kappa.shape[0]
    applicable = ~known
    A = observer_matrix(l_coeff, delta, sigma, g_bar)
    eig = jnp.linalg.eigvals(jax.lax.stop_gradient(A))
    abscissa = jnp.max(eig.real)
    hurwitz = abscissa < 0
    A_safe = jnp.where(hurwitz, A, -jnp.eye(n))  # keeps values and gradients NaN-free
    Lt = jnp.tril(L)
    Q = Lt @ Lt.T
    omega_bar = jnp.max(omega)
    g_max = jnp.max(g_bar)
    obs, P, pn, lq = _observer_margin(A_safe, Q, sigma, iota, omega_bar, g_max)
    K = _omega_term(omega_bar, g_max)
    obs = jnp.where(hurwitz, obs, -jnp.inf)
    a = jnp.where(hurwitz, -abscissa, 1.0)
    upper_spectral = jnp.where(hurwitz, a**2 / (sigma**2 * (2.0 + iota)) - K, -jnp.inf)
    upper_structural = jnp.where(hurwitz, g_bar[-1] ** 2 / (2.0 + iota) - K, -jnp.inf)
    upper = jnp.minimum(upper_spectral, upper_structural)

    m_omega = 2.0 * omega - 7.0 - iota
    m_lambda = lam * (1.0 - iota)
    m_kappa = 2.0 * (kappa - 1.0)
    m_kappa_iota = 2.0 * kappa - 1.0 - iota

    inf = jnp.inf
    gamma1 = jnp.min(
        jnp.stack(
            [
                obs,
                jnp.min(jnp.where(applicable, m_omega, inf)),
                jnp.min(m_kappa),
                jnp.min(jnp.where(applicable, m_lambda, inf)),
                jnp.min(m_kappa_iota),
            ]
        )
    )
    gamma2 = _gamma2(eta, gamma, lam, iota, applicable)
    return {
        "omega": m_omega,
        "lambda": m_lambda,
        "observer": obs,
        "kappa": m_kappa,
        "kappa_iota": m_kappa_iota,
        "observer_upper_bound": upper,
        "observer_upper_bound_spectral": upper_spectral,
        "observer_upper_bound_structural": upper_structural,
        "applicable": applicable,
        "Gamma1": gamma1,
        "Gamma2": gamma2,
        "A": A,
        "Q": Q,
        "P": P,
        "P_norm": pn,
        "lambda_min_Q": lq,
        "omega_term": K,
        "eigenvalues": eig,
        "spectral_abscissa": abscissa,
        "hurwitz": hurwitz,
    }


_SWEEP_KEYS = (
    "omega",
    "lambda",
    "observer",
    "kappa",
    "kappa_iota",
    "observer_upper_bound",
    "spectral_abscissa",
    "hurwitz",
    "Gamma1",
    "Gamma2",
)


def margins_of(controller, plant) -> dict:
    """`margins` for a `Proposed`-like controller on a plant; jit/vmap friendly.

    Real arrays only (keys `omega, lambda, observer, kappa, kappa_iota,
    observer_upper_bound, spectral_abscissa, hurwitz, Gamma1, Gamma2`). The observer
    margin is at `Q = I` (no optimisation inside a trace); `observer_upper_bound`
    bounds it over every `Q`. Steps with no unknown part as in `certify`.
    """
    omega, gamma, lam = controller.omega, controller.gamma, controller.lam
    known = (omega == 0) & (gamma == 0) & (lam == 0)
    bases = getattr(controller, "bases", None)
    if bases is not None and len(bases) == known.shape[0]:
        known = known & jnp.asarray([b is None for b in bases])
    m = margins(
        controller.kappa,
        controller.eta,
        tuple(controller.iota_pq),
        gamma,
        lam,
        omega,
        controller.l_coeff,
        controller.delta,
        controller.sigma,
        plant.g_bounds(),
        known=known,
    )
    return {k: m[k] for k in _SWEEP_KEYS}


def _gamma2(eta, gamma, lam, iota, applicable):
    """`Gamma2` of (69): `min(2^((iota+1)/2), 2^((iota+1)/2) eta_k, lambda_k/(2 gamma_k)^((1-iota)/2))`.

    The `lambda` term only for applicable steps (with an adaptive law); an applicable
    step with `gamma_k = 0` has an unbounded `theta_tilde_k^2/(2 gamma_k)` in `W_n`, so
    its term is 0 (Lemma 3 does not apply).
    """
    c = 2.0 ** ((iota + 1.0) / 2.0)
    g_safe = jnp.where(gamma > 0, gamma, 1.0)
    lam_term = jnp.where(gamma > 0, lam / (2.0 * g_safe) ** ((1.0 - iota) / 2.0), 0.0)
    lam_term = jnp.where(applicable, lam_term, jnp.inf)
    return jnp.min(jnp.concatenate([jnp.atleast_1d(c), c * eta, lam_term]))


# --------------------------------------------------------------------------------------
# Best Q and the diagonal rescaling (optimisation)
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
    pn = _spectral_norm_sym(P0)
    logr = 2.0 * jnp.log(lq) - 2.0 * jnp.log(pn)
    g_scaled = jnp.diagonal(At, 1) / sigma
    margin = jnp.exp(logr) / (4.0 * sigma**2 * (2.0 + iota)) - _omega_term(
        omega_bar, jnp.max(g_scaled)
    )
    return logr, margin


def _finite_or_zero(t):
    return jax.tree.map(lambda x: jnp.where(jnp.isfinite(x), x, 0.0), t)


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
    pn = _spectral_norm_sym(P0)
    c = lq / (2.0 * sigma * (2.0 + iota) * pn**2)
    Q = c * Q0
    g_scaled = jnp.diagonal(At, 1) / sigma
    margin, P, _, _ = _observer_margin(At, Q, sigma, iota, omega_bar, jnp.max(g_scaled))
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


def _search(A, sigma, iota, omega_bar, steps):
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
    return _search(A, sigma, iota, omega_bar, steps)[
        "rescaled" if rescale else "unscaled"
    ]


# --------------------------------------------------------------------------------------
# Lemma 3 / (69)-(71)
# --------------------------------------------------------------------------------------


def constant_C(
    iota, lam, gamma, g_bar, phi_bar, theta_star, varpi, applicable
) -> float:
    """`C` of (69).

    `C = 1/2 sum phi_bar_k^2 + sum lambda_k theta*_k^2/(2 gamma_k) + sum_{k<n} g_k varpi_{k+1}
    + sum lambda_k (1 - iota)/(4 gamma_k) + (2n+1)(1 - iota)/2`, the `lambda/gamma` terms
    over steps with an adaptive law (non-applicable steps excluded; an applicable
    step with `gamma_k = 0 < lambda_k` makes `C` infinite).
    """
    lam, gamma = np.asarray(lam, float), np.asarray(gamma, float)
    app = np.asarray(applicable, bool)
    n = lam.shape[0]
    phi_bar, theta_star, varpi = (
        np.asarray(x, float) for x in (phi_bar, theta_star, varpi)
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        t_theta = np.where(
            gamma > 0,
            lam * theta_star**2 / (2 * np.where(gamma > 0, gamma, 1.0)),
            np.where(lam > 0, np.inf, 0.0),
        )
        t_leak = np.where(
            gamma > 0,
            lam * (1 - iota) / (4 * np.where(gamma > 0, gamma, 1.0)),
            np.where(lam > 0, np.inf, 0.0),
        )
    t_theta = np.where(app, t_theta, 0.0)
    t_leak = np.where(app, t_leak, 0.0)
    return float(
        0.5 * np.sum(np.where(app, phi_bar, 0.0) ** 2)
        + np.sum(t_theta)
        + np.sum(np.asarray(g_bar, float) * varpi)
        + np.sum(t_leak)
        + (2 * n + 1) * (1 - iota) / 2
    )


def settling_time_bound(gamma1, gamma2, iota, lambda0, W0) -> tuple[float | None, str]:
    """`T_c - t0` of (70) (Lemma 3 (6) with `beta = (iota+1)/2`), or `None` with the reason."""
    if not (gamma1 > 0 and math.isfinite(gamma1)):
        return (
            None,
            f"Gamma1 = {gamma1:.6g} <= 0 (or not finite): Lemma 3 does not apply, no T_c",
        )
    if not (gamma2 > 0 and math.isfinite(gamma2)):
        return (
            None,
            f"Gamma2 = {gamma2:.6g} <= 0 (or not finite): Lemma 3 does not apply, no T_c",
        )
    one_b = (1.0 - iota) / 2.0
    w = W0**one_b
    t1 = math.log((lambda0 * gamma1 * w + gamma2) / gamma2) / (lambda0 * gamma1 * one_b)
    t2 = math.log((gamma1 * w + lambda0 * gamma2) / (lambda0 * gamma2)) / (
        gamma1 * one_b
    )
    return max(t1, t2), "T_c - t0 from (70)"


def ultimate_bound(gamma1, gamma2, C, iota, lambda0) -> tuple[float | None, str]:
    """`min{C/((1-lambda0) Gamma1), (C/((1-lambda0) Gamma2))^(2/(iota+1))}` of (71), or `None`."""
    if not (gamma1 > 0 and math.isfinite(gamma1)):
        return None, f"Gamma1 = {gamma1:.6g} <= 0 (or not finite): (71) does not apply"
    if not (gamma2 > 0 and math.isfinite(gamma2)):
        return None, f"Gamma2 = {gamma2:.6g} <= 0 (or not finite): (71) does not apply"
    if not math.isfinite(C):
        return None, f"C = {C} is not finite: (71) gives no bound"
    b1 = C / ((1 - lambda0) * gamma1)
    b2 = (C / ((1 - lambda0) * gamma2)) ** (2.0 / (iota + 1.0))
    return min(b1, b2), "lim W_n from (71)"


# --------------------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------------------


def _jf(x):
    """JSON-ready float: non-finite -> None."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _jsonify(x):
    if isinstance(x, dict):
        return {k: _jsonify(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonify(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonify(x.tolist())
    if isinstance(x, bool | np.bool_):
        return bool(x)
    if isinstance(x, int | np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        return _jf(x)
    return x


@dataclasses.dataclass
class Certificate:
    """Result of `certify`: margins of (72), best `Q`, `Gamma1, Gamma2, C` of (69),
    `T_c` (70), the bound (71), the rescaled observer condition and every assumption.
    `to_dict()` gives JSON-ready values (non-finite numbers as `None`, see `notes`)."""

    hurwitz: bool
    eigenvalues: np.ndarray
    conditions: list[dict]
    observer_margin_identity_Q: float
    observer_margin_best_Q: float
    best_Q: np.ndarray | None
    observer_margin_upper_bound: float
    sigma_cancels: dict
    Gamma1: float
    Gamma2: float
    C: float
    Tc_bound: float | None
    W_bound: float | None
    rescaled: dict
    assumptions: list[str]
    all_hold: bool
    iota: float
    lambda0: float
    W0: float
    notes: dict

    def to_dict(self) -> dict[str, Any]:
        return {
            "hurwitz": bool(self.hurwitz),
            "eigenvalues": [
                [float(z.real), float(z.imag)] for z in np.asarray(self.eigenvalues)
            ],
            "conditions": _jsonify(self.conditions),
            "observer_margin_identity_Q": _jf(self.observer_margin_identity_Q),
            "observer_margin_best_Q": _jf(self.observer_margin_best_Q),
            "best_Q": None
            if self.best_Q is None
            else _jsonify(np.asarray(self.best_Q)),
            "observer_margin_upper_bound": _jf(self.observer_margin_upper_bound),
            "sigma_cancels": _jsonify(self.sigma_cancels),
            "Gamma1": _jf(self.Gamma1),
            "Gamma2": _jf(self.Gamma2),
            "C": _jf(self.C),
            "Tc_bound": _jf(self.Tc_bound),
            "W_bound": _jf(self.W_bound),
            "rescaled": _jsonify(self.rescaled),
            "assumptions": list(self.assumptions),
            "all_hold": bool(self.all_hold),
            "iota": float(self.iota),
            "lambda0": float(self.lambda0),
            "W0": float(self.W0),
            "notes": _jsonify(self.notes),
        }


_BOUND_KEYS = ("phi_bar", "theta_star", "varpi")


def _bounds(bounds, n, applicable, theta0):
    bounds = {} if bounds is None else dict(bounds)
    unknown = set(bounds) - set(_BOUND_KEYS)
    if unknown:
        raise ValueError(
            f"unknown bounds {sorted(unknown)}; known keys: {list(_BOUND_KEYS)}"
        )
    out, assumptions = {}, []
    sizes = {"phi_bar": n, "theta_star": n, "varpi": n - 1}
    for key, size in sizes.items():
        if key in bounds:
            a = np.asarray(bounds[key], dtype=float)
            if a.ndim == 0:
                a = np.full(size, float(a))
            if a.shape != (size,):
                raise ValueError(
                    f"bounds[{key!r}] must have {size} entries; got shape {a.shape}"
                )
            if not np.all(np.isfinite(a)) or np.any(a < 0):
                raise ValueError(
                    f"bounds[{key!r}] must be finite and >= 0; got {a.tolist()}"
                )
            out[key] = a
    app = np.asarray(applicable, bool)
    if "phi_bar" not in out:
        out["phi_bar"] = np.where(app, 1.0, 0.0)
        assumptions.append(
            "ASSUMED phi_bar_k (bound of |d phi_k/dt|, Assumption 3; unknown in the paper) = "
            f"{out['phi_bar'].tolist()}: placeholder 1 for steps with an unknown part, 0 for steps "
            "without one"
        )
    if "theta_star" not in out:
        out["theta_star"] = np.asarray(theta0, float)
        assumptions.append(
            "ASSUMED theta*_k (ideal squared weight norm; unknown in the paper) = theta0_k = "
            f"{out['theta_star'].tolist()} (the initial estimate)"
        )
    if "varpi" not in out:
        out["varpi"] = np.ones(n - 1)
        assumptions.append(
            "ASSUMED varpi_{k+1} (command-filter error bounds |x_{k+1,c} - x_{k+1,d}|, Lemma 4; "
            f"unknown in the paper) = {out['varpi'].tolist()}: placeholder 1"
        )
    return out, assumptions


def _rescale_explanation() -> str:
    return (
        "Diagonal change of state coordinates x_k -> s_k x_k (s_1 = 1, so y = x_1 is unchanged; a "
        "common factor of all s_k leaves S A S^-1 unchanged, so only the ratios s_k/s_{k+1} matter). "
        "Form (1) is kept: x~_k' = s_k f_k + (g_k s_k/s_{k+1}) x~_{k+1} + s_k d_k, i.e. "
        "g_k -> g_k s_k/s_{k+1}, f_k, d_k, phi_k, phi_bar_k -> s_k (.), theta*_k -> s_k^2 theta*_k, "
        "varpi_{k+1} -> s_{k+1} varpi_{k+1}, observer gains l_k -> s_k l_k, omega_k unchanged; "
        "the NDSO (18), (21), (22) in the new coordinates is the same dynamical system (estimates "
        "scale with s_k), and A of (25) becomes S A S^-1 (same eigenvalues). Of (72) only the "
        "observer condition changes: lambda_min(Q)/sigma - (2+iota)||P||^2 for S A S^-1 and "
        "g_bar -> max_k g_k s_k/s_{k+1}. The backstepping design of Section 4 carried out in the "
        "scaled coordinates is a different controller (its coupling terms, eta z^iota, and the "
        "bounds change), so this is a certificate for that design, reported separately; it never "
        "replaces the unscaled verdict."
    )


def _controller_arrays(controller):
    names = (
        "kappa",
        "eta",
        "gamma",
        "lam",
        "theta0",
        "omega",
        "l_coeff",
        "delta",
        "sigma",
    )
    missing = [k for k in names if not hasattr(controller, k)]
    if missing or not hasattr(controller, "iota_pq"):
        raise ValueError(
            f"certify needs a Proposed-like controller with {names} and iota_pq; missing {missing}"
        )
    return {k: getattr(controller, k) for k in names}, tuple(controller.iota_pq)


def certify(
    controller,
    plant,
    *,
    bounds=None,
    lambda0=0.5,
    W0=None,
    optimise_Q=True,
    rescale=True,
    steps: int = 500,
) -> Certificate:
    """Certificate of Theorem 2 for a `Proposed` controller on a plant.

    1. Validates the gains (shapes, order against `plant.order`, finiteness, `iota`),
       `lambda0` in (0, 1) and `W0 >= 0`; raises `ValueError` naming the bad value.
    2. `margins` at `Q = I` (conditions (72), `A` of (25) with `g_bar = plant.g_bounds()`).
    3. With `optimise_Q`, the best `Q` (`best_observer_q`); the `observer` condition
       entry uses the best margin found ((72) asks for some `Q`).
    4. `sigma_cancels`: checks numerically that the observer margin at
       `(l_coeff, sigma, Q)` equals the one at `(l_coeff t/sigma, t, Q t/sigma)`
       (`t = 2 sigma`, at `Q = I` and at the best `Q`) and at the best `Q` after
       re-optimising; see the module docstring for what this means.
    5. `Gamma1, Gamma2, C` of (69), `T_c` (70) with `t0 = 0`, the bound (71). The
       unknown bounds `phi_bar` (n), `theta_star` (n), `varpi` (n-1, for
       `varpi_2..varpi_n`) come from `bounds`; missing ones are assumed placeholders,
       each listed in `assumptions`. `W0 = W_n(t0)` defaults to an assumed 1.
    6. With `rescale`, the diagonal state rescaling that maximises the observer
       margin (`rescaled`; never replaces the unscaled verdict).

    Steps with no unknown part (`omega_k = gamma_k = lambda_k = 0` and no network)
    have their `omega`/`lambda` entries marked `applicable: false` and excluded from
    `all_hold` (module docstring). `all_hold` = Hurwitz and every applicable entry
    holds.
    """
    g, iota_pq = _controller_arrays(controller)
    iota = _iota_value(iota_pq)
    n = int(np.shape(g["kappa"])[0]) if np.ndim(g["kappa"]) == 1 else None
    if n is None:
        raise ValueError(f"kappa must be a vector; got shape {np.shape(g['kappa'])}")
    if int(plant.order) != n:
        raise ValueError(
            f"controller order {n} does not match plant order {plant.order}"
        )
    g_bar = jnp.asarray(plant.g_bounds(), dtype=jnp.float64)
    lambda0 = float(lambda0)
    if not (0.0 < lambda0 < 1.0):
        raise ValueError(f"lambda0 must be in (0, 1); got {lambda0}")
    assumptions: list[str] = []
    if W0 is None:
        W0 = 1.0
        assumptions.append(
            "ASSUMED W_n(t0) = 1 (placeholder; pass W0 for the actual initial value)"
        )
    else:
        W0 = float(W0)
        if not (math.isfinite(W0) and W0 >= 0):
            raise ValueError(f"W0 must be finite and >= 0; got {W0}")

    omega = np.asarray(g["omega"], float)
    gamma = np.asarray(g["gamma"], float)
    lam = np.asarray(g["lam"], float)
    known = (omega == 0) & (gamma == 0) & (lam == 0)
    bases = getattr(controller, "bases", None)
    if bases is not None and len(bases) == n:
        known = known & np.array([b is None for b in bases])
    args = (
        g["kappa"],
        g["eta"],
        iota_pq,
        g["gamma"],
        g["lam"],
        g["omega"],
        g["l_coeff"],
        g["delta"],
        g["sigma"],
        g_bar,
    )
    m = margins(*args, known=jnp.asarray(known))
    applicable = np.asarray(m["applicable"])
    hurwitz = bool(m["hurwitz"])
    eig = np.asarray(m["eigenvalues"])
    sigma = float(g["sigma"])
    omega_bar = float(np.max(omega))
    obs_identity = float(m["observer"])
    notes: dict[str, Any] = {}

    best = None
    search = None
    obs_best = obs_identity
    if hurwitz and (optimise_Q or rescale):
        search = _search(m["A"], sigma, iota, omega_bar, steps)
    if search is not None and optimise_Q:
        best = dict(search["unscaled"])
        if obs_identity > best["margin"]:  # only by rounding: Q = I is a start
            best.update(margin=obs_identity, Q=np.eye(n), P=np.asarray(m["P"]))
        obs_best = best["margin"]
    if not hurwitz:
        notes["observer"] = (
            "A of (25) is not Hurwitz (max Re eig = "
            f"{float(m['spectral_abscissa']):.6g}): no P > 0 solves A^T P + P A = -Q for any Q > 0; "
            "observer margin = -inf (written as null)"
        )

    # sigma: (l, sigma, Q) ~ (l t/sigma, t, Q t/sigma)
    sig = _sigma_check(args, known, iota, sigma, omega_bar, best, hurwitz, steps)

    conditions = []
    for k in range(n):
        conditions.append(_entry("omega", k, float(m["omega"][k]), bool(applicable[k])))
    for k in range(n):
        conditions.append(
            _entry("lambda", k, float(m["lambda"][k]), bool(applicable[k]))
        )
    obs_entry = {
        "name": "observer",
        "k": None,
        "margin": obs_best,
        "holds": bool(hurwitz and obs_best > 0),
        "applicable": True,
        "note": ("at the best Q found" if best is not None else "at Q = I")
        + ("" if hurwitz else "; A not Hurwitz"),
    }
    conditions.append(obs_entry)
    for k in range(n):
        conditions.append(_entry("kappa", k, float(m["kappa"][k]), True))
    for k in range(n):
        conditions.append(_entry("kappa_iota", k, float(m["kappa_iota"][k]), True))
    all_hold = hurwitz and all(c["holds"] for c in conditions if c["applicable"])

    # (69)-(71)
    gamma1 = min(c["margin"] for c in conditions if c["applicable"])
    gamma2 = float(m["Gamma2"])
    b, assumed = _bounds(bounds, n, applicable, g["theta0"])
    assumptions += assumed
    C = constant_C(
        iota,
        lam,
        gamma,
        np.asarray(g_bar),
        b["phi_bar"],
        b["theta_star"],
        b["varpi"],
        applicable,
    )
    Tc, notes["Tc_bound"] = settling_time_bound(gamma1, gamma2, iota, lambda0, W0)
    Wb, notes["W_bound"] = ultimate_bound(gamma1, gamma2, C, iota, lambda0)
    notes["Gamma1"] = (
        "min over the applicable entries of (72) (observer entry at the best Q), as printed in (69). "
        "Note: matching W_n term by term, the e-part of W_n is e^T P e/2, so a consistent rate would "
        "use observer_margin/lambda_max(P), and the theta-part gives lambda_k(1-iota)/2, not "
        "lambda_k(1-iota); this report follows (69) as printed"
    )
    if not gamma1 > 0:
        notes["Gamma1"] += (
            f"; Gamma1 = {gamma1:.6g} <= 0, so Lemma 3, (70) and (71) do not apply"
        )
    notes["bounds_used"] = {k: v.tolist() for k, v in b.items()}
    notes["infeasibility"] = (
        "For every Q, gain and sigma: observer margin <= g_{n-1}^2/(2+iota) - K "
        f"= {float(m['observer_upper_bound_structural']):.6g} here (Q_nn = -2 sigma g_{{n-1}} P_{{n-1,n}}); "
        "it is negative whenever omega_bar^2 >= 1/(2+iota), and the omega condition needs "
        "omega_k > (7+iota)/2 at each step with an unknown part, so (72) cannot hold as printed "
        "when any step has an unknown part (module docstring)"
    )
    assumptions.append("t0 = 0: Tc_bound is T_c - t0")
    if any(not a for a in applicable):
        ks = [k + 1 for k in range(n) if not applicable[k]]
        assumptions.append(
            f"step(s) {ks} have no unknown part (omega = gamma = lambda = 0, no network): their "
            "estimation errors are identically zero; their omega/lambda entries are not applicable"
        )

    rescaled = _rescaled(m, sigma, iota, omega_bar, search, hurwitz, rescale, g, n)

    return Certificate(
        hurwitz=hurwitz,
        eigenvalues=eig,
        conditions=conditions,
        observer_margin_identity_Q=obs_identity,
        observer_margin_best_Q=obs_best,
        best_Q=None if best is None else best["Q"],
        observer_margin_upper_bound=float(m["observer_upper_bound"]),
        sigma_cancels=sig,
        Gamma1=float(gamma1),
        Gamma2=gamma2,
        C=C,
        Tc_bound=Tc,
        W_bound=Wb,
        rescaled=rescaled,
        assumptions=assumptions,
        all_hold=bool(all_hold),
        iota=iota,
        lambda0=lambda0,
        W0=W0,
        notes=notes,
    )


def _entry(name, k, margin, applicable):
    e = {
        "name": name,
        "k": k + 1,
        "margin": margin,
        "holds": bool(margin > 0),
        "applicable": applicable,
        "note": "",
    }
    if not applicable:
        e["note"] = (
            "step has no unknown part (omega = gamma = lambda = 0, no network): its estimation "
            "error is identically zero; not applicable"
        )
    return e


def _sigma_check(args, known, iota, sigma, omega_bar, best, hurwitz, steps):
    note = (
        "e' = (1/sigma) A e + Phi (25): with M = A/sigma (gains l_k/sigma), the margin at "
        "(l, sigma, Q) equals the margin at (l t/sigma, t, Q t/sigma) for every t > 0, so the best-Q "
        "margin depends on sigma only through l_k(delta)/sigma: sigma is not a separate degree of "
        "freedom of (72). It is not neutral at fixed (l_coeff, delta) (it divides the implemented "
        "gains), and at fixed Q the margin depends on sigma (Q = I at sigma is Q = I/sigma at 1)."
    )
    if not hurwitz:
        return {
            "value": None,
            "max_rel_diff": None,
            "note": note + " Not checked: A not Hurwitz.",
        }
    t = 2.0 * sigma
    kappa, eta, iota_pq, gamma, lam, omega, l_coeff, delta, _, g_bar = args
    l2 = jnp.asarray(l_coeff) * t / sigma
    n = len(np.asarray(kappa))
    diffs = []
    factors = [np.eye(n)]
    if best is not None:
        try:
            factors.append(np.linalg.cholesky(best["Q"]))
        except (
            np.linalg.LinAlgError
        ):  # best Q numerically singular: check at Q = I only
            pass
    for Qc in factors:
        m1 = margins(
            kappa,
            eta,
            iota_pq,
            gamma,
            lam,
            omega,
            l_coeff,
            delta,
            sigma,
            g_bar,
            Q_chol=Qc,
            known=jnp.asarray(known),
        )
        m2 = margins(
            kappa,
            eta,
            iota_pq,
            gamma,
            lam,
            omega,
            l2,
            delta,
            t,
            g_bar,
            Q_chol=Qc * math.sqrt(t / sigma),
            known=jnp.asarray(known),
        )
        a, b = float(m1["observer"]), float(m2["observer"])
        diffs.append(abs(a - b) / max(abs(a), abs(b), 1e-300))
    if best is not None:
        A2 = observer_matrix(l2, jnp.asarray(delta), jnp.asarray(t), jnp.asarray(g_bar))
        b2 = _search(A2, t, iota, omega_bar, steps)["unscaled"]
        a = best["margin"]
        diffs.append(abs(a - b2["margin"]) / max(abs(a), abs(b2["margin"]), 1e-300))
    mx = max(diffs)
    return {"value": bool(mx <= 1e-6), "max_rel_diff": mx, "t": t, "note": note}


def _rescaled(m, sigma, iota, omega_bar, search, hurwitz, rescale, g, n):
    expl = _rescale_explanation()
    if not rescale:
        return {"done": False, "explanation": expl}
    if not hurwitz:
        return {
            "done": False,
            "explanation": expl + " Not searched: A is not Hurwitz (eigenvalues are "
            "invariant under rescaling, so no scaling helps).",
        }
    r = search["rescaled"]
    s = r["scaling"]
    l = np.asarray(g["l_coeff"], float) * float(g["delta"]) ** np.arange(1, n + 1)
    eig = np.asarray(m["eigenvalues"])
    a = -float(np.max(eig.real))
    spectral = a**2 / (sigma**2 * (2 + iota))
    ub = (
        (0.0 if omega_bar**2 >= 1.0 / (2.0 + iota) else spectral)
        - 2 * omega_bar**2
        - omega_bar**4
    )
    return {
        "done": True,
        "scaling": s.tolist(),
        "observer_margin": r["margin"],
        "holds": bool(r["margin"] > 0),
        "g_scaled": r["g_scaled"].tolist(),
        "l_scaled": (s * l).tolist(),
        "l_coeff_scaled": (s * np.asarray(g["l_coeff"], float)).tolist(),
        "best_Q_scaled": r["Q"].tolist(),
        "upper_bound_any_scaling": ub,
        "explanation": expl,
    }


def format_table(cert: Certificate) -> str:
    """Plain-text table: each condition of (72) with margin and verdict, then
    `Gamma1, Gamma2, C, T_c, the bound (71)`, the rescaled result and the assumptions."""

    def num(x):
        if x is None:
            return "n/a"
        x = float(x)
        return f"{x:.6g}" if math.isfinite(x) else ("-inf" if x < 0 else "inf")

    lines = [
        f"A of (25) Hurwitz: {cert.hurwitz}; eigenvalues: "
        + ", ".join(f"{z.real:.6g}{z.imag:+.6g}j" for z in np.asarray(cert.eigenvalues))
    ]
    lines.append(f"{'condition':<12} {'k':>3} {'margin':>16} {'holds':>6}  note")
    for c in cert.conditions:
        k = "-" if c["k"] is None else str(c["k"])
        holds = str(c["holds"]) + ("" if c["applicable"] else "*")
        lines.append(
            f"{c['name']:<12} {k:>3} {num(c['margin']):>16} {holds:>6}  {c.get('note', '')}"
        )
    lines.append("(* not applicable, excluded from all_hold)")
    lines.append(
        f"observer margin at Q = I: {num(cert.observer_margin_identity_Q)}; at best Q: "
        f"{num(cert.observer_margin_best_Q)}; upper bound over all Q: "
        f"{num(cert.observer_margin_upper_bound)}"
    )
    lines.append(
        f"sigma cancels: {cert.sigma_cancels.get('value')} "
        f"(max rel. diff {num(cert.sigma_cancels.get('max_rel_diff'))})"
    )
    lines.append(f"all (72) hold: {cert.all_hold}")
    lines.append(
        f"Gamma1 = {num(cert.Gamma1)}, Gamma2 = {num(cert.Gamma2)}, C = {num(cert.C)}"
    )
    lines.append(
        f"T_c - t0 <= {num(cert.Tc_bound)}  ({cert.notes.get('Tc_bound', '')})"
    )
    lines.append(f"lim W_n <= {num(cert.W_bound)}  ({cert.notes.get('W_bound', '')})")
    r = cert.rescaled
    if r.get("done"):
        lines.append(
            f"rescaled: s = {[float(f'{v:.4g}') for v in r['scaling']]}, observer margin "
            f"{num(r['observer_margin'])} (holds: {r['holds']}); bound over any scaling "
            f"{num(r['upper_bound_any_scaling'])}"
        )
    lines.append("assumptions:")
    lines += [f"  - {a}" for a in cert.assumptions]
    return "\n".join(lines)
