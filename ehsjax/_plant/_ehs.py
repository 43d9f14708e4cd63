"""The electro-hydraulic servo system (EHS) of Section 5, eq. (73), as a physical model."""

from __future__ import annotations

import math

import jax.numpy as jnp
from jaxtyping import Array, Float

from .._core._math import signed_sqrt
from .._core._reference import MAX_REFERENCE_HZ, paper_reference
from .._core._validate import check_finite, check_numeric, check_positive, concrete
from ._base import AbstractPlant

# Plausibility bounds of `EHS.check_physics`: a stroke of a few millimetres at least (the
# smallest hydraulic cylinders have strokes of about 10 mm; 1e-3 m refuses lengths typed
# in the wrong unit, e.g. 1e-12), and the overshoot `diverged` lets the piston make.
MIN_STROKE = 1e-3
DIVERGENCE_MARGIN = 0.1
UNCERTAIN_PARAMETERS = ("m", "beta", "Ct", "b1", "b2", "Fext", "V10", "V20")
"""`EHS.uncertain_parameters()`: the default list of every tool that draws or perturbs plants."""

# The paper's symbol names, in the order of Section 5, with units.
EHS_PARAMETERS: dict[str, str] = {
    "L": "m, cylinder stroke",
    "A1": "m^2, bore-side area",
    "A2": "m^2, rod-side area",
    "m": "kg, moving mass",
    "b1": "N s/m, viscous friction",
    "b2": "N, Coulomb-like friction amplitude",
    "b3": "s/m, friction tanh slope",
    "Fext": "N, external load",
    "beta": "Pa, bulk modulus",
    "V10": "m^3, bore-side initial volume",
    "V20": "m^3, rod-side initial volume",
    "kt": "m^3/s/V/Pa^0.5, valve flow gain",
    "Ps": "Pa, supply pressure",
    "Pt": "Pa, tank pressure",
    "Ct": "m^3/s/Pa, internal leakage",
}
# Not printed in the paper; named here so that every value the model uses is visible.
EHS_EXTRA_PARAMETERS: dict[str, str] = {
    "dp_lam": "Pa, width of the laminar region of the regularised orifice law",
    "x0": "m, initial position",
    "v0": "m/s, initial velocity",
    "P10": "Pa, initial bore-side pressure",
    "P20": "Pa, initial rod-side pressure",
}


