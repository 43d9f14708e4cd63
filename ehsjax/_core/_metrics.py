"""Tracking metrics, computed the same way everywhere."""

from __future__ import annotations

import jax.numpy as jnp

from ._results import RESULT_CODES as RESULT_CODES  # noqa: F401  (re-exported)

METRIC_NAMES = (
    "max_abs_error_steady",
    "rms_error_steady",
    "peak_abs_error_transient",
    "max_abs_u",
    "success",
)
"""Names of the metrics every loop reports (errors in the output's units, m for the EHS; `max_abs_u` in V)."""

def steady_window(t1: float, steady_start: float = 2.0) -> tuple[float, float]:
    """`[2 s, t1]` as specified; for horizons of 2 s or less, `[t1/2, t1]` (stated in outputs)."""
    start = steady_start if t1 > steady_start else 0.5 * t1
    return float(start), float(t1)


def compute_metrics(ts, e, u, code, *, steady: tuple[float, float], transient_end: float = 1.0):
    """Metrics from the error `e = x1 - x1d` and `u` sampled on `ts`.

    - `max_abs_error_steady`, `rms_error_steady`: over `ts` in the steady window
      (RMS as the root of the sample mean, uniform grid);
    - `peak_abs_error_transient`: over `ts` in `[0, transient_end]`;
    - `max_abs_u`: over the whole horizon;
    - `success`: `code == 0`.

    A configuration that did not succeed gets `inf` error metrics (never NaN), so
    it sorts last; its `result` code says why.
    """
    ok = code == 0
    fin = jnp.isfinite(e) & jnp.isfinite(u)
    in_steady = (ts >= steady[0] - 1e-12) & (ts <= steady[1] + 1e-12) & fin
    in_trans = (ts <= transient_end + 1e-12) & fin
    ae = jnp.where(fin, jnp.abs(e), 0.0)
    n_st = jnp.maximum(jnp.sum(in_steady), 1)
    max_st = jnp.max(jnp.where(in_steady, ae, 0.0))
    rms_st = jnp.sqrt(jnp.sum(jnp.where(in_steady, ae * ae, 0.0)) / n_st)
    peak_tr = jnp.max(jnp.where(in_trans, ae, 0.0))
    max_u = jnp.max(jnp.where(fin, jnp.abs(u), 0.0))
    inf = jnp.inf
    return {
        "max_abs_error_steady": jnp.where(ok, max_st, inf),
        "rms_error_steady": jnp.where(ok, rms_st, inf),
        "peak_abs_error_transient": jnp.where(ok, peak_tr, inf),
        "max_abs_u": jnp.where(ok, max_u, inf),
        "success": ok,
    }
