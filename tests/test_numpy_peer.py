"""The numpy/scipy peer (benchmarks/numpy_peer.py) against the JAX closed loops."""

import importlib.util
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

import ehsjax as ej
from ehsjax._designs import make_controller

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "numpy_peer.py"
_spec = importlib.util.spec_from_file_location("numpy_peer", _PATH)
peer = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(peer)


def _block_paths(controller_name):
    """Where each block of the peer's flat layout lives in ehsjax's `(x_plant, state)` pytree."""
    fam = "proposed" if controller_name.startswith("proposed") else controller_name
    return {
        "pid": {"x": lambda y: y[0], "integral": lambda y: y[1]["integral"]},
        "bsc": {"x": lambda y: y[0], "chi": lambda y: y[1]["chi"], "zeta": lambda y: y[1]["zeta"]},
        "proposed": {
            "x": lambda y: y[0],
            "xhat": lambda y: y[1]["ndso"].xhat,
            "eps_hat": lambda y: y[1]["ndso"].eps_hat,
            "theta": lambda y: y[1]["theta"],
            "chi": lambda y: y[1]["chi"],
            "zeta": lambda y: y[1]["zeta"],
        },
    }[fam]


def _permutation(controller_name, y_tree):
    """`perm` with `peer_flat = jax_flat[perm]` (ravel_pytree order -> peer layout)."""
    flat, unravel = ravel_pytree(y_tree)
    idx_tree = unravel(jnp.arange(flat.shape[0], dtype=jnp.float64))
    paths = _block_paths(controller_name)
    perm = []
    for name, size in peer.state_layout(controller_name):
        idx = np.atleast_1d(np.asarray(paths[name](idx_tree))).astype(int)
        assert idx.shape == (size,), (name, idx.shape, size)
        perm += idx.tolist()
    assert sorted(perm) == list(range(flat.shape[0]))
    return np.asarray(perm), unravel


def _physical_random_state(rng, plant, y0_tree):
    """A random state with physically sized entries (pressures between tank and supply
    and beyond, positions inside the stroke, velocities of either sign, controller
    states of either sign around their scale)."""
    leaves, tree = jax.tree_util.tree_flatten(y0_tree)
    new = []
    for i, leaf in enumerate(leaves):
        a = np.asarray(leaf)
        if i == 0:  # plant (x, v, P1, P2)
            a = np.array([rng.uniform(0.0, 0.5), rng.normal(0.0, 0.3),
                          rng.uniform(-0.1e5, 101e5), rng.uniform(-0.1e5, 101e5)])
        else:
            a = a + (1.0 + np.abs(a)) * rng.normal(size=a.shape) * rng.choice([1e-3, 0.3, 3.0])
        new.append(jnp.asarray(a))
    return jax.tree_util.tree_unflatten(tree, new)


@pytest.mark.parametrize("name", ["pid", "bsc", "proposed-limited", "proposed"])
def test_rhs_equals_jax_vector_field(name):
    plant = ej.ehs_preset("paper")
    controller = make_controller(name, plant)
    reference = ej.paper_reference()
    plant_params, gains = peer.peer_parameters(plant, controller, reference)
    y0 = (plant.initial_state(), controller.init(plant, reference))
    perm, unravel = _permutation(name, y0)
    # same initial state
    np.testing.assert_array_equal(peer.initial_state(plant_params, gains, name), np.asarray(ravel_pytree(y0)[0])[perm])
    vf = jax.jit(lambda t, y: ravel_pytree(ej.vector_field(t, y, (plant, controller, reference)))[0])
    rng = np.random.default_rng(7)
    key = jax.random.PRNGKey(3)
    from helpers import random_state

    states = [y0]
    for i in range(12):
        states.append(_physical_random_state(rng, plant, y0))
    for i in range(6):
        states.append(random_state(jax.random.fold_in(key, i), plant, controller, reference))
    for k, y in enumerate(states):
        t = float(rng.uniform(0.0, 4.0)) if k else 0.0
        jax_dy = np.asarray(vf(t, y))[perm]
        y_flat = np.asarray(ravel_pytree(y)[0])[perm]
        np_dy = peer.rhs(t, y_flat, plant_params, gains, name)
        assert np.all(np.isfinite(jax_dy)), (name, k)
        # rtol 1e-10 per entry; an absolute floor of 1e-13 of the entry's block
        # scale only for entries that cancel to (nearly) zero
        scale = np.maximum(np.abs(jax_dy), 1e-300)
        np.testing.assert_allclose(np_dy, jax_dy, rtol=1e-10, atol=1e-13 * float(np.max(scale)),
                                   err_msg=f"{name}, state {k}")


def test_pid_trajectory_matches_simulate():
    plant = ej.ehs_preset("paper")
    controller = make_controller("pid", plant)
    t1 = 0.3
    sim = ej.simulate(plant, controller, t1=t1)
    assert sim.result == 0
    plant_params, gains = peer.peer_parameters(plant, controller)
    out = peer.simulate_numpy("pid", plant_params, gains, t1, rtol=1e-11, atol=1e-13, method="DOP853",
                              t_eval=sim.t_metric)
    assert out["success"]
    np.testing.assert_allclose(out["t"], sim.t_metric)
    diff = np.max(np.abs(out["error"] - sim.error_metric))
    assert diff < 1e-8, diff
