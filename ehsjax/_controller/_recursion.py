"""What the two controllers built on the command-filtered backstepping recursion share
(`Backstepping` and `Proposed`): their gains `kappa`, `eta`, `iota`, the command
filters (8) `chi` and the compensation (38) `zeta`, checked, initialised, scaled and
linearised the same way. The recursion itself is `_core/_filter.py`'s."""

from __future__ import annotations

import jax.numpy as jnp

from .._core._math import check_iota
from .._core._validate import check_finite, check_positive


def vec(x, n: int, name: str):
    """`x` as a float64 vector of `n` entries (a scalar is repeated); another shape raises."""
    a = jnp.asarray(x, dtype=jnp.float64)
    if a.ndim == 0:
        a = jnp.full((n,), a)
    if a.shape != (n,):
        raise ValueError(f"{name} must have {n} entries (one per step); got shape {a.shape}")
    return a


def step_gains(kappa):
    """`(kappa, n)`: the gains `kappa` (one per step, n >= 2) and the order they give."""
    kappa = jnp.asarray(kappa, dtype=jnp.float64)
    if kappa.ndim != 1 or kappa.shape[0] < 2:
        raise ValueError(f"kappa must have one entry per step (n >= 2); got {kappa.shape}")
    return kappa, int(kappa.shape[0])


def filter_gains(n: int, tau, vlimit, z_eps):
    """`(tau, vlimit, z_eps)` as vectors: filter constants and virtual-control limits per
    filter (n - 1), the regularisation of `z^iota` per step (n)."""
    return vec(tau, n - 1, "tau (filter constants)"), vec(vlimit, n - 1, "vlimit"), vec(z_eps, n, "z_eps")


def check_step_gains(c) -> None:
    """`iota` a ratio of odd integers in (1/2, 1), `kappa` finite, `eta >= 0`."""
    check_iota(*c.iota_pq)
    check_finite("kappa", c.kappa)
    check_positive("eta", c.eta, allow_zero=True)


def check_filter_gains(c) -> None:
    """`tau > 0`, `vlimit > 0` (infinite allowed), `z_eps > 0`."""
    check_positive("tau (command-filter constant)", c.tau)
    check_positive("vlimit", c.vlimit, allow_inf=True)
    check_positive("z_eps", c.z_eps)


def check_order(controller, plant) -> None:
    if controller.order != plant.order:
        raise ValueError(
            f"controller {controller.name!r} has order {controller.order} (length of kappa) "
            f"but the plant has order {plant.order}"
        )


def filter_init(n: int) -> dict:
    """`chi = 0`, `zeta = 0` (as (38) states)."""
    return {"chi": jnp.zeros(n - 1), "zeta": jnp.zeros(n)}


def filter_scale(sf) -> dict:
    """Filtered virtual controls `chi_k` like `x_{k+1}`, compensations `zeta_k` like `x_k`
    (`sf`: the plant's `strict_feedback_scale()`)."""
    return {"chi": sf[1:], "zeta": sf}


def filter_linear_parts(kappa, tau, g) -> dict:
    """Command filters `-chi/tau` and compensation (38) `-kappa zeta +- g zeta` with the
    chain gains `g_1..g_{n-1}` of `g` (for `ehsjax.discretize`, method `zoh`)."""
    zeta = -jnp.diag(kappa) + jnp.diag(g[:-1], k=1) - jnp.diag(g[:-1], k=-1)
    return {"chi": -jnp.diag(1.0 / tau), "zeta": zeta}
