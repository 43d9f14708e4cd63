"""The linear ADRC baseline: ESO gains, exact estimation on a known chain, the EHS, bad input, gradients."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import zero_f

import ehsjax as ej

# ---- gains and structure ---------------------------------------------------------------


@pytest.mark.parametrize("order", [1, 2, 3, 4])
def test_eso_gains_are_binomial_and_every_pole_is_at_minus_omega_o(order):
    wo, wc = 7.0, 2.5
    c = ej.ADRC(omega_o=wo, omega_c=wc, order=order)
    beta = np.asarray(c.eso_gains())
    np.testing.assert_allclose(beta, [math.comb(order + 1, i) * wo**i for i in range(1, order + 2)], rtol=1e-15)
    A = np.asarray(c.eso_matrix())
    # Characteristic polynomial of the estimation error: exactly (s + omega_o)^(n+1).
    np.testing.assert_allclose(np.poly(A), np.poly(np.full(order + 1, -wo)), rtol=1e-12)
    # A repeated root of multiplicity m is only computable to about eps^(1/m) relative.
    eig = np.linalg.eigvals(A)
    np.testing.assert_allclose(eig, -wo, atol=wo * 1e-3)
    # Feedback gains: (s + omega_c)^n, k_i multiplying the error in y^(i-1).
    k = np.asarray(c.feedback_gains())
    np.testing.assert_allclose(np.concatenate([[1.0], k[::-1]]), np.poly(np.full(order, -wc)), rtol=1e-12)


def test_named_gains_and_with_gains():
    c = ej.make_controller("adrc")
    assert c.label == "adrc" and c.name == "adrc"
    assert c.gain_names() == ["omega_o", "omega_c", "b0_scale"]
    assert c.gains() == {"omega_o": 1950.0, "omega_c": 487.5, "b0_scale": 1.0}
    c2 = c.with_gains({"omega_o": 800.0})
    assert float(c2.omega_o) == 800.0 and float(c2.omega_c) == 487.5
    assert c2.omega_o.dtype == jnp.float64 and not c2.estimates_state
    assert c.observer_design() is None
    assert "adrc" in ej.CONTROLLERS


def test_reference_derivatives_are_exact():
    ref = ej.SineSumReference(0.1, [0.2, 0.05], [0.5, 3.0], [0.0, 1.0])
    t = 0.37
    r = np.asarray(ref.derivatives(t, 5))
    w = 2 * np.pi * np.asarray([0.5, 3.0])
    a, ph = np.asarray([0.2, 0.05]), np.asarray([0.0, 1.0])
    expect = [0.1 + np.sum(a * np.sin(w * t + ph))]
    for k in range(1, 6):
        expect.append(np.sum(a * w**k * np.sin(w * t + ph + k * np.pi / 2)))
    np.testing.assert_allclose(r, expect, rtol=1e-12, atol=1e-12)


def test_held_rates_drive_the_eso_with_the_held_input():
    plant = ej.ehs_preset("paper")
    ref = ej.paper_reference()
    c = ej.make_controller("adrc")
    state = {"z": jnp.asarray([0.01, 0.1, 2.0, -3e4])}
    x = plant.initial_state().at[0].set(0.012)
    u, rates = c(0.1, x, state, plant, ref)
    held = c.held_rates(0.1, x, state, u + 0.5, plant, ref)
    b0 = float(np.prod(plant.known_g(x[0], x[:3])))
    np.testing.assert_allclose(held["z"] - rates["z"], [0.0, 0.0, b0 * 0.5, 0.0], rtol=1e-12, atol=1e-9)


# ---- a chain with known constant g and zero f ------------------------------------------------


G, D = (1.0, 2.0, 0.5), (0.1, -0.2, 0.5)


@pytest.fixture(scope="module")
def chain_runs():
    plant = ej.ChainPlant(g=G, d=D, f=zero_f)
    ref = ej.SineSumReference(0.0, [0.5], [0.2])
    return {bs: ej.simulate(plant, ej.ADRC(omega_o=40.0, omega_c=10.0, b0_scale=bs), ref, t1=6.0)
            for bs in (1.0, 1.25)}


def test_chain_tracks_and_the_eso_converges_to_the_lumped_term(chain_runs):
    """With f = 0 and constant d: y' = g1 x2 + d1, y'' = g1 (g2 x3 + d2) and
    y''' = g1 g2 g3 u + g1 g2 d3, so with b0 = g1 g2 g3 the total disturbance is the
    constant g1 g2 d3 and the ESO error decays to zero (poles at -omega_o)."""
    s = chain_runs[1.0]
    assert s.metrics["success"]
    assert s.metrics["max_abs_error_steady"] < 1e-6  # measured 3.2e-8 over [2, 6] s
    np.testing.assert_allclose(s.diagnostics["b0"], np.prod(G), rtol=1e-14)
    sel = s.t >= 3.0
    z, x = s.diagnostics["eso"][sel], s.x[sel]
    np.testing.assert_allclose(z[:, 0], x[:, 0], atol=1e-10)
    np.testing.assert_allclose(z[:, 1], G[0] * x[:, 1] + D[0], atol=1e-10)
    np.testing.assert_allclose(z[:, 2], G[0] * (G[1] * x[:, 2] + D[1]), atol=1e-9)
    np.testing.assert_allclose(z[:, 3], G[0] * G[1] * D[2], atol=1e-9)  # measured 4.7e-12


def test_chain_with_a_wrong_b0_lumps_the_mismatch(chain_runs):
    """b0 = 1.25 b: the total disturbance is g1 g2 d3 + (b - b0) u, time-varying;
    the ESO follows it with the lag its bandwidth allows."""
    s = chain_runs[1.25]
    assert s.metrics["success"]
    sel = s.t >= 3.0
    lumped = G[0] * G[1] * D[2] + (np.prod(G) - s.diagnostics["b0"][sel]) * s.u[sel]
    err = np.max(np.abs(s.diagnostics["total_disturbance_hat"][sel] - lumped))
    assert err < 0.05 * np.max(np.abs(lumped))  # measured 0.031 against |lumped| up to ~2
    assert s.metrics["max_abs_error_steady"] < 2e-4  # measured 7.0e-5


# ---- the EHS -----------------------------------------------------------------------------


def test_ehs_default_succeeds_at_the_measured_level():
    """Paper preset, paper reference, t1 = 2 s (steady window [1, 2] s), default options.
    Measured: max |e| 7.6e-5 m, peak |u| 101.57 V (proposed-revised: 101.83 V, the
    budget the default bandwidths were chosen against; benchmarks/adrc_bandwidth.py)."""
    s = ej.simulate(ej.ehs_preset("paper"), ej.make_controller("adrc"), t1=2.0)
    assert s.metrics["success"]
    assert s.metrics["max_abs_error_steady"] < 1.2e-4
    assert s.metrics["max_abs_u"] <= 101.83
    assert {"u", "eso", "total_disturbance_hat", "b0"} <= set(s.diagnostics)
    assert "xhat" not in s.diagnostics  # the ESO estimates output derivatives, not x3


# ---- bad input ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kw, word",
    [
        ({"omega_o": 0.0}, "omega_o"),
        ({"omega_o": -5.0}, "omega_o"),
        ({"omega_o": float("nan")}, "omega_o"),
        ({"omega_o": float("inf")}, "omega_o"),
        ({"omega_c": 0.0}, "omega_c"),
        ({"omega_c": float("nan")}, "omega_c"),
        ({"b0_scale": 0.0}, "b0_scale"),
        ({"b0_scale": float("nan")}, "b0_scale"),
        ({"order": 0}, "order"),
        ({"order": 2.5}, "order"),
    ],
)
def test_bad_values_raise_naming_them(kw, word):
    with pytest.raises(ValueError, match=word):
        ej.ADRC(**kw)


def test_bad_gains_and_wrong_order_raise():
    c = ej.make_controller("adrc")
    with pytest.raises(ValueError, match="omega_o"):
        c.with_gains({"omega_o": -1.0})
    with pytest.raises(ValueError, match="b0_scale"):
        c.with_gains({"b0_scale": 0.0})
    with pytest.raises(ValueError, match="order 2"):
        ej.ADRC(order=2).init(ej.ehs_preset("paper"), ej.paper_reference())
    with pytest.raises(ValueError, match="order"):
        ej.simulate(ej.ehs_preset("paper"), ej.ADRC(order=4), t1=0.01)


# ---- gradients ---------------------------------------------------------------------------------


def test_gradient_wrt_omega_o_is_finite_and_matches_finite_differences():
    plant, ref = ej.ehs_preset("paper"), ej.paper_reference()
    base = ej.make_controller("adrc")
    t1 = 0.05
    ts = jnp.linspace(0.0, t1, 101)
    options = ej.Options(bounds=ej.Bounds(enabled=False))

    def cost(w):
        c = eqx.tree_at(lambda c: c.omega_o, base, w)
        _, em, _, _ = ej.rollout(plant, c, ref, t1, None, ts, options)
        return jnp.log(jnp.mean(em[:, 0] ** 2))

    f = jax.jit(cost)
    w = jnp.asarray(1950.0)
    g = jax.jit(jax.grad(cost))(w)
    assert np.isfinite(g) and g != 0
    h = 1e-3 * float(w)
    np.testing.assert_allclose(g, (f(w + h) - f(w - h)) / (2 * h), rtol=1e-4)  # measured 1e-5
