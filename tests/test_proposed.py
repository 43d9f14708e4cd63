"""The proposed controller (ehsjax/_controller/_proposed.py): the error dynamics in the
observer's coordinates, the NDSO's identity, the adaptive law and its projection, and
bad configurations. The backstepping laws are tested in tests/test_backstepping.py, the
RBF bases in tests/test_rbf.py."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import chain_proposed, expected_zdot, random_state, time_derivative

import ehsjax as ej


@pytest.mark.parametrize("n", [2, 3, 4])
def test_proposed_error_dynamics_in_observer_coordinates(n):
    """Steps k >= 2 act on xhat: z_k' is exactly the proof's; step 1 differs by x1' - xhat1'."""
    plant = ej.ChainPlant(g=np.linspace(1.0, 1.5, n), d=0.2 * np.ones(n))
    c = chain_proposed(n)
    ref = ej.SineSumReference(0.2, [0.3], [0.2])
    args = (plant, c, ref)
    for seed in range(4):
        y = random_state(jax.random.PRNGKey(10 + seed), plant, c, ref)
        t = 0.21 * seed

        def zfn(tt, yy):
            return c.diagnostics(tt, yy[0], yy[1], plant, ref)["z"]

        zdot = time_derivative(zfn, t, y, args)
        expected = expected_zdot(zfn(t, y), c.kappa, c.eta, c.iota, c.z_eps, plant.g)
        u, dcs = c(t, y[0], y[1], plant, ref)
        x1dot_true = plant.dynamics(t, y[0], u)[0]
        x1dot_hat = dcs["ndso"].xhat[0]
        residual = zdot - expected
        np.testing.assert_allclose(residual[0], x1dot_true - x1dot_hat, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(residual[1:], 0.0, atol=1e-6 * (1 + float(jnp.max(jnp.abs(zdot)))))


def test_ndso_identity_phi_hat_dot():
    """From (18), (21), (22): d/dt phi_hat_k = omega_k (l_k/sigma) (y - xhat_1)."""
    plant = ej.ehs_preset("paper")
    c = ej.paper_proposed()
    ref = ej.paper_reference()
    for seed in range(5):
        y = random_state(jax.random.PRNGKey(seed), plant, c, ref, scale=0.5)
        _, dcs = c(0.1 * seed, y[0], y[1], plant, ref)
        dphi = dcs["ndso"].eps_hat + c.omega * dcs["ndso"].xhat
        innov = plant.to_strict_feedback(y[0])[0] - y[1]["ndso"].xhat[0]
        expected = c.omega * c.observer_gains() * innov
        np.testing.assert_allclose(dphi, expected, rtol=1e-8, atol=1e-6 * float(jnp.max(jnp.abs(c.omega * dcs["ndso"].xhat))))


def test_adaptive_law_and_projection():
    plant = ej.ehs_preset("paper")
    ref = ej.paper_reference()
    c = ej.paper_proposed()
    st0 = c.init(plant, ref)
    x = plant.initial_state()
    # theta at zero with a negative update: the projection holds it
    st_neg = dict(st0, theta=jnp.array([0.0, 0.0, 0.0]))
    _, d = c(0.0, x, st_neg, plant, ref)
    assert np.all(np.asarray(d["theta"]) >= 0)
    c_raw = ej.paper_proposed(project_theta=False)
    diag = c_raw.diagnostics(0.0, x, st0, plant, ref)
    _, d = c_raw(0.0, x, st0, plant, ref)
    phisq = jnp.stack([0.0, c_raw.bases[1].phi_sq(diag["xhat"].at[0].set(0.0)), c_raw.bases[2].phi_sq(diag["xhat"].at[0].set(0.0))])
    expected = 0.5 * c_raw.gamma * diag["z"] * phisq - c_raw.lam * st0["theta"]
    np.testing.assert_allclose(d["theta"], expected, rtol=1e-12)


@pytest.mark.parametrize(
    "kw, word",
    [
        (dict(gamma=(0.0, -1.0, 1.0)), "gamma"),
        (dict(lam=(0.0, -1.0, 1.0)), "lambda"),
        (dict(tau=0.0), "tau"),
        (dict(delta=-5.0), "delta"),
        (dict(l_coeff=(3.0, -3.0, 1.0)), "l_coeff"),
        (dict(kappa=(1.0, 2.0)), "entries|basis"),
        (dict(omega=(0.0, 15.0)), "omega"),
        (dict(iota="2/3"), "iota"),
    ],
)
def test_bad_proposed_configuration(kw, word):
    with pytest.raises(ValueError, match=word):
        ej.paper_proposed(**kw)


def test_non_hurwitz_observer_rejected():
    # s^3 + l1 s^2 + l2 s + l3 with l1 l2 < l3 is not Hurwitz
    with pytest.raises(ValueError, match="Hurwitz"):
        ej.paper_proposed(l_coeff=(0.1, 0.1, 1.0))
