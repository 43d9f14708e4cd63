"""The five conditions (72) as signed margins, with `Gamma1`, `Gamma2` of (69).

`margins` validates its inputs and calls the jitted, differentiable `_margins_core`,
which returns one typed `Margins`; `margins` hands it out as a dict (`Margins.as_dict`)
and `margins_of` as the real-valued subset a sweep stores (`Margins.sweep_dict`).
Conventions (spectral norm, non-Hurwitz `A`, steps with no unknown part, the upper
bounds no `Q` can beat): the docstring of `ehsjax._certificate`.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from .._core._math import parse_iota
from .._core._observer import NDSODesign, observer_matrix
from .._core._validate import concrete

CONDITION_NAMES = ("omega", "lambda", "observer", "kappa", "kappa_iota")


# --------------------------------------------------------------------------------------
# The typed result
# --------------------------------------------------------------------------------------

# `Margins` fields whose dict key differs (`lambda` is a Python keyword).
_DICT_KEY = {"lambda_": "lambda"}

# What `margins_of` returns (real arrays only): the keys a sweep stores as `margin_*`.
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


class Margins(NamedTuple):
    """Signed left-hand sides of (72) at one `Q` (positive = holds), `Gamma1`,
    `Gamma2` of (69) and the diagnostics they come from (a pytree: jit/vmap friendly).

    The eleven margin arrays: `omega`, `lambda_`, `kappa`, `kappa_iota` `(n,)`;
    `observer` and its bounds over every `Q` (`observer_upper_bound` = min of
    `observer_upper_bound_spectral`, `observer_upper_bound_structural`); `applicable`
    `(n,)`; `Gamma1`, `Gamma2`. Diagnostics: `A` (25), `Q`, `P`, `P_norm`,
    `lambda_min_Q`, `omega_term` (`K`), `eigenvalues` (complex), `spectral_abscissa`,
    `hurwitz`. `as_dict()` keys them as `margins` always has (`"lambda"` for
    `lambda_`); `sweep_dict()` is the real-valued subset `margins_of` returns."""

    omega: Array
    lambda_: Array
    observer: Array
    kappa: Array
    kappa_iota: Array
    observer_upper_bound: Array
    observer_upper_bound_spectral: Array
    observer_upper_bound_structural: Array
    applicable: Array
    Gamma1: Array
    Gamma2: Array
    A: Array
    Q: Array
    P: Array
    P_norm: Array
    lambda_min_Q: Array
    omega_term: Array
    eigenvalues: Array
    spectral_abscissa: Array
    hurwitz: Array

    def as_dict(self) -> dict:
        """Every field by the key `margins` returns it under, in sorted key order (the
        order a jitted function returning a dict has always given)."""
        d = {_DICT_KEY.get(k, k): v for k, v in zip(self._fields, self)}
        return {k: d[k] for k in sorted(d)}

    def sweep_dict(self) -> dict:
        """The real arrays `margins_of` returns (keys of `_SWEEP_KEYS`)."""
        d = self.as_dict()
        return {k: d[k] for k in _SWEEP_KEYS}


# --------------------------------------------------------------------------------------
# Input validation (before any computation)
# --------------------------------------------------------------------------------------


def iota_value(iota) -> float:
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


def _q_factor(Q_chol, n: int):
    """The validated `(n, n)` factor of `Q`, or None (`Q = I`)."""
    if Q_chol is None:
        return None
    L = jnp.asarray(Q_chol, dtype=jnp.float64)
    if L.shape != (n, n):
        raise ValueError(f"Q_chol must have shape ({n}, {n}); got {L.shape}")
    _check_values("Q_chol", L)
    return L


def _validate(
    kappa, eta, iota, gamma, lam, omega, l_coeff, delta, sigma, g_bar, Q_chol
):
    kappa = _vector("kappa", kappa, None)
    n = kappa.shape[0]
    if n < 2:
        raise ValueError(
            f"kappa must have one entry per step, n >= 2; got shape {kappa.shape}"
        )
    iota_f = iota_value(iota)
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
    out["Q_chol"] = _q_factor(Q_chol, n)
    return out, iota_f


def _known_mask(omega, gamma, lam):
    return (omega == 0) & (gamma == 0) & (lam == 0)


def _known_of(known, v: dict, n: int):
    """The validated mask of steps with no unknown part (default from the gains)."""
    if known is None:
        return _known_mask(v["omega"], v["gamma"], v["lam"])
    known = jnp.asarray(known, dtype=bool)
    if known.shape != (n,):
        raise ValueError(f"known must have shape ({n},); got {known.shape}")
    return known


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


def spectral_norm_sym(P):
    return jnp.max(jnp.abs(jnp.linalg.eigvalsh(P)))


def omega_term(omega_bar, g_max):
    """`omega_bar^2 (2 + g_bar^2) + omega_bar^4` of (72)."""
    return omega_bar**2 * (2.0 + g_max**2) + omega_bar**4


def observer_margin(A, Q, sigma, iota, omega_bar, g_max):
    Q = 0.5 * (Q + Q.T)
    P = lyapunov_solve(A, Q)
    pn = spectral_norm_sym(P)
    lq = jnp.linalg.eigvalsh(Q)[0]
    return (
        lq / sigma - pn**2 - (iota + 1.0) * pn**2 - omega_term(omega_bar, g_max),
        P,
        pn,
        lq,
    )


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
# The margins
# --------------------------------------------------------------------------------------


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
    `A` is (25), built by `ehsjax._core._observer.observer_matrix`.

    Returns a dict of JAX arrays (`Margins.as_dict()`):

    - `omega` `(n,)`: `2 omega_k - 7 - iota`; `lambda` `(n,)`: `lambda_k (1 - iota)`;
      `kappa` `(n,)`: `2 (kappa_k - 1)`; `kappa_iota` `(n,)`: `2 kappa_k - 1 - iota`;
    - `observer` (scalar): `lambda_min(Q)/sigma - (2+iota) ||P||_2^2 - K`,
      `K = omega_bar^2 (2 + g_bar^2) + omega_bar^4` (`-inf` when `A` is not Hurwitz);
    - `observer_upper_bound` = min of `observer_upper_bound_spectral`
      (`a^2/(sigma^2 (2+iota)) - K`, `a = -max Re eig(A)`) and
      `observer_upper_bound_structural` (`g_{n-1}^2/(2+iota) - K`): bounds no `Q` can
      exceed (docstring of `ehsjax._certificate`);
    - `applicable` `(n,)`: `~known` (for the per-step `omega` and `lambda` entries);
    - `Gamma1`, `Gamma2` of (69) at this `Q` (non-applicable entries excluded);
    - diagnostics: `A`, `Q`, `P`, `P_norm`, `lambda_min_Q`, `omega_term` (`K`),
      `eigenvalues` (complex, of `A`), `spectral_abscissa`, `hurwitz`.

    Validation (shapes, finiteness, signs, `iota`) runs on concrete values before any
    computation and raises `ValueError` naming the value; under `jit`/`grad` only
    shapes and `iota` are checked. The computation itself is jitted (`iota` static).
    """
    return checked_margins(
        kappa, eta, iota, gamma, lam, omega, l_coeff, delta, sigma, g_bar, Q_chol, known
    ).as_dict()


