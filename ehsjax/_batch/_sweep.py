"""Batched gain sweeps: many configurations in one compiled, vmapped, sharded call."""

from __future__ import annotations

import dataclasses
import functools
import math
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._certificate import margins_of
from .._core._metrics import METRIC_NAMES, compute_metrics
from .._core._result import Result
from .._core._results import RESULT_CODES
from .._core._validate import check_integer
from .._loop._continuous import rollout
from .._loop._options import DEFAULT_OPTIONS, Options, check_horizon, metric_grid
from .._loop._sampled import interval_budget
from .._loop._sampled_loop import SampledLoop
from .._loop._state import check_loop
from .._plant._base import plant_reference, plant_units
from ._checkpoint import Checkpoint, check_folder
from ._checkpoint import fingerprint as _fingerprint
from ._params import MAX_CONFIGS, configure, resolve, validate_values

MAX_CHUNK_BYTES = 4 * 2**30


# ---- the batched run ------------------------------------------------------------------
@dataclasses.dataclass
class SweepResult(Result):
    """Result of [`sweep`][ehsjax.sweep]: per configuration, the swept values, metrics,
    result code and (for NDSO designs) the (72) margins; `meta` says how it was obtained."""

    __repr__ = Result.__repr__  # values and units (`summary()`), not the dataclass's shapes

    params: dict[str, np.ndarray]
    metrics: dict[str, np.ndarray]
    result: np.ndarray
    margins: dict[str, np.ndarray]
    meta: dict
    num_steps: np.ndarray | None = None  # solver steps per configuration

    @property
    def n(self) -> int:
        return int(self.result.shape[0])

    def best(self, metric: str = "rms_error_steady", k: int = 5) -> list[dict]:
        if metric not in self.metrics:
            raise ValueError(f"unknown metric {metric!r}; known: {sorted(self.metrics)}")
        order = np.argsort(self.metrics[metric], kind="stable")[:k]
        return [
            {**{p: float(v[i]) for p, v in self.params.items()},
             **{m: (bool(v[i]) if m == "success" else float(v[i])) for m, v in self.metrics.items()},
             "result": int(self.result[i])}
            for i in order
        ]


@eqx.filter_jit
def _batched(plant, controller, reference, spec, values, horizon, ts_metric, options, t1, sampled=None):
    # `horizon` (traced) is where the integration stops: `t1` for the sweep, shorter for
    # its pilot, which so reuses the same compiled function; `t1` (static) fixes the
    # windows and the step budget. `sampled` (static, a checked `SampledLoop`): every
    # member runs the sampled loop of `simulate_sampled` instead (its own metric grid;
    # `horizon` and `ts_metric` unused, the pilot is not offered).
    steady, transient_end = options.windows(t1)
    budget = options.solver.steps_budget(t1)
    ts_metric = jnp.minimum(ts_metric, horizon)

    def one(v):
        p, c = configure(plant, controller, spec, v)
        if sampled is not None:
            return sampled.metrics(p, c, reference, t1, options)
        _, em, code, stats = rollout(p, c, reference, horizon, None, ts_metric, options, max_steps=budget)
        m = compute_metrics(ts_metric, em[:, 0], em[:, 1], code, steady=steady, transient_end=transient_end)
        return m, code, stats["num_steps"]

    return jax.vmap(one)(values)


def _columns(plant, controller, params):
    if not params:
        raise ValueError("nothing to sweep: give at least one parameter")
    names = list(params)
    spec = resolve(plant, controller, names)
    cols = [np.asarray(params[n], dtype=np.float64).ravel() for n in names]
    lengths = {len(c) for c in cols}
    if len(lengths) != 1:
        sizes = {n: len(c) for n, c in zip(names, cols, strict=True)}
        raise ValueError(f"swept parameters need equal lengths; got {sizes}")
    n = lengths.pop()
    if n > MAX_CONFIGS:
        raise ValueError(f"{n} configurations exceed the limit of {MAX_CONFIGS}")
    validate_values(plant, controller, spec, cols)
    return names, spec, np.stack(cols, axis=1)


def _chunking(n, chunk_size, n_dev, n_metric):
    check_integer("chunk_size", chunk_size, minimum=1)
    chunk = int(math.ceil(min(chunk_size, n) / n_dev) * n_dev)
    chunk_bytes = chunk * n_metric * 16 * 4
    if chunk_bytes > MAX_CHUNK_BYTES:
        raise ValueError(
            f"a chunk of {chunk} configurations x {n_metric} samples needs about "
            f"{chunk_bytes / 2**30:.1f} GiB (limit {MAX_CHUNK_BYTES / 2**30:.0f} GiB); lower chunk_size or raise "
            "metric_dt"
        )
    return chunk, int(math.ceil(n / chunk))


