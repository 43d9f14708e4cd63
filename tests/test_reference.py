"""The references' sine and cosine: values, derivatives and the compiled form."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ehsjax as ej
from ehsjax._core._math import sincos


@pytest.mark.parametrize("half_width", [7.0, 1e3, 1e6])
def test_sincos_is_libms_to_rounding(half_width):
    rng = np.random.default_rng(0)
    x = np.concatenate([np.linspace(-half_width, half_width, 20001), rng.uniform(-half_width, half_width, 20000),
                        np.arange(-8, 9) * np.pi / 4])  # the quadrants' edges
    s, c = jax.jit(sincos)(jnp.asarray(x))
    assert np.max(np.abs(np.asarray(s) - np.sin(x))) <= 2.3e-16
    assert np.max(np.abs(np.asarray(c) - np.cos(x))) <= 2.3e-16


def test_sincos_derivatives_are_cos_and_minus_sin():
    x = jnp.linspace(-10.0, 10.0, 2001)
    ds = jax.vmap(jax.grad(lambda v: sincos(v)[0]))(x)
    dc = jax.vmap(jax.grad(lambda v: sincos(v)[1]))(x)
    # each derivative is the other's series less its last term (0.785^16 / 16! = 1.0e-15)
    assert np.max(np.abs(np.asarray(ds) - np.cos(np.asarray(x)))) <= 1.5e-15
    assert np.max(np.abs(np.asarray(dc) + np.sin(np.asarray(x)))) <= 1.5e-15


def test_the_reference_and_its_derivatives_at_long_times():
    a, f, p = np.array([0.2, 0.05, 0.01]), np.array([0.5, 3.0, 0.0]), np.array([0.0, 1.0, 0.3])
    ref = ej.SineSumReference(0.25, a, f, p)
    t = np.linspace(0.0, 2000.0, 40001)
    x, dx, ddx = (np.asarray(v) for v in jax.vmap(ref)(jnp.asarray(t)))
    w = 2 * np.pi * f
    arg = np.outer(t, w) + p
    # numpy's own `w t + phase` carries a rounding of about 1e-16 |w t| (4e-12 rad at 2000 s, 3 Hz)
    slack = 4e-16 * np.max(np.abs(arg))  # the two angles, each within a few roundings of the true one
    assert np.max(np.abs(x - (0.25 + np.sum(a * np.sin(arg), 1)))) <= slack * np.sum(a) + 1e-15
    assert np.max(np.abs(dx - np.sum(a * w * np.cos(arg), 1))) <= slack * np.sum(a * w) + 1e-14
    assert np.max(np.abs(ddx + np.sum(a * w * w * np.sin(arg), 1))) <= slack * np.sum(a * w * w) + 1e-13
    tj = jnp.asarray(t[::400])
    d1 = jax.vmap(jax.grad(lambda s: ref(s)[0]))(tj)
    d2 = jax.vmap(jax.grad(lambda s: ref(s)[1]))(tj)
    np.testing.assert_allclose(np.asarray(d1), dx[::400], rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.asarray(d2), ddx[::400], rtol=0, atol=1e-13)


def test_a_batched_reference_compiles_without_libm_sines():
    # XLA's CPU backend calls libm per element for float64 sin and cos; the reference avoids both.
    ref = ej.paper_reference()
    hlo = jax.jit(jax.vmap(ref)).lower(jnp.linspace(0.0, 1.0, 32)).compile().as_text()
    assert " sine(" not in hlo and " cosine(" not in hlo
    assert " multiply(" in hlo  # the check reads the compiled text it thinks it reads
