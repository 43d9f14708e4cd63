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


def check_integer(name: str, v, *, minimum: int = 0) -> int:
    """`v` as an int, refusing bools, floats and values below `minimum`, naming `name`."""
    if isinstance(v, bool) or not isinstance(v, int | np.integer):
        raise ValueError(f"{name} must be an integer >= {minimum}; got {v!r}")
    if v < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}; got {v!r}")
    return int(v)


def check_real(name: str, v, *, lo: float | None = None, hi: float | None = None, lo_open: bool = False,
               hi_open: bool = False) -> float:
    """`v` as a finite float inside `[lo, hi]` (ends open where asked), naming `name`."""
    a = None if isinstance(v, bool | str) else concrete(v)
    if a is None or a.ndim != 0 or a.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be a number; got {v!r}")
    x = float(a)
    left = "" if lo is None else (f"> {lo:g}" if lo_open else f">= {lo:g}")
    right = "" if hi is None else (f"< {hi:g}" if hi_open else f"<= {hi:g}")
    want = " and ".join(w for w in (left, right) if w) or "finite"
    if not np.isfinite(x):
        raise ValueError(f"{name} must be a finite number{' ' + want if want != 'finite' else ''}; got {v!r}")
    if lo is not None and (x <= lo if lo_open else x < lo):
        raise ValueError(f"{name} must be {want}; got {v!r}")
    if hi is not None and (x >= hi if hi_open else x > hi):
        raise ValueError(f"{name} must be {want}; got {v!r}")
    return x
