"""Tracking metrics, computed the same way everywhere."""

from __future__ import annotations

import jax.numpy as jnp

from ._results import RESULT_CODES as RESULT_CODES  # noqa: F401  (re-exported)
from ._validate import check_real

METRIC_NAMES = (
    "max_abs_error_steady",
    "rms_error_steady",
    "peak_abs_error_transient",
    "max_abs_u",
    "success",
    "overshoot",
    "rise_time",
    "settling_time",
    "steady_state_error",
    "iae",
    "ise",
    "itae",
    "input_energy",
    "total_variation_u",
)
"""Names of the metrics every loop reports (errors in the output's units, m for the EHS; `max_abs_u` in V;
the step-response and effort metrics are defined in `step_metrics` and their units in `metric_unit`)."""

RISE = (0.1, 0.9)
"""Rise-time thresholds: from the first time the output covers 10% of the step to the first time it covers 90%."""
SETTLING = 0.02
"""Settling band: the error stays within 2% of the step size from the settling time on."""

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
    out = {
        "max_abs_error_steady": jnp.where(ok, max_st, inf),
        "rms_error_steady": jnp.where(ok, rms_st, inf),
        "peak_abs_error_transient": jnp.where(ok, peak_tr, inf),
        "max_abs_u": jnp.where(ok, max_u, inf),
        "success": ok,
    }
    out.update(step_metrics(ts, e, u, code))
    return out


# ---- step-response and effort metrics ------------------------------------------------------
_UNITS = {
    "max_abs_error_steady": "{y}", "rms_error_steady": "{y}", "peak_abs_error_transient": "{y}",
    "max_abs_u": "{u}", "success": "", "overshoot": "%", "rise_time": "s", "settling_time": "s",
    "steady_state_error": "{y}", "iae": "{y} s", "ise": "{y}^2 s", "itae": "{y} s^2", "input_energy": "{u}^2 s",
    "total_variation_u": "{u}",
}


def metric_unit(name: str, output_unit: str = "m", input_unit: str = "V") -> str:
    """The unit of metric `name` for a plant whose output is in `output_unit` and input in
    `input_unit` (m and V for the EHS); `""` for a dimensionless or unknown metric. An
    unknown unit (`""`) is written as the signal's symbol: `y s` for the IAE of an output
    whose unit is not stated."""
    tpl = _UNITS.get(name, "")
    return tpl.format(y=output_unit or "y", u=input_unit or "u")


def check_thresholds(rise=RISE, settling=SETTLING) -> tuple[tuple[float, float], float]:
    """Validated `(rise, settling)`: `rise = (lo, hi)` with `0 < lo < hi < 1`, `0 < settling < 1`
    (fractions of the step). Raises ValueError naming the value otherwise."""
    try:
        lo, hi = (float(v) for v in rise)
    except (TypeError, ValueError):
        raise ValueError(f"rise must be a pair (lo, hi) of fractions in (0, 1); got rise={rise!r}") from None
    if not (0.0 < lo < hi < 1.0):
        raise ValueError(f"rise thresholds must satisfy 0 < lo < hi < 1; got rise={rise!r}")
    settling = check_real("settling", settling, finite=False)  # nan and inf: the range message below
    if not (0.0 < settling < 1.0):
        raise ValueError(f"settling must be a fraction in (0, 1) (0.02 = a 2% band); got settling={settling!r}")
    return (lo, hi), settling


