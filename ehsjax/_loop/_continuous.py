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
from jax.flatten_util import ravel_pytree

from .._core._metrics import compute_metrics
from .._core._result import Result
from .._core._results import DIVERGED, RESULT_CODES, SUCCESS, result_code
from .._plant._base import plant_reference, plant_units
from ._options import DEFAULT_OPTIONS, Options, check_horizon, metric_grid
from ._state import Packing, check_loop, checks_without_callbacks, initial, packing, traced_once


@dataclasses.dataclass
class Simulation(Result):
    """Result of [`simulate`][]; every number says how it was obtained (`meta`)."""

    __repr__ = Result.__repr__  # values and units (`summary()`), not the dataclass's shapes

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


def vector_field(t, y, args):
    """The closed loop's right-hand side: `y = (plant state, controller state)`,
    `args = (plant, controller, reference)`; what `simulate` integrates (in the
    scaled, flat coordinates of `ehsjax._loop._state`)."""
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


def scaled_terms(pack: Packing):
    """The vector field, the `(e, u)` output and the flat state in the coordinates `z = y / S`."""

    def field(t, z, args):
        plant, controller, reference, S = args
        dy = vector_field(t, pack.unravel(z * S), (plant, controller, reference))
        # times the reciprocal, which XLA computes once per solve, not 18 divisions per call
        return ravel_pytree(dy)[0] * (1.0 / S)

    def error_and_u(t, z, args):
        plant, controller, reference, S = args
        return _error_and_u(t, pack.unravel(z * S), (plant, controller, reference))

    def state(t, z, args):
        return z * args[3]

    return traced_once(field), traced_once(error_and_u), state


def _divergence_event(bounds, p: int):
    # On the plant state and the error only: no second controller evaluation per step.
    # The |u| bound is applied to the saved u afterwards (see `rollout`).
    def cond_fn(t, z, args, **kwargs):
        plant, _, reference, S = args
        xp = z[:p] * S[:p]
        e = plant.to_strict_feedback(xp)[0] - reference(t)[0]
        return plant.diverged(xp) | ~jnp.all(jnp.isfinite(z)) | ~(jnp.abs(e) <= bounds.error_bound)

    return diffrax.Event(cond_fn)


def controller_stiffness(field, z0, args, p: int):
    """The fastest controller-state rate `max_i |d f_i / d z_i|` (i past the `p` plant
    states) of the scaled field at `t = 0`, without gradient: what `Solver.step_cap`
    divides the stability limit by (e.g. `1/tau` of the command filters)."""
    if z0.shape[0] <= p:
        return jnp.zeros(())
    z0 = jax.lax.stop_gradient(z0)
    args = jax.lax.stop_gradient(args)
    n = z0.shape[0]
    eye = jnp.eye(n, dtype=z0.dtype)[p:]

    def rate(z0, args):
        # t as the solver passes it (a float64 array, not a weakly typed Python float), so
        # that the field's trace is the solver's and not traced a second time.
        t0 = jnp.zeros((), z0.dtype)
        cols = jax.vmap(lambda v: jax.jvp(lambda z: field(t0, z, args), (z0,), (v,))[1])(eye)
        diag = jnp.abs(jnp.diagonal(cols[:, p:]))
        return jnp.max(jnp.where(jnp.isfinite(diag), diag, 0.0))

    # Inside a conditional, so that XLA cannot fold the computation into the solver's loop
    # (measured: computed inline, the default solver's steps cost 60 % more on the CPU).
    pred = jnp.all(jnp.isfinite(z0))
    return jax.lax.stop_gradient(jax.lax.cond(pred, rate, lambda z0, args: jnp.zeros((), z0.dtype), z0, args))


