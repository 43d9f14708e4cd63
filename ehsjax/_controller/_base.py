"""Controller interface and named gains."""

from __future__ import annotations

import abc
import dataclasses
import math
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._core._math import parse_iota
from .._core._validate import check_real


class AbstractController(eqx.Module):
    """A controller with internal states, as a pure function of `(t, x, state)`.

    This is the contract every controller of ehsjax, and a user's own, fulfils;
    everything the package calls on a controller is declared here.

    **Must define** (abstract):

    - `init(plant, reference)`: the internal state at `t0 = 0` (a pytree of float
      arrays; an empty dict for a static law);
    - `__call__(t, x, state, plant, reference)`: `(u, dstate/dt)`, `u` a scalar and
      `dstate/dt` shaped like `state`. The controller reads only what its
      information pattern allows (say it in the docstring): the output is
      `plant.to_strict_feedback(x)[0]`; a full-state law may read more.

    **May define** (documented defaults): `diagnostics` (named signals, default
    `{"u": u}`), `state_scale`, `held_rates` (sampled-data loops),
    `observer_design` (the conditions (72)), `order` (None: any order),
    `estimates_state`, `display_name`/`name`/`label`, and the gain interface below.

    **Gains** are `jnp` array fields: new values never recompile. The class names
    them in `vector_gains` (1-D fields, addressed by field name plus the paper's
    1-based step index: `kappa1`, `omega3`) and `scalar_gains` (by field name:
    `delta`); `iota` is addressed as `"p/q"` where `has_iota`. A class that declares
    neither list gets every float field as a gain (scalars by name, 1-D arrays by
    name and index), so a user's controller is sweepable and tunable as written.
    `with_gains` re-runs every `__check_init__` of the class on the new values.
    """

    name: ClassVar[str] = ""
    # None in both: every float field is a gain (see the class docstring).
    vector_gains: ClassVar[tuple[str, ...] | None] = None
    scalar_gains: ClassVar[tuple[str, ...] | None] = None
    # Field name -> public gain name (e.g. `lam` -> `lambda`).
    gain_alias: ClassVar[dict[str, str]] = {}
    # True for laws with the finite-time exponent `iota` (a static `iota_pq` field).
    has_iota: ClassVar[bool] = False
    # The design's name (`ehsjax.CONTROLLERS`) when built by `make_controller`.
    label: str = eqx.field(static=True, default="", kw_only=True)

    def display_name(self) -> str:
        """The design name (`label`), else the law's `name`, else the class name: what
        messages and records call it."""
        return self.label or self.name or type(self).__name__

    @property
    def order(self) -> int | None:
        """The plant order `n` this controller is built for; None (the default) when it
        works for any order."""
        return None

    @property
    def iota(self) -> float:
        """The finite-time exponent `iota = p/q` of laws with `has_iota` (from the static
        `iota_pq` field); for other laws, the paper's 3/5 (what the tuning box's
        `omega_k > (7 + iota)/2` constraint then uses)."""
        if not self.has_iota:
            return 0.6
        p, q = self.iota_pq
        return p / q

    def gain_fields(self) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """`(vector gain fields, scalar gain fields)`: the class's declared lists, or,
        where it declares neither, every 1-D and 0-D float field."""
        if self.vector_gains is not None or self.scalar_gains is not None:
            return tuple(self.vector_gains or ()), tuple(self.scalar_gains or ())
        vec, sca = [], []
        for f in dataclasses.fields(self):
            if f.metadata.get("static", False) or f.name == "label":
                continue
            a = getattr(self, f.name, None)
            if not isinstance(a, jax.Array | np.ndarray) or np.dtype(a.dtype).kind != "f" or a.ndim > 1:
                continue
            (sca if a.ndim == 0 else vec).append(f.name)
        return tuple(vec), tuple(sca)

    @abc.abstractmethod
    def init(self, plant, reference):
        ...

    @abc.abstractmethod
    def __call__(self, t, x, state, plant, reference):
        ...

    def diagnostics(self, t, x, state, plant, reference) -> dict:
        u, _ = self(t, x, state, plant, reference)
        return {"u": u}

    # ---- what loops, analyses and certificates may ask of a controller ------------
    # Whether `diagnostics` carries state estimates `xhat` (in the plant's
    # strict-feedback coordinates), with `theta_hat`, `phi_hat`, `positive_part`.
    estimates_state: ClassVar[bool] = False

    def state_scale(self, plant, reference):
        """The natural size of each internal state (a pytree shaped like `init`), in
        its units; the loops integrate `state / state_scale`. Default: 1 everywhere."""
        return jax.tree_util.tree_map(jnp.ones_like, self.init(plant, reference))

    def held_rates(self, t, x_meas, state, u_held, plant, reference):
        """Internal-state rates between samples of a sampled-data loop, where the
        plant receives the held `u_held` instead of this law's `u` (see
        `ehsjax.simulate_sampled`). Default: the rates do not involve `u`."""
        return self(t, x_meas, state, plant, reference)[1]

    def observer_design(self):
        """The NDSO design the conditions (72) are stated for (an
        `NDSODesign`), or None when this controller has none."""
        return None

    # ---- what a digital implementation asks (`ehsjax.discretize`) -------------------
    # True when the law reads only the output `y = x[0]` of the state it is handed, so
    # that a digital step takes the scalar measured output. Default: the full state.
    reads_output_only: ClassVar[bool] = False

    def linear_parts(self, plant, reference) -> dict:
        """Internal states whose rate is linear in their own value: `{key: A}` for
        entries `key` of `init`'s dict with rate `A @ flat(state[key]) + r`, `A`
        constant (square, the size of the flattened entry) and `r` the rest, which
        a zero-order-hold discretisation holds over a sample. Default: none (the
        `zoh` method is then forward Euler)."""
        return {}


    # ---- named gains -----------------------------------------------------------
    def gain_names(self) -> list[str]:
        """Every gain's public name (see the class docstring)."""
        vector, scalar = self.gain_fields()
        names = []
        for f in vector:
            n = np.shape(getattr(self, f))[0]
            offset = self._gain_index_offset(f)
            pub = self.gain_alias.get(f, f)
            names += [f"{pub}{k + 1 + offset}" for k in range(n)]
        names += list(scalar)
        if self.has_iota:
            names.append("iota")
        return names

    def _gain_index_offset(self, field: str) -> int:
        # Filter constants and virtual-control limits belong to x_{k+1,c}: named from 2.
        return 1 if field in ("tau", "vlimit") else 0

    def gains(self) -> dict[str, float | str]:
        """Every gain by name (JSON-ready)."""
        vector, scalar = self.gain_fields()
        out: dict[str, float | str] = {}
        for f in vector:
            arr = np.asarray(getattr(self, f))
            off = self._gain_index_offset(f)
            pub = self.gain_alias.get(f, f)
            for k, v in enumerate(arr):
                out[f"{pub}{k + 1 + off}"] = float(v)
        for f in scalar:
            out[f] = float(np.asarray(getattr(self, f)))
        if self.has_iota:
            p, q = self.iota_pq
            out["iota"] = f"{p}/{q}"
        return out

    def with_gains(self, gains: dict) -> AbstractController:
        """A copy with the named gains replaced; unknown names or non-numbers raise."""
        known = set(self.gain_names())
        unknown = [k for k in gains if k not in known]
        if unknown:
            raise ValueError(
                f"unknown gain name(s) {unknown} for controller {self.display_name()!r}; known: {sorted(known)}"
            )
        new = self
        for key, value in gains.items():
            if key == "iota":
                p, q = parse_iota(value)
                new = eqx.tree_at(lambda c: c.iota_pq, new, (p, q))
                continue
            value = check_real(f"gain {key!r}", value, finite=False)
            if not math.isfinite(value) and not (key.startswith("vlimit") and value == math.inf):
                raise ValueError(f"gain {key!r} must be finite; got {value!r}")
            field, idx = new.gain_address(key)
            value = jnp.asarray(float(value), dtype=jnp.float64)  # float64, never weakly typed: no recompiles
            if idx is not None:
                value = jnp.asarray(getattr(new, field)).at[idx].set(value)
            new = eqx.tree_at(lambda c, f=field: getattr(c, f), new, value)
        check_controller_invariants(new)
        return new

    def gain_address(self, name: str) -> tuple[str, int | None]:
        """`(field, index)` of the gain `name` (index None for a scalar gain); raises
        ValueError for a name that is not a gain of this controller."""
        if name not in set(self.gain_names()) - {"iota"}:
            raise ValueError(f"unknown gain name {name!r} for controller {self.display_name()!r}; "
                             f"known: {sorted(set(self.gain_names()) - {'iota'})}")
        vector, scalar = self.gain_fields()
        if name in scalar:
            return name, None
        # the longest public field name that prefixes `name` with only digits after it
        # (`theta02` is `theta0`, step 2: never split at the last letter)
        best = None
        for field in vector:
            pub = self.gain_alias.get(field, field)
            rest = name[len(pub):]
            if name.startswith(pub) and rest.isdigit() and (best is None or len(pub) > len(best[1])):
                best = (field, pub, int(rest))
        field, _, step = best
        return field, step - 1 - self._gain_index_offset(field)


