"""The strict-feedback system (1) as seen by a simulator and by a controller.

`AbstractPlant` is the contract every plant of ehsjax, and a user's own, fulfils.
Everything the package calls on a plant is declared here: either abstract (a
plant must say it) or with a documented default that is right for a user's model.
"""

from __future__ import annotations

import abc
import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from .._core._reference import AbstractReference, check_reference
from .._core._validate import check_finite, check_integer, check_real, concrete

# The methods a plant must define (checked when a plant is handed to a tool, so that
# a missing one is named at once and not deep inside a trace).
REQUIRED_PLANT_METHODS = ("order", "state_names", "initial_state", "dynamics", "to_strict_feedback",
                          "true_terms", "known_g", "g_bounds")


def _is_parameter_leaf(value) -> bool:
    # by dtype and shape only, so that it also holds for tracers (under vmap and grad)
    return isinstance(value, jax.Array | np.ndarray) and np.dtype(value.dtype).kind == "f" and value.ndim <= 1


class AbstractPlant(eqx.Module):
    """A plant in the strict-feedback form (1) of order `n`:
    `x_k' = f_k(x) + g_k(x_1..x_k) x_{k+1} + d_k`, `x_n' = f_n(x) + g_n u + d_n`, `y = x_1`.

    A plant has a physical state (what is integrated, `p` components; for the EHS:
    position, velocity and two chamber pressures) and a map to the coordinates
    `x = (x1, ..., xn)` of (1). The split between what a controller may know and what
    only the simulator knows is explicit:

    - `true_terms` gives the exact `f_k`, `g_k`, `d_k` of (1) at the true physical
      state: only the full-state, model-based backstepping may use it.
    - `known_g` gives the `g_k` an output-feedback controller may use, evaluated from
      the measured output `y = x1` and state estimates only.

    **Must define** (abstract): `order`, `state_names`, `initial_state`, `dynamics`,
    `to_strict_feedback`, `true_terms`, `known_g`, `g_bounds`.

    **May define** (documented defaults): `state_units`, `output_name`/`output_unit`,
    `input_name`/`input_unit`, `state_scale`, `strict_feedback_scale`,
    `input_scale`, `operating_range`, `input_range`, `default_reference`,
    `diverged`, `check_physics`, and the parameter interface (`parameters`,
    `parameter_names`, `set_parameter`, `replace`). The default parameters are every
    float field of the plant: a scalar field by its name (`m`), a 1-D array field
    by its name and 1-based index (`g1`, `g2`).

    Fields are `jnp` arrays (new values never recompile); the structure (the order,
    callables) is static. The output is `to_strict_feedback(x)[0]`.
    """

    # ---- what a plant must say ------------------------------------------------------
    @property
    @abc.abstractmethod
    def order(self) -> int:
        """`n`, the order of (1) (static)."""

    @property
    @abc.abstractmethod
    def state_names(self) -> tuple[str, ...]:
        """Names of the physical state components (static), e.g. `("x", "v", "P1", "P2")`."""

    @abc.abstractmethod
    def initial_state(self) -> Float[Array, " p"]:
        """The physical initial state (shape `(p,)`)."""

    @abc.abstractmethod
    def dynamics(self, t, x: Float[Array, " p"], u) -> Float[Array, " p"]:
        """True physical dynamics `dx/dt` under the scalar input `u` (shape `(p,)`)."""

    @abc.abstractmethod
    def to_strict_feedback(self, x: Float[Array, " p"]) -> Float[Array, " n"]:
        """The coordinates `x1..xn` of (1) (shape `(n,)`); `x1` is the output `y`."""

    @abc.abstractmethod
    def true_terms(
        self, t, x: Float[Array, " p"], u_sign
    ) -> tuple[Float[Array, " n"], Float[Array, " n"], Float[Array, " n"]]:
        """Exact `(f, g, d)` of (1), each of shape `(n,)`; `u_sign` selects `g_n` where it
        depends on sign(u)."""

    @abc.abstractmethod
    def known_g(self, y, xhat: Float[Array, " n"] | None) -> Float[Array, " n"]:
        """`g_1..g_n` (shape `(n,)`, all > 0) computable from the output `y` and state
        estimates `xhat` (which may be None: then the `g_k` must depend on `y` only)."""

    @abc.abstractmethod
    def g_bounds(self) -> Float[Array, " n_minus_1"]:
        """Upper bounds of `g_1..g_{n-1}` over the operating range (for (72))."""

    # ---- names and units ---------------------------------------------------------------
    def state_units(self) -> tuple[str, ...]:
        """Units of the physical state components (static). Default: `""` each."""
        return ("",) * len(self.state_names)

    def state_labels(self) -> tuple[str, ...]:
        """`"name [unit]"` per physical state, for figures and tables."""
        return tuple(f"{n} [{u}]" if u else n for n, u in zip(self.state_names, self.state_units(), strict=True))

    def output_name(self) -> str:
        """Name of the output `y = x1`. Default: the first state's name."""
        return self.state_names[0]

    def output_unit(self) -> str:
        """Unit of the output. Default: the first state's unit."""
        return self.state_units()[0]

    def input_name(self) -> str:
        """Name of the input. Default `"u"`."""
        return "u"

    def input_unit(self) -> str:
        """Unit of the input. Default `""`."""
        return ""

    # ---- sizes and ranges -------------------------------------------------------------
    def state_scale(self) -> Float[Array, " p"]:
        """The natural size of each physical state, in its units (shaped like
        `initial_state()`): the loops integrate `x / state_scale`, so one tolerance
        means the same for every state. Default: 1 for every state."""
        return jnp.ones_like(self.initial_state())

    def strict_feedback_scale(self) -> Float[Array, " n"]:
        """The natural size of each coordinate `x_k` of (1) (controllers size their own
        states from it). Default: half the width of `operating_range()` where the plant
        states one, else 1 for every coordinate."""
        rng = self.operating_range()
        if rng is None:
            return jnp.ones(self.order)
        lo, hi = rng
        return 0.5 * (jnp.asarray(hi, jnp.float64) - jnp.asarray(lo, jnp.float64))

    def input_scale(self):
        """The natural size of the input `u`, in its units. Default: half the width of
        `input_range()` where the plant states one, else 1."""
        rng = self.input_range()
        return 1.0 if rng is None else 0.5 * (float(rng[1]) - float(rng[0]))

    def operating_range(self) -> tuple[Float[Array, " n"], Float[Array, " n"]] | None:
        """`(lo, hi)`, each `(n,)`: the box of the coordinates `x1..xn` of (1) the plant is
        operated in (the design rule places the RBF bases over it, the reference must
        stay inside its first entry). Default None: not stated (the design rule then
        needs the ranges as arguments)."""
        return None

    def input_range(self) -> tuple[float, float] | None:
        """`(lo, hi)` of the input the actuator can deliver. Default None: not stated."""
        return None

    def output_range(self) -> tuple[float, float] | None:
        """`(lo, hi)` the output can physically reach (a reference must stay inside it).
        Default: the first entry of `operating_range()`, or None."""
        rng = self.operating_range()
        if rng is None:
            return None
        lo, hi = (np.asarray(concrete(v), dtype=np.float64) for v in rng)
        return float(lo[0]), float(hi[0])

    def design_bandwidth(self) -> float | None:
        """A closed-loop bandwidth [rad/s] this plant is commonly run at: the default of
        the design rule (`ehsjax.design`) and of the CLI's `--bandwidth`. Default None:
        the bandwidth must be given."""
        return None

    def exact_steps(self) -> tuple[int, ...]:
        """The 1-based steps `k` whose `f_k` and `d_k` are identically zero, so that
        `x_k' = g_k x_{k+1}` exactly (e.g. position -> velocity). The design rule puts
        no network and no disturbance estimate there. Default `()`: every step has
        an unknown part."""
        return ()

    def reference_limit_hz(self) -> float | None:
        """The highest reference frequency [Hz] worth asking this plant to follow (a
        faster one is refused before computing). Default None: no limit of the plant's
        own (the design rule still checks the reference against its bandwidth)."""
        return None

    def default_reference(self):
        """A reference that suits this plant (used where none is given). Default: None,
        meaning a reference must be passed explicitly."""
        return None

    def diverged(self, x: Float[Array, " p"]) -> Bool[Array, ""]:
        """True where the physical state left the region the model is valid in.
        Default: any state non-finite."""
        return ~jnp.all(jnp.isfinite(x))

    def check_physics(self) -> None:
        """Static plausibility checks run before a tool computes (raise ValueError naming
        the value). Default: none beyond the constructor's."""

    # ---- parameters ---------------------------------------------------------------------
    def _parameter_fields(self) -> dict[str, tuple[str, int | None]]:
        # public name -> (field, index or None) for every float field of the dataclass
        out: dict[str, tuple[str, int | None]] = {}
        for f in dataclasses.fields(self):
            if f.metadata.get("static", False):
                continue
            value = getattr(self, f.name, None)
            if not _is_parameter_leaf(value):
                continue
            if value.ndim == 0:
                out[f.name] = (f.name, None)
            else:
                for k in range(value.shape[0]):
                    out[f"{f.name}{k + 1}"] = (f.name, k)
        return out

    def parameters(self) -> dict[str, float]:
        """Every physical parameter by name, as floats (for records, sweeps and
        overrides). Default: every float field (see the class docstring)."""
        out = {}
        for name, (field, idx) in self._parameter_fields().items():
            a = np.asarray(concrete(getattr(self, field)))
            out[name] = float(a if idx is None else a[idx])
        return out

    def parameter_names(self) -> tuple[str, ...]:
        """The names of `parameters()` (static: usable inside a trace)."""
        return tuple(self.parameters())

    def uncertain_parameters(self) -> tuple[str, ...]:
        """The parameters an engineer is unsure of: what Monte Carlo runs, scenario
        certificates and falsification draw when no list is given. Default: every
        parameter of `parameters()` with a nonzero value (a zero cannot be spread
        relatively)."""
        return tuple(k for k, v in self.parameters().items() if v != 0.0)

    def set_parameter(self, name: str, value) -> AbstractPlant:
        """A copy with parameter `name` set to `value` (traceable: `value` may be a
        tracer under `vmap` or `grad`; no checks). Sweeps, Monte Carlo and scenario
        certificates set plant parameters through it. Default: the float field (or
        array element) `parameters()` names; raises ValueError for an unknown name."""
        fields = self._parameter_fields()
        if name not in fields:
            raise ValueError(f"{type(self).__name__} has no parameter {name!r}; known: {sorted(fields)}")
        field, idx = fields[name]
        old = getattr(self, field)
        new = jnp.asarray(value, jnp.float64) if idx is None else jnp.asarray(old).at[idx].set(value)
        return eqx.tree_at(lambda p: getattr(p, field), self, new)

    def replace(self, **params) -> AbstractPlant:
        """A copy with some parameters changed by name, validated like the constructor
        (the class's `__check_init__` and `check_physics` run on the new values).
        Unknown names and non-numbers raise ValueError naming them."""
        known = set(self.parameter_names())
        unknown = sorted(set(params) - known)
        if unknown:
            raise ValueError(f"unknown {type(self).__name__} parameter(s) {unknown}; known: {sorted(known)}")
        new = self
        for name, v in params.items():
            what = f"{type(self).__name__} parameter {name}"
            x = check_real(what, v, finite=False)
            check_finite(what, x)
            new = new.set_parameter(name, x)
        check_plant_invariants(new)
        return new


