"""The sample rate a design needs: the longest `Ts` at which the digital loop meets a spec.

[`sample_rate_search`][ehsjax.sample_rate_search] runs the sampled loop of
[`simulate_sampled`][ehsjax.simulate_sampled] (the digital controller's step, ZOH on
`u`, plant integrated in continuous time) for one controller over a set of sample
periods and variants in ONE vmapped call per stage: the sample period is a traced
leaf of the [`DigitalController`][ehsjax.DigitalController], the scan runs
`ceil(t1/Ts_min)` samples and a lane with a longer `Ts` does zero-length samples
after `t1` (left out of its metrics).

**Spec**: result code 0 (no divergence, no solver failure) and steady max |e| no
more than `factor` (default 2) times the continuous loop's (`ehsjax.simulate`, same
plant, reference, horizon and options) over the same steady window.

**Search**, per variant (method x delay x quantisation): a log-spaced grid of `Ts`
(stage 1, one call over grid x variants); then, where the grid brackets the limit
(a passing `Ts` next to a failing longer one), `bisect` rounds of bisection in
`log Ts` (one call per round over all bracketed variants). The answer is the
longest passing `Ts` found (a lower bound on the true limit, within the last
bracket's ratio), or None when no grid point passes.
"""

from __future__ import annotations

import dataclasses
import math
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from .._core._validate import check_integer
from .._loop._continuous import simulate
from .._loop._discrete import METHODS, check_delay, discretize
from .._loop._options import DEFAULT_OPTIONS, Options, check_horizon
from .._loop._sampled import check_sensor, make_sensor, sampled_metrics
from .._plant._base import plant_reference


def _check_grid(grid, t1):
    try:
        g = sorted(float(v) for v in grid)
    except (TypeError, ValueError):
        raise ValueError(f"Ts grid must be numbers of seconds; got grid={grid!r}") from None
    if len(g) < 2:
        raise ValueError(f"Ts grid needs at least 2 sample periods; got grid={grid!r}")
    for v in g:
        if not (math.isfinite(v) and 0 < v <= t1):
            raise ValueError(f"every Ts in the grid must be in (0, t1={t1!r}] s; got Ts={v!r}")
    return g


@eqx.filter_jit
def _lanes(plant, controller, reference, t1, digitals, sensors, options, structure, method_of_lane):
    def one(d, s):
        return sampled_metrics(plant, controller, reference, t1, None, 0.0, 0, options=options,
                               controller_update=method_of_lane, sensor=s, digital=d, structure_Ts=structure)

    return jax.vmap(one)(digitals, sensors)


def _stack(trees):
    return jax.tree_util.tree_map(lambda *a: jnp.stack(a), *trees)


def sample_rate_search(plant, controller, reference=None, t1: float = 1.0, *, grid=(1e-4, 2e-4, 5e-4, 1e-3, 2e-3),
                       methods=METHODS, delays=(0,), quantisations=(None,), y_range=None, factor: float = 2.0,
                       bisect: int = 2, options: Options = DEFAULT_OPTIONS, continuous_error: float | None = None):
    """The longest sample period meeting the spec (see the module docstring), per variant.

    `quantisations`: bit counts or None (no quantiser), over `y_range` (default the
    plant's `output_range()`). Returns a dict with `continuous` (the reference value
    and how obtained), `rows` (every evaluated lane: variant, `Ts`, result code,
    steady max |e|, pass) and `limits` (per variant: `Ts_max`, the bracket, the rate
    `1/Ts_max`).
    """
    reference = plant_reference(plant, reference)
    t1 = check_horizon(t1)
    grid, methods, delays, qs = _check_search(plant, controller, reference, t1, grid, methods, delays, quantisations,
                                              y_range, factor, bisect)
    options.check(t1)
    start = time.perf_counter()
    if continuous_error is None:  # (the sampled loop's per-interval step budget does not apply here)
        copt = dataclasses.replace(options, solver=dataclasses.replace(options.solver, max_steps=None))
        cont = simulate(plant, controller, reference, t1, options=copt)
        continuous_error = float(cont.metrics["max_abs_error_steady"]) if cont.result == 0 else math.inf
    limit = factor * continuous_error
    search = _Search(plant, controller, reference, t1, options, dict(methods), delays,
                     [(m, d, q) for d in delays for m, _ in methods for q in qs], limit, [])
    res = search.evaluate([(i, Ts) for i in range(len(search.variants)) for Ts in grid])
    brackets = _grid_brackets(res, grid, len(search.variants))
    for _ in range(bisect):
        pts = [(i, math.sqrt(lo * hi)) for i, (lo, hi) in brackets.items() if lo is not None and hi is not None]
        if not pts:
            break
        for (i, Ts), ok in search.evaluate(pts).items():
            lo, hi = brackets[i]
            brackets[i] = (Ts, hi) if ok else (lo, Ts)
    return {
        "controller": controller.display_name(), "t1": t1, "steady_window": list(options.windows(t1)[0]),
        "spec": f"result 0 and steady max |e| <= {factor:g} x continuous ({limit:.4g} m)",
        "continuous": {"max_abs_error_steady": continuous_error,
                       "how": f"ehsjax.simulate, same plant, reference, t1 = {t1:g} s and options"},
        "grid": grid, "bisection_rounds": bisect, "rows": search.rows, "limits": _limits(search.variants, brackets),
        "options": options.describe(t1), "wall_s": time.perf_counter() - start,
    }


