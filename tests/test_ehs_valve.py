"""The order-4 EHS with spool dynamics (`EHSValve`, ehsjax/_plant/_ehs_valve.py) and the
n = 4 proposed controller designed for it (`valve_proposed`)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ehsjax as ej
from ehsjax import EHSValve, ehs_valve_preset, valve_proposed


def test_valve_plant_dynamics_and_strict_feedback_form():
    p = ehs_valve_preset(tau_v=2e-3)
    assert p.order == 4 and len(p.state_names) == 5
    x = jnp.array([0.1, 0.2, 3e6, 5e6, 70.0])
    u = 0.4
    dx = p.dynamics(0.0, x, u)
    assert float(dx[4]) == pytest.approx((-70.0 + float(p.k_v) * u) / 2e-3)
    # the hydraulics are the ideal-spool EHS driven by the spool's equivalent command
    np.testing.assert_allclose(dx[:4], ej.ehs_preset("paper").dynamics(0.0, x[:4], 70.0 / float(p.k_v)), rtol=1e-13)
    f, g, d = p.true_terms(0.0, x, 1.0)
    xs = p.to_strict_feedback(x)
    dxs = jax.jvp(p.to_strict_feedback, (x,), (dx,))[1]
    np.testing.assert_allclose(dxs, f + g * jnp.concatenate([xs[1:], jnp.array([u])]) + d, rtol=1e-12)
    assert float(g[3]) == pytest.approx(float(p.k_v) / 2e-3)
    # known g from the output only; steady flow gain equals the ideal model's kt
    np.testing.assert_array_equal(p.known_g(0.2, jnp.zeros(4)), p.known_g(0.2, jnp.ones(4)))
    kg = p.known_g(0.2, None)
    assert float(kg[2] * p.k_v) == pytest.approx(float(ej.ehs_preset("paper").g3_nominal(0.2)))
    assert p.g_bounds().shape == (3,) and float(p.g_bounds()[2]) >= float(kg[2])
    assert p.replace(tau_v=1e-3).parameters()["tau_v"] == 1e-3
    assert bool(p.diverged(x.at[4].set(jnp.nan))) and not bool(p.diverged(x))
    with pytest.raises(ValueError, match="tau_v"):
        EHSValve(tau_v=0.0)
    with pytest.raises(ValueError, match="unknown"):
        EHSValve(tau=1.0)


class _ConstantInput(ej.AbstractController):
    name = "constant"

    def init(self, plant, reference):
        return {"dummy": jnp.zeros(())}

    def __call__(self, t, x, state, plant, reference):
        return jnp.asarray(2.0), {"dummy": jnp.zeros(())}


def test_spool_is_first_order():
    p = ehs_valve_preset(tau_v=1.5e-3)
    opts = ej.Options(metric_dt=1e-3, bounds=ej.Bounds(enabled=False))
    s = ej.simulate(p, _ConstantInput(), t1=0.01, save_dt=1e-3, options=opts)
    expect = float(p.k_v) * 2.0 * (1 - np.exp(-s.t / 1.5e-3))
    np.testing.assert_allclose(s.x[:, 4], expect, rtol=1e-7, atol=1e-9)


def test_order4_proposed_tracks():
    p = ehs_valve_preset()
    c = valve_proposed(p)
    assert c.order == 4 and all(b is not None for b in c.bases[1:])
    s = ej.simulate(p, c, t1=0.6, save_dt=1e-2)
    assert s.result == 0
    late = (s.t_metric >= 0.55)
    # from x = 0 to the reference at 0.25 m (velocity limited to 1 m/s), then tracking
    assert np.max(np.abs(s.error_metric[late])) < 2e-5
    assert s.metrics["peak_abs_error_transient"] == pytest.approx(0.25, rel=0.01)
