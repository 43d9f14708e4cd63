"""Quantities derived from a finished simulation (true model terms along the run)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def true_terms_along(plant, controller, sim) -> dict:
    """True `f_k`, `d_k` of (1) and the lumped term the NDSO estimates, on the save grid.

    `lumped_k = f_k + d_k + (g_k - g_k^known) x_{k+1} - 0.5 theta_hat_k phi_k^T phi_k`
    (with `x_{n+1} = u`): what `phi_hat_k` should converge to when the observer
    tracks, since the observer models `x_k' = pp_k + g_k^known x_{k+1} + phi_k`.
    For controllers without an observer the last term is absent.
    """
    x = jnp.asarray(sim.x)
    u = jnp.asarray(sim.diagnostics["u"])
    ok = np.all(np.isfinite(sim.x), axis=1) & np.isfinite(sim.diagnostics["u"])
    x = jnp.where(jnp.asarray(ok)[:, None], x, plant.initial_state()[None, :])
    u = jnp.where(jnp.asarray(ok), u, 0.0)

    def one(t, xp, ui):
        f, g, d = plant.true_terms(t, xp, ui)
        xs = plant.to_strict_feedback(xp)
        gk = plant.known_g(xs[0], xs)
        drive = jnp.concatenate([xs[1:], jnp.atleast_1d(ui)])
        return f, d, (g - gk) * drive, xs

    f, d, mismatch, xs = jax.vmap(one)(jnp.asarray(sim.t), x, u)
    lumped = f + d + mismatch
    if controller.estimates_state:
        lumped = lumped - jnp.asarray(sim.diagnostics["positive_part"])
    out = {"f_true": f, "d_true": d, "lumped_true": lumped, "x_sf": xs}
    out = {k: np.where(ok.reshape((-1,) + (1,) * (np.ndim(v) - 1)), np.asarray(v), np.nan) for k, v in out.items()}
    return out


def estimation_errors(plant, controller, sim, window) -> list[float]:
    """`max |x_k - xhat_k|` over the time window, per state of (1) (empty for
    controllers without state estimates)."""
    if not controller.estimates_state:
        return []
    tr = true_terms_along(plant, controller, sim)
    sel = (sim.t >= window[0]) & (sim.t <= window[1])
    err = np.abs(tr["x_sf"][sel] - sim.diagnostics["xhat"][sel])
    if err.size == 0 or not np.all(np.isfinite(err)):
        return [float("inf")] * plant.order
    return [float(v) for v in err.max(axis=0)]
