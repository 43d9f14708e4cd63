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

from ._closed_loop import DEFAULT_SOLVER, Bounds, check_horizon, metric_grid, rollout
from ._metrics import METRIC_NAMES, RESULT_CODES, compute_metrics, steady_window
from ._reference import paper_reference

MAX_CONFIGS = 10_000_000
MAX_CHUNK_BYTES = 4 * 2**30


# ---- parameter addressing -----------------------------------------------------------
def _plant_fields(plant) -> set[str]:
    return set(plant.parameters()) & {f.name for f in dataclasses.fields(plant)}


def resolve(plant, controller, names) -> list[tuple[str, str, str, int | None]]:
    """Map public names to `(name, "plant"|"controller", field, index)`; unknown names raise."""
    out = []
    gain_names = set(controller.gain_names()) - {"iota"}
    plant_names = _plant_fields(plant)
    for name in names:
        if name in gain_names:
            pub = name.rstrip("0123456789")
            field = {v: k for k, v in controller.gain_alias.items()}.get(pub, pub)
            if field in controller.scalar_gains:
                out.append((name, "controller", field, None))
            else:
                idx = int(name[len(pub):]) - 1 - controller._gain_index_offset(field)
                out.append((name, "controller", field, idx))
        elif name in plant_names:
            out.append((name, "plant", name, None))
        else:
            raise ValueError(
                f"unknown sweep parameter {name!r}; controller {controller.name!r} gains: "
                f"{sorted(gain_names)}; plant parameters: {sorted(plant_names)}"
            )
    return out


def configure(plant, controller, spec, values):
    """Set the swept values (traceable: works on tracers under vmap)."""
    for (name, owner, field, idx), v in zip(spec, values, strict=True):
        if owner == "plant":
            plant = eqx.tree_at(lambda p, f=field: getattr(p, f), plant, jnp.asarray(v, jnp.float64))
        elif idx is None:
            controller = eqx.tree_at(lambda c, f=field: getattr(c, f), controller, jnp.asarray(v, jnp.float64))
        else:
            arr = getattr(controller, field).at[idx].set(v)
            controller = eqx.tree_at(lambda c, f=field: getattr(c, f), controller, arr)
    return plant, controller


def validate_values(plant, controller, spec, columns):
    """Static checks of every swept value before compiling (by re-running the
    constructors' checks at each parameter's extremes; non-finite values anywhere)."""
    for (name, owner, field, idx), col in zip(spec, columns, strict=True):
        col = np.asarray(col, dtype=np.float64)
        if col.ndim != 1 or col.size == 0:
            raise ValueError(f"sweep parameter {name!r} needs a non-empty 1-D array of values")
        if not np.all(np.isfinite(col)):
            raise ValueError(f"sweep parameter {name!r} has non-finite values: {col[~np.isfinite(col)][:5].tolist()}")
        for v in (float(col.min()), float(col.max())):
            if owner == "plant":
                plant.replace(**{name: v})
            else:
                controller.with_gains({name: v})


