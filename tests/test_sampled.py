"""The sampled-data loop (ehsjax/_loop/_sampled.py): ZOH exact on a linear plant, bounded
seeded measurement noise, the continuous loop as Ts -> 0, the held rates, bad input.
Monte Carlo is tested in tests/test_montecarlo.py."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import zero_f

import ehsjax as ej
from ehsjax._loop._sampled import sampled_batch, simulate_sampled

OPT25 = ej.Options(metric_dt=2.5e-3)


G, D, X0 = (1.0, 2.0), (0.0, 0.5), (0.1, 0.0)
KP, KI, KD, R = 3.0, 1.0, 0.5, 0.3


@pytest.fixture(scope="module")
def linear_loop():
    plant = ej.ChainPlant(G, D, X0, f=zero_f)  # x1' = x2, x2' = 2 u + 0.5
    ref = ej.SineSumReference(R, 0.0, 0.0)  # constant 0.3
    return plant, ej.PID(KP, KI, KD), ref


def _exact_zoh(Ts, n, y_meas=None):
    """The sampled PID loop on the double integrator, exactly, in numpy."""
    (g1, g2), (d1, d2) = G, D
    x1, x2, integ = X0[0], X0[1], 0.0
    xs = []
    for k in range(n):
        xs.append((x1, x2))
        y = x1 if y_meas is None else y_meas[k]
        u = KP * (R - y) + KI * integ + KD * (0.0 - x2)
        a = g2 * u + d2
        x1, x2 = x1 + (g1 * x2 + d1) * Ts + g1 * a * Ts**2 / 2, x2 + a * Ts
        integ += (R - y) * Ts
    return np.asarray(xs), (x1, x2)


def test_zoh_is_exact_on_a_linear_plant(linear_loop):
    plant, pid, ref = linear_loop
    Ts, t1 = 0.01, 0.4
    s = simulate_sampled(plant, pid, ref, t1, Ts, options=OPT25)
    assert s.result == 0 and s.meta["n_samples"] == 40
    xs, last = _exact_zoh(Ts, 40)
    np.testing.assert_allclose(s.samples["x"], xs, atol=1e-9)
    np.testing.assert_allclose(s.samples["t"], Ts * np.arange(40), atol=1e-15)
    # the metric grid is 4 points per interval; its last point is the state at t1
    assert s.t_metric.shape == (161,) and s.t_metric[-1] == pytest.approx(t1)
    assert s.error_metric[-1] == pytest.approx(last[0] - R, abs=1e-9)
    # u is held: constant within each interval, equal to the sample's u
    np.testing.assert_allclose(s.u_metric[1:].reshape(40, 4), np.repeat(s.samples["u"][:, None], 4, 1))
    # the PID integral's rate is constant on an interval: a once-per-sample Euler update is exact too
    e = simulate_sampled(plant, pid, ref, t1, Ts, options=ej.Options(metric_dt=Ts), controller_update="euler")
    np.testing.assert_allclose(e.samples["x"], xs, atol=1e-9)
    np.testing.assert_allclose(e.samples["controller_state"]["integral"], s.samples["controller_state"]["integral"],
                               atol=1e-12)


def test_noise_is_bounded_seeded_and_enters_the_law(linear_loop):
    plant, pid, ref = linear_loop
    Ts, t1, nz = 0.01, 0.4, 1e-3
    a = simulate_sampled(plant, pid, ref, t1, Ts, noise=nz, seed=7, options=OPT25)
    b = simulate_sampled(plant, pid, ref, t1, Ts, noise=nz, seed=7, options=OPT25)
    c = simulate_sampled(plant, pid, ref, t1, Ts, noise=nz, seed=8, options=OPT25)
    w = a.samples["y_meas"] - a.samples["x"][:, 0]
    assert np.all(np.abs(w) <= nz) and np.max(np.abs(w)) > 0.5 * nz
    np.testing.assert_array_equal(a.error_metric, b.error_metric)
    assert a.metrics == b.metrics
    assert not np.array_equal(a.samples["y_meas"], c.samples["y_meas"])
    # the law saw the noisy sample (and the integral integrated the held noisy y)
    xs, _ = _exact_zoh(Ts, 40, y_meas=a.samples["y_meas"])
    np.testing.assert_allclose(a.samples["x"], xs, atol=1e-9)
    # identical under vmap (same seed): the batched core reproduces the single runs
    bt = sampled_batch(plant, pid, ref, t1, Ts, noises=[nz, nz, 0.0], seeds=[7, 8, 0], options=OPT25)
    assert bt["result"].tolist() == [0, 0, 0]
    for k in ("max_abs_error_steady", "rms_error_steady"):
        assert bt["metrics"][k][0] == pytest.approx(a.metrics[k], rel=1e-9, abs=1e-14)
        assert bt["metrics"][k][1] == pytest.approx(c.metrics[k], rel=1e-9, abs=1e-14)


def test_tiny_Ts_approaches_the_continuous_loop():
    plant, pid, t1 = ej.ehs_preset("paper"), ej.PID(), 0.2
    cont = ej.simulate(plant, pid, t1=t1)
    s = simulate_sampled(plant, pid, None, t1, 1e-5, save_samples=False)
    assert s.result == 0
    d = np.max(np.abs(s.error_metric - np.interp(s.t_metric, cont.t_metric, cont.error_metric)))
    # ZOH acts as a delay of Ts/2: the difference is first order in Ts (measured: 6e-3 m at
    # Ts = 1e-3, 6e-4 at 1e-4, 6e-5 at 1e-5, during the 0.25 m initial transient)
    assert d < 1e-4
    for k in ("peak_abs_error_transient", "max_abs_u"):
        assert s.metrics[k] == pytest.approx(cont.metrics[k], rel=1e-3)


def test_held_rates_use_the_held_input():
    from ehsjax._core._observer import ndso_rhs

    plant, ref = ej.ehs_preset("paper"), ej.paper_reference()
    x = jnp.array([0.1, 0.3, 4e6, 3e6])
    for c in (ej.PID(), ej.Backstepping(), ej.paper_proposed()):
        cs = jax.tree_util.tree_map(lambda a: a + 0.01, c.init(plant, ref))
        u, d = c(0.3, x, cs, plant, ref)
        same = c.held_rates(0.3, x, cs, u, plant, ref)
        for a, b in zip(jax.tree_util.tree_leaves(d), jax.tree_util.tree_leaves(same), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
        other = c.held_rates(0.3, x, cs, u + 1.5, plant, ref)
        if "ndso" not in d:  # PID, BSC: the rates do not involve u
            for a, b in zip(jax.tree_util.tree_leaves(d), jax.tree_util.tree_leaves(other), strict=True):
                np.testing.assert_array_equal(a, b)
            continue
        # the NDSO sees the applied input: the difference is that of (18), (21) at u + 1.5 vs u
        g = plant.known_g(x[0], cs["ndso"].xhat)
        z = jnp.zeros(3)
        ref_d = jax.tree_util.tree_map(lambda p, q: p - q, ndso_rhs(cs["ndso"], x[0], u + 1.5, z, g, z, c.omega),
                                       ndso_rhs(cs["ndso"], x[0], u, z, g, z, c.omega))
        got_d = jax.tree_util.tree_map(lambda p, q: p - q, other["ndso"], d["ndso"])
        for a, b in zip(jax.tree_util.tree_leaves(ref_d), jax.tree_util.tree_leaves(got_d), strict=True):
            np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-6)
        for k in ("theta", "chi", "zeta"):
            np.testing.assert_array_equal(other[k], d[k])


@pytest.mark.parametrize(
    "kw, match",
    [({"Ts": 0.0}, "Ts=0.0"), ({"Ts": -1e-3}, "Ts=-0.001"), ({"Ts": float("nan")}, "Ts=nan"),
     ({"Ts": 2.0}, "Ts=2.0"), ({"Ts": True}, "Ts=True"), ({"Ts": 1e-3, "noise": -1e-6}, "noise=-1e-06"),
     ({"Ts": 1e-3, "noise": float("inf")}, "noise=inf"), ({"Ts": 1e-3, "seed": -1}, "seed=-1"),
     ({"Ts": 1e-3, "seed": 2**32}, "seed=4294967296"),
     ({"Ts": 1e-3, "t1": -1.0}, "t1"), ({"Ts": 1e-3, "controller_update": "tustin"}, "tustin")],
)
def test_sampled_bad_inputs(kw, match):
    kw = {"t1": 1.0, **kw}
    with pytest.raises(ValueError, match=match.replace("(", r"\(")):
        simulate_sampled(ej.ehs_preset("paper"), ej.PID(), None, **kw)
