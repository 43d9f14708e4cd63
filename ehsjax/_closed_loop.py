"""The one closed-loop simulation: plant + controller (+ its states) as one diffrax ODE."""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._metrics import compute_metrics, steady_window
from ._reference import paper_reference

_SOLVERS = {
    "tsit5": diffrax.Tsit5,
    "dopri5": diffrax.Dopri5,
    "dopri8": diffrax.Dopri8,
    "bosh3": diffrax.Bosh3,
    "heun": diffrax.Heun,
    "ralston": diffrax.Ralston,
    "euler": diffrax.Euler,
    "kvaerno5": diffrax.Kvaerno5,
}


class Solver(eqx.Module):
    """How the closed loop is integrated; recorded with every result.

    - `method`: one of `tsit5`, `dopri5`, `dopri8`, `bosh3`, `heun`, `ralston`,
      `euler` (explicit) or `kvaerno5` (implicit).
    - Fixed step: give `dt` and leave `rtol`/`atol` as None.
    - Adaptive: give `rtol` and `atol` (PID step-size control); `dt` is then the
      first trial step and `dtmax` caps the step.
    - `max_steps`: the step budget; exhausting it is reported per run (code 2).
    """

    method: str = eqx.field(static=True, default="tsit5")
    dt: float = eqx.field(static=True, default=1e-5)
    rtol: float | None = eqx.field(static=True, default=None)
    atol: float | None = eqx.field(static=True, default=None)
    dtmax: float | None = eqx.field(static=True, default=None)
    max_steps: int | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        if self.method not in _SOLVERS:
            raise ValueError(f"unknown solver method {self.method!r}; known: {sorted(_SOLVERS)}")
        if not (isinstance(self.dt, int | float) and math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"solver dt must be a finite number > 0; got {self.dt!r}")
        if (self.rtol is None) != (self.atol is None):
            raise ValueError(f"give both rtol and atol (adaptive) or neither (fixed step); got rtol={self.rtol}, atol={self.atol}")
        for name in ("rtol", "atol", "dtmax"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"solver {name} must be > 0; got {v!r}")
        if self.max_steps is not None and (not isinstance(self.max_steps, int) or self.max_steps <= 0):
            raise ValueError(f"solver max_steps must be a positive integer; got {self.max_steps!r}")

    @property
    def adaptive(self) -> bool:
        return self.rtol is not None

    def steps_budget(self, t1: float) -> int:
        if self.max_steps is not None:
            return self.max_steps
        if self.adaptive:
            # The EHS loops take about 5e3 (PID) to 1.2e5 (BSC) steps per simulated
            # second at the default tolerances; twice the worst, plus a floor.
            return int(250_000 * t1) + 50_000
        return int(math.ceil(t1 / self.dt)) + 16

    def describe(self) -> dict:
        d = {"method": self.method}
        if self.adaptive:
            d.update(rtol=self.rtol, atol=self.atol, dt0=self.dt, dtmax=self.dtmax, controller="PID step size")
        else:
            d.update(dt=self.dt, controller="constant step")
        return d

    def text(self) -> str:
        if self.adaptive:
            return f"{self.method} adaptive rtol={self.rtol:g} atol={self.atol:g}"
        return f"{self.method} fixed dt={self.dt:g} s"

    def build(self):
        solver = _SOLVERS[self.method]()
        if self.adaptive:
            ctrl = diffrax.PIDController(rtol=self.rtol, atol=self.atol, dtmax=self.dtmax)
        else:
            ctrl = diffrax.ConstantStepSize()
        return solver, ctrl


# The default, chosen by measurement (benchmarks/solver_choice.py, tests/test_closed_loop.py):
# adaptive Tsit5 at rtol 1e-9 / atol 1e-11 keeps the position error signal within
# 1e-8 m of a much tighter solve for the PID (1.2e-9 m) and BSC loops on the EHS,
# at 5e3 (PID) to 1.2e5 (BSC) steps per simulated second.
# Fixed steps were rejected: at 1e-5 s the BSC transient (|u| up to 6e4 V against
# near-saturated chamber pressures) is numerically unstable.
DEFAULT_SOLVER = Solver("tsit5", dt=1e-7, rtol=1e-9, atol=1e-11)
# A very tight reference for checks (Dopri8 at rtol 1e-12 exhausts even 1e6 steps on
# the BSC's stiff first 20 ms; Tsit5 at 1e-11 converges, see benchmarks/solver_choice.py).
REFERENCE_SOLVER = Solver("tsit5", dt=1e-8, rtol=1e-11, atol=1e-13, max_steps=4_000_000)


