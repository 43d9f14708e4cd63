"""The Gaussian RBF bases (ehsjax/_core/_rbf.py): the norm bounded by the number of nodes,
Lemma 5 (more inputs never increase it), and bad centres or widths."""

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ehsjax as ej


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-5, 5), min_size=3, max_size=3), st.integers(1, 12), st.floats(0.1, 5.0))
def test_basis_norm_bounded_by_number_of_nodes(v, n_nodes, width):
    rng = np.random.default_rng(n_nodes)
    b = ej.GaussianRBF((0, 1, 2), rng.uniform(-3, 3, (3, n_nodes)), width)
    assert float(b.phi_sq(jnp.asarray(v))) <= n_nodes + 1e-12


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-5, 5), min_size=4, max_size=4), st.integers(1, 3))
def test_lemma5_more_inputs_never_increase_the_norm(v, k):
    """Lemma 5: ||phi(x_bar_m)||^2 <= ||phi(x_bar_k)||^2 <= N for m > k."""
    rng = np.random.default_rng(k)
    centres = rng.uniform(-2, 2, (4, 7))
    full = ej.GaussianRBF((0, 1, 2, 3), centres, 1.3)
    part = ej.GaussianRBF(tuple(range(k)), centres[:k], 1.3)
    vv = jnp.asarray(v)
    assert float(full.phi_sq(vv)) <= float(part.phi_sq(vv)) + 1e-12 <= 7 + 1e-12


def test_bad_basis():
    with pytest.raises(ValueError, match="centres"):
        ej.GaussianRBF((0, 1), jnp.zeros((3, 5)), 1.0)
    with pytest.raises(ValueError, match="widths"):
        ej.GaussianRBF((0, 1), jnp.zeros((2, 5)), -1.0)