def rollout(plant, controller, reference, t1, ts_save, ts_metric, options: Options = DEFAULT_OPTIONS, adjoint=None,
            max_steps: int | None = None):
    """The traceable core: integrate and return raw arrays (vmap/grad friendly).

    The state is integrated as one flat vector `z = y / S` (`options.solver.scaled`;
    `S` from the plant's and controller's `state_scale`). Returns `(ys_save, em,
    code, stats)` with `ys_save` the state pytree on `ts_save` (or None), `em` the
    `(e, u)` pairs on `ts_metric`, `code` the result code (`ehsjax.RESULT_CODES`).
    `t1` may be traced when `max_steps` is given.
    """

    def subs(error_and_u, state):
        out = [diffrax.SubSaveAt(ts=ts_metric, fn=error_and_u)]
        if ts_save is not None:
            out.append(diffrax.SubSaveAt(ts=ts_save, fn=state))
        return out

    sol, pack = solve_loop(plant, controller, reference, t1, subs, options, adjoint, max_steps)
    em = sol.ys[0]
    code = loop_code(sol, em, options)
    ys_save = jax.vmap(pack.unravel)(sol.ys[1]) if ts_save is not None else None
    stats = {k: sol.stats[k] for k in ("num_steps", "num_accepted_steps", "num_rejected_steps")}
    return ys_save, em, code, stats


def solve_loop(plant, controller, reference, t1, subs, options: Options, adjoint=None, max_steps: int | None = None):
    """The loop's one `diffrax.diffeqsolve` on the flat scaled state: `(solution, packing)`.
    `subs(error_and_u, state)` gives the `diffrax.SubSaveAt`s to save."""
    solver, bounds = options.solver, options.bounds
    pack = packing(plant, controller, reference, solver.scaled)
    z0 = pack.scale(initial(plant, controller, reference))
    args = (plant, controller, reference, pack.S)
    field, error_and_u, state = scaled_terms(pack)
    p = int(np.size(plant.initial_state()))
    dsolver, ctrl = solver.build(controller_stiffness(field, z0, args, p) if solver.caps_step else None)
    with checks_without_callbacks():  # so that JAX's persistent cache can keep the program
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(field),
            dsolver,
            t0=0.0,
            t1=t1,
            dt0=solver.dt,
            y0=z0,
            args=args,
            saveat=diffrax.SaveAt(subs=subs(error_and_u, state)),
            stepsize_controller=ctrl,
            event=_divergence_event(bounds, p) if bounds.enabled else None,
            max_steps=solver.steps_budget(float(t1)) if max_steps is None else max_steps,
            throw=False,
            adjoint=adjoint if adjoint is not None else diffrax.RecursiveCheckpointAdjoint(),
        )
    return sol, pack


def loop_code(sol, em, options: Options):
    """The result code of a loop's solve: the solver's, or `DIVERGED` where a saved `(e, u)`
    is not finite or a saved `u` passes the bounds' `|u|` limit."""
    code = result_code(sol.result)
    code = jnp.where((code == SUCCESS) & ~jnp.all(jnp.isfinite(em)), DIVERGED, code)
    if options.bounds.enabled:
        too_large = jnp.any(jnp.abs(em[:, 1]) > options.bounds.u_bound)
        code = jnp.where((code == SUCCESS) & too_large, DIVERGED, code)
    return code


def _mask_failed_rows(tree, ok_rows, fill):
    return jax.tree_util.tree_map(
        lambda a, f: jnp.where(ok_rows.reshape((-1,) + (1,) * (a.ndim - 1)), a, f), tree, fill)


@eqx.filter_jit
def _simulate_jit(plant, controller, reference, t1, ts_save, ts_metric, options):
    ys, em, code, stats = rollout(plant, controller, reference, t1, ts_save, ts_metric, options)
    steady, transient_end = options.windows(t1)
    metrics = compute_metrics(ts_metric, em[:, 0], em[:, 1], code, steady=steady, transient_end=transient_end)
    xp, cs = ys
    # Diagnostics on the save grid; rows after a failure are NaN (never evaluated on garbage).
    ok_rows = jnp.all(jnp.isfinite(xp), axis=1)
    xp_safe = jnp.where(ok_rows[:, None], xp, plant.initial_state()[None, :])
    cs0 = jax.tree_util.tree_map(lambda a: a[None], controller.init(plant, reference))
    cs_safe = _mask_failed_rows(cs, ok_rows, cs0)
    diags = jax.vmap(lambda t, x_, c_: controller.diagnostics(t, x_, c_, plant, reference))(ts_save, xp_safe, cs_safe)
    diags = jax.tree_util.tree_map(lambda a: jnp.where(ok_rows.reshape((-1,) + (1,) * (a.ndim - 1)), a, jnp.nan), diags)
    x1d = jax.vmap(lambda t: reference(t)[0])(ts_save)
    return xp, cs, diags, x1d, em, code, stats, metrics