class Bounds(eqx.Module):
    """Divergence bounds: a run stops early (code 1) when the plant state leaves its
    valid region (`plant.diverged`), any state becomes non-finite,
    `|x1 - x1d| > error_bound` (default 1.0, in the output's units: m for the EHS),
    or `|u| > u_bound` (default 1e6, V for the EHS; the paper's BSC peaks near 6e4 V).
    Checked after every accepted step."""

    error_bound: float = eqx.field(static=True, default=1.0)
    u_bound: float = eqx.field(static=True, default=1e6)
    enabled: bool = eqx.field(static=True, default=True)


@dataclasses.dataclass
class Simulation:
    """Result of [`simulate`][]; every number says how it was obtained (`meta`)."""

    t: np.ndarray  # save grid [s]
    x: np.ndarray  # physical plant state on the save grid (n_t x p)
    controller_state: Any  # pytree of arrays (n_t x ...)
    x1d: np.ndarray
    diagnostics: dict  # controller signals on the save grid (u, and more per controller)
    t_metric: np.ndarray
    error_metric: np.ndarray  # x1 - x1d on the metric grid
    u_metric: np.ndarray
    metrics: dict
    result: int
    stats: dict
    meta: dict
    extra: dict = dataclasses.field(default_factory=dict)  # derived quantities (true model terms)

    @property
    def u(self) -> np.ndarray:
        return self.diagnostics["u"]


def _vector_field(t, y, args):
    plant, controller, reference = args
    xp, cs = y
    u, dcs = controller(t, xp, cs, plant, reference)
    return plant.dynamics(t, xp, u), dcs


def _error_and_u(t, y, args):
    plant, controller, reference = args
    xp, cs = y
    u, _ = controller(t, xp, cs, plant, reference)
    e = plant.to_strict_feedback(xp)[0] - reference(t)[0]
    return jnp.stack([e, u])


def _tree_finite(tree):
    leaves = jax.tree_util.tree_leaves(tree)
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(leaf)) for leaf in leaves]))


def rollout(plant, controller, reference, t1, ts_save, ts_metric, solver: Solver, bounds: Bounds,
            adjoint=None):
    """The traceable core: integrate and return raw arrays (vmap/grad friendly).

    Returns `(ys_save, em, code, stats)` with `ys_save` the state pytree on
    `ts_save` (or None), `em` the `(e, u)` pairs on `ts_metric`, `code` the result code.
    """
    y0 = (plant.initial_state(), controller.init(plant, reference))
    args = (plant, controller, reference)
    subs = [diffrax.SubSaveAt(ts=ts_metric, fn=_error_and_u)]
    if ts_save is not None:
        subs.append(diffrax.SubSaveAt(ts=ts_save))
    saveat = diffrax.SaveAt(subs=subs)
    dsolver, ctrl = solver.build()
    event = None
    if bounds.enabled:
        def cond_fn(t, y, args, **kwargs):
            plant_, ctrl_, ref_ = args
            xp, cs = y
            e = plant_.to_strict_feedback(xp)[0] - ref_(t)[0]
            u, _ = ctrl_(t, xp, cs, plant_, ref_)
            return (plant_.diverged(xp) | ~_tree_finite(cs) | ~(jnp.abs(e) <= bounds.error_bound)
                    | ~(jnp.abs(u) <= bounds.u_bound))

        event = diffrax.Event(cond_fn)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(_vector_field),
        dsolver,
        t0=0.0,
        t1=t1,
        dt0=solver.dt,
        y0=y0,
        args=args,
        saveat=saveat,
        stepsize_controller=ctrl,
        event=event,
        max_steps=solver.steps_budget(float(t1)),
        throw=False,
        adjoint=adjoint if adjoint is not None else diffrax.RecursiveCheckpointAdjoint(),
    )
    R = diffrax.RESULTS
    code = jnp.where(
        sol.result == R.successful,
        0,
        jnp.where(sol.result == R.event_occurred, 1, jnp.where(sol.result == R.max_steps_reached, 2, 3)),
    )
    em = sol.ys[0]
    ys_save = sol.ys[1] if ts_save is not None else None
    stats = {k: sol.stats[k] for k in ("num_steps", "num_accepted_steps", "num_rejected_steps")}
    return ys_save, em, code, stats


def metric_grid(t1: float, metric_dt: float) -> np.ndarray:
    n = int(round(t1 / metric_dt))
    return np.linspace(0.0, t1, n + 1)


