"""A closed-loop specification that a certificate can check: signed, normalised margins.

The paper's (72) can never hold (see `ehsjax._certificate`), so whether a tuned
loop is safe has to come from the loop's own behaviour. A [`Spec`][ehsjax.Spec]
states what "safe" means for one run: no divergence, a steady-window error, an
input and (optionally) a steady RMS error below given bounds. `Spec.margins` turns
a run's metrics into one signed margin per condition (positive = holds), in the
same units for every condition, so that they can be compared, minimised over
samples, vmapped and differentiated.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._core._validate import check_real

# The margin of a condition on a run that did not finish (result code != 0) or whose
# metric is not finite. Finite on purpose (no -inf): margins are minimised, sorted,
# vmapped and written to strict JSON. A finished run has margin `1 - value/bound`,
# which reaches this value only for `value = 1001 bound`: it is clipped there, so a
# margin of -1e3 reads "failed, or at least 1001 times the bound".
FAILED_MARGIN = -1.0e3

# The metric each bound of a Spec is checked against (ehsjax.METRIC_NAMES).
SPEC_METRICS = {"e_max": "max_abs_error_steady", "u_max": "max_abs_u", "rms_max": "rms_error_steady"}


def _check_bound(name, v, *, optional=False):
    if v is None and optional:
        return None
    return check_real(f"Spec {name}", v, lo=0.0, lo_open=True)


class Spec(eqx.Module):
    """What a single closed-loop run must satisfy.

    - no divergence: result code 0 (`ehsjax.RESULT_CODES`);
    - `max_abs_error_steady <= e_max` (steady window of the run, in the output's
      units: m for the EHS);
    - `max_abs_u <= u_max` (whole horizon; V for the EHS);
    - optionally `rms_error_steady <= rms_max`.

    Bounds must be finite numbers > 0 (`ValueError` naming the value otherwise,
    at construction). The bounds are static: a `Spec` never recompiles a loop.

    [`margins`][ehsjax.Spec.margins] gives one margin per condition, positive where
    it holds:

    - `stable`: `1` for result code 0, `FAILED_MARGIN = -1e3` otherwise;
    - `max_abs_error_steady`, `max_abs_u`, `rms_error_steady`: `1 - value/bound`
      (1 for a zero error, 0 on the bound), clipped below at `-1e3`, and `-1e3` for a
      run that failed or whose metric is not finite. Never `-inf` or NaN.
    """

    e_max: float = eqx.field(static=True)
    u_max: float = eqx.field(static=True)
    rms_max: float | None = eqx.field(static=True, default=None)

    def __init__(self, e_max, u_max, rms_max=None):
        self.e_max = _check_bound("e_max", e_max)
        self.u_max = _check_bound("u_max", u_max)
        self.rms_max = _check_bound("rms_max", rms_max, optional=True)

    @property
    def bounds(self) -> dict[str, float]:
        """`metric name -> bound` of the conditions this spec checks (besides stability)."""
        out = {SPEC_METRICS["e_max"]: self.e_max, SPEC_METRICS["u_max"]: self.u_max}
        if self.rms_max is not None:
            out[SPEC_METRICS["rms_max"]] = self.rms_max
        return out

    @property
    def names(self) -> tuple[str, ...]:
        """The keys of `margins`, in order."""
        return ("stable", *self.bounds)

    def margins(self, metrics: dict, result) -> dict:
        """Signed, normalised margins (positive = holds) of a run's `metrics`
        (a `Simulation.metrics` dict or a `SweepResult.metrics` dict of arrays) and
        its `result` code(s). Pure `jax.numpy`: works elementwise on arrays, under
        `vmap` and `grad` (the gradient of a clipped or failed entry is 0)."""
        missing = [m for m in self.bounds if m not in metrics]
        if missing:
            raise ValueError(f"metrics lack {missing} needed by the spec; got {sorted(metrics)}")
        ok = jnp.asarray(result) == 0
        out = {"stable": jnp.where(ok, 1.0, FAILED_MARGIN)}
        for name, bound in self.bounds.items():
            v = jnp.asarray(metrics[name], dtype=jnp.float64)
            good = ok & jnp.isfinite(v)
            v_safe = jnp.where(good, v, 0.0)  # no inf/inf or inf*0 in the unused branch's gradient
            out[name] = jnp.where(good, jnp.maximum(1.0 - v_safe / bound, FAILED_MARGIN), FAILED_MARGIN)
        return out

    def smallest(self, margins: dict):
        """The smallest margin over the conditions (elementwise); the run holds the
        spec iff it is `>= 0` (a value exactly on its bound holds)."""
        return jnp.min(jnp.stack([jnp.asarray(margins[k]) for k in self.names]), axis=0)

    def holds(self, metrics: dict, result):
        """True where every condition holds (margin >= 0)."""
        return self.smallest(self.margins(metrics, result)) >= 0.0

    @classmethod
    def from_nominal(cls, metrics: dict, result=0, *, e_factor: float = 10.0, u_factor: float = 2.0,
                     rms_factor: float | None = None) -> Spec:
        """A spec relative to a nominal run: `e_max = e_factor x` its steady maximum
        error, `u_max = u_factor x` its peak `|u|` (and `rms_max = rms_factor x` its
        steady RMS error, if given). Raises if the nominal run did not succeed."""
        if int(np.asarray(result)) != 0:
            raise ValueError(f"the nominal run did not succeed (result code {int(np.asarray(result))}); "
                             "a spec relative to it is undefined: give the bounds explicitly")
        for name, f in (("e_factor", e_factor), ("u_factor", u_factor), ("rms_factor", rms_factor)):
            if f is not None:
                _check_bound(name, f)
        e = float(metrics["max_abs_error_steady"]) * e_factor
        u = float(metrics["max_abs_u"]) * u_factor
        r = None if rms_factor is None else float(metrics["rms_error_steady"]) * rms_factor
        return cls(e, u, r)

    def describe(self) -> dict:
        """A JSON-ready record of the spec and of how its margins are defined."""
        return {
            "no_divergence": "result code 0",
            "bounds": dict(self.bounds),
            "margin": (f"1 - value/bound (positive = holds), clipped below at {FAILED_MARGIN:g}; "
                       f"{FAILED_MARGIN:g} for a failed run or a non-finite metric; stable: 1 or {FAILED_MARGIN:g}"),
        }