def step_metrics(ts, e, u, code, *, rise=RISE, settling=SETTLING):
    """Step-response and effort metrics from the error `e = y - r` and the input `u` on `ts`.

    The step is read from the error: the loop starts `e(0)` away from the reference and
    the normalised response is `s(t) = 1 - e(t)/e(0)` (0 at the start, 1 on the
    reference). For a constant reference `r` this is `(y - y(0))/(r - y(0))`, the
    definitions of python-control's `step_info` (sample-based, no interpolation):

    - `overshoot`: `100 max(0, max s - 1)` [%];
    - `rise_time`: from the first sample with `s >= rise[0]` to the first with `s >= rise[1]` [s];
    - `settling_time`: the first sample time from which `|e| < settling |e(0)|` holds to
      the end of the horizon [s];
    - `steady_state_error`: `e` at the last sample (output units);
    - `iae`, `ise`, `itae`: integrals of `|e|`, `e^2` and `t|e|` over `[0, t1]` (trapezoid);
    - `input_energy`: the integral of `u^2` over `[0, t1]`;
    - `total_variation_u`: the sum of `|u_{k+1} - u_k|` over the grid.

    A threshold never reached (or `e(0) = 0`: no step to measure) gives `inf` for the
    times; a run that did not succeed gives `inf` for every metric (never NaN).
    """
    (lo, hi), band = check_thresholds(rise, settling)
    ok = code == 0
    fin = jnp.isfinite(e) & jnp.isfinite(u)
    e_ = jnp.where(fin, e, 0.0)
    u_ = jnp.where(fin, u, 0.0)
    e0 = e_[0]
    has_step = jnp.abs(e0) > 0
    e0_safe = jnp.where(has_step, e0, 1.0)
    overshoot, rise_time, settling_time = _step_shape(ts, e_, e0_safe, has_step, lo, hi, band)
    inf = jnp.inf
    dt = jnp.diff(ts)

    def integral(f):
        return jnp.sum(0.5 * (f[1:] + f[:-1]) * dt)

    out = {
        "overshoot": overshoot,
        "rise_time": rise_time,
        "settling_time": settling_time,
        "steady_state_error": e_[-1],
        "iae": integral(jnp.abs(e_)),
        "ise": integral(e_ * e_),
        "itae": integral(ts * jnp.abs(e_)),
        "input_energy": integral(u_ * u_),
        "total_variation_u": jnp.sum(jnp.abs(jnp.diff(u_))),
    }
    return {k: jnp.where(ok, v, inf) for k, v in out.items()}


def _step_shape(ts, e, e0, has_step, lo, hi, band):
    """`(overshoot [%], rise time, settling time)` of `s = 1 - e/e0` on `ts` (`inf`
    where there is no step or a threshold is never reached)."""
    inf = jnp.inf
    s = 1.0 - e / e0
    n = ts.shape[0]
    idx = jnp.arange(n)

    def first_time(mask):
        i = jnp.min(jnp.where(mask, idx, n))
        return jnp.where(i < n, ts[jnp.minimum(i, n - 1)], inf)

    t_lo, t_hi = first_time(s >= lo), first_time(s >= hi)
    rise_time = jnp.where(has_step & jnp.isfinite(t_hi), t_hi - t_lo, inf)
    settled = jnp.max(jnp.where(jnp.abs(e) >= band * jnp.abs(e0), idx, -1)) + 1
    settling_time = jnp.where(has_step & (settled < n), ts[jnp.minimum(settled, n - 1)], inf)
    overshoot = jnp.where(has_step, 100.0 * jnp.maximum(jnp.max(s) - 1.0, 0.0), inf)
    return overshoot, rise_time, settling_time


def step_info(result, *, rise=RISE, settling=SETTLING) -> dict:
    """Step-response and effort metrics of a simulation result (`Simulation`,
    `SampledSimulation`, or anything with `t_metric`, `error_metric`, `u_metric` and
    `result`) with the stated thresholds: `rise = (lo, hi)` fractions of the step
    (default 10% and 90%), `settling` the band as a fraction of the step (default 2%).
    Same definitions as `step_metrics` (and python-control's `step_info` for a step
    from 0 to a constant reference). Thresholds outside (0, 1) raise ValueError.

    Returns floats: `overshoot` [%], `rise_time` [s], `settling_time` [s],
    `steady_state_error`, `iae`, `ise`, `itae`, `input_energy`, `total_variation_u`,
    and the thresholds used (`rise`, `settling`)."""
    (lo, hi), band = check_thresholds(rise, settling)
    try:
        ts, e, u, code = result.t_metric, result.error_metric, result.u_metric, result.result
    except AttributeError:
        raise ValueError(f"step_info needs a simulation result (with t_metric, error_metric, u_metric and result); "
                         f"got {type(result).__name__}") from None
    out = step_metrics(jnp.asarray(ts), jnp.asarray(e), jnp.asarray(u), jnp.asarray(int(code)), rise=(lo, hi),
                       settling=band)
    info = {k: float(v) for k, v in out.items()}
    info.update(rise=(lo, hi), settling=band)
    return info