def _check_search(plant, controller, reference, t1, grid, methods, delays, quantisations, y_range, factor, bisect):
    """Every input of `sample_rate_search`, checked before anything is computed."""
    grid = _check_grid(grid, t1)
    methods = [_parse_method(m, controller, plant, reference) for m in methods]
    delays = [check_delay(d) for d in delays]
    qs = [check_sensor(plant, reference, t1, "uniform", b, y_range if b is not None else None) for b in quantisations]
    if not (isinstance(factor, int | float) and factor >= 1):
        raise ValueError(f"spec factor must be a number >= 1; got factor={factor!r}")
    check_integer("bisect", bisect, minimum=0, arg="bisect")
    return grid, methods, delays, qs


@dataclasses.dataclass
class _Search:
    """The lanes of one search: variants (method, delay, (bits, range)), the spec's limit,
    and every evaluated row."""

    plant: object
    controller: object
    reference: object
    t1: float
    options: Options
    methods_exact: dict
    delays: list
    variants: list
    limit: float
    rows: list

    def evaluate(self, points) -> dict:
        """points: list of (variant index, Ts); one vmapped call per delay value.
        Returns `(i, Ts) -> meets the spec`, and appends a row per point."""
        out = {}
        for d in self.delays:
            sel = [(i, Ts) for i, Ts in points if self.variants[i][1] == d]
            if sel:
                out.update(self._evaluate_delay(d, sel))
        return out

    def _evaluate_delay(self, d, sel) -> dict:
        plant, controller, reference = self.plant, self.controller, self.reference
        digs, sens = [], []
        for i, Ts in sel:
            m, _, (bits, rng) = self.variants[i]
            base, exact = self.methods_exact[m]
            digs.append(discretize(controller, plant, reference, Ts, method=base, delay=d, exact=exact))
            sens.append(make_sensor(0.0, "uniform", bits, rng))
        # euler and zoh share one structure (only Gamma differs): run them as "zoh" lanes
        digs = [_as_zoh_layout(dd, controller, plant, reference) for dd in digs]
        tss = [Ts for _, Ts in sel]
        m_, code, _ = _lanes(plant, controller, reference, self.t1, _stack(digs), _stack(sens), self.options,
                             (min(tss), max(tss)), "zoh")
        err = np.asarray(m_["max_abs_error_steady"])
        code = np.asarray(code)
        out = {}
        for j, (i, Ts) in enumerate(sel):
            ok = bool(code[j] == 0 and err[j] <= self.limit)
            m, dl, (bits, _) = self.variants[i]
            self.rows.append({"method": m, "delay": dl, "bits": bits, "Ts": Ts, "rate_hz": 1.0 / Ts,
                              "result": int(code[j]), "max_abs_error_steady": float(err[j]) if code[j] == 0 else None,
                              "meets_spec": ok})
            out[(i, Ts)] = ok
        return out


