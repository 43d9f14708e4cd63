"""Robust gain tuning: the tuning cost over a training set of plants, the spec as a hinge,
then a scenario certificate on fresh plants.

`ehsjax.tune` tunes on the nominal plant. `tune_robust` draws `train_samples`
plants in a box (as a scenario certificate does), evaluates the rollout cost of
every one of them inside the cost (`vmap` over plants, one gradient for all), and
aggregates: the mean, or a soft maximum (`worst`) that concentrates on the worst
plants. A [`Spec`][ehsjax.Spec] enters as a squared hinge on its smooth margins
(the surrogates of `falsify`): `spec_weight * sum_c max(0, target - m_c)^2` per
plant. Gains stay inside the box conditions of (72) by the same reparametrisation
as `tune` (`ehsjax._batch._tuning_setup`).

A design tuned on samples cannot be certified on those samples with the fixed-design
bound; the certificate is therefore computed on **fresh** plants (a different
seed), for the tuned gains and for the initial (paper) gains, side by side. The (72)
margins of both are kept in the report: they say the paper's condition cannot hold,
whatever the tuning.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._certificate import margins_of
from .._core._json import strict_json
from .._core._result import Result
from .._core._validate import check_integer, check_real
from .._loop._continuous import rollout
from .._loop._options import DEFAULT_OPTIONS, Options, check_horizon, metric_grid
from .._loop._state import check_loop
from .._plant._base import plant_reference, plant_units
from ._adjoint import ExponentialAdjoint, adjoint_rollout, describe_adjoint
from ._box import box_addresses, parameter_box
from ._falsify import surrogate_margins
from ._params import configure, random_samples
from ._scenario import scenario_certificate
from ._spec import Spec
from ._tune import DEFAULT_PARAMS, TUNE_OPTIONS, CostWeights, _raw_terms, check_adjoint, check_weights
from ._tuning_setup import (
    TunedGains,
    describe_optimiser,
    guarded_update,
    iterate,
    margin_penalty,
    normalisations,
    optimiser,
    to_constrained,
    to_unconstrained,
    tuned_gains,
    weighted_terms,
    without_bounds,
)

AGGREGATES = ("mean", "worst")


@dataclasses.dataclass
class RobustTuneResult(Result):
    """Result of [`tune_robust`][ehsjax.tune_robust].

    - `names`, `initial`, `final`: tuned gains (initial and best iterate);
    - `history`: per iteration `cost`, `worst_margin` (smallest smooth spec margin
      over the training plants), `mean_rms` (steady RMS error, mean over them),
      `rejected`, `params`;
    - `train_box`, `train_params`: the training plants;
    - `certificate_initial`, `certificate_tuned`: scenario certificates on fresh
      plants (or None with `certify_samples=0`);
    - `margins72_initial`, `margins72_tuned`: the (72) margins (`margins_of`), or None
      for controllers without an NDSO design;
    - `meta`: how it was obtained.
    """

    __repr__ = Result.__repr__  # values and units (`summary()`), not the dataclass's shapes

    names: list[str]
    initial: dict
    final: dict
    history: dict
    train_box: dict
    train_params: dict
    certificate_initial: object
    certificate_tuned: object
    margins72_initial: dict | None
    margins72_tuned: dict | None
    meta: dict

    def comparison(self) -> dict | None:
        """Fresh-sample worst case and violations, initial against tuned gains."""
        a, b = self.certificate_initial, self.certificate_tuned
        if a is None or b is None:
            return None

        def one(c):
            return {
                "worst_smallest_margin": c.worst["smallest_margin"],
                "worst_margin_per_condition": {k: float(np.min(v)) for k, v in c.margins.items()},
                "worst_metric": {k: float(np.max(c.metrics[k])) for k in c.spec.bounds},
                "n_violations": c.n_violations,
                "epsilon_bound": c.epsilon_bound,
                "statement": c.statement,
            }

        return {"n_fresh_samples": a.n_samples, "fresh_seed": a.seed, "initial": one(a), "tuned": one(b)}

    def to_dict(self) -> dict:
        """Strict JSON (non-finite values as null, counted in `notes`)."""
        doc = {
            "kind": "robust tuning over a training set of plants, certified on fresh plants",
            "names": self.names,
            "initial": self.initial,
            "final": self.final,
            "history": {k: np.asarray(v).tolist() for k, v in self.history.items()},
            "train_box": {k: list(v) for k, v in self.train_box.items()},
            "train_params": {k: np.asarray(v).tolist() for k, v in self.train_params.items()},
            "comparison": self.comparison(),
            "certificate_initial": None if self.certificate_initial is None else _summary(self.certificate_initial),
            "certificate_tuned": None if self.certificate_tuned is None else _summary(self.certificate_tuned),
            "margins72_initial": _lists(self.margins72_initial),
            "margins72_tuned": _lists(self.margins72_tuned),
            "how": self.meta,
        }
        clean, n_bad = strict_json(doc)
        clean["notes"] = [f"{n_bad} non-finite value(s) written as null (a (72) margin of -inf: non-Hurwitz A, "
                          "or metrics of failed runs)"] if n_bad else []
        return clean


def _summary(cert) -> dict:
    d = cert.to_dict()
    d.pop("samples")
    return d


def _lists(m):
    return None if m is None else {k: np.asarray(v).tolist() for k, v in m.items()}


def _margins72(controller, plant):
    if controller.observer_design() is None:
        return None
    return {k: np.asarray(v) for k, v in jax.jit(margins_of)(controller, plant).items()}


def tune_robust(plant, controller, spec: Spec, params=DEFAULT_PARAMS, *, train_samples: int = 8,
                plant_params=None, spread: float = 0.2, box: dict | None = None, seed: int = 0,
                aggregate: str = "mean", temperature: float = 0.1, steps: int = 10, learning_rate: float = 0.05,
                weights: CostWeights = CostWeights(), spec_weight: float = 10.0, spec_target: float = 0.1,
                reference=None, t1: float = 2.0, options: Options = TUNE_OPTIONS, certify_samples: int | None = 32,
                certify_seed: int | None = None, epsilon: float = 0.01, beta: float = 1e-3,
                certify_options: Options = DEFAULT_OPTIONS, chunk_size: int = 64, adjoint=None,
                log=None) -> RobustTuneResult:
    """Tune `params` of `controller` against a training set of plants and `spec`.

    **Arguments:**

    - `plant`, `controller`, `spec`, `params`: the nominal plant, the design, the
      spec, the gains to tune (default `ehsjax.DEFAULT_TUNE_PARAMS`).
    - `train_samples`, `plant_params`, `spread`, `box`, `seed`: the training plants,
      `ehsjax.random_samples` in the box (as `scenario_certificate` builds it;
      `plant_params` default: the plant's `uncertain_parameters()`).
    - `aggregate`: `mean` of the per-plant cost, or `worst`: the soft maximum
      `temperature * log(mean exp(J_i / temperature))` (`-> max J_i` as the
      temperature falls).
    - `steps`, `learning_rate`, `weights`: as in `ehsjax.tune` (Adam on the
      unconstrained gains, clipping, non-finite steps rejected and backed off from, a
      stop on non-finite gains in `meta["stopped"]`); each term is normalised by its
      mean over the training plants at the initial gains.
    - `spec_weight`, `spec_target`: hinge `spec_weight * sum_c max(0, spec_target - m_c)^2`
      on the smooth margins of each plant (`ehsjax.falsify`'s surrogates).
    - `certify_samples`, `certify_seed` (default `seed + 1000`, must differ from
      `seed`), `epsilon`, `beta`, `certify_options`: the scenario certificates on
      fresh plants for the initial and the tuned gains (`certify_samples=0`: none).
    - `adjoint`: how each training plant's rollout is differentiated, as in
      `ehsjax.tune` (default `ExponentialAdjoint()`, the loop's continuous adjoint in
      the tuned gains only; `diffrax.RecursiveCheckpointAdjoint()` for reverse mode
      through the solver).

    **Returns:** a [`RobustTuneResult`][ehsjax.RobustTuneResult].
    """
    pb = _checked_problem(plant, controller, spec, params, reference, t1, options, certify_options, dict(
        train_samples=train_samples, plant_params=plant_params, spread=spread, box=box, seed=seed,
        aggregate=aggregate, temperature=temperature, steps=steps, learning_rate=learning_rate, weights=weights,
        spec_weight=spec_weight, spec_target=spec_target, certify_samples=certify_samples,
        certify_seed=certify_seed, epsilon=epsilon, beta=beta, chunk_size=chunk_size, adjoint=adjoint))
    step, norms = _training_cost(pb)
    return _certified(pb, norms, *_descend(pb, step, log))


class _Problem(NamedTuple):
    """A checked robust-tuning problem: what every step of `tune_robust` reads."""

    plant: object
    controller: object
    spec: Spec
    reference: object
    t1: float
    gains: TunedGains
    train_box: dict
    addresses: tuple  # the tuned gains', then the training plant parameters'
    draws: dict  # the training plants' parameters by name
    options: Options  # without divergence bounds
    certify_options: Options
    s: dict  # the checked settings, by argument name


def _checked_problem(plant, controller, spec, params, reference, t1, options, certify_options, s) -> _Problem:
    """Every input of `tune_robust` checked (before anything is compiled), and the
    training plants drawn."""
    if not isinstance(spec, Spec):
        raise ValueError(f"spec must be an ehsjax.Spec; got {spec!r}")
    reference = plant_reference(plant, reference)
    t1 = check_horizon(t1)
    for name, low in (("train_samples", 1), ("steps", 1), ("seed", 0)):
        s[name] = check_integer(name, s[name], minimum=low)
    seed = s["seed"]
    s["certify_seed"] = seed + 1000 if s["certify_seed"] is None else check_integer("certify_seed", s["certify_seed"])
    if s["certify_seed"] == seed:
        raise ValueError(f"certify_seed must differ from the training seed {seed}: the certificate needs fresh plants")
    if s["certify_samples"] is not None:
        s["certify_samples"] = check_integer("certify_samples", s["certify_samples"])
    for name in ("epsilon", "beta"):
        s[name] = check_real(name, s[name], lo=0.0, hi=1.0, lo_open=True, hi_open=True)
    if s["aggregate"] not in AGGREGATES:
        raise ValueError(f"aggregate must be one of {AGGREGATES}; got {s['aggregate']!r}")
    for name in ("temperature", "spec_weight", "learning_rate"):
        s[name] = check_real(name, s[name], lo=0.0, lo_open=True)
    s["spec_target"] = check_real("spec_target", s["spec_target"], lo=0.0, hi=1.0, hi_open=True)
    check_weights(s["weights"])
    s["adjoint"] = check_adjoint(s["adjoint"])
    gains = tuned_gains(plant, controller, params)
    train_box = parameter_box(plant, s["spread"], s["plant_params"], s["box"])
    p_addr = box_addresses(plant, controller, train_box)
    options.check(t1)
    certify_options.check(t1)
    check_loop(plant, controller, reference)
    draws = random_samples(train_box, s["train_samples"], seed)
    return _Problem(plant, controller, spec, reference, t1, gains, train_box, gains.addresses + tuple(p_addr), draws,
                    without_bounds(options), certify_options, s)


class _TrainingLoop(NamedTuple):
    """What the training cost reads: passed to `tune_robust`'s jitted functions as an
    argument (arrays traced, the rest static), so that a later call of the same structure,
    horizon, settings and number of training plants reuses their compiled programs."""

    plant: object
    controller: object
    spec: Spec
    reference: object
    t1: float
    gain_addresses: tuple
    addresses: tuple  # the tuned gains', then the training plant parameters'
    lows: np.ndarray
    thetas: np.ndarray  # (plants, parameters)
    options: Options
    weights: CostWeights
    spec_weight: float
    spec_target: float
    aggregate: str
    temperature: float
    adjoint: object  # ExponentialAdjoint or a diffrax adjoint


def _per_plant(tl: _TrainingLoop, v, theta):
    """The cost terms, the spec's hinge, the smallest smooth margin and `ok` of one training plant."""
    ts = metric_grid(tl.t1, tl.options.metric_dt)
    steady, _ = tl.options.windows(tl.t1)
    if isinstance(tl.adjoint, ExponentialAdjoint):  # differentiated in the gains only, not the plant's
        p, c = configure(tl.plant, tl.controller, tl.addresses[len(tl.gain_addresses):], theta)
        em, code = adjoint_rollout(p, c, tl.gain_addresses, v, tl.reference, tl.t1, ts, tl.options, tl.adjoint)
    else:
        p, c = configure(tl.plant, tl.controller, tl.addresses, jnp.concatenate([v, theta]))
        _, em, code, _ = rollout(p, c, tl.reference, tl.t1, None, ts, tl.options, adjoint=tl.adjoint)
    tr, ef, ch, rms, fin = _raw_terms(ts, em, steady, tl.weights.term())
    sm = surrogate_margins(tl.spec, ts, em, code, steady)
    hinge = sum(jnp.maximum(tl.spec_target - sm[k], 0.0) ** 2 for k in tl.spec.names)
    smallest = jnp.min(jnp.stack([sm[k] for k in tl.spec.names]))
    return tr, ef, ch, rms, hinge, smallest, fin & (code == 0)


def _terms(tl: _TrainingLoop, w):
    v = to_constrained(w, tl.lows)
    if tl.controller.observer_design() is None:
        ceiling = jnp.zeros(())
    else:
        ceiling = margins_of(configure(tl.plant, tl.controller, tl.gain_addresses, v)[1],
                             tl.plant)["observer_upper_bound"]
    return jax.vmap(lambda theta: _per_plant(tl, v, theta))(tl.thetas), ceiling


_initial_terms = eqx.filter_jit(_terms)


def _aggregated_cost(tl: _TrainingLoop, norms, ceiling0):
    """The aggregated training cost `w -> (J, (mean rms, smallest smooth margin))`."""

    def cost_fn(w):
        (tr, ef, ch, rms, hinge, smallest, ok), ceiling = _terms(tl, w)
        j_i = weighted_terms(tl.weights, norms, tr, ef, ch) + tl.spec_weight * hinge
        if tl.aggregate == "mean":
            j = jnp.mean(j_i)
        else:
            top = jax.lax.stop_gradient(jnp.max(j_i))
            j = top + tl.temperature * jnp.log(jnp.mean(jnp.exp((j_i - top) / tl.temperature)))
        j = j + margin_penalty(tl.weights, norms, ceiling0, ceiling)
        return jnp.where(jnp.all(ok), j, jnp.inf), (jnp.mean(rms), jnp.min(smallest))

    return cost_fn


@eqx.filter_jit
def _training_step(tl: _TrainingLoop, norms, ceiling0, learning_rate: float, w, state):
    return guarded_update(_aggregated_cost(tl, norms, ceiling0), optimiser(learning_rate), w, state, batched=False)


def _training_cost(pb: _Problem):
    """The optimiser step on the aggregated training cost (see `guarded_update`), each term
    normalised by its mean over the training plants at the initial gains (which must give
    a finished rollout on every one), and those normalisations."""
    s = pb.s
    tl = _TrainingLoop(pb.plant, pb.controller, pb.spec, pb.reference, pb.t1, pb.gains.addresses, pb.addresses,
                       np.asarray(pb.gains.lows), np.stack([pb.draws[n] for n in pb.train_box], axis=1), pb.options,
                       s["weights"], s["spec_weight"], s["spec_target"], s["aggregate"], s["temperature"],
                       s["adjoint"])
    (tr0, ef0, ch0, _, _, _, ok0), ceil0 = _initial_terms(tl, to_unconstrained(pb.gains.initial, pb.gains.lows))
    if not bool(np.all(np.asarray(ok0))):
        bad = np.nonzero(~np.asarray(ok0))[0].tolist()
        raise ValueError(f"at the initial gains the training plant(s) {bad} give a rollout that does not finish; "
                         "robust tuning needs a starting point that works on every training plant")
    norms = normalisations(np.mean(tr0), np.mean(ef0), np.mean(ch0), ceil0)
    return functools.partial(_training_step, tl, jnp.asarray(norms), ceil0, s["learning_rate"]), norms


def _descend(pb: _Problem, step, log):
    """Adam on the training cost (see `iterate`): `(best_w, best_cost, stopped, history,
    wall time)`, one log line per iteration."""
    lows = pb.gains.lows
    hist = {"cost": [], "mean_rms": [], "worst_margin": [], "rejected": [], "params": []}
    t_start = time.perf_counter()

    def record(it, w_prev, j, aux, good, grad_finite):
        j, rms, smallest, good = float(j), float(aux[0]), float(aux[1]), bool(good)
        x = np.asarray(to_constrained(jnp.asarray(w_prev), lows))
        for key, v in zip(hist, (j, rms, smallest, not good, x), strict=True):
            hist[key].append(v)
        if log is not None:
            log(f"robust iter {it:3d}  cost {j:.4g}  mean rms e {rms:.3e}  worst smooth margin {smallest:.4g}  "
                f"{'rejected' if not good else ''} ({time.perf_counter() - t_start:.0f} s)")

    opt = optimiser(pb.s["learning_rate"])
    best_w, best_j, stopped = iterate(step,
                                      to_unconstrained(pb.gains.initial, lows), opt, lows=lows, names=pb.gains.names,
                                      steps=pb.s["steps"], learning_rate=pb.s["learning_rate"], record=record,
                                      log=log)
    return best_w, float(best_j[0]), stopped, hist, time.perf_counter() - t_start


def _certified(pb: _Problem, norms, best_w, best_j, stopped, hist, tune_wall) -> RobustTuneResult:
    """The tuned gains certified on fresh plants beside the initial ones (scenario
    certificates, none with `certify_samples=0`), with the (72) margins and the record."""
    s, names, controller = pb.s, pb.gains.names, pb.controller
    final = {n: float(v) for n, v in zip(names, np.asarray(to_constrained(jnp.asarray(best_w), pb.gains.lows)),
                                         strict=True)}
    initial = {n: float(v) for n, v in zip(names, pb.gains.initial, strict=True)}
    tuned = controller.with_gains(final)
    cert_a = cert_b = None
    if s["certify_samples"] != 0:
        kw = dict(n_samples=s["certify_samples"], epsilon=s["epsilon"], beta=s["beta"], params=tuple(pb.train_box),
                  box=pb.train_box, seed=s["certify_seed"], reference=pb.reference, t1=pb.t1,
                  options=pb.certify_options, chunk_size=s["chunk_size"])
        cert_a = scenario_certificate(pb.plant, controller, pb.spec, **kw)
        cert_b = scenario_certificate(pb.plant, tuned, pb.spec, **kw)
    history = {k: np.asarray(v) for k, v in hist.items()}
    meta = _robust_meta(pb, norms, tune_wall, best_j, stopped, hist["cost"][0])
    return RobustTuneResult(names, initial, final, history, pb.train_box, pb.draws, cert_a, cert_b,
                            _margins72(controller, pb.plant), _margins72(tuned, pb.plant), meta)


def _robust_meta(pb: _Problem, norms, tune_wall, best_cost, stopped, initial_cost) -> dict:
    """How a [`RobustTuneResult`][ehsjax.RobustTuneResult] was obtained (its `meta`)."""
    s, t1 = pb.s, pb.t1
    return {
        "units": plant_units(pb.plant),
        "controller": pb.controller.display_name(),
        "tuned": pb.gains.names,
        "constraints": pb.gains.constraints,
        "tuning": pb.options.describe(t1),
        "certificate": pb.certify_options.describe(t1),
        "train_samples": s["train_samples"],
        "seed": s["seed"],
        "certify_seed": s["certify_seed"],
        "aggregate": s["aggregate"] if s["aggregate"] == "mean" else
        f"worst (soft max, temperature {s['temperature']:g})",
        "weights": dataclasses.asdict(s["weights"]),
        "spec": pb.spec.describe(),
        "spec_hinge": f"{s['spec_weight']:g} * sum_c max(0, {s['spec_target']:g} - smooth margin_c)^2 per plant",
        "normalisation_mean_over_training_plants": dict(
            zip(("tracking", "effort", "chattering", "margin"), norms, strict=True)),
        "optimiser": describe_optimiser(s["learning_rate"]),
        "gradient": describe_adjoint(s["adjoint"]),
        "steps": s["steps"],
        "wall_time_s_tuning": tune_wall,
        "best_cost": best_cost,
        "stopped": stopped,
        "initial_cost": initial_cost,
    }
