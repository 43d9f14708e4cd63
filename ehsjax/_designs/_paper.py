"""The paper's named configurations (Section 5) and the numbers it reports."""

from __future__ import annotations

import jax.numpy as jnp

from .._controller import Proposed
from .._core._rbf import GaussianRBF

# Section 5's reported steady tracking levels [m] (the paper's only numbers for them).
PAPER_REPORTED = {"pid": 1.15e-4, "bsc": 2.5e-5}
"""Section 5's reported steady tracking levels [m] per controller (PID, BSC); the paper gives no number for the proposed controller."""
PAPER_TEXT = {
    "pid": "+-1.15e-4 m",
    "bsc": "+-2.5e-5 m",
    "proposed": '"nearly similar" to BSC',
    "proposed-limited": "(variant, not in the paper)",
    "proposed-revised": "(variant, not in the paper)",
    "proposed-weights": "(variant, not in the paper)",
    "adrc": "(output-feedback baseline, not in the paper)",
}
# proposed-revised: the step-3 basis width [N] (half the 250 N centre spacing); see CONTROLLER_NOTES.
REVISED_WIDTH3 = 125.0


def force_limit(plant) -> float:
    """The largest load force the cylinder can produce, `(Ps - Pt) A1` [N]."""
    return float((plant.Ps - plant.Pt) * plant.A1)


def paper_bases() -> tuple[GaussianRBF | None, ...]:
    """The networks of Section 5: none at step 1; 5 nodes on `(x1, xhat2)` at step 2
    (centres `[-2..2]` in both inputs, width 2); 9 nodes on `(x1, xhat2, xhat3)` at
    step 3 (centres `[-2..2]` by 0.5 in the first two, `1e3 [-1..1]` by 0.25 in the
    third, width 20)."""
    c2 = jnp.linspace(-2.0, 2.0, 5)
    c3 = jnp.linspace(-2.0, 2.0, 9)
    c33 = 1e3 * jnp.linspace(-1.0, 1.0, 9)
    return (
        None,
        GaussianRBF((0, 1), jnp.stack([c2, c2]), 2.0),
        GaussianRBF((0, 1, 2), jnp.stack([c3, c3, c33]), 20.0),
    )


def paper_proposed(**overrides) -> Proposed:
    """The proposed controller with every gain of Section 5.

    `kappa = (500, 300, 1500)`, `eta = (2, 1, 1)`, `iota = 3/5`; `gamma = (0, 2e3,
    2e4)`, `lambda = (0, 5e-4, 5e-4)`, `theta0 = (0, 10, 2e5)`; NDSO `sigma = 1`,
    `delta = 2000`, `l = (3 delta, 3 delta^2, delta^3)`, `omega = (0, 15, 150)`;
    filters `1e-4`.
    """
    kw = dict(
        kappa=(500.0, 300.0, 1500.0),
        eta=(2.0, 1.0, 1.0),
        gamma=(0.0, 2e3, 2e4),
        lam=(0.0, 5e-4, 5e-4),
        theta0=(0.0, 10.0, 2e5),
        omega=(0.0, 15.0, 150.0),
        l_coeff=(3.0, 3.0, 1.0),
        delta=2000.0,
        sigma=1.0,
        bases=paper_bases(),
        iota=(3, 5),
        tau=1e-4,
    )
    kw.update(overrides)
    return Proposed(**kw)