def check_plant_invariants(plant) -> None:
    """Re-run every `__check_init__` along the class's MRO and `check_physics`."""
    for cls in type(plant).__mro__:
        fn = cls.__dict__.get("__check_init__")
        if fn is not None:
            fn(plant)
    plant.check_physics()


def _shape_error(plant, method: str, got, want) -> ValueError:
    return ValueError(f"{type(plant).__name__}.{method} must return shape {want}; got {got}")


def check_plant(plant) -> None:
    """Checks a plant (a user's included) before any tool computes on it: it is an
    `AbstractPlant`, its methods return the declared shapes, finite values, and
    `known_g` is finite and > 0 on the stated operating range. Each failure names the
    method and the value."""
    if not isinstance(plant, AbstractPlant):
        raise ValueError(f"plant must be an ehsjax.AbstractPlant (see the 'Your own plant' docs); got {plant!r}")
    n = check_integer(f"{type(plant).__name__}.order", plant.order, minimum=2)
    x0 = np.asarray(plant.initial_state())
    if x0.ndim != 1:
        raise _shape_error(plant, "initial_state()", x0.shape, "(p,)")
    p = x0.shape[0]
    if len(plant.state_names) != p:
        raise ValueError(f"{type(plant).__name__}.state_names has {len(plant.state_names)} names for {p} states")
    if len(plant.state_units()) != p:
        raise ValueError(f"{type(plant).__name__}.state_units() has {len(plant.state_units())} units for {p} states")
    if not np.all(np.isfinite(x0)):
        raise ValueError(f"{type(plant).__name__}.initial_state() must be finite; got {x0.tolist()}")
    key = jax.tree_util.tree_structure(plant)
    if key not in _SHAPES_CHECKED:
        _check_plant_shapes(plant, n, p, x0)
        _SHAPES_CHECKED.add(key)
    for method in ("state_scale", "strict_feedback_scale"):
        s = np.asarray(getattr(plant, method)())
        if not (np.all(np.isfinite(s)) and np.all(s > 0)):
            raise ValueError(f"{type(plant).__name__}.{method}() must be finite and > 0; got {s.tolist()}")
    check_known_g_on_range(plant)


