"""The backstepping controller (ehsjax/_controller/_backstepping.py): with the exact model
its tracking errors follow the proof's dynamics, on chains and on the EHS."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import expected_zdot, random_state, time_derivative

import ehsjax as ej


@pytest.mark.parametrize("n", [2, 3, 4])
def test_bsc_tracking_error_dynamics_are_the_proofs(n):
    """With the exact model, z' = -kappa z - eta z^iota + g_k z_{k+1} - g_{k-1} z_{k-1}."""
    plant = ej.ChainPlant(g=np.linspace(1.0, 2.0, n), d=0.3 * np.ones(n))
    c = ej.Backstepping(kappa=np.linspace(3, 6, n), eta=np.linspace(0.5, 1.0, n), tau=np.full(n - 1, 0.01),
                        z_eps=1e-3)
    ref = ej.SineSumReference(0.1, [0.5], [0.3])
    args = (plant, c, ref)
    for seed in range(5):
        y = random_state(jax.random.PRNGKey(seed), plant, c, ref)
        t = 0.37 * seed

        def zfn(tt, yy):
            return c.diagnostics(tt, yy[0], yy[1], plant, ref)["z"]

        zdot = time_derivative(zfn, t, y, args)
        expected = expected_zdot(zfn(t, y), c.kappa, c.eta, c.iota, c.z_eps, plant.g)
        np.testing.assert_allclose(zdot, expected, rtol=1e-9, atol=1e-9)


def test_bsc_on_ehs_cancels_the_true_model():
    plant = ej.ehs_preset("paper")
    c = ej.Backstepping()
    ref = ej.paper_reference()
    args = (plant, c, ref)
    y0 = (jnp.array([0.2, 0.1, 6e6, 4e6]), {"chi": jnp.array([0.12, 300.0]), "zeta": jnp.array([1e-4, 1e-3, 0.5])})
    t = 0.3

    def zfn(tt, yy):
        return c.diagnostics(tt, yy[0], yy[1], plant, ref)["z"]

    zdot = time_derivative(zfn, t, y0, args)
    g = plant.true_terms(t, y0[0], 1.0)[1]
    expected = expected_zdot(zfn(t, y0), c.kappa, c.eta, c.iota, c.z_eps, g)
    np.testing.assert_allclose(zdot, expected, rtol=1e-7, atol=1e-6)
