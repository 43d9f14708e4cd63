"""The spec and its margins (ehsjax/_batch/_spec.py): bad bounds refused naming the value,
margins on dicts and arrays, finite for failed runs, under vmap and grad."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ehsjax
from ehsjax._batch._spec import FAILED_MARGIN


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), True, "1"])
def test_spec_bad_bounds_raise_naming_the_value(bad):
    with pytest.raises(ValueError, match="e_max"):
        ehsjax.Spec(e_max=bad, u_max=1.0)
    with pytest.raises(ValueError, match="rms_max"):
        ehsjax.Spec(e_max=1.0, u_max=1.0, rms_max=bad)


def test_spec_margins_on_dicts_and_arrays():
    spec = ehsjax.Spec(e_max=2.0, u_max=10.0, rms_max=1.0)
    sim_like = {"max_abs_error_steady": 1.0, "max_abs_u": 5.0, "rms_error_steady": 0.5, "success": True}
    m = spec.margins(sim_like, 0)
    assert {k: float(v) for k, v in m.items()} == {"stable": 1.0, "max_abs_error_steady": 0.5, "max_abs_u": 0.5,
                                                  "rms_error_steady": 0.5}
    arrays = {"max_abs_error_steady": np.array([1.0, 4.0, np.inf]), "max_abs_u": np.array([5.0, 5.0, np.inf]),
              "rms_error_steady": np.array([0.1, 0.1, np.inf])}
    m = spec.margins(arrays, np.array([0, 0, 1]))
    np.testing.assert_allclose(m["max_abs_error_steady"], [0.5, -1.0, FAILED_MARGIN])
    np.testing.assert_allclose(m["stable"], [1.0, 1.0, FAILED_MARGIN])
    assert all(np.all(np.isfinite(v)) for v in m.values())
    np.testing.assert_array_equal(np.asarray(spec.holds(arrays, np.array([0, 0, 1]))), [True, False, False])


def test_spec_margins_vmap_and_grad():
    spec = ehsjax.Spec(e_max=2.0, u_max=10.0)

    def f(e, code):
        return spec.margins({"max_abs_error_steady": e, "max_abs_u": 1.0}, code)["max_abs_error_steady"]

    assert float(jax.grad(f)(1.0, 0)) == pytest.approx(-0.5)
    assert float(jax.grad(f)(jnp.inf, 0)) == 0.0  # failed: finite value, zero gradient
    assert float(jax.grad(f)(1.0, 1)) == 0.0
    out = jax.vmap(f)(jnp.array([0.0, 1.0, 2.0]), jnp.array([0, 0, 0]))
    np.testing.assert_allclose(out, [1.0, 0.5, 0.0])
