"""Batched gain sweeps: many configurations in one compiled, vmapped, sharded call."""

from __future__ import annotations

import dataclasses
import json
import math
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from .._certificate import margins_of
from .._core._json import json_ready
from .._core._metrics import METRIC_NAMES, compute_metrics
from .._core._reference import paper_reference
from .._core._results import RESULT_CODES
from .._loop._continuous import rollout
from .._loop._options import DEFAULT_OPTIONS, Options, check_horizon, metric_grid
from ._params import MAX_CONFIGS, configure, resolve, validate_values

MAX_CHUNK_BYTES = 4 * 2**30


# ---- the batched run ------------------------------------------------------------------
@dataclasses.dataclass
class SweepResult:
    """Result of [`sweep`][ehsjax.sweep]: per configuration, the swept values, metrics,
    result code and (for NDSO designs) the (72) margins; `meta` says how it was obtained."""

    params: dict[str, np.ndarray]
    metrics: dict[str, np.ndarray]
    result: np.ndarray
    margins: dict[str, np.ndarray]
    meta: dict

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

    def save(self, path: str):
        arrays = {f"param_{k}": v for k, v in self.params.items()}
        arrays.update({k: v for k, v in self.metrics.items()})
        arrays.update({f"margin_{k}": v for k, v in self.margins.items()})
        arrays["result"] = self.result
        meta, non_finite = json_ready(self.meta)
        if non_finite:
            meta["notes"] = f"non-finite values written as null: {', '.join(non_finite)}"
        arrays["meta"] = np.asarray(json.dumps(meta, allow_nan=False))
        with open(path, "wb") as f:
            np.savez(f, **arrays)


@eqx.filter_jit
def _batched(plant, controller, reference, spec, values, t1, ts_metric, options):
    steady, transient_end = options.windows(t1)

    def one(v):
        p, c = configure(plant, controller, spec, v)
        _, em, code, stats = rollout(p, c, reference, t1, None, ts_metric, options)
        m = compute_metrics(ts_metric, em[:, 0], em[:, 1], code, steady=steady, transient_end=transient_end)
        return m, code, stats["num_steps"]

    return jax.vmap(one)(values)


def _mesh(devices):
    devices = list(jax.devices()) if devices is None else list(devices)
    return Mesh(np.asarray(devices), ("batch",)), len(devices)


def _columns(plant, controller, params):
    if not params:
        raise ValueError("nothing to sweep: give at least one parameter")
    names = list(params)
    spec = resolve(plant, controller, names)
    cols = [np.asarray(params[n], dtype=np.float64).ravel() for n in names]
    lengths = {len(c) for c in cols}
    if len(lengths) != 1:
        raise ValueError(f"swept parameters need equal lengths; got { {n: len(c) for n, c in zip(names, cols, strict=True)} }")
    n = lengths.pop()
    if n > MAX_CONFIGS:
        raise ValueError(f"{n} configurations exceed the limit of {MAX_CONFIGS}")
    validate_values(plant, controller, spec, cols)
    return names, spec, np.stack(cols, axis=1)


def _chunking(n, chunk_size, n_dev, n_metric):
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size <= 0:
        raise ValueError(f"chunk_size must be a positive integer; got {chunk_size!r}")
    chunk = int(math.ceil(min(chunk_size, n) / n_dev) * n_dev)
    chunk_bytes = chunk * n_metric * 16 * 4
    if chunk_bytes > MAX_CHUNK_BYTES:
        raise ValueError(
            f"a chunk of {chunk} configurations x {n_metric} samples needs about "
            f"{chunk_bytes / 2**30:.1f} GiB (limit {MAX_CHUNK_BYTES / 2**30:.0f} GiB); lower chunk_size or raise metric_dt"
        )
    return chunk, int(math.ceil(n / chunk))


