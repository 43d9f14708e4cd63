"""Command filters (8), compensation (38) and the command-filtered backstepping recursion.

The recursion of Section 4 is the same for the full-state model-based backstepping
(BSC) of Section 5 and for the proposed output-feedback controller; only the states
it acts on and the "known drift" it cancels at each step differ:

- BSC: true states `x_k`, drift `f_k + d_k`, true `g_k`;
- proposed (42), (49), (57): `y, xhat_2, ..., xhat_n`, drift
  `0.5 theta_hat_k phi_k^T phi_k + (l_k/sigma)(y - xhat_1) + phi_hat_k`, known `g_k`.

Step k (1-based) computes `s_k`, `z_k = s_k - zeta_k` (37) and

`alpha_k = (1/g_k)(-drift_k + xdot_{k,c} - kappa_k s_k - eta_k z_k^iota - g_{k-1} s_{k-1})`

with `xdot_{1,c} = x1d'`; `alpha_k` is the virtual control `x_{k+1,d}` for k < n and
`u` for k = n. The filter (8) `tau_k chi' + chi = alpha` gives `x_{k+1,c}` and its
derivative. The compensation (38) is driven by `x_{k+1,c} - x_{k+1,d}` with the
unlimited `x_{k+1,d}`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax.numpy as jnp
from jaxtyping import Array, Float

from ._math import odd_power


class BacksteppingOut(NamedTuple):
    u: Array
    alpha: Float[Array, " n_minus_1"]  # unlimited virtual controls x_{k+1,d}
    chi_dot: Float[Array, " n_minus_1"]  # filter derivatives xdot_{k+1,c}
    zeta_dot: Float[Array, " n"]
    s: Float[Array, " n"]
    z: Float[Array, " n"]


def command_filtered_backstepping(
    xs,
    x1d,
    dx1d,
    drift,
    g,
    g_last: Callable,
    chi,
    zeta,
    kappa,
    eta,
    iota,
    z_eps,
    tau,
    vlimit,
) -> BacksteppingOut:
    """One evaluation of the recursion; see the module docstring.

    **Arguments:**

    - `xs`: `(n,)` states the law acts on (`xs[0]` is the measured output).
    - `drift`: `(n,)` known drift terms cancelled at each step.
    - `g`: `(n,)` the `g_k` used for k < n (entry n is ignored).
    - `g_last`: `numerator -> g_n`, so that a `g_n` depending on sign(u) is resolved
      from the sign of the numerator (`g_n > 0`).
    - `chi`: `(n-1,)` filter outputs `x_{k+1,c}`; `zeta`: `(n,)` compensation errors.
    - `vlimit`: `(n-1,)` magnitude limits applied to `alpha_k` before the filters
      (`inf` = none, the paper's design).
    """
    n = xs.shape[0]
    s, z, alpha, chi_dot = [], [], [], []
    u = None
    for i in range(n):
        if i == 0:
            s_i = xs[0] - x1d
            cdot = dx1d
        else:
            s_i = xs[i] - chi[i - 1]
            cdot = chi_dot[i - 1]
        z_i = s_i - zeta[i]
        numer = -drift[i] + cdot - kappa[i] * s_i - eta[i] * odd_power(z_i, iota, z_eps[i])
        if i > 0:
            numer = numer - g[i - 1] * s[i - 1]
        s.append(s_i)
        z.append(z_i)
        if i < n - 1:
            a = numer / g[i]
            alpha.append(a)
            a_lim = jnp.clip(a, -vlimit[i], vlimit[i])
            chi_dot.append((a_lim - chi[i]) / tau[i])
        else:
            u = numer / g_last(numer)
    alpha_a = jnp.stack(alpha)
    zeta_dot = _compensation_rates(kappa, g, chi, alpha_a, zeta)
    return BacksteppingOut(u, alpha_a, jnp.stack(chi_dot), zeta_dot, jnp.stack(s), jnp.stack(z))


def _compensation_rates(kappa, g, chi, alpha, zeta):
    """`zeta_dot` of the compensation errors: `-kappa_k zeta_k + g_k (chi_k - alpha_k)
    + g_k zeta_{k+1} - g_{k-1} zeta_{k-1}` (terms past the ends absent)."""
    n = zeta.shape[0]
    zeta_dot = []
    for i in range(n):
        zd = -kappa[i] * zeta[i]
        if i < n - 1:
            zd = zd + g[i] * (chi[i] - alpha[i]) + g[i] * zeta[i + 1]
        if i > 0:
            zd = zd - g[i - 1] * zeta[i - 1]
        zeta_dot.append(zd)
    return jnp.stack(zeta_dot)
