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

import jax.numpy as jnp
from jaxtyping import Array, Float

from .._validate import check_finite, check_positive
from ._base import AbstractPlant
from ._ehs import EHS, EHS_EXTRA_PARAMETERS, EHS_PARAMETERS, PRESETS

VALVE_PARAMETERS: dict[str, str] = {
    "tau_v": "s, spool time constant",
    "k_v": "um/V, spool gain (steady spool position per volt of command)",
    "xv0": "um, initial spool position",
}
VALVE_DEFAULTS: dict[str, float] = {"tau_v": 1.5e-3, "k_v": 100.0, "xv0": 0.0}


class EHSValve(AbstractPlant):
    """The EHS of (73) with a first-order spool; five physical states
    `(x, v, P1, P2, x_v)`, strict-feedback order 4. See the module docstring."""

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
    tau_v: Float[Array, ""]
    k_v: Float[Array, ""]
    xv0: Float[Array, ""]

    def __init__(self, **params):
        names = _names()
        unknown = set(params) - set(names)
        if unknown:
            raise ValueError(f"unknown EHSValve parameter(s) {sorted(unknown)}; known: {names}")
        defaults = {**PRESETS["paper"], **VALVE_DEFAULTS}
        defaults.update(params)
        for name in names:
            v = defaults[name]
            if isinstance(v, bool) or isinstance(v, str):
                raise ValueError(f"EHSValve parameter {name} must be a number; got {v!r}")
            setattr(self, name, jnp.asarray(v, dtype=jnp.float64))

    def __check_init__(self):
        for name in _names():
            check_finite(f"EHSValve parameter {name}", getattr(self, name))
        for name in ("L", "A1", "A2", "m", "beta", "V10", "V20", "kt", "Ps", "dp_lam", "tau_v", "k_v"):
            check_positive(f"EHSValve parameter {name}", getattr(self, name))
        for name in ("b1", "b2", "b3", "Pt", "Ct"):
            check_positive(f"EHSValve parameter {name}", getattr(self, name), allow_zero=True)

    # ---- the hydraulic part is the paper's EHS driven by x_v / k_v ---------------------
    def hydraulics(self) -> EHS:
        """The ideal-spool `EHS` with the same hydraulic parameters (traceable)."""
        return EHS(**{k: getattr(self, k) for k in list(EHS_PARAMETERS) + list(EHS_EXTRA_PARAMETERS)})

    @property
    def order(self) -> int:
        return 4

    @property
    def state_names(self) -> tuple[str, ...]:
        return ("x [m]", "v [m/s]", "P1 [Pa]", "P2 [Pa]", "x_v [um]")

    def initial_state(self):
        return jnp.stack([self.x0, self.v0, self.P10, self.P20, self.xv0])

    def dynamics(self, t, x, u):
        h = self.hydraulics().dynamics(t, x[:4], x[4] / self.k_v)
        dxv = (-x[4] + self.k_v * u) / self.tau_v
        return jnp.concatenate([h, dxv[None]])

    def to_strict_feedback(self, x):
        return jnp.stack([x[0], x[1], self.A1 * x[2] - self.A2 * x[3], x[4]])

    def flow_gain(self, pos, P1, P2, xv_sign):
        """`g3` of the order-4 chain: `beta (kt/k_v) (A1 R1/V1 + A2 R2/V2)`."""
        return self.hydraulics().g3(pos, P1, P2, xv_sign) / self.k_v

    def flow_gain_nominal(self, pos):
        """`g3` at the nominal pressures `P1 = P2 = (Ps + Pt)/2`. (Deliberately not
        named `g3_nominal`: for this plant the last `g` is `g4`.)"""
        return self.hydraulics().g3_nominal(pos) / self.k_v

    def true_terms(self, t, x, u_sign):
        """Exact `(f, g, d)`; `g3` uses the spool side `sign(x_v)`; `g4` does not
        depend on `u`, so `u_sign` is unused."""
        h = self.hydraulics()
        f3, g3, d3 = h.true_terms(t, x[:4], x[4])
        xv = x[4]
        f = jnp.concatenate([f3, (-xv / self.tau_v)[None]])
        g = jnp.concatenate([g3[:2], (g3[2] / self.k_v)[None], (self.k_v / self.tau_v)[None]])
        d = jnp.concatenate([d3, jnp.zeros(1)])
        return f, g, d

    def known_g(self, y, xhat):
        """`(1, 1/m, g3 at nominal pressures at position y, k_v/tau_v)`: output only."""
        one = jnp.ones_like(y)
        return jnp.stack([one, one / self.m, self.flow_gain_nominal(y), one * self.k_v / self.tau_v])

    def g_bounds(self):
        """Upper bounds of `g1, g2, g3` over the stroke and chamber pressures in
        `[0, Ps]`: `g3` with both orifice factors at `sqrt(Ps)` and the smallest
        chamber volumes."""
        V1min = jnp.minimum(self.V10, self.V10 + self.A1 * self.L)
        V2min = jnp.minimum(self.V20, self.V20 + self.A2 * self.L)
        g3max = self.beta * self.kt / self.k_v * (self.A1 / V1min + self.A2 / V2min) * jnp.sqrt(self.Ps)
        return jnp.stack([jnp.asarray(1.0), 1.0 / self.m, g3max])

    def diverged(self, x):
        """As `EHS.diverged` (non-finite, piston 10% of the stroke beyond either end)."""
        return self.hydraulics().diverged(x[:4]) | ~jnp.isfinite(x[4])

    def parameters(self) -> dict[str, float]:
        return {k: float(getattr(self, k)) for k in _names()}

    def replace(self, **params) -> EHSValve:
        d = self.parameters()
        d.update(params)
        return EHSValve(**d)


