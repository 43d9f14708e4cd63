"""Scenario certificates: a probabilistic statement over a box of plants, from batched runs.

`scenario_certificate` draws `N` plants independently and uniformly in a box of
plant parameters (seeded, through `ehsjax.random_samples`), runs them all with one
fixed controller (one batched `ehsjax.sweep`), checks a [`Spec`][ehsjax.Spec] on each
and counts the violations `k`.

**The statement** (a fixed design: the controller is not chosen from these samples).
Let `p` be the probability that a plant drawn from the box distribution violates the
spec. `k ~ Binomial(N, p)`. The exact one-sided (Clopper-Pearson) upper confidence
bound is

    eps_k = the smallest eps with P[Binomial(N, eps) <= k] <= beta,

and `P[p > eps_k] <= beta` over the draws: "with confidence >= 1 - beta, p <= eps_k".
This is the scenario approach's bound (Campi & Garatti, 2008; Calafiore & Campi,
2006) with zero decision variables, which is the case for a design that is fixed
before sampling. For `k = 0` it is `eps_0 = 1 - beta^(1/N)`, so a requested
`(epsilon, beta)` needs `N >= ln(1/beta) / ln(1/(1 - epsilon))` samples (688 for
`epsilon = 0.01`, `beta = 1e-3`); with `k` violations allowed, the smallest `N` with
`P[Binomial(N, epsilon) <= k] <= beta` (`scenario_sample_size`). A design tuned on
the same samples would need the bound with `d > 0` decision variables: certify a
tuned design on fresh samples (as `tune_robust` does).

What it is not: a proof for every plant in the box. It says nothing about plants
outside the box, other distributions, other references, horizons or initial states,
and it is only as good as the simulation (solver and tolerances are recorded).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._core._json import strict_json
from .._core._result import Result
from .._core._validate import check_integer, check_probability
from .._loop._options import DEFAULT_OPTIONS, Options, check_horizon
from .._plant._base import plant_reference
from ._binomial import scenario_sample_size, statement, violation_lower_bound
from ._box import box_addresses, parameter_box
from ._params import random_samples
from ._spec import FAILED_MARGIN, Spec
from ._sweep import sweep

SCENARIO_PARAMETERS = ("m", "b1", "beta", "kt", "Ct", "Fext")
"""The EHS parameters the published scenario certificates drew (mass, friction, bulk
modulus, valve gain, leakage, load), kept so they can be run again: pass it as `params`.
The default of every tool is the plant's `uncertain_parameters()`."""


