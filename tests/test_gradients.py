"""Gradients through the rollout: finite, equal to finite differences, plain and under vmap."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ehsjax as ej
from ehsjax._loop._options import metric_grid
from ehsjax._designs import make_controller
from ehsjax._batch._params import resolve
from ehsjax._batch._tune import lower_bound, rollout_terms, tune


# Finite differences of an adaptive solve are only as good as its tolerance: compare
# gradients on a tight one, so a mismatch is the gradient's and not the solver's.
GRAD_OPTIONS = ej.Options(solver=ej.Solver("dopri8", dt=1e-7, rtol=1e-11, atol=1e-11), bounds=ej.Bounds(enabled=False))


def _cost(plant, controller, names, t1, ts_dt=5e-4):
    spec = tuple(resolve(plant, controller, names))
    ts = jnp.asarray(metric_grid(t1, ts_dt))
    ref = ej.paper_reference()

    def f(v):
        tr, ef, ch, rms, ceiling, ok = rollout_terms(plant, controller, spec, v, ref, t1, ts, GRAD_OPTIONS, (t1 / 2, t1))
        return jnp.log(tr)

    return f


def _fd(f, v, i, rel=1e-4):
    h = rel * abs(float(v[i]))
    e = jnp.zeros_like(v).at[i].set(h)
    return (f(v + e) - f(v - e)) / (2 * h)


def test_pid_gradient_matches_finite_differences():
    plant = ej.ehs_preset("paper")
    f = jax.jit(_cost(plant, ej.PID(), ["Kp", "Ki", "Kd"], 0.5))
    v = jnp.array([500.0, 1e4, 0.01])
    g = jax.jit(jax.grad(f))(v)
    assert np.all(np.isfinite(g))
    for i in range(3):
        np.testing.assert_allclose(g[i], _fd(f, v, i), rtol=1e-3)


@pytest.fixture(scope="module")
def proposed_cost():
    plant = ej.ehs_preset("paper")
    c = make_controller("proposed-revised", plant)
    names = ["kappa1", "kappa2", "omega2", "omega3"]
    return jax.jit(_cost(plant, c, names, 0.3)), jnp.array([500.0, 300.0, 15.0, 150.0])


def test_proposed_gradient_finite_and_matches_fd(proposed_cost):
    """Through the NDSO, the networks, the filters, sign(z)|z|^iota, the orifice
    square roots, tanh(1e4 v) and the valve's switch on sign(u)."""
    f, v = proposed_cost
    g = jax.jit(jax.grad(f))(v)
    assert np.all(np.isfinite(g))
    for i in range(v.shape[0]):
        # Compared as relative sensitivities d log(cost) / d log(gain); below 1e-7 the
        # finite difference is at the level of the adaptive solver's tolerance.
        np.testing.assert_allclose(g[i] * v[i], _fd(f, v, i, rel=1e-3) * v[i], rtol=1e-3, atol=1e-7)


def test_gradient_under_vmap_equals_single(proposed_cost):
    f, v = proposed_cost
    vs = jnp.stack([v, v * jnp.array([1.1, 0.9, 1.2, 0.8])])
    gb = jax.jit(jax.vmap(jax.grad(f)))(vs)
    g0 = jax.jit(jax.grad(f))(vs[1])
    assert np.all(np.isfinite(gb))
    np.testing.assert_allclose(gb[1], g0, rtol=1e-6, atol=1e-6 * float(jnp.max(jnp.abs(g0))))


def test_gradient_through_the_literal_transient_is_finite():
    """The first 20 ms of the paper's design (|u| ~ 1e4 V, pressures at the rails)."""
    plant = ej.ehs_preset("paper")
    f = jax.jit(_cost(plant, ej.paper_proposed(), ["kappa1", "omega3"], 0.004, ts_dt=1e-4))
    g = jax.jit(jax.grad(f))(jnp.array([500.0, 150.0]))
    assert np.all(np.isfinite(g))


def test_constraints_and_bad_input():
    assert lower_bound("kappa2", 0.6)[0] == 1.0
    assert lower_bound("omega3", 0.6)[0] == pytest.approx(3.8)
    plant = ej.ehs_preset("paper")
    c = make_controller("proposed-revised", plant)
    with pytest.raises(ValueError, match="omega2"):
        tune(plant, c.with_gains({"omega2": 3.0}), ["omega2"], steps=1, t1=0.1, log=lambda *a: None)
    with pytest.raises(ValueError, match="nope1"):
        tune(plant, c, ["nope1"], steps=1, t1=0.1)
    with pytest.raises(ValueError, match="steps"):
        tune(plant, c, ["kappa1"], steps=0, t1=0.1)
    with pytest.raises(ValueError, match="t1"):
        tune(plant, c, ["kappa1"], steps=1, t1=-1.0)


def test_tune_lowers_the_cost_and_keeps_constraints():
    plant = ej.ehs_preset("paper")
    res = tune(plant, ej.PID(), ["Kp", "Ki"], t1=0.4, steps=3, starts=2, learning_rate=0.1, log=lambda *a: None)
    assert res.meta["best_cost"] < res.meta["initial_cost"]
    assert np.all(res.history["params"] > 0)
    assert res.history["cost"].shape == (4, 2)
