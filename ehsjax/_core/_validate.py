"""Checks of static (concrete) values, run before anything is compiled."""

from __future__ import annotations

import jax
import numpy as np


def concrete(x):
    """Return `x` as a numpy array, or None when it is a tracer (inside jit/vmap/grad)."""
    leaves = jax.tree_util.tree_leaves(x)
    if any(isinstance(leaf, jax.core.Tracer) for leaf in leaves):
        return None
    return np.asarray(x)


def check_finite(name: str, x) -> None:
    v = concrete(x)
    if v is not None and not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be finite; got {v.tolist()}")


def check_positive(name: str, x, *, allow_zero: bool = False, allow_inf: bool = False) -> None:
    v = concrete(x)
    if v is None:
        return
    if np.any(np.isnan(v)) or (not allow_inf and not np.all(np.isfinite(v))):
        raise ValueError(f"{name} must be finite; got {v.tolist()}")
    bad = v < 0 if allow_zero else v <= 0
    if np.any(bad):
        rel = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be {rel}; got {v.tolist()}")


def check_shape(name: str, x, shape: tuple) -> None:
    s = np.shape(x)
    if tuple(s) != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}; got shape {tuple(s)}")
