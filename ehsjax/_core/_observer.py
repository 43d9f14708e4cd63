"""The nonlinear disturbance-state observer (NDSO), eqs. (18), (21), (22)."""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float


def _delta_powers(delta, n: int):
    """`(delta, delta^2, ..., delta^n)` by multiplication (integer powers, no general `pow`:
    1.3 against 26.2 ns per f64 element on the CPU, `benchmarks/rhs_cost.py`)."""
    return jnp.stack([delta**k for k in range(1, n + 1)])


def observer_gains(l_coeff, delta, sigma):
    """`l_k(delta) / sigma` with `l_k = l_coeff_k delta^k` (Section 5: `(3, 3, 1)`)."""
    return l_coeff * _delta_powers(delta, l_coeff.shape[0]) / sigma


def observer_matrix(l_coeff, delta, sigma, g_bar):
    """`A` of (25): first column `-l_k(delta)`, superdiagonal `sigma g_k`."""
    n = l_coeff.shape[0]
    l = l_coeff * _delta_powers(delta, n)
    A = jnp.zeros((n, n), dtype=jnp.float64).at[:, 0].set(-l)
    return A + jnp.diag(sigma * g_bar, k=1)


class NDSODesign(NamedTuple):
    """What the conditions (72) read from an NDSO-based design (given by the controller).

    `known[k]` marks steps with no unknown part (no network, `omega_k = gamma_k =
    lambda_k = 0`): their `omega`/`lambda` conditions do not apply."""

    kappa: Array
    eta: Array
    iota_pq: tuple[int, int]
    gamma: Array
    lam: Array
    theta0: Array
    omega: Array
    l_coeff: Array
    delta: Array
    sigma: Array
    known: Array


class NDSOState(eqx.Module):
    """State estimates `xhat` and auxiliary variables `eps_hat` of (21)."""

    xhat: Float[Array, " n"]
    eps_hat: Float[Array, " n"]


def phi_hat(state: NDSOState, omega) -> Float[Array, " n"]:
    """Lumped-disturbance estimate (22): `phi_hat_k = eps_hat_k + omega_k xhat_k`."""
    return state.eps_hat + omega * state.xhat


def ndso_rhs(state: NDSOState, y, u, pos_part, g, gains, omega) -> NDSOState:
    """Right-hand side of (18) and (21).

    `pos_part[k] = 0.5 theta_hat_k phi_k^T phi_k` (the paper writes `theta*`; only
    `theta_hat` can be implemented), `g` the known `g_k`, `gains = l_k / sigma`.
    With this, `d/dt phi_hat_k = omega_k (l_k / sigma) (y - xhat_1)` exactly.
    """
    xhat = state.xhat
    drive = g * jnp.concatenate([xhat[1:], jnp.atleast_1d(u)])
    ph = phi_hat(state, omega)
    innovation = y - xhat[0]
    dxhat = pos_part + drive + gains * innovation + ph
    deps = -omega * (pos_part + drive + state.eps_hat + omega * xhat)
    return NDSOState(dxhat, deps)