# ---- the certificate ------------------------------------------------------------------
@dataclasses.dataclass
class ScenarioCertificate(Result):
    """Result of [`scenario_certificate`][ehsjax.scenario_certificate].

    Per sample (arrays of length `n_samples`): `params`, `metrics`, `result`,
    `margins` (per condition) and `smallest` (the smallest margin; `< 0` = violates).
    `worst` and `nominal` (the box's nominal plant, run alongside, not counted) are
    records with parameters, margins, metrics and result code. `meta` says how it
    was obtained (solver, tolerances, horizon, windows, box, seed, wall time).
    """

    __repr__ = Result.__repr__  # values and units (`summary()`), not the dataclass's shapes

    n_samples: int
    n_violations: int
    epsilon: float
    beta: float
    epsilon_bound: float
    epsilon_lower: float
    holds: bool
    statement: str
    n_required: int
    params: dict[str, np.ndarray]
    metrics: dict[str, np.ndarray]
    result: np.ndarray
    margins: dict[str, np.ndarray]
    smallest: np.ndarray
    worst: dict
    nominal: dict
    spec: Spec
    box: dict[str, tuple[float, float]]
    seed: int
    meta: dict

    @property
    def violated(self) -> np.ndarray:
        return self.smallest < 0.0

    def worst_indices(self, k: int, condition: str | None = None) -> np.ndarray:
        """Indices of the `k` samples with the smallest margins, worst first (ties
        broken by `worst_order`); by one condition's margin with `condition`."""
        if condition is None:
            return worst_order(self.margins, self.spec.names)[: int(k)]
        if condition not in self.margins:
            raise ValueError(f"unknown condition {condition!r}; known: {list(self.margins)}")
        return np.argsort(self.margins[condition], kind="stable")[: int(k)]

    def record(self, i: int) -> dict:
        """Sample `i` as a record: parameters, margins, smallest margin, metrics, result."""
        return _record(i, self.params, self.margins, self.smallest, self.metrics, self.result)

    def to_dict(self) -> dict:
        """Strict JSON (no NaN/Infinity: non-finite values are null, counted in `notes`)."""
        doc = {
            "kind": "scenario certificate (fixed design)",
            "n_samples": self.n_samples,
            "n_violations": self.n_violations,
            "epsilon": self.epsilon,
            "beta": self.beta,
            "epsilon_bound": self.epsilon_bound,
            "epsilon_lower_bound": self.epsilon_lower,
            "holds": self.holds,
            "statement": self.statement,
            "n_required": self.n_required,
            "bound_used": ("exact one-sided binomial (Clopper-Pearson) bound: smallest eps with "
                           "P[Binomial(N, eps) <= k] <= beta; the scenario bound with 0 decision variables "
                           "(fixed design)"),
            "spec": self.spec.describe(),
            "worst": self.worst,
            "nominal": self.nominal,
            "box": {k: list(v) for k, v in self.box.items()},
            "seed": self.seed,
            "distribution": "independent uniform in the box, numpy default_rng(seed) via ehsjax.random_samples",
            "how": self.meta,
            "samples": [self.record(i) for i in range(self.n_samples)],
        }
        clean, n_bad = strict_json(doc)
        clean["notes"] = []
        if n_bad:
            clean["notes"].append(f"{n_bad} non-finite value(s) (metrics of failed runs: inf) written as null")
        return clean


def worst_order(margins: dict, names) -> np.ndarray:
    """Sample indices, worst first: by the smallest margin, ties broken by the next
    smallest and so on. A condition that binds equally for every sample (e.g. a peak
    `|u|` at `t = 0`, fixed by the controller and the initial error alone) then does
    not hide which plant is worst on the others."""
    m = np.sort(np.stack([np.asarray(margins[k], dtype=np.float64) for k in names]), axis=0)
    return np.lexsort(m[::-1])


def _record(i, params, margins, smallest, metrics, result) -> dict:
    return {
        "index": int(i),
        "params": {k: float(v[i]) for k, v in params.items()},
        "margins": {k: float(v[i]) for k, v in margins.items()},
        "smallest_margin": float(smallest[i]),
        "violated": bool(smallest[i] < 0.0),
        "result": int(result[i]),
        "metrics": {k: (bool(v[i]) if k == "success" else float(v[i])) for k, v in metrics.items()},
    }


def check_scenario_inputs(plant, controller, spec, epsilon, beta, n_samples, seed, params, spread, box):
    """Every static check of `scenario_certificate`, before anything runs;
    returns `(epsilon, beta, n_samples, seed, box)`."""
    if not isinstance(spec, Spec):
        raise ValueError(f"spec must be an ehsjax.Spec; got {spec!r}")
    epsilon = check_probability("epsilon", epsilon)
    beta = check_probability("beta", beta)
    n_samples = scenario_sample_size(epsilon, beta) if n_samples is None else check_integer(
        "n_samples", n_samples, minimum=1)
    seed = check_integer("seed", seed)
    box = parameter_box(plant, spread, params, box)
    box_addresses(plant, controller, box)
    return epsilon, beta, n_samples, seed, box


