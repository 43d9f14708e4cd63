"""The proposed controller at n = 4 for the EHS with spool dynamics (`EHSValve`)."""

from __future__ import annotations

import jax.numpy as jnp

from .._controller import Proposed
from .._core._rbf import GaussianRBF
from .._plant import EHSValve, ehs_valve_preset
from ._paper import REVISED_WIDTH3, force_limit, paper_bases

VALVE_X4_CENTRES = 1e3  # half-range [um] of the step-4 centres in xhat4 (the spool stroke)


def valve_bases(width3: float = REVISED_WIDTH3, width4: float = 125.0):
    """Networks for the order-4 chain: the paper's steps 1-3 (step 3 with the revised
    width 125 N, as `proposed-revised`) plus a step-4 network of 9
    nodes on `(y, xhat2, xhat3, xhat4)`: centres as step 3's in the first three
    inputs and `1e3 [-1..1]` um (the spool stroke) in `xhat4`, width `width4`."""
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
        vlimit=(1.0, force_limit(plant), 10.0 * float(plant.k_v)),
    )
    kw.update(overrides)
    return Proposed(**kw)
