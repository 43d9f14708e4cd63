import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ehsjax as ej
from ehsjax._core._math import odd_power, parse_iota, signed_sqrt, vector_log
from ehsjax._plant import EHS_PARAMETERS, PRESETS


def test_presets_as_printed_and_corrected():
    pp = ej.ehs_preset("paper-as-printed")
    assert float(pp.Ct) == 1.8e-8
    p = ej.ehs_preset("paper")
    assert float(p.Ct) == pytest.approx(1.8e-13)
    # every other printed value is identical
    for k in EHS_PARAMETERS:
        if k != "Ct":
            assert float(getattr(p, k)) == float(getattr(pp, k)), k
    assert float(pp.Ps) == 1e7 and float(pp.Pt) == 1e5 and float(pp.kt) == 2e-8
    np.testing.assert_array_equal(np.asarray(p.initial_state()), [0.0, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_derived_x3_dynamics_equal_papers_f3_g3_d3(preset):
    """d/dt (A1 P1 - A2 P2) from the physical model equals f3 + g3 u + d3 of (73)."""
    plant = ej.ehs_preset(preset)
    rng = np.random.default_rng(0)
    for _ in range(50):
        x = jnp.array([rng.uniform(0, 0.5), rng.uniform(-1, 1), rng.uniform(-1e5, 1.1e7), rng.uniform(-1e5, 1.1e7)])
        u = rng.uniform(-10, 10)
        dx = plant.dynamics(0.0, x, u)
        dx3 = float(plant.A1 * dx[2] - plant.A2 * dx[3])
        f, g, d = plant.true_terms(0.0, x, u)
        expected = float(f[2] + g[2] * u + d[2])
        assert dx3 == pytest.approx(expected, rel=1e-10, abs=1e-6)
        # x1' = x2 and x2' = f2 + g2 x3 + d2
        xs = plant.to_strict_feedback(x)
        assert float(dx[0]) == pytest.approx(float(xs[1]))
        assert float(dx[1]) == pytest.approx(float(f[1] + g[1] * xs[2] + d[1]), rel=1e-12, abs=1e-9)


def test_paper_formulas_written_out():
    """f2, f3, d3, g3 as printed in Section 5, evaluated independently."""
    p = ej.ehs_preset("paper-as-printed")
    x, v, P1, P2 = 0.1, 0.3, 6e6, 3e6
    V1 = 1.15e-4 + 1.2e-4 * x
    V2 = 1.15e-4 + 1.2e-4 * (0.5 - x)
    f, g, d = p.true_terms(0.0, jnp.array([x, v, P1, P2]), 1.0)
    assert float(f[1]) == pytest.approx((-45 * v - 0.01 * np.tanh(1e4 * v)) / 0.327)
    assert float(f[2]) == pytest.approx(-(1.2e-4**2 / V1 + 1.2e-4**2 / V2) * 1.5e9 * v)
    assert float(d[2]) == pytest.approx(-(1.2e-4 / V1 + 1.2e-4 / V2) * 1.5e9 * 1.8e-8 * (P1 - P2))
    R1, R2 = np.sqrt(1e7 - P1), np.sqrt(P2 - 1e5)
    assert float(g[2]) == pytest.approx((1.2e-4 / V1 * R1 + 1.2e-4 / V2 * R2) * 1.5e9 * 2e-8, rel=1e-6)
    assert float(d[1]) == pytest.approx(-10 / 0.327)


def test_signed_sqrt_and_odd_power_are_exact_away_from_zero_and_smooth_at_zero():
    dp = jnp.array([-1e6, -1e4, 1e4, 5e6])
    np.testing.assert_allclose(signed_sqrt(dp, 1e3), np.sign(dp) * np.sqrt(np.abs(dp)), rtol=3e-3)
    np.testing.assert_allclose(signed_sqrt(dp[jnp.array([0, 3])], 1e3), np.sign(dp[jnp.array([0, 3])]) * np.sqrt(np.abs(dp[jnp.array([0, 3])])), rtol=1e-6)
    g = jax.grad(lambda p: signed_sqrt(p, 1e3))(0.0)
    assert np.isfinite(g) and g == pytest.approx(1e3**-0.5)
    z = jnp.array([-0.3, -1e-5, 2e-6, 0.7])
    np.testing.assert_allclose(odd_power(z, 0.6, 1e-9), np.sign(z) * np.abs(z) ** 0.6, rtol=1e-6)
    gz = jax.grad(lambda z: odd_power(z, 0.6, 1e-9))(0.0)
    assert np.isfinite(gz) and gz > 0


def test_vector_log_is_numpys_to_3_ulp_with_its_edges_and_derivative():
    rng = np.random.default_rng(0)
    x = np.concatenate([np.exp(rng.uniform(-708.0, 709.0, 100000)), rng.uniform(0.5, 2.0, 50000),
                        1.0 + rng.uniform(-1e-6, 1e-6, 1000), 2.0 ** np.arange(-1022, 1024, 7.0)])
    got, want = np.asarray(jax.jit(vector_log)(jnp.asarray(x))), np.log(x)
    assert np.max(np.abs(got - want) / np.spacing(np.maximum(np.abs(want), 1e-300))) <= 3.0
    edges = jnp.array([np.inf, 0.0, -0.0, -1.0, -np.inf, np.nan, 1.0, np.finfo(np.float64).max])
    np.testing.assert_array_equal(np.asarray(jax.jit(vector_log)(edges)),
                                  np.asarray(jax.jit(jnp.log)(edges)))  # XLA's own log at the edges
    d = jax.vmap(jax.grad(vector_log))(jnp.asarray([1e-300, 0.3, 1.0, 7.0, 1e300]))
    np.testing.assert_allclose(np.asarray(d), 1.0 / np.array([1e-300, 0.3, 1.0, 7.0, 1e300]), rtol=1e-15)


def test_a_batched_odd_power_compiles_without_libm_logs():
    # XLA's CPU backend calls libm per element for a float64 log; the odd power avoids it.
    hlo = jax.jit(jax.vmap(lambda z: odd_power(z, 0.6, 1e-3))).lower(jnp.linspace(-1.0, 1.0, 32)).compile().as_text()
    assert " log(" not in hlo
    assert " exponential(" in hlo  # the check reads the compiled text it thinks it reads


@pytest.mark.parametrize(
    "kw, word",
    [({"m": 0.0}, "m"), ({"beta": -1.0}, "beta"), ({"V10": float("nan")}, "V10"), ({"Ct": -1e-12}, "Ct"),
     ({"mass": 1.0}, "mass"), ({"b3": float("inf")}, "b3")],
)
def test_bad_plant_parameters_name_the_value(kw, word):
    with pytest.raises(ValueError, match=word):
        ej.ehs_preset("paper", **kw)


def test_unknown_preset():
    with pytest.raises(ValueError, match="no-such"):
        ej.ehs_preset("no-such")


@pytest.mark.parametrize("bad", [0.4, 1.0, "2/4", (3, 4), "4/5", 0.75, "x"])
def test_bad_iota(bad):
    with pytest.raises(ValueError, match="iota"):
        parse_iota(bad)
    with pytest.raises(ValueError, match="iota"):
        ej.Backstepping(iota=bad)


def test_good_iota():
    assert parse_iota(0.6) == (3, 5)
    assert parse_iota("7/9") == (7, 9)


def test_reference_derivatives_and_json(tmp_path):
    ref = ej.paper_reference()
    x, dx, ddx = ref(0.3)
    assert float(x) == pytest.approx(0.25 + 0.2 * np.sin(np.pi * 0.3))
    assert float(dx) == pytest.approx(float(jax.grad(lambda t: ref(t)[0])(0.3)))
    assert float(ddx) == pytest.approx(float(jax.grad(lambda t: ref(t)[1])(0.3)))
    p = tmp_path / "r.json"
    p.write_text('{"offset": 0.25, "sines": [{"amplitude": 0.2, "frequency_hz": 0.5, "phase": 0.0}]}')
    r2 = ej.SineSumReference.from_json(p)
    assert float(r2(0.7)[0]) == pytest.approx(float(ref(0.7)[0]))
    with pytest.raises(ValueError, match="frequency_hz"):
        ej.SineSumReference.from_dict({"offset": 0, "sines": [{"amplitude": 1, "frequency_hz": -1}]})
    with pytest.raises(ValueError, match="amplitude"):
        ej.SineSumReference.from_dict({"offset": 0, "sines": [{"amplitude": "a", "frequency_hz": 1}]})