@eqx.filter_jit
def _simulate_jit(plant, controller, reference, t1, ts_save, ts_metric, solver, bounds, steady, transient_end):
    ys, em, code, stats = rollout(plant, controller, reference, t1, ts_save, ts_metric, solver, bounds)
    metrics = compute_metrics(ts_metric, em[:, 0], em[:, 1], code, steady=steady, transient_end=transient_end)
    xp, cs = ys

    def diag(t, xp_, cs_):
        d = controller.diagnostics(t, xp_, cs_, plant, reference)
        return d

    ok_rows = jnp.all(jnp.isfinite(xp), axis=1)
    xp_safe = jnp.where(ok_rows[:, None], xp, plant.initial_state()[None, :])
    cs_safe = jax.tree_util.tree_map(
        lambda a, a0: jnp.where(ok_rows.reshape((-1,) + (1,) * (a.ndim - 1)), a, a0[None]),
        cs,
        controller.init(plant, reference),
    )
    diags = jax.vmap(diag)(ts_save, xp_safe, cs_safe)
    diags = jax.tree_util.tree_map(
        lambda a: jnp.where(ok_rows.reshape((-1,) + (1,) * (a.ndim - 1)), a, jnp.nan), diags
    )
    x1d = jax.vmap(lambda t: reference(t)[0])(ts_save)
    return xp, cs, diags, x1d, em, code, stats, metrics


def check_horizon(t1) -> float:
    if isinstance(t1, bool) or not isinstance(t1, int | float | np.floating | np.integer):
        raise ValueError(f"t1 must be a number of seconds; got {t1!r}")
    t1 = float(t1)
    if not math.isfinite(t1) or t1 <= 0:
        raise ValueError(f"t1 must be a finite horizon > 0 s; got {t1!r}")
    return t1


def simulate(
    plant,
    controller,
    reference=None,
    t1: float = 4.0,
    *,
    solver: Solver = DEFAULT_SOLVER,
    save_dt: float = 1e-3,
    metric_dt: float = 1e-4,
    steady_start: float = 2.0,
    transient_end: float = 1.0,
    bounds: Bounds = Bounds(),
) -> Simulation:
    """Simulate the closed loop `plant` + `controller` tracking `reference` on `[0, t1]`.

    One diffrax ODE holds the plant's physical state and the controller's internal
    states; it is jit-compiled once per structure and horizon (new gain values or
    plant parameters do not recompile). Float64 throughout.

    **Arguments:**

    - `plant`, `controller`: e.g. `ehsjax.ehs_preset("paper")`, `ehsjax.PID()`.
    - `reference`: a `SineSumReference` (default: the paper's `0.25 + 0.2 sin(pi t)`).
    - `t1`: horizon [s].
    - `solver`: a [`Solver`][]; default fixed-step Tsit5 at 1e-5 s (chosen by
      measurement, see README).
    - `save_dt`: spacing of the saved trajectory [s].
    - `metric_dt`: spacing of the grid the metrics are computed on [s] (the error
      and `u` are evaluated exactly there, by dense output).

    **Returns:** a [`Simulation`][] with trajectory, diagnostics, metrics
    (`max_abs_error_steady`, `rms_error_steady` over `[2, t1]`,
    `peak_abs_error_transient` over `[0, 1]`, `max_abs_u`, `success`), the result
    code, solver statistics and `meta` (solver, grids, windows, wall time).
    """
    reference = paper_reference() if reference is None else reference
    t1 = check_horizon(t1)
    for name, v in (("save_dt", save_dt), ("metric_dt", metric_dt)):
        if not (isinstance(v, int | float) and math.isfinite(v) and 0 < v <= t1):
            raise ValueError(f"{name} must be in (0, t1={t1}]; got {v!r}")
    controller.init(plant, reference)  # order and structure checks, before compiling
    ts_save = jnp.asarray(metric_grid(t1, save_dt))
    ts_metric = jnp.asarray(metric_grid(t1, metric_dt))
    steady = steady_window(t1, steady_start)
    start = time.perf_counter()
    out = _simulate_jit(plant, controller, reference, t1, ts_save, ts_metric, solver, bounds, steady, transient_end)
    out = jax.block_until_ready(out)
    wall = time.perf_counter() - start
    xp, cs, diags, x1d, em, code, stats, metrics = jax.tree_util.tree_map(np.asarray, out)
    metrics = {k: (bool(v) if k == "success" else float(v)) for k, v in metrics.items()}
    meta = {
        "solver": solver.describe(),
        "t1": t1,
        "save_dt": save_dt,
        "metric_dt": metric_dt,
        "steady_window": list(steady),
        "transient_window": [0.0, transient_end],
        "error_bound": bounds.error_bound if bounds.enabled else None,
        "wall_time_s_including_any_compile": wall,
        "controller": controller.name,
        "gains": controller.gains(),
        "plant": type(plant).__name__,
        "plant_parameters": plant.parameters(),
        "x0": [float(v) for v in np.asarray(plant.initial_state())],
        "reference": reference.to_dict(),
    }
    return Simulation(
        t=np.asarray(ts_save),
        x=xp,
        controller_state=cs,
        x1d=x1d,
        diagnostics=diags,
        t_metric=np.asarray(ts_metric),
        error_metric=em[:, 0],
        u_metric=em[:, 1],
        metrics=metrics,
        result=int(code),
        stats={k: int(v) for k, v in stats.items()},
        meta=meta,
    )