# Plant structures whose method shapes were checked (shapes depend on the structure only).
_SHAPES_CHECKED: set = set()


def _check_plant_shapes(plant, n: int, p: int, x0) -> None:
    shapes = {
        "dynamics(t, x0, 0)": (lambda: plant.dynamics(0.0, jnp.asarray(x0), 0.0), (p,)),
        "to_strict_feedback(x0)": (lambda: plant.to_strict_feedback(jnp.asarray(x0)), (n,)),
        "known_g(y0, None)": (lambda: plant.known_g(plant.to_strict_feedback(jnp.asarray(x0))[0], None), (n,)),
        "g_bounds()": (lambda: plant.g_bounds(), (n - 1,)),
        "state_scale()": (lambda: plant.state_scale(), (p,)),
        "strict_feedback_scale()": (lambda: plant.strict_feedback_scale(), (n,)),
    }
    for method, (fn, want) in shapes.items():
        got = jax.eval_shape(fn).shape
        if tuple(got) != want:
            raise _shape_error(plant, method, tuple(got), want)
    terms = jax.eval_shape(lambda: plant.true_terms(0.0, jnp.asarray(x0), 1.0))
    if len(terms) != 3 or any(tuple(a.shape) != (n,) for a in terms):
        raise _shape_error(plant, "true_terms(t, x0, 1)", [tuple(a.shape) for a in terms], f"three of ({n},)")