def _grid_brackets(res, grid, n_variants) -> dict:
    """Per variant `(longest passing Ts, the next longer grid Ts)`; `(None, grid[0])` when
    none passes, `(best, None)` when every longer one passes."""
    brackets = {}
    for i in range(n_variants):
        passing = [Ts for Ts in grid if res[(i, Ts)]]
        if not passing:
            brackets[i] = (None, grid[0])
            continue
        best = max(passing)
        longer = [Ts for Ts in grid if Ts > best]
        brackets[i] = (best, longer[0] if longer else None)
    return brackets


def _limits(variants, brackets) -> list:
    limits = []
    for i, (m, d, (bits, rng)) in enumerate(variants):
        lo, hi = brackets[i]
        limits.append({"method": m, "delay": d, "bits": bits, "y_range": None if rng is None else list(rng),
                       "Ts_max": lo, "rate_min_hz": None if lo is None else 1.0 / lo,
                       "first_failing_Ts": hi,
                       "note": ("no grid point meets the spec" if lo is None else
                                "passes at every grid point (limit beyond the grid)" if hi is None else
                                f"limit in [{lo:.4g}, {hi:.4g}] s")})
    return limits


def digital_batch(plant, digitals, reference=None, t1: float = 1.0, *, bits=None, y_range=None,
                  options: Options = DEFAULT_OPTIONS) -> dict:
    """Several digital controllers (different gains, methods or sample periods, one
    controller class, one delay) through the sampled loop in one vmapped call.

    Each [`DigitalController`][ehsjax.DigitalController] runs as in
    [`simulate_sampled`][ehsjax.simulate_sampled]; `bits`/`y_range` quantise the
    measured output for every lane. Returns `{"metrics": name -> array, "result": codes}`.
    """
    reference = plant_reference(plant, reference)
    t1 = check_horizon(t1)
    digitals = list(digitals)
    if not digitals:
        raise ValueError("digital_batch needs at least one DigitalController")
    delays = {d.delay for d in digitals}
    if len(delays) != 1:
        raise ValueError(f"digital_batch lanes must share one delay; got delays {sorted(delays)}")
    tss = [float(d.Ts) for d in digitals]
    for v in tss:
        if v > t1:
            raise ValueError(f"sample period Ts={v!r} s must be <= the horizon t1={t1!r} s")
    bits, y_range = check_sensor(plant, reference, t1, "uniform", bits, y_range)
    options.check(t1)
    ctrl = digitals[0].controller
    lanes = [_as_zoh_layout(d, d.controller, plant, reference) for d in digitals]
    sens = [make_sensor(0.0, "uniform", bits, y_range)] * len(lanes)
    m, code, _ = _lanes(plant, ctrl, reference, t1, _stack(lanes), _stack(sens), options, (min(tss), max(tss)), "zoh")
    return {"metrics": {k: np.asarray(v) for k, v in m.items()}, "result": np.asarray(code).astype(int)}


def _parse_method(spec, controller, plant, reference):
    """`"euler"`, `"zoh"`, or `"zoh[a+b]"` (zoh of the declared blocks a, b only):
    `(spec, (method, exact))`."""
    if not isinstance(spec, str):
        raise ValueError(f"method must be 'euler', 'zoh' or 'zoh[block+block]'; got method={spec!r}")
    if spec in METHODS:
        return spec, (spec, None)
    if spec.startswith("zoh[") and spec.endswith("]"):
        blocks = tuple(b for b in spec[4:-1].split("+") if b)
        declared = controller.linear_parts(plant, reference)
        bad = [b for b in blocks if b not in declared]
        if bad or not blocks:
            raise ValueError(f"method={spec!r}: {controller.display_name()!r} declares the linear blocks "
                             f"{sorted(declared)}; got {list(blocks)}")
        return spec, ("zoh", blocks)
    raise ValueError(f"method must be 'euler', 'zoh' or 'zoh[block+block]'; got method={spec!r}")


def _as_zoh_layout(d, controller, plant, reference):
    """Euler as `Gamma = Ts I` on every declared linear block not treated exactly (the
    same update, exactly), so that all lanes share one structure."""
    state0 = controller.init(plant, reference)
    gam = dict(d.gammas)
    for k in controller.linear_parts(plant, reference):
        if k not in gam:
            gam[k] = d.Ts * jnp.eye(int(ravel_pytree(state0[k])[0].shape[0]))
    return dataclasses.replace(d, gammas=gam, method="zoh")