def _names() -> list[str]:
    return list(EHS_PARAMETERS) + list(EHS_EXTRA_PARAMETERS) + list(VALVE_PARAMETERS)


def ehs_valve_preset(name: str = "paper", **overrides) -> EHSValve:
    """`EHSValve` with the hydraulic parameters of an `EHS` preset and valve overrides."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; known presets: {sorted(PRESETS)}")
    return EHSValve(**{**PRESETS[name], **overrides})


# ---- the proposed controller at n = 4 ------------------------------------------------
VALVE_X4_CENTRES = 1e3  # half-range [um] of the step-4 centres in xhat4 (the spool stroke)


def valve_bases(width3: float = 125.0, width4: float = 125.0):
    """Networks for the order-4 chain: the paper's steps 1-3 (step 3 with the revised
    width 125 N, see `ehsjax._presets.REVISED_WIDTH3`) plus a step-4 network of 9
    nodes on `(y, xhat2, xhat3, xhat4)`: centres as step 3's in the first three
    inputs and `1e3 [-1..1]` um (the spool stroke) in `xhat4`, width `width4`."""
    from .._controller import paper_bases
    from .._rbf import GaussianRBF

    b = paper_bases()
    b3 = GaussianRBF(b[2].inputs, b[2].centres, width3)
    c4 = jnp.concatenate([b[2].centres, VALVE_X4_CENTRES * jnp.linspace(-1.0, 1.0, 9)[None, :]], axis=0)
    return (b[0], b[1], b3, GaussianRBF((0, 1, 2, 3), c4, width4))


def observer_coefficients(plant: EHSValve) -> tuple[float, float, float, float]:
    """`l_coeff` such that the NDSO error polynomial with the known `g` at mid-stroke,
    `s^4 + l1 d s^3 + l2 d^2 g1 s^2 + l3 d^3 g1 g2 s + l4 d^4 g1 g2 g3`, is `(s + d)^4`:
    `(4, 6, 4/(g1 g2), 1/(g1 g2 g3))`. (The paper's `(3, 3, 1)` at n = 3 ignores
    `g2 = 1/m ~ 3`, harmless there; at n = 4 the product `g2 g3 ~ 3e3` is not.)"""
    g = [float(v) for v in plant.known_g(jnp.asarray(0.5 * float(plant.L)), None)]
    return (4.0, 6.0, 4.0 / (g[0] * g[1]), 1.0 / (g[0] * g[1] * g[2]))


def valve_proposed(plant: EHSValve | None = None, **overrides):
    """The proposed controller at n = 4 for `EHSValve` (tuned by simulation, t1 = 3 s):

    - steps 1-3 as `proposed-revised` (the paper's gains, step-3 width 125 N,
      `|x2d| <= 1 m/s`, `|x3d| <= (Ps - Pt) A1`);
    - step 4: `kappa4 = 1500`, `eta4 = 1`, `omega4 = 150`, `lambda4 = 5e-4`, network
      of `valve_bases()` with `gamma4 = 2e2`, `theta0_4 = 1e3` (um/s scale;
      `2e5` as at step 3 doubles the steady error);
    - `|x4d| <= 10 k_v` (the spool stroke at 10 V: 1 mm), filters `1e-4` s;
    - NDSO `delta = 2000`, `sigma = 1`, `l_coeff = observer_coefficients(plant)`.
    """
    from .._controller import Proposed

    plant = ehs_valve_preset() if plant is None else plant
    kw = dict(
        kappa=(500.0, 300.0, 1500.0, 1500.0),
        eta=(2.0, 1.0, 1.0, 1.0),
        gamma=(0.0, 2e3, 2e4, 2e2),
        lam=(0.0, 5e-4, 5e-4, 5e-4),
        theta0=(0.0, 10.0, 2e5, 1e3),
        omega=(0.0, 15.0, 150.0, 150.0),
        l_coeff=observer_coefficients(plant),
        delta=2000.0,
        sigma=1.0,
        bases=valve_bases(),
        iota=(3, 5),
        tau=1e-4,
        vlimit=(1.0, float((plant.Ps - plant.Pt) * plant.A1), 10.0 * float(plant.k_v)),
    )
    kw.update(overrides)
    return Proposed(**kw)
