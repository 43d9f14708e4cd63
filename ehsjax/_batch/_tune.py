"""Gradient-based gain tuning through the simulated closed loop, against (72).

The paper tunes by hand (the recipe after (72)); here an optimiser does it:
gradients of a rollout cost come from the loop's continuous adjoint along the diffrax
solve (`ExponentialAdjoint`, the default) or from reverse mode through it, the box
conditions of (72) are kept by reparametrisation, the observer condition is a
measured penalty, several initial guesses are tuned at once with `vmap`.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from typing import NamedTuple

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._certificate import margins_of
from .._core._result import Result
from .._core._validate import check_integer, check_real
from ._adjoint import ExponentialAdjoint, adjoint_rollout, describe_adjoint
from .._loop._continuous import rollout
from .._loop._options import Bounds, Options, check_horizon, metric_grid
from .._loop._sampled_loop import SampledLoop
from .._loop._state import check_loop
from .._plant._base import plant_reference, plant_units
from ._params import configure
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

# Tuning evaluates the cost on a 5e-4 s grid (the steady-window mean of e^2 and the
# total variation of u change by < 1% against 1e-4 s) and without divergence bounds
# (a diverging rollout gives a non-finite cost and its step is rejected).
TUNE_OPTIONS = Options(metric_dt=5e-4, bounds=Bounds(enabled=False))

DEFAULT_PARAMS = ("kappa1", "kappa2", "kappa3", "omega2", "omega3", "gamma2", "gamma3")


# ---- the cost ----------------------------------------------------------------------------
class CostWeights(eqx.Module):
    """Weights of the rollout cost terms (each term is normalised by its value at the
    first initial guess, so the weights are dimensionless).

    - `tracking`: over the steady window, the mean of `e^2` (`tracking_term="ise"`, the
      default), of `|e|` (`"iae"`) or of `t|e|` (`"itae"`; also `itae=True`): the
      integral metrics `ise`, `iae`, `itae` of `ehsjax.METRIC_NAMES` restricted to the
      steady window, divided by its length;
    - `effort`: mean of `u^2` over the horizon;
    - `chattering`: total variation of `u` over the steady window;
    - `margin`: squared hinge on the loss of observer margin (the best-`Q` ceiling of
      (72), `observer_upper_bound`) relative to the initial guess.
    """

    tracking: float = 1.0
    effort: float = 0.0
    chattering: float = 0.01
    margin: float = 1.0
    itae: bool = eqx.field(static=True, default=False)
    tracking_term: str = eqx.field(static=True, default="ise")

    def term(self) -> str:
        """The tracking term in use: `"itae"` where `itae=True`, else `tracking_term`."""
        return "itae" if self.itae else self.tracking_term


TRACKING_TERMS = ("ise", "iae", "itae")
"""The tracking terms a tuning cost can use (`CostWeights.tracking_term`)."""


def _raw_terms(ts, em, steady, itae):
    e, u = em[:, 0], em[:, 1]
    fin = jnp.all(jnp.isfinite(em))
    e = jnp.where(jnp.isfinite(e), e, 0.0)
    u = jnp.where(jnp.isfinite(u), u, 0.0)
    w = (ts >= steady[0]).astype(jnp.float64)
    nw = jnp.sum(w)
    term = ("itae" if itae else "ise") if isinstance(itae, bool) else itae
    if term not in TRACKING_TERMS:
        raise ValueError(f"tracking term must be one of {TRACKING_TERMS}; got {term!r}")
    integrand = {"ise": e * e, "iae": jnp.abs(e), "itae": ts * jnp.abs(e)}[term]
    tracking = jnp.sum(w * integrand) / nw
    effort = jnp.mean(u * u)
    du = jnp.abs(jnp.diff(u)) * w[1:]
    chattering = jnp.sum(du)
    rms = jnp.sqrt(jnp.sum(w * e * e) / nw)
    return tracking, effort, chattering, rms, fin


def rollout_terms(plant, controller, addresses, values, reference, t1, ts, options, steady, itae=False, adjoint=None,
                  sampled=None):
    """`(tracking, effort, chattering, rms, ceiling, ok)` of one rollout with `values` set
    at `addresses` (from `resolve`; traceable, differentiable; `ceiling` is the best-Q observer-margin ceiling of (72),
    0 for controllers without an NDSO design). `adjoint`: a diffrax adjoint (default recursive
    checkpointing; `diffrax.ForwardMode()` for `jax.jacfwd`), or an
    [`ExponentialAdjoint`][ehsjax.ExponentialAdjoint] (the loop's continuous adjoint;
    `ts` must then be concrete). `sampled`: a checked
    [`SampledLoop`][ehsjax.SampledLoop] to run the digital sampled loop instead (its own
    grid replaces `ts`; `adjoint` does not apply)."""
    p, c = configure(plant, controller, addresses, values)
    if sampled is None and isinstance(adjoint, ExponentialAdjoint):
        em, code = adjoint_rollout(plant, controller, addresses, values, reference, t1, ts, options, adjoint)
    elif sampled is None:
        _, em, code, _ = rollout(p, c, reference, t1, None, ts, options, adjoint=adjoint)
    else:
        ts, em, code = sampled.rollout(p, c, reference, t1, options)
    tr, ef, ch, rms, fin = _raw_terms(ts, em, steady, itae)
    has_design = c.observer_design() is not None
    ceiling = margins_of(c, p)["observer_upper_bound"] if has_design else jnp.zeros(())
    return tr, ef, ch, rms, ceiling, fin & (code == 0)


@dataclasses.dataclass
class TuneResult(Result):
    """Result of [`tune`][ehsjax.tune]: initial and best gains per start, the best start, its
    gains by name, the history per iteration (cost, steady RMS error, observer-margin ceiling,
    rejected steps, non-finite gradients of finite rollouts, parameters) and `meta` (how it
    was obtained; `meta["events"]` lists every non-finite gradient of a finite rollout)."""

    __repr__ = Result.__repr__  # values and units (`summary()`), not the dataclass's shapes

    names: list[str]
    initial: np.ndarray  # (K, P)
    final: np.ndarray  # (K, P) best iterate per start
    best_start: int
    best_gains: dict
    history: dict  # arrays (steps+1, K)
    meta: dict


def default_tune_params(controller) -> tuple[str, ...]:
    """The gains `tune` tunes when none are named: those of `DEFAULT_PARAMS` the
    controller has with a nonzero value (for the proposed controller: `kappa`, and
    `omega`, `gamma` where a step has an unknown part); for a law with none of them,
    every nonzero gain but `iota`."""
    gains = controller.gains()
    names = tuple(n for n in DEFAULT_PARAMS if n in gains and gains[n] != 0.0)
    return names or tuple(n for n, v in gains.items() if n != "iota" and v != 0.0)


def tune(
    plant,
    controller,
    params=None,
    reference=None,
    t1: float = 2.0,
    *,
    steps: int = 20,
    starts: int = 1,
    spread: float = 0.2,
    seed: int = 0,
    learning_rate: float = 0.05,
    weights: CostWeights = CostWeights(),
    options: Options = TUNE_OPTIONS,
    log=None,
    sampled: SampledLoop | None = None,
    adjoint=None,
) -> TuneResult:
    """Tune `params` of `controller` on `plant` tracking `reference` over `[0, t1]`.

    Adam (optax) on the unconstrained parameters `w` with `gain = bound + exp(w)`,
    global-norm gradient clipping at 1 and skipping of non-finite updates
    (`optax.apply_if_finite`): a rollout that diverges gives a non-finite cost and
    its step is rejected (and counted), and that start backs off halfway towards its
    best point so far; an update that gives non-finite gains stops the run
    (`meta["stopped"]`). `starts` initial guesses (the controller's gains, then seeded
    perturbations within `+-spread`) are tuned at once by `vmap`. The best iterate
    (lowest cost, finite) of each start is kept.

    `sampled`: a [`SampledLoop`][ehsjax.SampledLoop] (sample period, discretisation,
    delay, quantisation) to tune for a digital controller: the cost is then computed
    on the sampled loop (zero-order hold, the `DigitalController` step rebuilt from
    the gains), and the gradients flow through the sample scan. Default: the
    continuous rollout.

    `adjoint`: how the gradient of the continuous rollout is computed. The default
    (None: `ExponentialAdjoint()`) solves the loop's continuous adjoint backwards along
    the forward solve ([`ExponentialAdjoint`][ehsjax.ExponentialAdjoint]), in about 3-7x a
    forward run, at most about as much as reverse mode, in a program that compiles faster; it
    approximates the loop's gradient, to an accuracy that depends on the loop (within
    about 1e-4 of the largest sensitivity over steady windows of 1 s and more, up to
    about 0.5 % where a signal crosses a saturation or switch inside an adjoint step;
    measured on the benchmarks page). `diffrax.RecursiveCheckpointAdjoint()`
    differentiates through the solver's steps in reverse mode instead: the exact
    gradient of the computed rollout, about 5x a forward run; any other diffrax adjoint
    is passed to the solve. It does not apply to `sampled` (reverse mode through the sample scan).

    **Returns:** a [`TuneResult`][] with the gains, the history (cost, steady RMS
    error, observer-margin ceiling, rejections and non-finite gradients of finite
    rollouts per iteration) and `meta` (solver, horizon, windows, weights, wall time,
    and `events`: one entry per non-finite gradient of a finite rollout, with its
    iteration, start and gains, also passed to `log`).
    """
    problem = _checked_problem(plant, controller, params, reference, t1, steps=steps, starts=starts, spread=spread,
                               seed=seed, learning_rate=learning_rate, weights=weights, options=options,
                               sampled=sampled, adjoint=adjoint)
    step, norms = _normalised_cost(problem)
    return _descend(problem, step, norms, log)


class _Problem(NamedTuple):
    """A checked tuning problem: what every step of `tune` reads."""

    plant: object
    controller: object
    reference: object
    t1: float
    gains: TunedGains
    inits: np.ndarray  # (starts, P)
    options: Options  # without divergence bounds
    sampled: SampledLoop | None
    weights: CostWeights
    steps: int
    spread: float
    seed: int
    learning_rate: float
    adjoint: object  # ExponentialAdjoint or a diffrax adjoint


def check_adjoint(adjoint, continuous: bool = True):
    """`adjoint` checked (None, an `ExponentialAdjoint` or a `diffrax.AbstractAdjoint`) and
    resolved: None is the tuners' default, `ExponentialAdjoint()`, for a `continuous`
    loop (a sampled loop keeps None: reverse mode through its scan)."""
    if adjoint is not None and not isinstance(adjoint, ExponentialAdjoint | diffrax.AbstractAdjoint):
        raise ValueError("adjoint must be an ehsjax.ExponentialAdjoint or a diffrax adjoint (e.g. "
                         f"diffrax.RecursiveCheckpointAdjoint()); got adjoint={adjoint!r}")
    return ExponentialAdjoint() if adjoint is None and continuous else adjoint


def check_weights(weights) -> CostWeights:
    """`weights` as checked [`CostWeights`][ehsjax.CostWeights]: finite weights >= 0, a
    known tracking term."""
    if not isinstance(weights, CostWeights):
        raise ValueError(f"weights must be an ehsjax.CostWeights; got {weights!r}")
    for f in ("tracking", "effort", "chattering", "margin"):
        check_real(f"weights.{f}", getattr(weights, f), lo=0.0)
    if weights.tracking_term not in TRACKING_TERMS:
        raise ValueError(f"weights.tracking_term must be one of {TRACKING_TERMS}; got {weights.tracking_term!r}")
    return weights


def _checked_problem(plant, controller, params, reference, t1, *, steps, starts, spread, seed, learning_rate,
                     weights, options, sampled, adjoint) -> _Problem:
    """Every input of `tune` checked (before anything is compiled), and the starts drawn."""
    reference = plant_reference(plant, reference)
    t1 = check_horizon(t1)
    steps = check_integer("steps", steps, minimum=1)
    starts = check_integer("starts", starts, minimum=1)
    seed = check_integer("seed", seed, minimum=0)
    spread = check_real("spread", spread, lo=0.0, hi=1.0, hi_open=True)
    learning_rate = check_real("learning_rate", learning_rate, lo=0.0, lo_open=True)
    weights = check_weights(weights)
    adjoint = check_adjoint(adjoint, continuous=sampled is None)
    names = default_tune_params(controller) if params is None else params
    gains = tuned_gains(plant, controller, names)
    check_loop(plant, controller, reference)
    rng = np.random.default_rng(seed)
    x0, lows = gains.initial, gains.lows
    inits = [x0] + [lows + (x0 - lows) * rng.uniform(1 - spread, 1 + spread, size=x0.shape)
                    for _ in range(starts - 1)]
    options.check(t1)
    if sampled is not None:
        if not isinstance(sampled, SampledLoop):
            raise ValueError(f"sampled must be an ehsjax.SampledLoop or None; got sampled={sampled!r}")
        sampled = sampled.checked(plant, controller, reference, t1)
    return _Problem(plant, controller, reference, t1, gains, np.stack(inits), without_bounds(options), sampled,
                    weights, steps, spread, seed, learning_rate, adjoint)


class _CostLoop(NamedTuple):
    """What the tuning cost reads: passed to `tune`'s jitted functions as an argument
    (arrays traced, the rest static), so that a later `tune` of the same structure and
    horizon reuses their compiled programs instead of compiling them again."""

    plant: object
    controller: object
    reference: object
    t1: float
    addresses: tuple
    lows: np.ndarray
    options: Options
    sampled: SampledLoop | None
    weights: CostWeights
    adjoint: object


def _evaluate(cl: _CostLoop, w):
    """`rollout_terms` of one start at the unconstrained gains `w`."""
    ts = metric_grid(cl.t1, cl.options.metric_dt)
    steady, _ = cl.options.windows(cl.t1)
    return rollout_terms(cl.plant, cl.controller, cl.addresses, to_constrained(w, cl.lows), cl.reference, cl.t1, ts,
                         cl.options, steady, cl.weights.term(), sampled=cl.sampled, adjoint=cl.adjoint)


@eqx.filter_jit
def _initial_terms(cl: _CostLoop, w):
    return jax.vmap(lambda x: _evaluate(cl, x))(w)


def _cost(cl: _CostLoop, norms, ceiling0):
    """The cost `w -> (J, (rms, ceiling, ok))` of one start, each term over its scale."""

    def cost_fn(w):
        tr, ef, ch, rms, ceiling, ok = _evaluate(cl, w)
        wt = cl.weights
        j = weighted_terms(wt, norms, tr, ef, ch) + margin_penalty(wt, norms, ceiling0, ceiling)
        return jnp.where(ok, j, jnp.inf), (rms, ceiling, ok)

    return cost_fn


@eqx.filter_jit
def _tune_step(cl: _CostLoop, norms, ceiling0, learning_rate: float, w, state):
    return guarded_update(_cost(cl, norms, ceiling0), optimiser(learning_rate), w, state, batched=True)


def _normalised_cost(pb: _Problem):
    """The tuning step `(w, state) -> ...` of every start at once (see `guarded_update`),
    each cost term normalised by its value at the first initial guess (which must give a
    finished rollout), and those normalisations `(tracking, effort, chattering, margin)`."""
    cl = _CostLoop(pb.plant, pb.controller, pb.reference, pb.t1, pb.gains.addresses, np.asarray(pb.gains.lows),
                   pb.options, pb.sampled, pb.weights, pb.adjoint)
    tr0, ef0, ch0, _, ceil0, ok0 = _initial_terms(cl, to_unconstrained(pb.inits, pb.gains.lows))
    if not bool(ok0[0]):
        raise ValueError("the initial gains give a rollout that does not finish (diverges or exhausts the step "
                         "budget); tuning needs a working starting point")
    norms = normalisations(tr0[0], ef0[0], ch0[0], ceil0[0])
    return functools.partial(_tune_step, cl, jnp.asarray(norms), ceil0[0], pb.learning_rate), norms


def _descend(pb: _Problem, step, norms, log) -> TuneResult:
    """Adam from every start at once (see `iterate`), with the history, the events (a
    finite rollout with a non-finite gradient: a numerical failure of the gradient, not of
    the gains, never skipped silently) and the log line of each iteration."""
    names, lows, starts = pb.gains.names, pb.gains.lows, pb.inits.shape[0]
    steady, _ = pb.options.windows(pb.t1)
    hist = {"cost": [], "rms_error_steady": [], "observer_margin_ceiling": [], "rejected": [], "params": [],
            "nonfinite_gradient": []}
    events = []
    t_start = time.perf_counter()

    def record(it, w_prev, j, aux, good, grad_finite):
        rms, ceiling, _ = aux
        x = np.asarray(to_constrained(w_prev, lows))
        nan_grad = np.isfinite(j) & ~grad_finite
        for k in np.nonzero(nan_grad)[0].tolist():
            vals = ", ".join(f"{n} = {v:.10g}" for n, v in zip(names, x[k], strict=True))
            msg = (f"iteration {it}, start {k}: finite cost {j[k]:.6g} but a non-finite gradient at {vals}; "
                   "the step was rejected")
            events.append({"iteration": it, "start": k, "kind": "nonfinite_gradient", "cost": float(j[k]),
                           "message": msg})
            if log is not None:
                log(msg)
        for key, v in zip(hist, (j, rms, ceiling, ~good, x, nan_grad), strict=True):
            hist[key].append(v)
        k = int(np.nanargmin(np.where(np.isfinite(j), j, np.inf)))
        if log is not None:
            log(f"iter {it:3d}  cost {j[k]:.4g}  rms e [{steady[0]:g},{pb.t1:g}] s {rms[k]:.3e} m  "
                f"observer margin ceiling {ceiling[k]:.4g}  rejected {int(np.sum(~good))}/{starts}  "
                f"({time.perf_counter() - t_start:.0f} s)")

    opt = optimiser(pb.learning_rate)
    best_w, best_j, stopped = iterate(step, to_unconstrained(pb.inits, lows),
                                      opt, lows=lows, names=names, steps=pb.steps, learning_rate=pb.learning_rate,
                                      record=record, log=log)
    final = np.asarray(to_constrained(jnp.asarray(best_w), lows))
    bs = int(np.argmin(best_j))
    meta = _tune_meta(pb, norms, time.perf_counter() - t_start, float(best_j[bs]), stopped, hist, events)
    best_gains = {n: float(v) for n, v in zip(names, final[bs], strict=True)}
    return TuneResult(names, pb.inits, final, bs, best_gains, {k: np.stack(v) for k, v in hist.items()}, meta)


def _tune_meta(pb: _Problem, norms, wall, best_cost, stopped, hist, events) -> dict:
    """How a [`TuneResult`][] was obtained (its `meta`)."""
    return {
        "units": plant_units(pb.plant),
        "controller": pb.controller.display_name(),
        "tuned": pb.gains.names,
        "constraints": pb.gains.constraints,
        **pb.options.describe(pb.t1),
        "weights": dataclasses.asdict(pb.weights),
        "normalisation_at_initial_guess": dict(zip(("tracking", "effort", "chattering", "margin"), norms, strict=True)),
        "optimiser": describe_optimiser(pb.learning_rate),
        "gradient": "sampled loop: reverse mode through the sample scan" if pb.sampled is not None
        else describe_adjoint(pb.adjoint),
        "steps": pb.steps,
        "starts": pb.inits.shape[0],
        "spread": pb.spread,
        "seed": pb.seed,
        "wall_time_s": wall,
        "best_cost": best_cost,
        "stopped": stopped,
        "completed_iterations": len(hist["cost"]),
        "events": events,
        "sampled_loop": None if pb.sampled is None else pb.sampled.describe(pb.t1),
        "nonfinite_gradients": len(events),
        "initial_cost": float(np.asarray(hist["cost"][0])[0]),
    }


DEFAULT_TUNE_PARAMS = DEFAULT_PARAMS
"""The gains `tune` adjusts by default: kappa1-3, omega2-3, gamma2-3."""