@functools.lru_cache(maxsize=32)
def _pmapped(n_dev):
    # One process-wide pmapped function per device count: its compile cache is keyed
    # on the (static) plant/controller structure and the array shapes, as `_batched`'s is.
    return eqx.filter_pmap(_batched, in_axes=(None, None, None, None, 0, None, None, None, None, None))


def _run_one_chunk(plant, controller, reference, spec, v, t1, ts_metric, options, devices, horizon, sampled=None):
    """One chunk: vmapped on one device, or split over several with `pmap` of vmapped shares
    (jit + NamedSharding runs the shares one after the other on CPU; pmap runs them at once)."""
    n_dev = len(devices)
    if n_dev == 1:
        out = _batched(plant, controller, reference, tuple(spec), jax.device_put(jnp.asarray(v), devices[0]),
                       jnp.asarray(horizon, jnp.float64), ts_metric, options, t1, sampled)
    else:
        vv = jnp.asarray(v).reshape((n_dev, -1) + v.shape[1:])
        out = _pmapped(n_dev)(plant, controller, reference, tuple(spec), vv, jnp.asarray(horizon, jnp.float64),
                              ts_metric, options, t1, sampled)
        out = jax.tree_util.tree_map(lambda a: a.reshape((-1,) + a.shape[2:]), out)
    return jax.tree_util.tree_map(np.asarray, jax.block_until_ready(out))


def lockstep_waste(steps: np.ndarray, chunk: int) -> float:
    """`sum over chunks (slowest member's steps x chunk size) / sum of all members' steps`:
    how much work a vmapped adaptive solve does beyond what its members need (1 = none).
    Members are taken in the given order; the last chunk counts its real size."""
    steps = np.asarray(steps, dtype=np.float64)
    total = float(np.sum(steps))
    if total <= 0:
        return 1.0
    work = sum(float(np.max(steps[i:i + chunk])) * len(steps[i:i + chunk]) for i in range(0, len(steps), chunk))
    return work / total


def _run_chunks(plant, controller, reference, spec, values, t1, ts_metric, options, chunk, devices, progress,
                checkpoint=None, horizon=None, sampled=None):
    horizon = t1 if horizon is None else horizon
    n = len(values)
    n_chunks = int(math.ceil(n / chunk))
    pad = n_chunks * chunk - n
    values_p = np.concatenate([values, np.repeat(values[-1:], pad, axis=0)]) if pad else values
    outs = []
    t_start = time.perf_counter()
    t_first = None
    if progress:
        progress(0, n)
    for i in range(n_chunks):
        out = checkpoint.load(i, chunk) if checkpoint is not None else None
        if out is None:
            out = _run_one_chunk(plant, controller, reference, spec, values_p[i * chunk:(i + 1) * chunk], t1,
                                 ts_metric, options, devices, horizon, sampled)
            if checkpoint is not None:
                checkpoint.save(i, out)
            if t_first is None:
                t_first = time.perf_counter() - t_start
        outs.append(out)
        if progress:
            progress(min((i + 1) * chunk, n), n)
    metrics = {k: np.concatenate([o[0][k] for o in outs])[:n] for k in METRIC_NAMES}
    result = np.concatenate([o[1] for o in outs])[:n].astype(np.int32)
    steps = np.concatenate([o[2] for o in outs])[:n]
    return metrics, result, steps, time.perf_counter() - t_start, t_first


def _pilot_order(plant, controller, reference, spec, values, t1, ts_metric, options, chunk, devices):
    """Configurations ordered by the steps of a short pilot run (the first `PILOT_T1` s,
    same solver), most expensive first, so that members of a chunk finish together. A
    configuration whose pilot fails is ordered first (it is still run and flagged, never dropped)."""
    tp = min(PILOT_T1, t1)
    _, code, steps, _, _ = _run_chunks(plant, controller, reference, spec, values, t1, ts_metric, options, chunk,
                                       devices, None, horizon=tp)
    key = np.where(code != 0, np.inf, steps.astype(np.float64))
    return np.argsort(-key, kind="stable"), steps


# Pilot horizon [s]. How well the steps of the first 0.1 s rank the members' full costs
# is what benchmarks/sweep.py reports (Spearman's rho of pilot against full steps); the
# lock-step waste with and without the pilot, and what the pilot costs, are on
# docs/benchmarks.md ("A 256-configuration sweep").
PILOT_T1 = 0.1