@eqx.filter_jit
def _known_g_at(plant, pts):
    # One compiled program per plant structure (eagerly, each operation of the vmapped
    # known_g would be compiled on its own on its first use).
    return jax.vmap(lambda x: plant.known_g(x[0], x))(pts)


def check_known_g_on_range(plant, x_range=None, samples: int = 33) -> None:
    """Refuse a plant whose known `g_k` is zero, negative or non-finite anywhere on its
    operating range (sampled on a grid of the output range, estimates at the box's
    corners and centre); without a stated range, at the initial state only."""
    rng = plant.operating_range() if x_range is None else x_range
    n = plant.order
    if rng is None:
        x0 = plant.to_strict_feedback(plant.initial_state())
        pts = np.asarray(x0)[None, :]
    else:
        lo, hi = (np.asarray(concrete(v), dtype=np.float64).reshape(n) for v in rng)
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo < hi)):
            raise ValueError(f"{type(plant).__name__}.operating_range() must be finite with lo < hi; "
                             f"got lo={lo.tolist()}, hi={hi.tolist()}")
        ys = np.linspace(lo[0], hi[0], samples)
        others = np.stack([lo, 0.5 * (lo + hi), hi])
        pts = np.concatenate([np.concatenate([np.full((3, 1), y), others[:, 1:]], axis=1) for y in ys])
    g = np.asarray(_known_g_at(plant, jnp.asarray(pts)))
    bad = ~(np.isfinite(g) & (g > 0))
    if np.any(bad):
        i, k = np.argwhere(bad)[0]
        raise ValueError(f"{type(plant).__name__}.known_g gives g{k + 1} = {g[i, k]:g} at x = {pts[i].tolist()}: the "
                         "known g_k of (1) must be finite and > 0 on the whole operating range")


def plant_reference(plant, reference=None):
    """`reference`, or the plant's `default_reference()` where it is None; refused (a
    ValueError naming the values) when neither exists, or when the reference leaves the
    plant's `output_range()` or exceeds its `reference_limit_hz()`. Traced references
    (inside `vmap`/`grad`) are passed through unchecked."""
    if reference is None:
        reference = plant.default_reference()
        if reference is None:
            raise ValueError(f"{type(plant).__name__} states no default_reference(): pass a reference "
                             "(e.g. ehsjax.SineSumReference(offset, amplitudes, frequencies_hz))")
    if not isinstance(reference, AbstractReference):
        raise ValueError(f"reference must be an ehsjax.AbstractReference (e.g. SineSumReference); got {reference!r}")
    if any(concrete(leaf) is None for leaf in jax.tree_util.tree_leaves(reference)):
        return reference
    rng = plant.output_range()
    if rng is not None:
        check_reference(reference, rng, max_frequency_hz=plant.reference_limit_hz(), unit=plant.output_unit())
    return reference


def plant_units(plant) -> dict:
    """The plant's names and units as every result records them (`meta["units"]`):
    figures and tables label their axes from it."""
    return {"output": plant.output_unit(), "output_name": plant.output_name(), "input": plant.input_unit(),
            "input_name": plant.input_name(), "states": list(plant.state_labels())}
