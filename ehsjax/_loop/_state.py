"""The closed loop's state as one flat, scaled vector.

The plant's physical state and the controller's internal states are packed into
one vector `z = y / S`, with `S` the natural size of every state (declared by the
plant, `state_scale()`, and the controller, `state_scale(plant, reference)`), so
one relative and absolute tolerance means the same thing for metres, pascals,
newtons and norm estimates of 2e5. One flat leaf instead of a pytree of many
also makes each solver step cheaper (measured in `benchmarks/step_cost.py`).
"""

from __future__ import annotations

import contextlib
import os
import threading
from typing import NamedTuple

import equinox as eqx
import equinox._errors as _eqx_errors
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from .._controller._base import check_controller
from .._core._validate import concrete
from .._plant._base import check_plant


class Packing(NamedTuple):
    """How `(plant state, controller state)` maps to the flat vector `z` (traceable)."""

    S: jax.Array  # flat scales (ones when not scaled)
    unravel: object  # flat y -> (plant state, controller state)
    n: int  # length of z

    def unscale(self, z):
        return self.unravel(z * self.S)

    def scale(self, y):
        return ravel_pytree(y)[0] / self.S


def traced_once(fn):
    """`fn` (a loop's vector field or output, `(t, z, args)`) as a jitted function, so that
    the many traces of one `diffeqsolve` (diffrax traces the field for the solver's
    stages, the initial step, the dense output and the adjoint's structure) trace it once
    per argument structure and reuse that (first calls measured in docs/benchmarks.md,
    "First calls"). XLA inlines the call, so the compiled loop is the same."""
    return eqx.filter_jit(fn)


_NAN_CHECKS = {"depth": 0, "saved": None, "lock": threading.Lock()}


@contextlib.contextmanager
def checks_without_callbacks():
    """While a loop's `diffrax.diffeqsolve` is traced: equinox's runtime checks inside it
    resolve to NaN instead of raising through a host callback.

    diffrax checks the `SaveAt` times that way whenever they are traced, and JAX's
    persistent compilation cache (`JAX_COMPILATION_CACHE_DIR`) stores no program that
    has a host callback. The loops' time grids are increasing and inside their solve's
    interval by construction, and a continuous loop whose state or saved `(e, u)` turns
    NaN is reported as failed (code 1). Equinox's setting is kept where the user chose
    one (`EQX_ON_ERROR`, e.g. `breakpoint`) or where equinox has no such setting.
    Re-entrant and thread-safe (`ehsjax reproduce` traces loops from several threads)."""
    st = _NAN_CHECKS
    active = "EQX_ON_ERROR" not in os.environ and getattr(_eqx_errors, "EQX_ON_ERROR", None) in ("raise", "nan")
    if active:
        with st["lock"]:
            if st["depth"] == 0:
                st["saved"] = _eqx_errors.EQX_ON_ERROR
                _eqx_errors.EQX_ON_ERROR = "nan"
            st["depth"] += 1
    try:
        yield
    finally:
        if active:
            with st["lock"]:
                st["depth"] -= 1
                if st["depth"] == 0:
                    _eqx_errors.EQX_ON_ERROR = st["saved"]


def initial(plant, controller, reference):
    return plant.initial_state(), controller.init(plant, reference)


def scales(plant, controller, reference):
    """`(plant scale, controller scale)`, shaped like the initial state."""
    return plant.state_scale(), controller.state_scale(plant, reference)


def packing(plant, controller, reference, scaled: bool = True) -> Packing:
    y0 = initial(plant, controller, reference)
    flat0, unravel = ravel_pytree(y0)
    if scaled:
        S = ravel_pytree(scales(plant, controller, reference))[0]
    else:
        S = jnp.ones_like(flat0)
    return Packing(S, unravel, int(flat0.shape[0]))


def check_loop(plant, controller, reference) -> None:
    """Every check of a closed loop before it is compiled: the plant's and the
    controller's contracts (`ehsjax.check_plant`, `check_controller`) and the scales."""
    check_plant(plant)
    check_controller(controller, plant, reference)
    check_scales(plant, controller, reference)


def check_scales(plant, controller, reference) -> None:
    """Scales that are non-positive, non-finite or not shaped like the state raise a
    ValueError naming the state, before anything is compiled."""
    y0 = initial(plant, controller, reference)
    s = scales(plant, controller, reference)
    owners = ("plant", f"controller {controller.display_name()!r}")
    for owner, a, b in zip(owners, y0, s, strict=True):
        ta, tb = jax.tree_util.tree_structure(a), jax.tree_util.tree_structure(b)
        if ta != tb:
            raise ValueError(f"the {owner}'s state_scale has structure {tb}, but its state has structure {ta}")
        for (path, leaf), sc in zip(jax.tree_util.tree_flatten_with_path(a)[0], jax.tree_util.tree_leaves(b),
                                    strict=True):
            name = jax.tree_util.keystr(path) or "state"
            if np.shape(leaf) != np.shape(sc):
                raise ValueError(f"the {owner}'s scale of {name} has shape {np.shape(sc)}, its state {np.shape(leaf)}")
            v = concrete(sc)
            if v is not None and not (np.all(np.isfinite(v)) and np.all(v > 0)):
                raise ValueError(f"the {owner}'s scale of {name} must be finite and > 0; got {v.tolist()}")
