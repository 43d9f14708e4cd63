"""Sweeps across processes with `jax.distributed`: each process owns a contiguous
share of the configurations, runs it on its local devices, and the results are
gathered so that every process holds the whole answer."""

from __future__ import annotations

import numpy as np

from .._core._validate import check_integer
from .._loop._options import DEFAULT_OPTIONS, Options
from ._sweep import SweepResult, sweep


def init_distributed(coordinator_address: str, num_processes: int, process_id: int) -> None:
    """Start `jax.distributed` for a multi-process run (call once per process, before any
    other JAX work). On CPU the cross-process collectives use gloo."""
    import jax

    num_processes, process_id = check_integer("num_processes", num_processes), check_integer("process_id", process_id)
    if not 0 <= process_id < num_processes:
        raise ValueError(f"process_id must be in [0, num_processes={num_processes}); got {process_id}")
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(coordinator_address=coordinator_address, num_processes=num_processes,
                               process_id=process_id)


def process_share(n: int, process_index: int, process_count: int) -> slice:
    """The contiguous block of `n` configurations owned by one process (sizes differ by <= 1)."""
    base, extra = divmod(n, process_count)
    start = process_index * base + min(process_index, extra)
    return slice(start, start + base + (1 if process_index < extra else 0))


def _gather(local: np.ndarray, n_max: int) -> np.ndarray:
    """Every process's `local` rows (padded to `n_max`), stacked by process index."""
    from jax.experimental import multihost_utils

    pad = n_max - local.shape[0]
    padded = np.concatenate([local, np.repeat(local[-1:], pad, axis=0)]) if pad else local
    return np.asarray(multihost_utils.process_allgather(padded))


def sweep_distributed(plant, controller, params: dict, reference=None, t1: float = 2.0, *,
                      options: Options = DEFAULT_OPTIONS, chunk_size: int = 64, progress=None) -> SweepResult:
    """`sweep` split across the processes of a `jax.distributed` run.

    Process `i` of `P` runs `process_share(n, i, P)` of the configurations on its
    first local device (the processes are the parallelism: start one per core or
    per machine); metrics, result codes and steps are gathered with
    `multihost_utils.process_allgather`, so every process returns the same
    [`SweepResult`][ehsjax.SweepResult] as a one-process `sweep` (same numbers;
    `meta` records the processes). With one process it is `sweep`.
    """
    import jax

    P, i = jax.process_count(), jax.process_index()
    names = list(params)
    cols = {k: np.asarray(v, dtype=np.float64).ravel() for k, v in params.items()}
    n = len(next(iter(cols.values()))) if cols else 0
    if P == 1:
        return sweep(plant, controller, cols, reference, t1, options=options, chunk_size=chunk_size,
                     progress=progress, with_margins=False)
    if n < P:
        raise ValueError(f"{n} configurations cannot be shared by {P} processes; give at least one each")
    share = process_share(n, i, P)
    local = sweep(plant, controller, {k: v[share] for k, v in cols.items()}, reference, t1, options=options,
                  chunk_size=chunk_size, devices=jax.local_devices()[:1], progress=progress, with_margins=False)
    sizes = [process_share(n, j, P).stop - process_share(n, j, P).start for j in range(P)]
    n_max = max(sizes)

    def gathered(a):
        g = _gather(np.asarray(a), n_max)
        return np.concatenate([g[j, :sizes[j]] for j in range(P)])

    metrics = {k: gathered(v) for k, v in local.metrics.items()}
    result = gathered(local.result)
    meta = dict(local.meta)
    meta.update(n_configs=n, processes=P, configurations_per_process=sizes,
                devices=[str(d) for d in jax.devices()])
    meta.pop("num_steps_per_config", None)
    return SweepResult({k: cols[k] for k in names}, metrics, result, {}, meta)
