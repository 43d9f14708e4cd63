"""The strict-feedback system (1) as seen by a simulator and by a controller."""

from __future__ import annotations

import abc
import dataclasses

import equinox as eqx
from jaxtyping import Array, Bool, Float


class AbstractPlant(eqx.Module):
    """A plant in the strict-feedback form (1) of order `n`.

    A plant has a physical state (what is integrated; for the EHS: position,
    velocity and two chamber pressures) and a map to the coordinates
    `x = (x1, ..., xn)` of (1). The split between what a controller may know and
    what only the simulator knows is explicit:

    - `true_terms` gives the exact `f_k`, `g_k`, `d_k` of (1) at the true physical
      state: only the full-state, model-based backstepping may use it.
    - `known_g` gives the `g_k` an output-feedback controller may use, evaluated
      from the measured output `y = x1` and state estimates only.
    """

    @property
    @abc.abstractmethod
    def order(self) -> int:
        """`n`, the order of (1)."""

    @property
    @abc.abstractmethod
    def state_names(self) -> tuple[str, ...]:
        """Names of the physical state components (with units)."""

    @abc.abstractmethod
    def initial_state(self) -> Float[Array, " p"]:
        """The physical initial state."""

    @abc.abstractmethod
    def dynamics(self, t, x: Float[Array, " p"], u) -> Float[Array, " p"]:
        """True physical dynamics `dx/dt` under input `u`."""

    @abc.abstractmethod
    def to_strict_feedback(self, x: Float[Array, " p"]) -> Float[Array, " n"]:
        """The coordinates `x1..xn` of (1)."""

    @abc.abstractmethod
    def true_terms(
        self, t, x: Float[Array, " p"], u_sign
    ) -> tuple[Float[Array, " n"], Float[Array, " n"], Float[Array, " n"]]:
        """Exact `(f, g, d)` of (1); `u_sign` selects `g_n` where it depends on sign(u)."""

    @abc.abstractmethod
    def known_g(self, y, xhat: Float[Array, " n"]) -> Float[Array, " n"]:
        """`g_1..g_n` computable from the output and state estimates."""

    @abc.abstractmethod
    def g_bounds(self) -> Float[Array, " n_minus_1"]:
        """Upper bounds of `g_1..g_{n-1}` over the operating range (for (72))."""

    def state_scale(self) -> Float[Array, " p"]:
        """The natural size of each physical state, in its units (shaped like
        `initial_state()`): the loops integrate `x / state_scale`, so one tolerance
        means the same for every state. Default: 1 for every state."""
        import jax.numpy as jnp

        return jnp.ones_like(self.initial_state())

    def strict_feedback_scale(self) -> Float[Array, " n"]:
        """The natural size of each coordinate `x_k` of (1) (controllers size their
        own states from it). Default: 1 for every coordinate."""
        import jax.numpy as jnp

        return jnp.ones(self.order)

    def input_scale(self):
        """The natural size of the input `u`, in its units. Default 1."""
        return 1.0

    def diverged(self, x: Float[Array, " p"]) -> Bool[Array, ""]:
        """True where the physical state left the region the model is valid in."""
        import jax.numpy as jnp

        return ~jnp.all(jnp.isfinite(x))

    def parameters(self) -> dict[str, float]:
        """Every physical parameter by name (for records and overrides)."""
        return {}

    def parameter_where(self, name: str):
        """Where parameter `name` lives in this pytree, as a function for
        `equinox.tree_at` (sweeps and Monte Carlo set parameters under `vmap`
        through it). Raises ValueError for a name that is not a scalar field."""
        fields = {f.name for f in dataclasses.fields(self)}
        if name not in fields or name not in self.parameter_names():
            raise ValueError(f"{type(self).__name__} has no parameter {name!r}; known: {sorted(self.parameter_names())}")
        return lambda p: getattr(p, name)

    def parameter_names(self) -> tuple[str, ...]:
        """The names of `parameters()` (static: usable inside a trace)."""
        return tuple(self.parameters())