def scenario_certificate(plant, controller, spec: Spec, *, n_samples: int | None = None, epsilon: float, beta: float,
                         spread: float = 0.2, params=None, box: dict | None = None, seed: int = 0, reference=None,
                         t1: float = 2.0, options: Options = DEFAULT_OPTIONS, chunk_size: int = 64,
                         progress=None) -> ScenarioCertificate:
    """A scenario certificate of `spec` for the fixed `controller` over a box of plants.

    **Arguments:**

    - `plant`: the nominal plant; the box is `+-spread` (relative, in (0, 1)) around
      its values of `params` (default: the plant's `uncertain_parameters()`; the
      published EHS certificates used `ehsjax.SCENARIO_PARAMETERS`), with `box = {name: (lo, hi)}` overrides
      (`ehsjax._batch._box.parameter_box`).
    - `controller`: the fixed design (it keeps its nominal model: a sampled plant is
      a mismatched plant, as in `ehsjax.montecarlo`).
    - `spec`: an [`ehsjax.Spec`][].
    - `n_samples`: `N` (default: `scenario_sample_size(epsilon, beta)`, the smallest
      `N` for which zero violations give the requested statement).
    - `epsilon`, `beta`: the requested violation probability and `1 -` confidence,
      each in `(0, 1)`.
    - `seed`: the draws are `ehsjax.random_samples(box, N, seed)`: reproducible.
    - `reference`, `t1`, `options`, `chunk_size`, `progress`: as for `ehsjax.sweep`
      (steady window `[2, t1]`, or `[t1/2, t1]` for `t1 <= 2`).

    Bad input (`epsilon`, `beta` or `spread` outside (0, 1), `lo > hi`, a name that is not a
    plant parameter, a box corner the plant rejects, a bad seed or `N`) raises
    `ValueError` before anything runs.

    **Returns:** a [`ScenarioCertificate`][ehsjax.ScenarioCertificate]: `N`, `k`,
    the statement (exact binomial bound, see the module notes), the worst sample,
    the nominal plant's run, every draw with its margins, and `meta`.
    """
    epsilon, beta, n_samples, seed, box = check_scenario_inputs(
        plant, controller, spec, epsilon, beta, n_samples, seed, params, spread, box)
    reference = plant_reference(plant, reference)
    t1 = check_horizon(t1)
    options.check(t1)
    res, margins, smallest = _run_with_nominal(plant, controller, spec, random_samples(box, n_samples, seed),
                                               reference, t1, options, chunk_size, progress)
    n = n_samples
    drawn = [{k: v[:n] for k, v in d.items()} for d in (res.params, res.metrics, margins)]
    params_s, metrics_s, margins_s = drawn
    result_s, smallest_s = res.result[:n], smallest[:n]
    k = int(np.sum(smallest_s < 0.0))
    text, eps_k, met = statement(n, k, epsilon, beta)
    worst = _record(int(worst_order(margins_s, spec.names)[0]), params_s, margins_s, smallest_s, metrics_s, result_s)
    nominal = _record(n, res.params, margins, smallest, res.metrics, res.result)
    del nominal["index"]
    return ScenarioCertificate(
        n_samples=n, n_violations=k, epsilon=epsilon, beta=beta, epsilon_bound=eps_k,
        epsilon_lower=violation_lower_bound(n, k, beta), holds=met, statement=text,
        n_required=scenario_sample_size(epsilon, beta), params=params_s, metrics=metrics_s, result=result_s,
        margins=margins_s, smallest=smallest_s, worst=worst, nominal=nominal, spec=spec, box=box, seed=seed,
        meta=_meta(res.meta, n, spread, box, reference))


def _run_with_nominal(plant, controller, spec, draws, reference, t1, options, chunk_size, progress):
    """One batched sweep of the draws with the nominal plant as one extra, last row (not
    counted in N): `(sweep result, margins per condition, smallest margin)` per row."""
    base = plant.parameters()
    swept = {k: np.concatenate([v, [base[k]]]) for k, v in draws.items()}
    res = sweep(plant, controller, swept, reference, t1, options=options, chunk_size=chunk_size,
                progress=progress, with_margins=False)
    margins = {k: np.asarray(v, dtype=np.float64) for k, v in spec.margins(res.metrics, res.result).items()}
    smallest = np.min(np.stack([margins[k] for k in spec.names]), axis=0)
    return res, margins, smallest


def _meta(sweep_meta, n, spread, box, reference) -> dict:
    meta = dict(sweep_meta)
    meta.update(
        n_configs=n + 1,
        rows="N sampled plants, then the nominal plant (not counted)",
        spread=float(spread),
        drawn=list(box),
        reference=reference.to_dict(),
        failed_margin=FAILED_MARGIN,
    )
    return meta
