"""The EHS with first-order servo-valve spool dynamics: a strict-feedback plant of order 4.

The paper (Section 5) takes the spool as ideal: the flow is `kt u R(P)`, the spool
position following the command instantly. A real servo valve has a spool with its
own dynamics; the simplest model, used here, is first order:

`tau_v x_v' = -x_v + k_v u`,   `Q1 = (kt / k_v) x_v R1`,   `Q2 = (kt / k_v) x_v R2`.

The flow coefficient is `kt / k_v` so that the *steady* flow gain (constant `u`,
`x_v = k_v u`) is exactly the ideal-spool model's `kt`: as `tau_v -> 0` this model
is the paper's EHS. The strict-feedback coordinates (1) are

- `x1 = x`, `x2 = v`, `x3 = A1 P1 - A2 P2` (as in `EHS`), `x4 = x_v`;
- `x3' = f3 + g3 x4 + d3` with `g3 = beta (kt/k_v) (A1 R1/V1 + A2 R2/V2)`, the
  orifice factors `R` taken on the spool side `sign(x_v)`;
- `x4' = f4 + g4 u` with `f4 = -x_v / tau_v`, `g4 = k_v / tau_v`, `d4 = 0`.

**Parameter values, justified:**

- `tau_v = 1.5e-3 s` (default): a first-order fit of a flow-control servo valve of
  about 100 Hz bandwidth (`1/(2 pi 100 Hz) = 1.6 ms`; data sheets of two-stage
  servo valves give -90 deg at 100-250 Hz, i.e. 0.6-1.6 ms, proportional valves
  2-5 ms). 1-3 ms is the range asked for; 1.5 ms is the conservative middle.
- `k_v = 100 um/V` (default), `x_v` in micrometres: a spool stroke of +-1 mm at
  +-10 V, typical of servo valves of this size. Since the flow coefficient is
  `kt/k_v`, every `k_v` gives the same input-output behaviour; `k_v` only sets the
  scale of the coordinate `x4`, and that scale matters to backstepping: the law's
  cross term `g3 s3` and the plant's `g3 s4` couple steps 3 and 4 skew-symmetrically,
  which puts closed-loop eigenvalues near `+-j g3`. With `x_v` in equivalent volts
  (`k_v = 1`) `g3 ~ 1.1e5 /s`: measured, a lightly damped closed-loop pair at
  `-770 +- 1.1e5 j` (18 kHz), 5e5 solver steps per simulated second and the
  default step budget exhausted at 1.5 s. In micrometres `g3 ~ 1.1e3`, of the
  order of the gains `kappa`: the fastest closed-loop eigenvalues are then near
  `-1.4e4` and the same controller runs 3 s in 8.5e5 steps.
- `xv0 = 0`: the spool starts centred.

No spool stroke limit is modelled (the paper's ideal spool has none either).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._core._validate import check_finite, check_numeric, check_positive
from ._base import AbstractPlant
from ._ehs import EHS, PRESETS

VALVE_PARAMETERS: dict[str, str] = {
    "tau_v": "s, spool time constant",
    "k_v": "um/V, spool gain (steady spool position per volt of command)",
    "xv0": "um, initial spool position",
}
VALVE_DEFAULTS: dict[str, float] = {"tau_v": 1.5e-3, "k_v": 100.0, "xv0": 0.0}


class EHSValve(AbstractPlant):
    """The EHS of (73) with a first-order spool; five physical states
    `(x, v, P1, P2, x_v)`, strict-feedback order 4. See the module docstring.

    The hydraulic part is an [`EHS`][ehsjax.EHS] (field `hydraulics`, with its own
    checks); its parameters are addressed by their plain names (`m`, `beta`, ...)
    like the valve's own `tau_v`, `k_v`, `xv0`."""

    hydraulics: EHS
    tau_v: Float[Array, ""]
    k_v: Float[Array, ""]
    xv0: Float[Array, ""]

    def __init__(self, hydraulics: EHS | None = None, **params):
        valve = {k: params.pop(k) for k in list(params) if k in VALVE_PARAMETERS}
        if hydraulics is None:
            hydraulics = EHS(**params)
        elif params:
            hydraulics = hydraulics.replace(**params)
        self.hydraulics = hydraulics
        values = {**VALVE_DEFAULTS, **valve}
        for name in VALVE_PARAMETERS:
            v = check_numeric(f"EHSValve parameter {name}", values[name])
            setattr(self, name, jnp.asarray(v, dtype=jnp.float64))

    def __check_init__(self):
        for name in VALVE_PARAMETERS:
            check_finite(f"EHSValve parameter {name}", getattr(self, name))
        for name in ("tau_v", "k_v"):
            check_positive(f"EHSValve parameter {name}", getattr(self, name))
        if not isinstance(self.hydraulics, EHS):
            raise ValueError(f"EHSValve hydraulics must be an ehsjax.EHS; got {type(self.hydraulics).__name__}")
        # Ps > Pt, the stroke, positive volumes, x0 in the stroke: also for an EHS whose
        # values were set after its construction (e.g. by `equinox.tree_at`).
        self.hydraulics.check_physics()

    def __getattr__(self, name):
        # The hydraulic parameters read as the plant's own (`plant.m`, `plant.Ps`, ...).
        if name != "hydraulics" and name in _HYDRAULIC_NAMES:
            return getattr(self.hydraulics, name)
        raise AttributeError(name)

    @property
    def order(self) -> int:
        return 4

    @property
    def state_names(self) -> tuple[str, ...]:
        return ("x", "v", "P1", "P2", "x_v")

    def state_units(self) -> tuple[str, ...]:
        return ("m", "m/s", "Pa", "Pa", "um")

    def input_name(self) -> str:
        return "valve command u"

    def input_unit(self) -> str:
        return "V"

    def operating_range(self):
        """The hydraulics' box and the spool travel at +-10 V, `+-10 k_v` [um]."""
        lo, hi = self.hydraulics.operating_range()
        xv = 10.0 * self.k_v
        return jnp.concatenate([lo, -xv[None]]), jnp.concatenate([hi, xv[None]])

    def input_range(self):
        return self.hydraulics.input_range()

    def design_bandwidth(self) -> float:
        """500 rad/s: the paper's step-1 gain `kappa1` (Section 5), about half the
        hydraulic natural frequency (950 rad/s at mid-stroke)."""
        return 500.0

    def exact_steps(self) -> tuple[int, ...]:
        """Step 1: `x' = v` exactly."""
        return (1,)

    def reference_limit_hz(self):
        return self.hydraulics.reference_limit_hz()

    def default_reference(self):
        return self.hydraulics.default_reference()

    def initial_state(self):
        return jnp.concatenate([self.hydraulics.initial_state(), self.xv0[None]])

    def dynamics(self, t, x, u):
        h = self.hydraulics.dynamics(t, x[:4], x[4] / self.k_v)
        dxv = (-x[4] + self.k_v * u) / self.tau_v
        return jnp.concatenate([h, dxv[None]])

    def to_strict_feedback(self, x):
        return jnp.concatenate([self.hydraulics.to_strict_feedback(x[:4]), x[4:5]])

    def state_scale(self):
        """The hydraulics' `(L, 1 m/s, Ps, Ps)` and the spool stroke at 10 V, `10 k_v` [um]."""
        return jnp.concatenate([self.hydraulics.state_scale(), (10.0 * self.k_v)[None]])

    def strict_feedback_scale(self):
        """The hydraulics' `(L, 1 m/s, (Ps - Pt) A1)` and the spool stroke `10 k_v` [um]."""
        return jnp.concatenate([self.hydraulics.strict_feedback_scale(), (10.0 * self.k_v)[None]])

    def input_scale(self):
        """10 V: the servo valve's rated command."""
        return 10.0

    def flow_gain(self, pos, P1, P2, xv_sign):
        """`g3` of the order-4 chain: `beta (kt/k_v) (A1 R1/V1 + A2 R2/V2)`."""
        return self.hydraulics.g3(pos, P1, P2, xv_sign) / self.k_v

    def flow_gain_nominal(self, pos):
        """`g3` at the nominal pressures `P1 = P2 = (Ps + Pt)/2`."""
        return self.hydraulics.g3_nominal(pos) / self.k_v

    def true_terms(self, t, x, u_sign):
        """Exact `(f, g, d)`; `g3` uses the spool side `sign(x_v)`; `g4` does not
        depend on `u`, so `u_sign` is unused."""
        f3, g3, d3 = self.hydraulics.true_terms(t, x[:4], x[4])
        xv = x[4]
        f = jnp.concatenate([f3, (-xv / self.tau_v)[None]])
        g = jnp.concatenate([g3[:2], (g3[2] / self.k_v)[None], (self.k_v / self.tau_v)[None]])
        d = jnp.concatenate([d3, jnp.zeros(1)])
        return f, g, d

    def known_g(self, y, xhat):
        """`(1, 1/m, g3 at nominal pressures at position y, k_v/tau_v)`: output only."""
        one = jnp.ones_like(y)
        return jnp.stack([one, one / self.hydraulics.m, self.flow_gain_nominal(y), one * self.k_v / self.tau_v])

    def g_bounds(self):
        """Upper bounds of `g1, g2, g3` over the stroke and chamber pressures in
        `[0, Ps]`: `g3` with both orifice factors at `sqrt(Ps)` and the smallest
        chamber volumes."""
        h = self.hydraulics
        V1min = jnp.minimum(h.V10, h.V10 + h.A1 * h.L)
        V2min = jnp.minimum(h.V20, h.V20 + h.A2 * h.L)
        g3max = h.beta * h.kt / self.k_v * (h.A1 / V1min + h.A2 / V2min) * jnp.sqrt(h.Ps)
        return jnp.stack([jnp.asarray(1.0), 1.0 / h.m, g3max])

    def diverged(self, x):
        """As `EHS.diverged` (non-finite, piston 10% of the stroke beyond either end)."""
        return self.hydraulics.diverged(x[:4]) | ~jnp.isfinite(x[4])

    def parameters(self) -> dict[str, float]:
        return {**self.hydraulics.parameters(), **{k: float(getattr(self, k)) for k in VALVE_PARAMETERS}}

    def parameter_names(self) -> tuple[str, ...]:
        return self.hydraulics.parameter_names() + tuple(VALVE_PARAMETERS)

    def uncertain_parameters(self) -> tuple[str, ...]:
        """The hydraulics' (`EHS.uncertain_parameters`)."""
        return self.hydraulics.uncertain_parameters()

    def set_parameter(self, name: str, value) -> EHSValve:
        if name in _HYDRAULIC_NAMES:
            return eqx.tree_at(lambda p: p.hydraulics, self, self.hydraulics.set_parameter(name, value))
        return super().set_parameter(name, value)

    def replace(self, **params) -> EHSValve:
        valve = {k: params.pop(k) for k in list(params) if k in VALVE_PARAMETERS}
        unknown = set(params) - _HYDRAULIC_NAMES
        if unknown:
            raise ValueError(f"unknown EHSValve parameter(s) {sorted(unknown)}; known: {sorted(self.parameters())}")
        return EHSValve(self.hydraulics.replace(**params), **{**{k: float(getattr(self, k)) for k in VALVE_PARAMETERS},
                                                               **valve})


_HYDRAULIC_NAMES = set(PRESETS["paper"])


def ehs_valve_preset(name: str = "paper", **overrides) -> EHSValve:
    """`EHSValve` with the hydraulic parameters of an `EHS` preset and valve overrides."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; known presets: {sorted(PRESETS)}")
    return EHSValve(**{**PRESETS[name], **overrides})
