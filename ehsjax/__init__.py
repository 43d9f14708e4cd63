"""ehsjax: differentiable, batched observer-based RBFNN finite-time control in JAX.

Importing ehsjax turns on float64 (`jax_enable_x64`): the EHS mixes pressures of
1e7 Pa with position errors of 1e-7 m and time scales from 1e-6 s to seconds.
Figures are in `ehsjax.plot`, the application helpers (tables, the Section 5 run, strict
JSON) in `ehsjax.app`, the traceable pieces under `sweep` and `tune` in `ehsjax.lowlevel`.
"""

import importlib.metadata as _metadata
import os as _os


# jaxlib releases whose XLA knows `--xla_cpu_use_fusion_emitters` (measured: 0.5.3 to
# 0.10.2; 0.4.30 aborts on it). XLA aborts on a flag it does not know, so other releases
# get XLA's own default.
_LEGACY_EMITTERS_KNOWN = ((0, 5, 3), (0, 11))

# XLA's CPU compiler runs a while loop whose bytes accessed per iteration (its cost
# analysis) are under this threshold as one compiled function instead of one runtime call
# per operation of its body (XLA's default: 1 024 bytes). Every loop of the package is far
# above that and pays the per-operation calls on every step; this value takes them all.
# An option of `--xla_backend_extra_options`, a map: releases whose XLA lacks the pass
# ignore the key.
_SMALL_LOOP_KEY = "xla_cpu_small_while_loop_byte_threshold"
_SMALL_LOOP_BYTES = 1 << 40


def _jaxlib_version() -> tuple[int, ...]:
    try:
        parts = _metadata.version("jaxlib").split(".")[:3]
        return tuple(int("".join(ch for ch in p if ch.isdigit()) or 0) for p in parts)
    except (_metadata.PackageNotFoundError, ValueError):
        return ()


def _cpu_flags() -> None:
    """XLA flags for the CPU backend, set before JAX starts it. A flag already named in
    `XLA_FLAGS` keeps the user's value.

    - One XLA host device per core (at most 8): sweeps split each chunk over the local
      devices, so they run at once; `EHSJAX_HOST_DEVICES=N` sets the number, 1 keeps one.
    - `--xla_cpu_use_fusion_emitters=false`: XLA's LLVM IR fusion emitters instead of its
      newer MLIR ones, which compile the loops' programs slower and run their batches
      slower on the CPU (docs/benchmarks.md, "XLA's CPU emitters");
      `XLA_FLAGS=--xla_cpu_use_fusion_emitters=true` keeps XLA's default.
    - `xla_cpu_small_while_loop_byte_threshold` in `--xla_backend_extra_options`: each
      while loop (a solve's steps) compiled as one function, not one runtime call per
      operation and step (docs/benchmarks.md, "One compiled function per loop");
      `XLA_FLAGS=--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=1024`
      keeps XLA's default.
    """
    flags = _os.environ.get("XLA_FLAGS", "")
    extra = []
    if "xla_force_host_platform_device_count" not in flags:
        n = _os.environ.get("EHSJAX_HOST_DEVICES")
        n = int(n) if n and n.isdigit() else min(_os.cpu_count() or 1, 8)
        if n > 1:
            extra.append(f"--xla_force_host_platform_device_count={n}")
    low, high = _LEGACY_EMITTERS_KNOWN
    if "xla_cpu_use_fusion_emitters" not in flags and low <= _jaxlib_version() < high:
        extra.append("--xla_cpu_use_fusion_emitters=false")
    _os.environ["XLA_FLAGS"] = " ".join([_with_small_loops(flags), *extra]).strip()


def _with_small_loops(flags: str) -> str:
    """`flags` with the loop threshold added to `--xla_backend_extra_options` (the map
    the user gave, if any, keeps its entries; a threshold the user gave is kept)."""
    if _SMALL_LOOP_KEY in flags:
        return flags
    entry = f"{_SMALL_LOOP_KEY}={_SMALL_LOOP_BYTES}"
    words = flags.split()
    for i, word in enumerate(words):
        if word.startswith("--xla_backend_extra_options="):
            words[i] = word + ("," if not word.endswith("=") else "") + entry
            return " ".join(words)
    return " ".join([*words, f"--xla_backend_extra_options={entry}"])