def checked_margins(
    kappa, eta, iota, gamma, lam, omega, l_coeff, delta, sigma, g_bar, Q_chol=None, known=None
) -> Margins:
    """`margins` as the typed `Margins` (same arguments, same validation)."""
    v, iota_f = _validate(
        kappa, eta, iota, gamma, lam, omega, l_coeff, delta, sigma, g_bar, Q_chol
    )
    n = v["kappa"].shape[0]
    known = _known_of(known, v, n)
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


def _observer_part(l_coeff, delta, sigma, g_bar, L, omega, iota):
    """`A` (25), its spectrum, the observer margin at `Q = tril(L) tril(L)^T` and the
    bounds no `Q` can beat; a non-Hurwitz `A` gives `-inf` (and a dummy solve)."""
    n = l_coeff.shape[0]
    A = observer_matrix(l_coeff, delta, sigma, g_bar)
    eig = jnp.linalg.eigvals(jax.lax.stop_gradient(A))
    abscissa = jnp.max(eig.real)
    hurwitz = abscissa < 0
    A_safe = jnp.where(hurwitz, A, -jnp.eye(n))  # keeps values and gradients NaN-free
    Lt = jnp.tril(L)
    Q = Lt @ Lt.T
    omega_bar = jnp.max(omega)
    g_max = jnp.max(g_bar)
    obs, P, pn, lq = observer_margin(A_safe, Q, sigma, iota, omega_bar, g_max)
    K = omega_term(omega_bar, g_max)
    obs = jnp.where(hurwitz, obs, -jnp.inf)
    a = jnp.where(hurwitz, -abscissa, 1.0)
    upper_spectral = jnp.where(hurwitz, a**2 / (sigma**2 * (2.0 + iota)) - K, -jnp.inf)
    upper_structural = jnp.where(hurwitz, g_bar[-1] ** 2 / (2.0 + iota) - K, -jnp.inf)
    return dict(
        observer=obs,
        observer_upper_bound=jnp.minimum(upper_spectral, upper_structural),
        observer_upper_bound_spectral=upper_spectral,
        observer_upper_bound_structural=upper_structural,
        A=A,
        Q=Q,
        P=P,
        P_norm=pn,
        lambda_min_Q=lq,
        omega_term=K,
        eigenvalues=eig,
        spectral_abscissa=abscissa,
        hurwitz=hurwitz,
    )


