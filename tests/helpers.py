import jax
import jax.numpy as jnp
import numpy as np

import ehsjax as ej
from ehsjax._loop._continuous import vector_field


def random_state(key, plant, controller, reference, scale=0.3):
    """A random closed-loop state (plant, controller) near the initial one."""
    y0 = (plant.initial_state(), controller.init(plant, reference))
    leaves, tree = jax.tree_util.tree_flatten(y0)
    keys = jax.random.split(key, len(leaves))
    new = [leaf + scale * (1 + jnp.abs(leaf)) * jax.random.normal(k, leaf.shape) for leaf, k in zip(leaves, keys)]
    return jax.tree_util.tree_unflatten(tree, new)


def time_derivative(fn, t, y, args):
    """d/dt fn(t, y(t)) along the closed-loop flow."""
    dy = vector_field(t, y, args)
    _, dfn = jax.jvp(lambda tt, yy: fn(tt, yy), (jnp.asarray(t), y), (jnp.asarray(1.0), dy))
    return dfn


def chain_proposed(n, **kw):
    """A proposed controller for a ChainPlant of order n (NN at every step but the first)."""
    bases = [None]
    for k in range(1, n):
        c = jnp.stack([jnp.linspace(-2, 2, 5)] * (k + 1))
        bases.append(ej.GaussianRBF(tuple(range(k + 1)), c, 1.0))
    binom = [float(np.math.comb(n, k)) if hasattr(np, "math") else 1.0 for k in range(1, n + 1)]
    import math

    binom = [float(math.comb(n, k)) for k in range(1, n + 1)]
    args = dict(
        kappa=[4.0] * n, eta=[0.5] * n, gamma=[0.0] + [0.5] * (n - 1), lam=[0.0] + [0.1] * (n - 1),
        theta0=[0.0] + [0.5] * (n - 1), omega=[0.0] + [5.0] * (n - 1), l_coeff=binom,
        delta=20.0, sigma=1.0, bases=tuple(bases), tau=2e-3,
    )
    args.update(kw)
    return ej.Proposed(**args)