_cpu_flags()

import jax as _jax  # noqa: E402

_jax.config.update("jax_enable_x64", True)

# Public names, grouped as on the API page (docs/api.md). The application helpers
# (tables, progress bar, the Section 5 run, strict JSON) are in `ehsjax.app`; the
# traceable pieces under sweep and tune in `ehsjax.lowlevel`; figures in `ehsjax.plot`.
# ruff: noqa: I001  (the groups are the API page's, not alphabetical)

from ._app import _result_plots as _result_plots  # noqa: F401  (fills `.plot()` of every result)

# Simulating one loop: the closed loop, its solver settings and metrics
from ._loop._continuous import simulate as simulate
from ._loop._continuous import Simulation as Simulation
from ._loop._sampled import simulate_sampled as simulate_sampled
from ._loop._sampled import SampledSimulation as SampledSimulation
from ._loop._sampled import sampled_batch as sampled_batch
from ._loop._continuous import rollout as rollout
from ._loop._continuous import vector_field as vector_field
from ._loop._options import Options as Options
from ._loop._options import Solver as Solver
from ._loop._solver import StallGuard as StallGuard
from ._loop._state_major import StateMajorDopri8 as StateMajorDopri8
from ._loop._state_major import StateMajorTsit5 as StateMajorTsit5
from ._loop._state_major import StateMajorDopri5 as StateMajorDopri5
from ._loop._state_major import StateMajorBosh3 as StateMajorBosh3
from ._loop._options import Bounds as Bounds
from ._loop._options import DEFAULT_OPTIONS as DEFAULT_OPTIONS
from ._loop._options import DEFAULT_SOLVER as DEFAULT_SOLVER
from ._loop._options import REFERENCE_SOLVER as REFERENCE_SOLVER
from ._loop._options import SCALED_REFERENCE_SOLVER as SCALED_REFERENCE_SOLVER
from ._batch._tolerance import tolerance_search as tolerance_search
from ._loop._options import metric_grid as metric_grid
from ._core._results import RESULT_CODES as RESULT_CODES
from ._core._metrics import METRIC_NAMES as METRIC_NAMES
from ._core._metrics import step_info as step_info
from ._loop._analysis import estimation_errors as estimation_errors
from ._loop._analysis import true_terms_along as true_terms_along

# Digital controllers: a discrete-time step at a sample period, its rate, its export
from ._loop._discrete import discretize as discretize
from ._loop._discrete import DigitalController as DigitalController
from ._loop._sampled_loop import SampledLoop as SampledLoop
from ._loop._sampled import Sensor as Sensor
from ._batch._sample_rate import sample_rate_search as sample_rate_search
from ._batch._sample_rate import digital_batch as digital_batch
from ._loop._export import export_controller as export_controller
from ._loop._export import load_controller as load_controller
from ._loop._export import LoadedController as LoadedController

# Keeping results: every result saves itself; `load` reads one back
from ._core._result import load as load

# Plants: the plant contract, the EHS and its presets, the example plants
from ._plant import AbstractPlant as AbstractPlant
from ._plant import check_plant as check_plant
from ._plant import EHS as EHS
from ._plant import EHSValve as EHSValve
from ._plant import ChainPlant as ChainPlant
from ._plant import PRESETS as PRESETS
from ._plant import PRESET_NOTES as PRESET_NOTES
from ._designs import PLANT_PRESETS as PLANT_PRESETS
from ._plant import ehs_preset as ehs_preset
from ._plant import ehs_valve_preset as ehs_valve_preset
from ._plant import leakage_time_constant as leakage_time_constant
from ._designs import PLANT_MODELS as PLANT_MODELS
from ._designs import make_plant as make_plant
from ._designs import force_limit as force_limit