class EHS(AbstractPlant):
    """Valve-controlled single-rod cylinder, four physical states `(x, v, P1, P2)`.

    **Equations** (Section 5, (73), written physically):

    - `x' = v`,
    - `m v' = A1 P1 - A2 P2 - b1 v - b2 tanh(b3 v) - Fext`,
    - `P1' = beta / V1 (Q1 - A1 v - qL)`, `V1 = V10 + A1 x`,
    - `P2' = beta / V2 (-Q2 + A2 v + qL)`, `V2 = V20 + A2 (L - x)`,
    - `Q1 = kt u R1`, `Q2 = kt u R2`, `qL = Ct (P1 - P2)`,
    - `R1 = s(u) ssqrt(Ps - P1) + s(-u) ssqrt(P1 - Pt)`,
      `R2 = s(u) ssqrt(P2 - Pt) + s(-u) ssqrt(Ps - P2)`.

    `ssqrt` is the signed square root: the paper starts at `P1 = P2 = 0`, below tank
    pressure, where `sqrt(P1 - Pt)` is undefined, but flow from the tank into the
    chamber is what physically happens there. It is regularised in a laminar region
    of width `dp_lam` (default 1e3 Pa = 0.01 bar, see `ehsjax._core._math.signed_sqrt`).
    The paper's `x3 = A1 P1 - A2 P2` is derived; differentiating it gives the paper's
    `f3 + g3 u + d3` exactly (tested).

    The spool is taken as ideal (`x_v` proportional to `u`), as in the paper.
    """

    L: Float[Array, ""]
    A1: Float[Array, ""]
    A2: Float[Array, ""]
    m: Float[Array, ""]
    b1: Float[Array, ""]
    b2: Float[Array, ""]
    b3: Float[Array, ""]
    Fext: Float[Array, ""]
    beta: Float[Array, ""]
    V10: Float[Array, ""]
    V20: Float[Array, ""]
    kt: Float[Array, ""]
    Ps: Float[Array, ""]
    Pt: Float[Array, ""]
    Ct: Float[Array, ""]
    dp_lam: Float[Array, ""]
    x0: Float[Array, ""]
    v0: Float[Array, ""]
    P10: Float[Array, ""]
    P20: Float[Array, ""]

    def __init__(self, **params):
        names = list(EHS_PARAMETERS) + list(EHS_EXTRA_PARAMETERS)
        unknown = set(params) - set(names)
        if unknown:
            raise ValueError(f"unknown EHS parameter(s) {sorted(unknown)}; known: {names}")
        defaults = dict(PRESETS["paper"])
        defaults.update(params)
        for name in names:
            v = check_numeric(f"EHS parameter {name}", defaults[name])
            setattr(self, name, jnp.asarray(v, dtype=jnp.float64))

    def __check_init__(self):
        for name in list(EHS_PARAMETERS) + list(EHS_EXTRA_PARAMETERS):
            check_finite(f"EHS parameter {name}", getattr(self, name))
        for name in ("L", "A1", "A2", "m", "beta", "V10", "V20", "kt", "Ps", "dp_lam"):
            check_positive(f"EHS parameter {name}", getattr(self, name))
        for name in ("b1", "b2", "b3", "Pt", "Ct"):
            check_positive(f"EHS parameter {name}", getattr(self, name), allow_zero=True)
        self.check_physics()

    def check_physics(self) -> None:
        """Physical plausibility of concrete parameter values (skipped under tracing):
        supply above tank pressure, a stroke of at least `MIN_STROKE`, chamber volumes
        positive wherever `diverged` lets the piston go (`[-0.1 L, 1.1 L]`), and the
        initial position inside the stroke `[0, L]`."""
        vals = {k: concrete(getattr(self, k)) for k in ("Ps", "Pt", "L", "A1", "A2", "V10", "V20", "x0")}
        if any(v is None for v in vals.values()):
            return
        v = {k: float(x) for k, x in vals.items()}
        if not v["Ps"] > v["Pt"]:
            raise ValueError(
                f"EHS supply pressure Ps = {v['Ps']:g} Pa must exceed the tank pressure Pt = {v['Pt']:g} Pa "
                "(with Ps <= Pt no oil flows into the cylinder)"
            )
        if v["L"] < MIN_STROKE:
            raise ValueError(f"EHS parameter L (stroke) = {v['L']:g} m is below {MIN_STROKE:g} m; is it in m?")
        margin = DIVERGENCE_MARGIN * v["L"]
        v1 = v["V10"] - v["A1"] * margin  # bore side at x = -0.1 L
        v2 = v["V20"] - v["A2"] * margin  # rod side at x = 1.1 L
        if v1 <= 0 or v2 <= 0:
            side, name, area, law = (("bore", "V10", "A1", "V10 + A1 x") if v1 <= 0 else
                                     ("rod", "V20", "A2", "V20 + A2 (L - x)"))
            raise ValueError(
                f"EHS {side}-side volume {law} turns non-positive within the stroke range the model "
                f"allows ([-0.1 L, 1.1 L], L = {v['L']:g} m): {name} = {v[name]:g} m^3 must exceed "
                f"{area} * 0.1 L = {v[area] * margin:g} m^3"
            )
        if not (0.0 <= v["x0"] <= v["L"]):
            raise ValueError(f"EHS initial position x0 = {v['x0']:g} m must be inside the stroke [0, L = {v['L']:g}] m")

    # ---- AbstractPlant -------------------------------------------------------------
    @property
    def order(self) -> int:
        return 3

    @property
    def state_names(self) -> tuple[str, ...]:
        return ("x", "v", "P1", "P2")

    def state_units(self) -> tuple[str, ...]:
        return ("m", "m/s", "Pa", "Pa")

    def output_name(self) -> str:
        return "piston position x"

    def input_name(self) -> str:
        return "valve command u"

    def input_unit(self) -> str:
        return "V"

    def operating_range(self):
        """Position over the stroke `[0, L]` m, velocity `+-1` m/s (the paper's reference
        peaks at 0.63 m/s), load force `+-(Ps - Pt) A1` N (the most the cylinder gives)."""
        F = (self.Ps - self.Pt) * self.A1
        one = jnp.ones_like(self.L)
        return jnp.stack([0.0 * self.L, -one, -F]), jnp.stack([self.L, one, F])

    def input_range(self):
        """`+-10` V: the servo valve's rated command."""
        return (-10.0, 10.0)

    def design_bandwidth(self) -> float:
        """500 rad/s: the paper's step-1 gain `kappa1` (Section 5), about half the
        hydraulic natural frequency (950 rad/s at mid-stroke)."""
        return 500.0

    def exact_steps(self) -> tuple[int, ...]:
        """Step 1: `x' = v` exactly."""
        return (1,)

    def reference_limit_hz(self) -> float:
        """50 Hz: about a third of the hydraulic natural frequency (152 Hz at mid-stroke on
        the paper preset); see `ehsjax._core._reference.MAX_REFERENCE_HZ`."""
        return MAX_REFERENCE_HZ

    def default_reference(self):
        """The paper's `0.25 + 0.2 sin(pi t)` m."""
        return paper_reference()

    def initial_state(self):
        return jnp.stack([self.x0, self.v0, self.P10, self.P20])

    def volumes(self, pos):
        return self.V10 + self.A1 * pos, self.V20 + self.A2 * (self.L - pos)

    def orifice_factors(self, P1, P2, u_sign):
        """`(R1, R2)` of (73) for the spool side selected by `u_sign >= 0`."""
        pos = u_sign >= 0
        R1 = jnp.where(pos, signed_sqrt(self.Ps - P1, self.dp_lam), signed_sqrt(P1 - self.Pt, self.dp_lam))
        R2 = jnp.where(pos, signed_sqrt(P2 - self.Pt, self.dp_lam), signed_sqrt(self.Ps - P2, self.dp_lam))
        return R1, R2

    def dynamics(self, t, x, u):
        pos, v, P1, P2 = x[0], x[1], x[2], x[3]
        V1, V2 = self.volumes(pos)
        R1, R2 = self.orifice_factors(P1, P2, u)
        Q1 = self.kt * u * R1
        Q2 = self.kt * u * R2
        qL = self.Ct * (P1 - P2)
        force = self.A1 * P1 - self.A2 * P2
        dv = (force - self.b1 * v - self.b2 * jnp.tanh(self.b3 * v) - self.Fext) / self.m
        dP1 = self.beta / V1 * (Q1 - self.A1 * v - qL)
        dP2 = self.beta / V2 * (-Q2 + self.A2 * v + qL)
        return jnp.stack([v, dv, dP1, dP2])

    def to_strict_feedback(self, x):
        return jnp.stack([x[0], x[1], self.A1 * x[2] - self.A2 * x[3]])

    def g3(self, pos, P1, P2, u_sign):
        V1, V2 = self.volumes(pos)
        R1, R2 = self.orifice_factors(P1, P2, u_sign)
        return (self.A1 / V1 * R1 + self.A2 / V2 * R2) * self.beta * self.kt

    def g3_nominal(self, pos):
        """`g3` at the nominal pressures `P1 = P2 = (Ps + Pt)/2` (either spool side)."""
        Pn = 0.5 * (self.Ps + self.Pt)
        return self.g3(pos, Pn, Pn, 1.0)

    def true_terms(self, t, x, u_sign):
        pos, v, P1, P2 = x[0], x[1], x[2], x[3]
        V1, V2 = self.volumes(pos)
        qL = self.Ct * (P1 - P2)
        f = jnp.stack(
            [
                jnp.zeros_like(v),
                (-self.b1 * v - self.b2 * jnp.tanh(self.b3 * v)) / self.m,
                -(self.A1**2 / V1 + self.A2**2 / V2) * self.beta * v,
            ]
        )
        g = jnp.stack([jnp.ones_like(v), jnp.ones_like(v) / self.m, self.g3(pos, P1, P2, u_sign)])
        d = jnp.stack(
            [
                jnp.zeros_like(v),
                -self.Fext / self.m * jnp.ones_like(v),
                -(self.A1 / V1 + self.A2 / V2) * self.beta * qL,
            ]
        )
        return f, g, d

    def state_scale(self):
        """`(L, 1 m/s, Ps, Ps)`: stroke [m], a velocity [m/s], supply pressure [Pa] twice."""
        one = jnp.ones_like(self.L)
        return jnp.stack([self.L, one, self.Ps, self.Ps])

    def strict_feedback_scale(self):
        """`(L, 1 m/s, (Ps - Pt) A1)`: stroke [m], a velocity [m/s], the largest load force [N]."""
        return jnp.stack([self.L, jnp.ones_like(self.L), (self.Ps - self.Pt) * self.A1])

    def input_scale(self):
        """10 V: the servo valve's rated command."""
        return 10.0

    def known_g(self, y, xhat):
        one = jnp.ones_like(y)
        return jnp.stack([one, one / self.m, self.g3_nominal(y)])

    def g_bounds(self):
        return jnp.stack([jnp.asarray(1.0), 1.0 / self.m])

    def diverged(self, x):
        """Non-finite state, or the piston more than 10% of the stroke beyond either
        end (the model has no end stops, and the volumes would eventually turn
        negative). No velocity bound: the paper's BSC itself reaches 20 m/s in its
        first 12 ms."""
        margin = DIVERGENCE_MARGIN * self.L
        out_of_stroke = (x[0] < -margin) | (x[0] > self.L + margin)
        return ~jnp.all(jnp.isfinite(x)) | out_of_stroke

    def parameters(self) -> dict[str, float]:
        return {k: float(getattr(self, k)) for k in self.parameter_names()}

    def parameter_names(self) -> tuple[str, ...]:
        return tuple(EHS_PARAMETERS) + tuple(EHS_EXTRA_PARAMETERS)

    def uncertain_parameters(self) -> tuple[str, ...]:
        """Mass, bulk modulus, leakage, friction, load and dead volumes: the parameters
        of a servo cylinder that vary from unit to unit and with the oil."""
        return UNCERTAIN_PARAMETERS

    def replace(self, **params) -> EHS:
        """A copy with some parameters changed (validated like the constructor)."""
        d = self.parameters()
        d.update(params)
        return EHS(**d)