def check_controller_invariants(controller) -> None:
    """Re-run every `__check_init__` along the controller's class hierarchy (after its
    gains were changed by `with_gains` or `equinox.tree_at`)."""
    for cls in type(controller).__mro__:
        fn = cls.__dict__.get("__check_init__")
        if fn is not None:
            fn(controller)


def check_controller(controller, plant, reference) -> None:
    """Checks a controller (a user's included) on `plant` and `reference` before anything
    is compiled: it is an `AbstractController`, `init` gives float arrays, `__call__`
    gives a scalar `u` and rates shaped like the state, `state_scale` is shaped like the
    state. Each failure names the method and what it returned."""
    if not isinstance(controller, AbstractController):
        raise ValueError(f"controller must be an ehsjax.AbstractController (see the 'Your own plant' docs); "
                         f"got {controller!r}")
    name = type(controller).__name__
    order = controller.order
    if order is not None and order != plant.order:
        raise ValueError(f"controller {controller.display_name()!r} is built for order {order}; the plant "
                         f"{type(plant).__name__} has order {plant.order}")
    state = controller.init(plant, reference)
    leaves = jax.tree_util.tree_leaves(state)
    bad = [type(v).__name__ for v in leaves if not (isinstance(v, jax.Array | np.ndarray)
                                                    and np.dtype(v.dtype).kind == "f")]
    if bad:
        raise ValueError(f"{name}.init must return a pytree of float arrays; got leaves of type {bad}")
    key = jax.tree_util.tree_structure((controller, plant, reference))
    if key in _LOOPS_CHECKED:  # shapes depend on the structures only
        return
    out = jax.eval_shape(lambda: controller(0.0, plant.initial_state(), state, plant, reference))
    if not (isinstance(out, tuple) and len(out) == 2):
        raise ValueError(f"{name}.__call__ must return (u, dstate/dt); got {out!r}")
    u, rates = out
    if tuple(u.shape) != ():
        raise ValueError(f"{name}.__call__ must return a scalar u; got shape {tuple(u.shape)}")
    want = jax.tree_util.tree_map(lambda a: (tuple(np.shape(a)), np.dtype(a.dtype)), state)
    got = jax.tree_util.tree_map(lambda a: (tuple(a.shape), np.dtype(a.dtype)), rates)
    if jax.tree_util.tree_structure(want) != jax.tree_util.tree_structure(got) or want != got:
        raise ValueError(f"{name}.__call__ must return rates shaped like init's state {want}; got {got}")
    _LOOPS_CHECKED.add(key)


# (controller, plant, reference) structures whose shapes were checked.
_LOOPS_CHECKED: set = set()