def sweep(plant, controller, params: dict[str, np.ndarray], reference=None, t1: float = 2.0, *,
          options: Options = DEFAULT_OPTIONS, chunk_size: int = 64, devices=None, progress=None,
          with_margins: bool = True, order: str = "given", checkpoint=None, resume: bool = False,
          sampled=None) -> SweepResult:
    """Run every configuration in `params` (name -> equal-length arrays of values).

    Names are the controller's gain names (`kappa1`, `omega3`, ...) or the plant's
    parameter names (`m`, `beta`, `Ct`, ...). The closed loop is vmapped and
    compiled once; the batch is processed in chunks of `chunk_size` (memory
    bounded: about `chunk_size * t1/metric_dt * 16` bytes of saved signals), each
    chunk split over `devices` (default: all local devices; `pmap` of vmapped
    shares). A configuration that diverges is stopped by the solver's event and
    flagged in `result`; it never changes the others' numbers.

    `order="pilot"` (adaptive solvers, more than one chunk): a pilot run of the
    first `PILOT_T1` s orders the configurations by cost so that members of a chunk
    finish together; results come back in the given order. `meta["lockstep_waste"]`
    reports the waste of the given order, of the order run and of the best possible
    order (members sorted by their own steps), so the gain available is visible.
    The default keeps the given order: measured on this package's sweeps the pilot
    helps wide PID gain boxes (waste 2.1 -> 1.2) and costs more than it saves on
    the backstepping loops, whose members finish within a few per cent of each other
    on the scaled states (waste 1.004-1.08).

    `checkpoint` (a folder): every finished chunk is written there atomically;
    `resume=True` continues an interrupted run with the same configurations and
    settings from its finished chunks (the answer is identical to an uninterrupted
    run). The folder is removed by the caller once the final result is saved.

    `sampled` (a [`SampledLoop`][ehsjax.SampledLoop]): every configuration runs the
    digital sampled loop of [`simulate_sampled`][ehsjax.simulate_sampled] instead of
    the continuous one: the [`DigitalController`][ehsjax.DigitalController] step of
    `discretize` (rebuilt from each configuration's gains and plant), zero-order
    hold on `u`, the plant integrated by `options.solver` between samples, with the
    loop's delay, quantiser, noise and input limit; metrics on its grid (`t=0` plus
    `ceil(Ts/metric_dt)` points per interval), `meta["sampled_loop"]` says which
    loop. A member that diverges or exhausts its per-interval step budget is flagged
    in `result` and does zero-length samples from there on. The pilot order is
    not offered with it.

    `progress`, if given, is called as `progress(done, total)` after every chunk
    (configurations finished so far, all of them), e.g. `ehsjax.app.progress_bar()`.

    Lock-step caveat: with an adaptive solver a vmapped chunk runs until its
    slowest member is done; a fixed-step `Solver` has no such cost.
    """
    plan = _plan(plant, controller, params, reference, t1, options, chunk_size, devices, order, checkpoint, sampled)
    metrics, result, steps, steps_run, perm, times = _execute(plan, plant, controller, options, checkpoint, resume,
                                                              progress)
    margins = _margins(plant, controller, plan.spec, plan.values) if with_margins else {}
    meta = _sweep_meta(plan, plant, controller, options, steps, steps_run, times)
    if times["recomputed"]:
        meta["checkpoint_chunks_recomputed"] = list(times["recomputed"])
    return SweepResult({k: plan.values[:, j] for j, k in enumerate(plan.names)}, metrics, result, margins, meta,
                       steps)


@dataclasses.dataclass(frozen=True)
class _Plan:
    """What a sweep runs, every input checked: configurations, loop, chunks, devices."""

    reference: object
    t1: float
    names: list
    spec: list
    values: np.ndarray
    devices: list
    ts_metric: jax.Array
    chunk: int
    use_pilot: bool
    sampled: object


def _plan(plant, controller, params, reference, t1, options, chunk_size, devices, order, checkpoint, sampled):
    """Every check before anything is computed (errors name the value)."""
    reference = plant_reference(plant, reference)
    t1 = check_horizon(t1)
    options.check(t1)
    names, spec, values = _columns(plant, controller, params)
    check_loop(plant, controller, reference)
    if order not in ("pilot", "given"):
        raise ValueError(f"order must be 'pilot' or 'given'; got {order!r}")
    if sampled is not None:
        if not isinstance(sampled, SampledLoop):
            raise ValueError(f"sampled must be an ehsjax.SampledLoop or None; got sampled={sampled!r}")
        if order == "pilot":
            raise ValueError("order='pilot' is for the continuous loop; with sampled=SampledLoop(...) use "
                             "order='given'")
        sampled = sampled.checked(plant, controller, reference, t1)
    devices = list(jax.local_devices()) if devices is None else list(devices)
    if sampled is None:
        ts_metric = jnp.asarray(metric_grid(t1, options.metric_dt))
        n_metric = int(ts_metric.shape[0])
    else:  # the sampled loop makes its own grid
        ts_metric = jnp.zeros(1)
        n_metric = sampled.n_metric_points(t1, options.metric_dt)
    chunk, n_chunks = _chunking(len(values), chunk_size, len(devices), n_metric)
    use_pilot = order == "pilot" and n_chunks > 1 and options.solver.adaptive
    if checkpoint is not None:
        check_folder(checkpoint)
    return _Plan(reference, t1, names, spec, values, devices, ts_metric, chunk, use_pilot, sampled)


