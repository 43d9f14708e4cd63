"""ehsjax: differentiable, batched observer-based RBFNN finite-time control in JAX.

Importing ehsjax turns on float64 (`jax_enable_x64`): the EHS mixes pressures of
1e7 Pa with position errors of 1e-7 m and time scales from 1e-6 s to seconds.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from ._certificate import Certificate as Certificate
from ._certificate import certify as certify
from ._certificate import margins as margins
from ._certificate import margins_of as margins_of
from ._closed_loop import DEFAULT_SOLVER as DEFAULT_SOLVER
from ._closed_loop import REFERENCE_SOLVER as REFERENCE_SOLVER
from ._closed_loop import Bounds as Bounds
from ._closed_loop import Simulation as Simulation
from ._closed_loop import Solver as Solver
from ._closed_loop import rollout as rollout
from ._closed_loop import simulate as simulate
from ._controller import PID as PID
from ._controller import AbstractController as AbstractController
from ._controller import Backstepping as Backstepping
from ._controller import Proposed as Proposed
from ._controller import paper_bases as paper_bases
from ._controller import paper_proposed as paper_proposed
from ._metrics import METRIC_NAMES as METRIC_NAMES
from ._metrics import RESULT_CODES as RESULT_CODES
from ._plant import EHS as EHS
from ._plant import PRESETS as PRESETS
from ._plant import AbstractPlant as AbstractPlant
from ._plant import ChainPlant as ChainPlant
from ._plant import ehs_preset as ehs_preset
from ._montecarlo import montecarlo as montecarlo
from ._plant import EHSValve as EHSValve
from ._plant import ehs_valve_preset as ehs_valve_preset
from ._plant import valve_bases as valve_bases
from ._plant import valve_proposed as valve_proposed
from ._presets import CONTROLLERS as CONTROLLERS
from ._presets import make_controller as make_controller
from ._rbf import GaussianRBF as GaussianRBF
from ._reference import SineSumReference as SineSumReference
from ._reference import paper_reference as paper_reference
from ._sampled import SampledSimulation as SampledSimulation
from ._sampled import sampled_batch as sampled_batch
from ._sampled import simulate_sampled as simulate_sampled
from ._sweep import SweepResult as SweepResult
from ._sweep import grid as grid
from ._sweep import random_samples as random_samples
from ._sweep import sweep as sweep
from ._tune import CostWeights as CostWeights
from ._tune import TuneResult as TuneResult
from ._tune import tune as tune

__version__ = "0.1.0"