def simulate(
    plant,
    controller,
    reference=None,
    t1: float = 4.0,
    *,
    options: Options = DEFAULT_OPTIONS,
    save_dt: float = 1e-3,
) -> Simulation:
    """Simulate the closed loop `plant` + `controller` tracking `reference` on `[0, t1]`.

    One diffrax ODE holds the plant's physical state and the controller's internal
    states; it is jit-compiled once per structure and horizon (new gain values or
    plant parameters do not recompile). Float64 throughout.

    **Arguments:**

    - `plant`, `controller`: e.g. `ehsjax.ehs_preset("paper")`,
      `ehsjax.make_controller("proposed-revised")`.
    - `reference`: a `SineSumReference` (default: the paper's `0.25 + 0.2 sin(pi t)`).
    - `t1`: horizon [s].
    - `options`: an [`Options`][ehsjax.Options]: solver, divergence bounds, metric
      grid and windows (default: the measured default solver, metrics every 1e-4 s,
      steady window `[2, t1]`, transient `[0, 1]`).
    - `save_dt`: spacing of the saved trajectory [s].

    **Returns:** a [`Simulation`][ehsjax.Simulation] with trajectory, diagnostics,
    metrics (`max_abs_error_steady`, `rms_error_steady`, `peak_abs_error_transient`,
    `max_abs_u`, `success`), the result code, solver statistics and `meta` (solver,
    grids, windows, wall time).
    """
    reference, t1 = _check_simulate(plant, controller, reference, t1, options, save_dt)
    ts_save = jnp.asarray(metric_grid(t1, save_dt))
    ts_metric = jnp.asarray(metric_grid(t1, options.metric_dt))
    start = time.perf_counter()
    out = jax.block_until_ready(_simulate_jit(plant, controller, reference, t1, ts_save, ts_metric, options))
    wall = time.perf_counter() - start
    xp, cs, diags, x1d, em, code, stats, metrics = jax.tree_util.tree_map(np.asarray, out)
    metrics = {k: (bool(v) if k == "success" else float(v)) for k, v in metrics.items()}
    meta = _simulation_meta(plant, controller, reference, t1, options, save_dt, wall, code)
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


def _check_simulate(plant, controller, reference, t1, options, save_dt):
    """`simulate`'s checks, before anything compiles; returns `(reference, t1)`."""
    reference = plant_reference(plant, reference)
    t1 = check_horizon(t1)
    if not isinstance(options, Options):
        raise ValueError(f"options must be an ehsjax.Options; got {options!r}")
    options.check(t1)
    if not (isinstance(save_dt, int | float) and math.isfinite(save_dt) and 0 < save_dt <= t1):
        raise ValueError(f"save_dt must be in (0, t1={t1}]; got {save_dt!r}")
    controller.init(plant, reference)  # order and structure checks, before compiling
    check_loop(plant, controller, reference)
    return reference, t1


def _simulation_meta(plant, controller, reference, t1, options, save_dt, wall, code) -> dict:
    """How a `simulate` result was obtained."""
    return {
        **options.describe(t1),
        "save_dt": save_dt,
        "wall_time_s_including_any_compile": wall,
        "controller": controller.display_name(),
        "gains": controller.gains(),
        "plant": type(plant).__name__,
        "plant_parameters": plant.parameters(),
        "units": plant_units(plant),
        "x0": [float(v) for v in np.asarray(plant.initial_state())],
        "reference": reference.to_dict(),
        "result_text": RESULT_CODES[int(code)],
    }
