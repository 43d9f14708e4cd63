"""ehsjax: differentiable, batched observer-based RBFNN finite-time control in JAX.

Importing ehsjax turns on float64 (`jax_enable_x64`): the EHS mixes pressures of
1e7 Pa with position errors of 1e-6 m and time scales from 1e-6 s to 1 s.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from ._closed_loop import (  # noqa: E402
    Bounds as Bounds,
    DEFAULT_SOLVER as DEFAULT_SOLVER,
    REFERENCE_SOLVER as REFERENCE_SOLVER,
    rollout as rollout,
    simulate as simulate,
    Simulation as Simulation,
    Solver as Solver,
)
from ._controller import (  # noqa: E402
    AbstractController as AbstractController,
    Backstepping as Backstepping,
    paper_bases as paper_bases,
    paper_proposed as paper_proposed,
    PID as PID,
    Proposed as Proposed,
)
from ._metrics import METRIC_NAMES as METRIC_NAMES, RESULT_CODES as RESULT_CODES  # noqa: E402
from ._plant import (  # noqa: E402
    AbstractPlant as AbstractPlant,
    ChainPlant as ChainPlant,
    EHS as EHS,
    ehs_preset as ehs_preset,
    PRESETS as PRESETS,
)
from ._rbf import GaussianRBF as GaussianRBF  # noqa: E402
from ._reference import paper_reference as paper_reference, SineSumReference as SineSumReference  # noqa: E402

__version__ = "0.1.0"