# Controllers: the controller contract, the laws, the paper's gains, the design rule
from ._controller import AbstractController as AbstractController
from ._controller import check_controller as check_controller
from ._controller import Proposed as Proposed
from ._controller import PID as PID
from ._controller import Backstepping as Backstepping
from ._controller import ADRC as ADRC
from ._designs import CONTROLLERS as CONTROLLERS
from ._designs import CONTROLLER_NOTES as CONTROLLER_NOTES
from ._designs import make_controller as make_controller
from ._designs import design as design
from ._designs import DESIGN_KINDS as DESIGN_KINDS
from ._designs import RULE_CONTROLLERS as RULE_CONTROLLERS
from ._designs import linearise as linearise
from ._designs import Linearisation as Linearisation
from ._designs import paper_proposed as paper_proposed
from ._designs import paper_bases as paper_bases
from ._designs import valve_proposed as valve_proposed
from ._designs import valve_bases as valve_bases
from ._core._observer import NDSODesign as NDSODesign
from ._core._rbf import GaussianRBF as GaussianRBF
from ._designs import PAPER_REPORTED as PAPER_REPORTED

# References: what the loops track
from ._core._reference import AbstractReference as AbstractReference
from ._core._reference import SineSumReference as SineSumReference
from ._core._reference import paper_reference as paper_reference
from ._core._reference import check_reference as check_reference
from ._batch._generalise import HELD_OUT_REFERENCES as HELD_OUT_REFERENCES
from ._batch._generalise import GENERALISATION_PARAMETERS as GENERALISATION_PARAMETERS

# Sweeps and Monte Carlo: many configurations in one compiled, batched call
from ._batch._sweep import sweep as sweep
from ._batch._sweep import SweepResult as SweepResult
from ._batch._params import grid as grid
from ._batch._params import random_samples as random_samples
from ._batch._montecarlo import montecarlo as montecarlo
from ._batch._montecarlo import MonteCarloResult as MonteCarloResult
from ._batch._montecarlo import MC_PARAMETERS as MC_PARAMETERS
from ._batch._distributed import sweep_distributed as sweep_distributed
from ._batch._distributed import init_distributed as init_distributed
from ._batch._distributed import process_share as process_share

# Tuning: gradient-based tuning through the simulated loop
from ._batch._tune import tune as tune
from ._batch._tune import TuneResult as TuneResult
from ._batch._tune import CostWeights as CostWeights
from ._batch._tune import ExponentialAdjoint as ExponentialAdjoint
from ._batch._tune import DEFAULT_TUNE_PARAMS as DEFAULT_TUNE_PARAMS
from ._batch._generalise import evaluate_generalisation as evaluate_generalisation
from ._batch._robust_tune import tune_robust as tune_robust
from ._batch._robust_tune import RobustTuneResult as RobustTuneResult

# Certificates: the conditions (72) as margins, scenario certificates, falsification
from ._certificate import certify as certify
from ._certificate import Certificate as Certificate
from ._certificate import margins as margins
from ._certificate import margins_of as margins_of
from ._batch._spec import Spec as Spec
from ._batch._scenario import scenario_certificate as scenario_certificate
from ._batch._scenario import SCENARIO_PARAMETERS as SCENARIO_PARAMETERS
from ._batch._scenario import ScenarioCertificate as ScenarioCertificate
from ._batch._binomial import scenario_sample_size as scenario_sample_size
from ._batch._binomial import violation_bound as violation_bound
from ._batch._falsify import falsify as falsify
from ._batch._falsify import FalsificationResult as FalsificationResult

try:
    __version__ = _metadata.version("ehsjax")
except _metadata.PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"


def __getattr__(name):
    # `ehsjax.plot` (matplotlib) is imported on first use, so that `import ehsjax` stays light.
    if name == "plot":
        import importlib

        return importlib.import_module(".plot", __name__)
    raise AttributeError(f"module 'ehsjax' has no attribute {name!r}")