# ---- building configurations ----------------------------------------------------------
def parse_range(text: str) -> tuple[str, float, float, int]:
    """`name=lo:hi:count` -> `(name, lo, hi, count)`."""
    try:
        name, rng = text.split("=", 1)
        lo, hi, cnt = rng.split(":")
        lo, hi = float(lo), float(hi)
        cnt = int(cnt)
    except ValueError:
        raise ValueError(f"--param must look like name=lo:hi:count (e.g. kappa1=100:1000:8); got {text!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError(f"range of {name!r} must be finite; got {lo}:{hi}")
    if cnt <= 0:
        raise ValueError(f"count of {name!r} must be positive; got {cnt}")
    if hi < lo or (hi == lo and cnt > 1):
        raise ValueError(f"range of {name!r} is empty or inverted: {lo}:{hi}")
    return name.strip(), lo, hi, cnt


def grid(ranges: dict[str, tuple[float, float, int]], log: bool = False) -> dict[str, np.ndarray]:
    """Cartesian grid; `ranges[name] = (lo, hi, count)`, log-spaced with `log=True`."""
    axes = []
    for name, (lo, hi, cnt) in ranges.items():
        if log and lo <= 0:
            raise ValueError(f"--log needs positive ranges; {name!r} starts at {lo}")
        axes.append(np.geomspace(lo, hi, cnt) if log else np.linspace(lo, hi, cnt))
    total = int(np.prod([len(a) for a in axes]))
    if total > MAX_CONFIGS:
        raise ValueError(f"grid of {total} configurations exceeds the limit of {MAX_CONFIGS}")
    mesh = np.meshgrid(*axes, indexing="ij")
    return {name: m.ravel() for name, m in zip(ranges, mesh, strict=True)}


def random_samples(ranges: dict[str, tuple[float, float]], n: int, seed: int = 0, log: bool = False):
    """`n` uniform (or log-uniform) samples in the box, reproducible from `seed`."""
    if not isinstance(n, int) or n <= 0:
        raise ValueError(f"number of random samples must be a positive integer; got {n!r}")
    if n > MAX_CONFIGS:
        raise ValueError(f"{n} samples exceed the limit of {MAX_CONFIGS}")
    rng = np.random.default_rng(seed)
    out = {}
    for name, (lo, hi) in ranges.items():
        u = rng.uniform(size=n)
        if log:
            if lo <= 0:
                raise ValueError(f"--log needs positive ranges; {name!r} starts at {lo}")
            out[name] = np.exp(np.log(lo) + u * (np.log(hi) - np.log(lo)))
        else:
            out[name] = lo + u * (hi - lo)
    return out


# ---- the batched run ------------------------------------------------------------------
@dataclasses.dataclass
class SweepResult:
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
        arrays["meta"] = np.asarray(json.dumps(self.meta, default=float))
        with open(path, "wb") as f:
            np.savez(f, **arrays)


@eqx.filter_jit
def _batched(plant, controller, reference, spec, values, t1, ts_metric, solver, bounds, steady, transient_end):
    def one(v):
        p, c = configure(plant, controller, spec, v)
        _, em, code, stats = rollout(p, c, reference, t1, None, ts_metric, solver, bounds)
        m = compute_metrics(ts_metric, em[:, 0], em[:, 1], code, steady=steady, transient_end=transient_end)
        return m, code, stats["num_steps"]

    return jax.vmap(one)(values)


def _mesh(devices):
    devices = list(jax.devices()) if devices is None else list(devices)
    return Mesh(np.asarray(devices), ("batch",)), len(devices)


def sweep(
    plant,
    controller,
    params: dict[str, np.ndarray],
    reference=None,
    t1: float = 2.0,
    *,
    solver=DEFAULT_SOLVER,
    chunk_size: int = 64,
    metric_dt: float = 1e-4,
    steady_start: float = 2.0,
    transient_end: float = 1.0,
    bounds: Bounds = Bounds(),
    devices=None,
    progress: bool = True,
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

    Lock-step caveat: with an adaptive solver a vmapped chunk runs until its
    slowest member is done; a fixed-step `Solver` has no such cost.
    """
    reference = paper_reference() if reference is None else reference
    t1 = check_horizon(t1)
    if not params:
        raise ValueError("nothing to sweep: give at least one parameter")
    names = list(params)
    spec = resolve(plant, controller, names)
    cols = [np.asarray(params[n], dtype=np.float64).ravel() for n in names]
    lengths = {len(c) for c in cols}
    if len(lengths) != 1:
        raise ValueError(f"swept parameters need equal lengths; got { {n: len(c) for n, c in zip(names, cols, strict=True)} }")
    validate_values(plant, controller, spec, cols)
    n = lengths.pop()
    if n > MAX_CONFIGS:
        raise ValueError(f"{n} configurations exceed the limit of {MAX_CONFIGS}")
    if not isinstance(chunk_size, int) or chunk_size <= 0:
        raise ValueError(f"chunk_size must be a positive integer; got {chunk_size!r}")
    controller.init(plant, reference)
    mesh, n_dev = _mesh(devices)
    chunk = min(chunk_size, n)
    chunk = int(math.ceil(chunk / n_dev) * n_dev)
    ts_metric = jnp.asarray(metric_grid(t1, metric_dt))
    chunk_bytes = chunk * ts_metric.shape[0] * 16 * 4
    if chunk_bytes > MAX_CHUNK_BYTES:
        raise ValueError(
            f"a chunk of {chunk} configurations x {ts_metric.shape[0]} samples needs about "
            f"{chunk_bytes / 2**30:.1f} GiB (limit {MAX_CHUNK_BYTES / 2**30:.0f} GiB); lower chunk_size or raise metric_dt"
        )
    steady = steady_window(t1, steady_start)
    values = np.stack(cols, axis=1)
    n_chunks = int(math.ceil(n / chunk))
    pad = n_chunks * chunk - n
    values_p = np.concatenate([values, np.repeat(values[-1:], pad, axis=0)]) if pad else values
    sharding = NamedSharding(mesh, PartitionSpec("batch"))
    out_m, out_code, out_steps = [], [], []
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=n_chunks, desc=f"sweep {n} configs", unit="chunk")
    t_start = time.perf_counter()
    t_first = None
    for i in range(n_chunks):
        v = jax.device_put(jnp.asarray(values_p[i * chunk:(i + 1) * chunk]), sharding)
        m, code, steps = _batched(plant, controller, reference, tuple(spec), v, t1, ts_metric, solver, bounds,
                                  steady, transient_end)
        m, code, steps = jax.tree_util.tree_map(np.asarray, jax.block_until_ready((m, code, steps)))
        if t_first is None:
            t_first = time.perf_counter() - t_start
        out_m.append(m)
        out_code.append(code)
        out_steps.append(steps)
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    wall = time.perf_counter() - t_start
    metrics = {k: np.concatenate([m[k] for m in out_m])[:n] for k in METRIC_NAMES}
    result = np.concatenate(out_code)[:n].astype(np.int32)
    steps = np.concatenate(out_steps)[:n]
    margins = {}
    if with_margins:
        margins = _margins(plant, controller, spec, values)
    meta = {
        "controller": controller.name,
        "base_gains": controller.gains(),
        "plant_parameters": plant.parameters(),
        "swept": names,
        "n_configs": n,
        "t1": t1,
        "solver": solver.describe(),
        "metric_dt": metric_dt,
        "steady_window": list(steady),
        "transient_window": [0.0, transient_end],
        "chunk_size": chunk,
        "devices": [str(d) for d in mesh.devices.ravel()],
        "wall_time_s": wall,
        "first_chunk_s_including_compile": t_first,
        "result_codes": {str(k): v for k, v in RESULT_CODES.items()},
        "num_steps_per_config": {"min": int(steps.min()), "median": float(np.median(steps)), "max": int(steps.max())},
    }
    return SweepResult({k: values[:, j] for j, k in enumerate(names)}, metrics, result, margins, meta)


def _margins(plant, controller, spec, values) -> dict[str, np.ndarray]:
    """Signed margins of (72) per configuration, when a certificate exists for this controller."""
    try:
        from ._certificate import margins_of
    except ImportError:
        return {}
    if controller.name != "proposed":
        return {}

    @jax.jit
    def f(v):
        p, c = configure(plant, controller, spec, v)
        return margins_of(c, p)

    out = jax.vmap(f)(jnp.asarray(values))
    return {k: np.asarray(v) for k, v in out.items()}
