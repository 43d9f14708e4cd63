"""Gradient falsification: search the parameter box for a plant that breaks the spec.

A scenario certificate samples the box at random; a counterexample may hide in a
small corner of it. `falsify` climbs towards one: projected gradient descent on
the smallest spec margin over the box (optax Adam in box-normalised coordinates
`s in [0, 1]^P`, `theta = lo + s (hi - lo)`, clipped back into the box after every
step), several starts at once (`vmap`), gradients through the differentiable
closed loop (`configure` on the plant parameters, `rollout`, diffrax's recursive
checkpointing).

**The surrogate.** `max |e|` over the steady window and `max |u|` over the horizon
are not smooth; the descent uses their p-norm means `(mean r^p)^(1/p)` with
`r = |e|/e_max` (or `|u|/u_max`) and `p = SURROGATE_P = 16` on the metric grid (a
lower bound of the maximum, equal to it for a flat peak), the RMS error as it is,
and the hard minimum over the conditions (its gradient is the active condition's).
Every iterate's **exact** margins come from the same rollout (`compute_metrics` on
its saved error and input, as `sweep` computes them), and the worst iterate by
exact margin is re-run with `simulate` and reported with those margins.

**What it is not.** A falsifier finds counterexamples; it never proves that none
exists. A run that does not find one says only that this search did not.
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
import optax

from .._core._json import strict_json
from .._core._metrics import compute_metrics
from .._core._result import Result
from .._core._validate import check_integer, check_real
from .._loop._continuous import rollout, simulate
from .._loop._options import DEFAULT_OPTIONS, Options, check_horizon, metric_grid
from .._loop._state import check_loop
from .._plant._base import plant_reference, plant_units
from ._box import box_addresses, parameter_box
from ._params import configure, random_samples
from ._scenario import ScenarioCertificate
from ._spec import FAILED_MARGIN, Spec
from ._sweep import sweep

# The exponent of the p-norm surrogate of a maximum. With p = 16 the surrogate of a
# peak that covers a fraction f of the grid is max * f^(1/16): 0.87 max at f = 10%,
# 0.75 max at 1%; larger p sharpens it but makes the gradient follow single grid points.
SURROGATE_P = 16.0


def _pnorm_max(r, w, p):
    """`(sum w r^p / sum w)^(1/p)` for `r >= 0`, scaled by its (stopped) maximum so no power overflows."""
    top = jax.lax.stop_gradient(jnp.max(jnp.where(w > 0, r, 0.0)))
    top = jnp.where(top > 0, top, 1.0)
    q = r / top
    return top * (jnp.sum(w * q**p) / jnp.maximum(jnp.sum(w), 1.0)) ** (1.0 / p)


def surrogate_margins(spec: Spec, ts, em, code, steady, p: float = SURROGATE_P) -> dict:
    """Smooth margins of one rollout (`em` = saved `(e, u)` on `ts`): p-norm surrogates
    of `max|e|` (steady window) and `max|u|` (horizon), the exact RMS error;
    `FAILED_MARGIN` for a run that did not finish (gradient 0 there)."""
    e, u = em[:, 0], em[:, 1]
    fin = jnp.isfinite(e) & jnp.isfinite(u)
    ok = (code == 0) & jnp.all(fin)
    e = jnp.where(fin, e, 0.0)
    u = jnp.where(fin, u, 0.0)
    w_st = ((ts >= steady[0] - 1e-12) & (ts <= steady[1] + 1e-12)).astype(jnp.float64)
    w_all = jnp.ones_like(ts)
    out = {"stable": jnp.where(ok, 1.0, FAILED_MARGIN)}
    values = {
        "max_abs_error_steady": _pnorm_max(jnp.abs(e) / spec.e_max, w_st, p) * spec.e_max,
        "max_abs_u": _pnorm_max(jnp.abs(u) / spec.u_max, w_all, p) * spec.u_max,
        "rms_error_steady": jnp.sqrt(jnp.sum(w_st * e * e) / jnp.maximum(jnp.sum(w_st), 1.0)),
    }
    for name, bound in spec.bounds.items():
        out[name] = jnp.where(ok, jnp.maximum(1.0 - values[name] / bound, FAILED_MARGIN), FAILED_MARGIN)
    return out


@dataclasses.dataclass
class FalsificationResult(Result):
    """Result of [`falsify`][ehsjax.falsify].

    - `names`, `box`: the searched parameters and their box;
    - `history`: per iteration (rows) and start (columns): `surrogate` and `exact`
      target margins (the smallest margin, or the `target` condition's), `params`
      (iterations x starts x P), `failed` (run did not finish), and `wall_s`
      (cumulative, the first row includes compilation);
    - `worst`: the worst plant found (parameters, exact margins re-evaluated with
      `simulate`, metrics, result code); `simulation`: that run (for figures);
    - `random`: the same number of uniform random samples in the box, run by
      `sweep`: their smallest margins, the worst, wall time;
    - `comparison`: gradient against random (worst margins, evaluations, times);
    - `meta`: how it was obtained.
    """

    __repr__ = Result.__repr__  # values and units (`summary()`), not the dataclass's shapes

    names: list[str]
    box: dict
    spec: Spec
    history: dict
    worst: dict
    simulation: object
    random: dict | None
    comparison: dict
    meta: dict

    def to_dict(self) -> dict:
        """Strict JSON (non-finite values as null, counted in `notes`); no trajectories."""
        hist = {k: np.asarray(v).tolist() for k, v in self.history.items()}
        rnd = None
        if self.random is not None:
            rnd = {k: (np.asarray(v).tolist() if isinstance(v, np.ndarray) else v) for k, v in self.random.items()}
        doc = {
            "kind": "gradient falsification (finds counterexamples, never proves their absence)",
            "names": self.names,
            "box": {k: list(v) for k, v in self.box.items()},
            "spec": self.spec.describe(),
            "worst": self.worst,
            "comparison": self.comparison,
            "random": rnd,
            "history": hist,
            "how": self.meta,
        }
        clean, n_bad = strict_json(doc)
        clean["notes"] = [f"{n_bad} non-finite value(s) written as null"] if n_bad else []
        return clean


def _initial_points(init, box, names, starts, seed, target):
    lo = np.array([box[n][0] for n in names])
    hi = np.array([box[n][1] for n in names])
    if init is None:
        draws = random_samples(box, starts, seed)
        x0 = np.stack([draws[n] for n in names], axis=1)
        how = f"{starts} uniform random points in the box (seed {seed})"
    elif isinstance(init, ScenarioCertificate):
        missing = [n for n in names if n not in init.params]
        if missing:
            raise ValueError(f"the certificate given as init did not draw {missing}; it drew {list(init.params)}")
        idx = init.worst_indices(starts, target)
        x0 = np.stack([init.params[n][idx] for n in names], axis=1)
        by = "smallest margin" if target is None else f"margin {target}"
        how = f"the {len(idx)} worst samples of a scenario certificate by {by} (indices {idx.tolist()})"
    else:
        x0 = np.atleast_2d(np.asarray(init, dtype=np.float64))
        if x0.shape[1] != len(names):
            raise ValueError(f"init needs shape (starts, {len(names)}) in the order {names}; got {x0.shape}")
        how = f"{x0.shape[0]} given points"
    if not np.all(np.isfinite(x0)):
        raise ValueError("initial points must be finite")
    if np.any(x0 < lo - 1e-12 * np.abs(lo)) or np.any(x0 > hi + 1e-12 * np.abs(hi)):
        raise ValueError("initial points must lie in the box")
    width = np.where(hi > lo, hi - lo, 1.0)
    return x0, np.clip((x0 - lo) / width, 0.0, 1.0), lo, hi, how


def falsify(plant, controller, spec: Spec, box: dict | None = None, *, init=None, target: str | None = None,
            params=None, spread: float = 0.2, starts: int = 4, steps: int = 10, learning_rate: float = 0.1,
            seed: int = 0, random_seed: int | None = None, random_baseline: bool = True, reference=None,
            t1: float = 2.0, options: Options = DEFAULT_OPTIONS, chunk_size: int = 64, log=None) -> FalsificationResult:
    """Search the box for the plant with the smallest spec margin, by gradient.

    **Arguments:**

    - `plant`, `controller`, `spec`: as for `scenario_certificate`.
    - `box`: `name -> (lo, hi)` of plant parameters; default: the certificate's box
      when `init` is a `ScenarioCertificate`, else `+-spread` around `plant` on
      `params` (default: the plant's `uncertain_parameters()`).
    - `init`: starting points: a `ScenarioCertificate` (its `starts` worst samples),
      an array `(starts, P)` in the box's order, or None (`starts` uniform points,
      `seed`).
    - `target`: the margin to drive down: None for the smallest over the spec's
      conditions, or one condition's name (`spec.names`), e.g. when another
      condition binds equally for every plant (a peak `|u|` at `t = 0`).
    - `steps`, `learning_rate`: Adam iterations and rate in box-normalised
      coordinates (0.1 = a tenth of the box's width).
    - `random_baseline`: also run `starts x (steps + 1)` uniform random samples
      (`random_seed`, default `seed + 1`) with `sweep`, the same number of rollouts
      as the gradient search (each of its rollouts also has a backward pass).
    - `reference`, `t1`, `options`: the closed loop (the divergence event stays on:
      a diverging plant is a counterexample; its gradient is 0 and its start stops).
    - `log`: called with one line per iteration, if given.

    **Returns:** a [`FalsificationResult`][ehsjax.FalsificationResult].
    """
    targets = _check_target(spec, target)
    starts = check_integer("starts", starts, minimum=1)
    steps = check_integer("steps", steps)
    seed = check_integer("seed", seed)
    random_seed = seed + 1 if random_seed is None else check_integer("random_seed", random_seed)
    check_real("learning_rate", learning_rate, lo=0.0, hi=1.0, lo_open=True)
    box = _search_box(plant, init, box, params, spread)
    names = list(box)
    addrs = box_addresses(plant, controller, box)
    reference = plant_reference(plant, reference)
    t1 = check_horizon(t1)
    options.check(t1)
    x0, s0, lo, hi, init_how = _initial_points(init, box, names, starts, seed, target)
    starts = x0.shape[0]
    check_loop(plant, controller, reference)
    loop = _Loop(plant, controller, addrs, reference, t1, options)
    label = "smallest margin" if target is None else f"margin {target}"
    descent = _descent_step(loop, spec, targets, lo, hi, learning_rate)
    history = _descend(descent, s0, lo, hi, steps, label, log)
    worst, sim = _worst_found(loop, spec, targets, names, history)
    comparison = _comparison(label, history, worst["target_margin"], starts, steps)
    rnd = None
    if random_baseline:
        rnd = _random_search(loop, spec, targets, box, starts * (steps + 1), random_seed, chunk_size)
        comparison.update(_versus_random(history, worst["target_margin"], rnd))
    meta = _falsify_meta(loop, init_how, learning_rate, steps, starts, seed, label)
    return FalsificationResult(names, box, spec, history, worst, sim, rnd, comparison, meta)


# ---- the steps of `falsify` ------------------------------------------------------------
def _falsify_meta(loop, init_how, learning_rate, steps, starts, seed, label) -> dict:
    return {
        **loop.options.describe(loop.t1),
        "controller": loop.controller.display_name(),
        "plant_parameters": loop.plant.parameters(),
        "units": plant_units(loop.plant),
        "init": init_how,
        "optimiser": f"adam(lr={learning_rate}) in box-normalised coordinates, projected (clipped) onto the box",
        "surrogate": f"p-norm mean (p = {SURROGATE_P:g}) of |e|/e_max (steady) and |u|/u_max; hard min over conditions",
        "steps": steps,
        "starts": starts,
        "seed": seed,
        "target": label,
    }


class _Loop(NamedTuple):
    """The closed loop every evaluation runs: the nominal objects, the box's addresses
    and how to simulate."""

    plant: object
    controller: object
    addrs: list
    reference: object
    t1: float
    options: Options


def _check_target(spec, target) -> tuple[str, ...]:
    """The conditions whose smallest margin is driven down (all of the spec's, or one)."""
    if not isinstance(spec, Spec):
        raise ValueError(f"spec must be an ehsjax.Spec; got {spec!r}")
    if target is not None and target not in spec.names:
        raise ValueError(f"target must be None or one of the spec's conditions {list(spec.names)}; got {target!r}")
    return spec.names if target is None else (target,)


def _search_box(plant, init, box, params, spread) -> dict:
    """The box searched: `box` (checked), else the certificate's given as `init`, else
    `+-spread` around the plant on `params` (default: its `uncertain_parameters()`)."""
    if box is not None:
        return parameter_box(plant, names=list(box), box=box)
    if isinstance(init, ScenarioCertificate):
        return dict(init.box)
    return parameter_box(plant, spread, params)


def _evaluate(loop: _Loop, spec, targets, lo, hi, s):
    """`(surrogate margin, (exact target margin, result code))` of one point `s` of the box."""
    ts = jnp.asarray(metric_grid(loop.t1, loop.options.metric_dt))
    steady, transient_end = loop.options.windows(loop.t1)
    p, c = configure(loop.plant, loop.controller, loop.addrs, lo + s * (hi - lo))
    _, em, code, _ = rollout(p, c, loop.reference, loop.t1, None, ts, loop.options)
    sm = surrogate_margins(spec, ts, em, code, steady)
    j = jnp.min(jnp.stack([sm[k] for k in targets]))
    exact = spec.margins(compute_metrics(ts, em[:, 0], em[:, 1], code, steady=steady,
                                         transient_end=transient_end), code)
    return j, (jnp.min(jnp.stack([exact[k] for k in targets])), code)


@eqx.filter_jit
def _projected_step(loop: _Loop, spec, targets, learning_rate: float, lo, hi, s, state, active):
    """One projected Adam step over all starts (a module-level jitted function of the loop,
    so that a later `falsify` of the same structure reuses its compiled program)."""
    value_and_grad = jax.value_and_grad(lambda x: _evaluate(loop, spec, targets, lo, hi, x), has_aux=True)
    (j, (exact, code)), g = jax.vmap(value_and_grad)(s)
    good = jnp.isfinite(j) & jnp.all(jnp.isfinite(g), axis=1) & active & (code == 0)
    g = jnp.where(good[:, None], g, 0.0)
    updates, state = jax.vmap(optax.adam(learning_rate).update)(g, state, s)
    updates = jnp.where(good[:, None], updates, 0.0)
    s_new = jnp.clip(optax.apply_updates(s, updates), 0.0, 1.0)  # the projection onto the box
    return s_new, state, j, exact, code


def _descent_step(loop: _Loop, spec, targets, lo, hi, learning_rate):
    """The compiled projected Adam step over all starts, in box coordinates `s in [0, 1]^P`:
    `(s, state, active) -> (s_new, state, surrogate, exact target margin, result code)`,
    and the optimiser state's initialiser."""
    step = functools.partial(_projected_step, loop, spec, tuple(targets), float(learning_rate), jnp.asarray(lo),
                             jnp.asarray(hi))
    return step, jax.vmap(optax.adam(learning_rate).init)


def _descend(step_and_init, s0, lo, hi, steps, label, log) -> dict:
    """Run `steps + 1` evaluations (the last evaluates the final iterate; its update is
    discarded); a start whose run fails stops. Per iteration and start: the history."""
    step, init = step_and_init
    s = jnp.asarray(s0)
    state = init(s)
    active = jnp.ones(s.shape[0], dtype=bool)
    hist = {"surrogate": [], "exact": [], "failed": [], "params": [], "wall_s": []}
    t_start = time.perf_counter()
    for it in range(steps + 1):
        s_prev = np.asarray(s)
        s, state, j, exact, code = step(s, state, active)
        j, exact, code = np.asarray(j), np.asarray(exact), np.asarray(code)
        active = active & jnp.asarray(code == 0)
        hist["surrogate"].append(j)
        hist["exact"].append(exact)
        hist["failed"].append(code != 0)
        hist["params"].append(lo + s_prev * (hi - lo))
        hist["wall_s"].append(time.perf_counter() - t_start)
        if log is not None:
            log(f"falsify iter {it:3d}  {label} exact {exact.min():.4g}  surrogate {j.min():.4g}  "
                f"failed {int((code != 0).sum())}/{s.shape[0]}  ({hist['wall_s'][-1]:.0f} s)")
    return {k: np.stack(v) for k, v in hist.items()}


def _worst_found(loop: _Loop, spec, targets, names, history) -> tuple[dict, object]:
    """The iterate with the smallest exact target margin, re-run with `simulate`."""
    it_w, st_w = np.unravel_index(int(np.argmin(history["exact"])), history["exact"].shape)
    theta_w = history["params"][it_w, st_w]
    p_w, c_w = configure(loop.plant, loop.controller, loop.addrs, [float(v) for v in theta_w])
    sim = simulate(p_w, c_w, loop.reference, loop.t1, options=loop.options)
    m_w = {k: float(v) for k, v in spec.margins(sim.metrics, sim.result).items()}
    worst = {
        "params": {n: float(v) for n, v in zip(names, theta_w, strict=True)},
        "margins": m_w,
        "smallest_margin": min(m_w.values()),
        "target_margin": min(m_w[k] for k in targets),
        "violated": min(m_w.values()) < 0.0,
        "result": int(sim.result),
        "metrics": dict(sim.metrics),
        "found_at": {"iteration": int(it_w), "start": int(st_w)},
        "re_evaluated_with": "simulate",
    }
    return worst, sim


def _comparison(label, history, target_w, starts, steps) -> dict:
    return {
        "target": label,
        "start_worst_margin": float(history["exact"][0].min()),
        "gradient_worst_margin": target_w,
        "gradient_rollouts": int(starts * (steps + 1)),
        "gradient_rollouts_note": "each with a backward pass (value_and_grad)",
        "gradient_wall_s_including_compile": float(history["wall_s"][-1]),
        "gradient_first_iteration_s_including_compile": float(history["wall_s"][0]),
    }


def _random_search(loop: _Loop, spec, targets, box, n_rand, random_seed, chunk_size) -> dict:
    """`n_rand` uniform random plants of the box, run by `sweep`: the baseline."""
    draws = random_samples(box, n_rand, random_seed)
    res = sweep(loop.plant, loop.controller, draws, loop.reference, loop.t1, options=loop.options,
                chunk_size=chunk_size, with_margins=False)
    mr = spec.margins(res.metrics, res.result)
    small = np.asarray(jnp.min(jnp.stack([mr[k] for k in targets]), axis=0))
    i_r = int(np.argmin(small))
    return {
        "n": n_rand,
        "seed": random_seed,
        "smallest": small,
        "best_so_far": np.minimum.accumulate(small),
        "worst_margin": float(small[i_r]),
        "worst_params": {n: float(draws[n][i_r]) for n in box},
        "worst_result": int(res.result[i_r]),
        "wall_s_including_compile": float(res.meta["wall_time_s"]),
        "first_chunk_s_including_compile": float(res.meta["first_chunk_s_including_compile"]),
    }


def _versus_random(history, g_w, rnd) -> dict:
    """How the gradient search and the random baseline compare: worst margins, the
    iteration (and time) the gradient reached the random worst, and the other way round."""
    r_w = rnd["worst_margin"]
    beat = np.nonzero(np.minimum.accumulate(history["exact"].min(axis=1)) <= r_w)[0]
    reach = np.nonzero(rnd["best_so_far"] <= g_w)[0]
    return dict(
        random_rollouts=rnd["n"],
        random_worst_margin=r_w,
        random_wall_s_including_compile=rnd["wall_s_including_compile"],
        gradient_found_worse=bool(g_w < r_w),
        gradient_iteration_reaching_random_worst=int(beat[0]) if beat.size else None,
        gradient_s_to_reach_random_worst=float(history["wall_s"][beat[0]]) if beat.size else None,
        random_samples_to_reach_gradient_worst=int(reach[0]) + 1 if reach.size else None,
    )