@functools.partial(jax.jit, static_argnames=("iota",))
def _margins_core(
    kappa, eta, gamma, lam, omega, l_coeff, delta, sigma, g_bar, L, known, *, iota
) -> Margins:
    applicable = ~known
    obs = _observer_part(l_coeff, delta, sigma, g_bar, L, omega, iota)
    m_omega = 2.0 * omega - 7.0 - iota
    m_lambda = lam * (1.0 - iota)
    m_kappa = 2.0 * (kappa - 1.0)
    m_kappa_iota = 2.0 * kappa - 1.0 - iota

    inf = jnp.inf
    gamma1 = jnp.min(
        jnp.stack(
            [
                obs["observer"],
                jnp.min(jnp.where(applicable, m_omega, inf)),
                jnp.min(m_kappa),
                jnp.min(jnp.where(applicable, m_lambda, inf)),
                jnp.min(m_kappa_iota),
            ]
        )
    )
    return Margins(
        omega=m_omega,
        lambda_=m_lambda,
        kappa=m_kappa,
        kappa_iota=m_kappa_iota,
        applicable=applicable,
        Gamma1=gamma1,
        Gamma2=_gamma2(eta, gamma, lam, iota, applicable),
        **obs,
    )


# --------------------------------------------------------------------------------------
# From a controller
# --------------------------------------------------------------------------------------


def controller_design(controller) -> NDSODesign:
    """The controller's NDSO design (`controller.observer_design()`), or `ValueError`."""
    d = controller.observer_design()
    if d is None:
        raise ValueError(
            f"controller {controller.display_name()!r} has no NDSO design: the conditions (72) do not apply to it"
        )
    return d


def margins_of(controller, plant) -> dict:
    """`margins` for a controller with an NDSO design on a plant; jit/vmap friendly.

    Real arrays only (keys `omega, lambda, observer, kappa, kappa_iota,
    observer_upper_bound, spectral_abscissa, hurwitz, Gamma1, Gamma2`). The observer
    margin is at `Q = I` (no optimisation inside a trace); `observer_upper_bound`
    bounds it over every `Q`. Steps with no unknown part as in `certify`.
    """
    d = controller_design(controller)
    m = checked_margins(d.kappa, d.eta, d.iota_pq, d.gamma, d.lam, d.omega, d.l_coeff, d.delta, d.sigma,
                        plant.g_bounds(), known=d.known)
    return m.sweep_dict()