def _run_chunks(plant, controller, reference, spec, values, t1, ts_metric, options, chunk, n_chunks, sharding,
                progress, n):
    pad = n_chunks * chunk - len(values)
    values_p = np.concatenate([values, np.repeat(values[-1:], pad, axis=0)]) if pad else values
    outs = []
    t_start = time.perf_counter()
    t_first = None
    if progress:
        progress(0, n)
    for i in range(n_chunks):
        v = jax.device_put(jnp.asarray(values_p[i * chunk:(i + 1) * chunk]), sharding)
        out = _batched(plant, controller, reference, tuple(spec), v, t1, ts_metric, options)
        outs.append(jax.tree_util.tree_map(np.asarray, jax.block_until_ready(out)))
        if t_first is None:
            t_first = time.perf_counter() - t_start
        if progress:
            progress(min((i + 1) * chunk, n), n)
    metrics = {k: np.concatenate([o[0][k] for o in outs])[:n] for k in METRIC_NAMES}
    result = np.concatenate([o[1] for o in outs])[:n].astype(np.int32)
    steps = np.concatenate([o[2] for o in outs])[:n]
    return metrics, result, steps, time.perf_counter() - t_start, t_first


def sweep(
    plant,
    controller,
    params: dict[str, np.ndarray],
    reference=None,
    t1: float = 2.0,
    *,
    options: Options = DEFAULT_OPTIONS,
    chunk_size: int = 64,
    devices=None,
    progress=None,
    with_margins: bool = True,
) -> SweepResult:
    """Run every configuration in `params` (name -> equal-length arrays of values).

    Names are the controller's gain names (`kappa1`, `omega3`, ...) or the plant's
    parameter names (`m`, `beta`, `Ct`, ...). The closed loop is vmapped and
    compiled once; the batch is processed in chunks of `chunk_size` (memory
    bounded: about `chunk_size * t1/metric_dt * 16` bytes of saved signals), each
    chunk split over `devices` (default: all) with a `NamedSharding` on a one-axis
    mesh. A configuration that diverges is stopped by the solver's event and
    flagged in `result`; it never changes the others' numbers.

    `progress`, if given, is called as `progress(done, total)` after every chunk
    (configurations finished so far, all of them), e.g. `ehsjax.progress_bar()`.

    Lock-step caveat: with an adaptive solver a vmapped chunk runs until its
    slowest member is done; a fixed-step `Solver` has no such cost.
    """
    reference = paper_reference() if reference is None else reference
    t1 = check_horizon(t1)
    options.check(t1)
    names, spec, values = _columns(plant, controller, params)
    n = len(values)
    controller.init(plant, reference)
    mesh, n_dev = _mesh(devices)
    ts_metric = jnp.asarray(metric_grid(t1, options.metric_dt))
    chunk, n_chunks = _chunking(n, chunk_size, n_dev, ts_metric.shape[0])
    sharding = NamedSharding(mesh, PartitionSpec("batch"))
    metrics, result, steps, wall, t_first = _run_chunks(
        plant, controller, reference, spec, values, t1, ts_metric, options, chunk, n_chunks, sharding, progress, n)
    margins = _margins(plant, controller, spec, values) if with_margins else {}
    meta = {
        "controller": controller.display_name(),
        "base_gains": controller.gains(),
        "plant_parameters": plant.parameters(),
        "swept": names,
        "n_configs": n,
        **options.describe(t1),
        "chunk_size": chunk,
        "devices": [str(d) for d in mesh.devices.ravel()],
        "wall_time_s": wall,
        "first_chunk_s_including_compile": t_first,
        "result_codes": {str(k): v for k, v in RESULT_CODES.items()},
        "num_steps_per_config": {"min": int(steps.min()), "median": float(np.median(steps)), "max": int(steps.max())},
    }
    return SweepResult({k: values[:, j] for j, k in enumerate(names)}, metrics, result, margins, meta)


def _margins(plant, controller, spec, values) -> dict[str, np.ndarray]:
    """Signed margins of (72) per configuration, for controllers with an NDSO design."""
    if controller.observer_design() is None:
        return {}

    @jax.jit
    def f(v):
        p, c = configure(plant, controller, spec, v)
        return margins_of(c, p)

    out = jax.vmap(f)(jnp.asarray(values))
    return {k: np.asarray(v) for k, v in out.items()}
