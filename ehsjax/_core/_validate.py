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


def is_integer(v) -> bool:
    """Whether `v` is a Python or numpy integer (never a bool): the rule `check_integer`
    applies, for checks that word their own message."""
    return not isinstance(v, bool | np.bool_) and isinstance(v, int | np.integer)


def _got(v, arg: str | None) -> str:
    return f"got {arg}={v!r}" if arg else f"got {v!r}"


def check_integer(name: str, v, *, minimum: int = 0, maximum: int | None = None, arg: str | None = None) -> int:
    """`v` as an int in `[minimum, maximum]`, refusing bools and floats, naming `name`
    (and the argument `arg` with the value given: "got bits=40")."""
    want = f"an integer >= {minimum}" if maximum is None else f"an integer in {minimum}..{maximum}"
    if not is_integer(v) or v < minimum or (maximum is not None and v > maximum):
        raise ValueError(f"{name} must be {want}; {_got(v, arg)}")
    return int(v)


def check_real(name: str, v, *, lo: float | None = None, hi: float | None = None, lo_open: bool = False,
               hi_open: bool = False, finite: bool = True, arg: str | None = None) -> float:
    """`v` as a finite float inside `[lo, hi]` (ends open where asked), naming `name`.

    A number is a real scalar (Python, numpy or a concrete 0-d array), never a bool or a
    string. `finite=False` lets inf and nan through (for values where inf is allowed, or
    whose caller reports non-finite values itself, e.g. with `check_finite`). `arg` names
    the argument with the value given ("got Ts=0")."""
    a = None if isinstance(v, bool | str) else concrete(v)
    if a is None or a.ndim != 0 or a.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be a number; {_got(v, arg)}")
    x = float(a)
    left = "" if lo is None else (f"> {lo:g}" if lo_open else f">= {lo:g}")
    right = "" if hi is None else (f"< {hi:g}" if hi_open else f"<= {hi:g}")
    want = " and ".join(w for w in (left, right) if w) or "finite"
    if finite and not np.isfinite(x):
        raise ValueError(f"{name} must be a finite number{' ' + want if want != 'finite' else ''}; {_got(v, arg)}")
    if lo is not None and (x <= lo if lo_open else x < lo):
        raise ValueError(f"{name} must be {want}; {_got(v, arg)}")
    if hi is not None and (x >= hi if hi_open else x > hi):
        raise ValueError(f"{name} must be {want}; {_got(v, arg)}")
    return x


def check_numeric(name: str, v):
    """`v` unchanged unless it is a bool or a string: for values that may be arrays or
    tracers (a model's parameters under `vmap`), whose range is checked later."""
    if isinstance(v, bool | np.bool_ | str):
        raise ValueError(f"{name} must be a number; got {v!r}")
    return v


def check_probability(name: str, v) -> float:
    """`v` as a float in the open interval (0, 1) (a violation probability, a confidence
    level's complement), naming `name`."""
    return check_real(name, v, lo=0.0, hi=1.0, lo_open=True, hi_open=True)


def check_spread(v, name: str = "spread") -> float:
    """`v` as a relative half-width of a plant box, in the open interval (0, 1).

    Zero is refused: a box of zero width holds one plant, the nominal one, so N draws
    from it are N copies of one run, and a robustness table or a scenario statement
    over them would claim robustness that was never tested (a parameter held fixed is
    left out of the drawn list, or given an explicit `(lo, hi)` box). One and above
    are refused: `v (1 - spread)` would reach zero or change sign (a mass <= 0)."""
    try:
        return check_real(name, v, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
    except ValueError:
        raise ValueError(f"{name} must be a number in (0, 1), a relative half-width (0.2 = +-20%); "
                         f"got {v!r}") from None