def _execute(plan, plant, controller, options, checkpoint, resume, progress):
    """The (pilot-ordered) chunked run, resumable from `checkpoint`; results in the given order."""
    args = (plant, controller, plan.reference, plan.spec)
    t0 = time.perf_counter()
    perm = np.arange(len(plan.values))
    if plan.use_pilot:
        perm, _ = _pilot_order(*args, plan.values, plan.t1, plan.ts_metric, options, plan.chunk, plan.devices)
    pilot_s = time.perf_counter() - t0
    ck = None
    if checkpoint is not None:
        # the sampled loop is part of what fixes the answer: it travels with the options' record
        what = options if plan.sampled is None else (options, plan.sampled)
        ck = Checkpoint.open(checkpoint, _fingerprint(plant, controller, plan.reference, plan.spec, plan.values,
                                                      plan.t1, what, plan.chunk, perm), resume=resume)
    metrics, result, steps, wall, t_first = _run_chunks(
        *args, plan.values[perm], plan.t1, plan.ts_metric, options, plan.chunk, plan.devices, progress, ck,
        sampled=plan.sampled)
    inv = np.argsort(perm)
    times = {"wall": wall, "pilot": pilot_s, "first": t_first, "recomputed": ck.recomputed if ck is not None else []}
    return {k: v[inv] for k, v in metrics.items()}, result[inv], steps[inv], steps, perm, times


def _sweep_meta(plan, plant, controller, options, steps, steps_run, times) -> dict:
    """How the sweep was obtained (JSON-ready)."""
    chunk, t1 = plan.chunk, plan.t1
    meta = {
        "controller": controller.display_name(),
        "base_gains": controller.gains(),
        "plant_parameters": plant.parameters(),
        "units": plant_units(plant),
        "swept": plan.names,
        "n_configs": len(plan.values),
        **options.describe(t1),
        "chunk_size": chunk,
        "devices": [str(d) for d in plan.devices],
        "order": "pilot" if plan.use_pilot else "given",
        "pilot": {"t1": min(PILOT_T1, t1), "wall_time_s": times["pilot"]} if plan.use_pilot else None,
        "lockstep_waste": {"given_order": lockstep_waste(steps, chunk), "run_order": lockstep_waste(steps_run, chunk),
                           "best_order": lockstep_waste(np.sort(steps)[::-1], chunk),
                           "definition": "sum over chunks of (slowest member's steps x chunk size) / sum of steps; "
                                         "best_order: members sorted by their own steps (no ordering does better)"},
        "wall_time_s": times["wall"] + times["pilot"],
        "first_chunk_s_including_compile": times["first"],
        "result_codes": {str(k): v for k, v in RESULT_CODES.items()},
        "num_steps_per_config": {"min": int(steps.min()), "median": float(np.median(steps)), "max": int(steps.max())},
        "loop": "continuous (ehsjax.simulate's rollout)",
        "sampled_loop": None,
    }
    if plan.sampled is not None:
        s = plan.sampled
        M = max(1, int(math.ceil(s.Ts / options.metric_dt - 1e-9)))
        meta.update(loop="sampled (ehsjax.simulate_sampled's loop on the DigitalController step)",
                    sampled_loop={**s.describe(t1), "interval_max_steps": interval_budget(options.solver, s.Ts)[0]},
                    metric_grid=f"t=0 plus {M} point(s) per sampling interval")
    return meta


@eqx.filter_jit
def _margins_batch(plant, controller, spec, values):
    def one(v):
        p, c = configure(plant, controller, spec, v)
        return margins_of(c, p)

    return jax.vmap(one)(values)


def _margins(plant, controller, spec, values) -> dict[str, np.ndarray]:
    """Signed margins of (72) per configuration, for controllers with an NDSO design."""
    if controller.observer_design() is None:
        return {}
    out = _margins_batch(plant, controller, tuple(spec), jnp.asarray(values))
    return {k: np.asarray(v) for k, v in out.items()}
