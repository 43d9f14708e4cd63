"""Monte Carlo robustness: plant parameters drawn uniformly around a preset, one batched sweep.

Each of `MC_PARAMETERS` (mass, bulk modulus, leakage, friction, load, dead
volumes) is drawn independently and uniformly in `[v (1 - spread), v (1 + spread)]`
around the plant's value `v` (numpy `default_rng(seed)`, through
`ehsjax.random_samples`), and every sample is run by `ehsjax.sweep` (one
compiled, vmapped call per chunk). The controller is the same for all samples:
it keeps the gains and the nominal model it was built with (the output-feedback
controllers read their known `g_k` from that model, so a sampled plant is a
mismatched plant; the full-state BSC uses the sampled plant's exact model, as its
information pattern says).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._core._result import Result
from .._core._validate import check_integer, check_spread
from .._loop._options import DEFAULT_OPTIONS, Options, check_horizon
from .._plant._ehs import UNCERTAIN_PARAMETERS
from ._box import parameter_box
from ._params import random_samples
from ._sweep import SweepResult, sweep

MC_PARAMETERS = UNCERTAIN_PARAMETERS
"""The EHS's `uncertain_parameters()` (mass, bulk modulus, leakage, friction, load, dead
volumes): what `montecarlo` and every other tool draws on the EHS when no list is named."""
QUANTILES = (0.0, 0.05, 0.5, 0.95, 1.0)
TABLE_METRICS = ("max_abs_error_steady", "rms_error_steady")


@dataclasses.dataclass
class MonteCarloResult(Result):
    """Result of [`montecarlo`][ehsjax.montecarlo]: the underlying sweep (per-sample parameters,
    metrics, codes), the quantile table, the spread and the seed."""

    __repr__ = Result.__repr__  # values and units (`summary()`), not the dataclass's shapes

    sweep: SweepResult
    table: dict
    spread: float
    seed: int

    @property
    def n(self) -> int:
        return self.sweep.n


def check_montecarlo(samples, spread) -> tuple[int, float]:
    """`(samples, spread)` checked: a positive integer and a spread in (0, 1) (`check_spread`)."""
    return check_integer("samples", samples, minimum=1), check_spread(spread)


def summarise(res: SweepResult) -> dict:
    """Fraction stable (result code 0) and quantiles of the steady errors over the stable runs."""
    ok = res.result == 0
    table = {"samples": res.n, "stable": int(ok.sum()), "fraction_stable": float(ok.mean()),
             "quantiles": [float(q) for q in QUANTILES], "codes": {}}
    for code in sorted(set(res.result.tolist())):
        table["codes"][str(int(code))] = int(np.sum(res.result == code))
    for m in TABLE_METRICS:
        v = res.metrics[m][ok]
        table[m] = [float(np.quantile(v, q)) for q in QUANTILES] if v.size else [None] * len(QUANTILES)
    return table


def montecarlo(plant, controller, samples: int, spread: float = 0.2, seed: int = 0, t1: float = 3.0, *,
               reference=None, names=None, options: Options = DEFAULT_OPTIONS, chunk_size: int = 64,
               progress=None, checkpoint=None, resume: bool = False, sampled=None) -> MonteCarloResult:
    """Draw `samples` plants with `names` uniform in `+-spread` (in (0, 1)) around
    `plant`'s values (`parameter_box`), run them all with `controller` (one batched
    `ehsjax.sweep`), and summarise: fraction stable and quantiles `QUANTILES` of the
    steady maximum and RMS errors over the stable samples (steady window `[2, t1]`, or
    `[t1/2, t1]`).
    `names` default: `plant.uncertain_parameters()` (`MC_PARAMETERS` for the EHS).
    `sampled` (an `ehsjax.SampledLoop`): every sample runs that digital sampled loop
    (as `ehsjax.sweep(..., sampled=)` does; `sweep.meta["sampled_loop"]` records it)."""
    samples, spread = check_montecarlo(samples, spread)
    seed = check_integer("seed", seed)
    t1 = check_horizon(t1)
    box = parameter_box(plant, spread, names)
    params = random_samples(box, samples, int(seed))
    res = sweep(plant, controller, params, reference, t1, options=options, chunk_size=chunk_size, progress=progress,
                checkpoint=checkpoint, resume=resume,
                with_margins=False, sampled=sampled)
    res.meta["montecarlo_box"] = {k: list(v) for k, v in box.items()}
    return MonteCarloResult(res, summarise(res), spread, int(seed))