_AS_PRINTED = {
    "L": 0.5,
    "A1": 1.2e-4,
    "A2": 1.2e-4,
    "m": 0.327,
    "b1": 45.0,
    "b2": 0.01,
    "b3": 1e4,
    "Fext": 10.0,
    "beta": 1.5e9,
    "V10": 1.15e-4,
    "V20": 1.15e-4,
    "kt": 2e-8,
    "Ps": 100e5,
    "Pt": 1e5,
    "Ct": 1.8e-8,
    "dp_lam": 1e3,
    "x0": 0.0,
    "v0": 0.0,
    "P10": 0.0,
    "P20": 0.0,
}

PRESETS: dict[str, dict[str, float]] = {
    # Every value exactly as Section 5 prints it.
    "paper-as-printed": dict(_AS_PRINTED),
    # The printed leakage read per bar: 1.8e-8 m^3/s/bar = 1.8e-13 m^3/s/Pa. With the
    # printed 1.8e-8 m^3/s/Pa the leakage time constant is about 2 microseconds and the
    # cylinder can barely hold the 10 N load (see docs/model.md, "Presets and the leakage coefficient").
    "paper": {**_AS_PRINTED, "Ct": 1.8e-13},
}
"""Preset name -> every EHS parameter value (`paper-as-printed`: Section 5 exactly; `paper`: leakage read per bar)."""

PRESET_NOTES: dict[str, str] = {
    "paper-as-printed": "Section 5 values exactly as printed (Ct = 1.8e-8 m^3/s/Pa)",
    "paper": "Section 5 values with Ct read per bar: 1.8e-8 m^3/s/bar = 1.8e-13 m^3/s/Pa",
}
"""Preset name -> one sentence saying how it differs from the printed values."""


def ehs_preset(name: str = "paper", **overrides) -> EHS:
    """The EHS of Section 5 for a named preset, with optional parameter overrides."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; known presets: {sorted(PRESETS)}")
    d = dict(PRESETS[name])
    d.update(overrides)
    return EHS(**d)


def leakage_time_constant(plant: EHS) -> float:
    """`V / (2 beta Ct)` at mid-stroke: how fast leakage equalises the chambers [s]."""
    V1, _ = plant.volumes(plant.L / 2)
    ct = float(plant.Ct)
    return math.inf if ct == 0 else float(V1) / (2.0 * float(plant.beta) * ct)


