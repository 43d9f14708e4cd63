"""Sampled-data (digital) closed loop: sampler + zero-order hold on `u`, measurement noise.

[`simulate`][ehsjax.simulate] treats the controller as continuous-time: `u(t)` is
recomputed at every solver stage from the exact plant state. A digital controller
instead reads the output at the sample times `t_k = k Ts`, computes `u_k`, and a
zero-order hold (ZOH) applies `u_k` on `[t_k, t_{k+1})`. This module simulates that.

**What happens at sample `k`** (`t_k = k Ts`, `k = 0..N-1`, `N = ceil(t1/Ts)`):

1. The controller reads the *measured* plant state `x_meas,k`: the exact physical
   state `x(t_k)` with bounded noise added to the output `y = x[0]` (every plant of
   this package has its output as physical state 0):
   `y_meas,k = y(t_k) + w_k`, `w_k ~ U[-noise, noise]` i.i.d., drawn with
   `jax.random` from `seed` (the whole sequence `w_0..w_{N-1}` is one draw from
   `PRNGKey(seed)`, seed a uint32: reproducible, and identical whether or not the call is
   vmapped). Other components a controller may read (the PID's ideal derivative
   `x2`, the BSC's full state) are sampled without noise.
2. `u_k = controller(t_k, x_meas,k, c(t_k))[0]` from the controller's internal
   state `c(t_k)` and the reference at `t_k`.
3. `u_k` is held (ZOH) on `[t_k, t_{k+1}]`; the last interval ends at `t1` (it is
   shorter when `t1` is not a multiple of `Ts`).

**Between samples** one `diffrax.diffeqsolve` per interval (inside a `lax.scan`)
integrates, exactly up to the solver's tolerance:

- the plant under the held `u_k` (`plant.dynamics(t, x, u_k)`, `t` continuous);
- the controller's internal states (observer, command filters, compensation,
  adaptation, PID integral) *continuously*, driven by the **held sample**
  `x_meas,k` (in particular the held `y_meas,k`), the **held input** `u_k`, the
  reference at the continuous time `t`, and the internal states themselves. For
  the proposed controller this means the NDSO (18), (21) is fed `y_meas,k` and the
  applied `u_k` (not the `u` its law would give between samples); the adaptive
  laws, filters (8) and compensation (38) use the law evaluated at
  `(t, x_meas,k, c(t))`. For the PID the integral integrates `x1d(t) - y_meas,k`;
  the BSC's filters and compensation use its law at the held full state.

With `controller_update="euler"` or `"zoh"` the loop runs a digital controller:
exactly the step of [`discretize`][ehsjax.discretize]`(controller, plant, reference,
Ts, method=controller_update, delay=, u_limit=)`, once per sample (`euler`:
`c_{k+1} = c_k + Ts c'(t_k, x_meas,k, c_k)`; `zoh`: exact zero-order hold of the
parts linear in their own state, the rest held), and only the plant is integrated
between samples. Options of the digital loop: a one-sample computation delay
(`delay=1`: `u_k` applied on `[t_{k+1}, t_{k+2})`, 0 on the first interval), a
sensor (`noise_model` uniform or Gaussian, then `bits` of quantisation over
`y_range`, see [`Sensor`][ehsjax.Sensor]), and an input limit `u_limit`.

Why both: in the `continuous` mode the NDSO's innovation `y_meas,k - xhat_1(t)`
drifts within each interval (`xhat_1` moves, the sample is held) while `u_k`, which
cancels that innovation at `t_k` through the drift term `(l_k/sigma)(y - xhat_1)`
with `l_3 = delta^3 = 8e9`, does not: the paper's proposed controller is then
driven into a regime (measured, preset `paper`, from its initial state) where
`theta_hat` decays to 0 and the velocity stalls below the 1 m/s limit (0.86 m/s
at Ts = 1e-6 s, 0.38 m/s at 1e-5 s) and it does not track. The `euler` mode keeps
the law's cancellation exact at every sample.

**Metrics** are those of `ehsjax._core._metrics.compute_metrics` (steady window `[2, t1]`
or `[t1/2, t1]`, transient `[0, 1]`) on the true error `x1 - x1d` and the applied
(held) `u`, on a fine grid: `t = 0` plus `M = ceil(Ts / metric_dt)` equally spaced
points in every interval (so the spacing is `Ts` when `Ts <= metric_dt`, else
`Ts/M <= metric_dt`), evaluated by the interval solves' own output (not
interpolated between samples).

**Divergence** (result code 1) is checked at every sample (plant valid region,
finite states, `|e| <= bounds.error_bound`, `|u_k| <= bounds.u_bound`) and, as in
`simulate`, after every accepted step inside the intervals (by a `diffrax.Event`:
valid region, finite states, error bound). An interval solve that exhausts its
step budget (`solver.max_steps` per interval if given, else
`ceil(2.5e6 Ts) + 2000`) gives code 2, any other solver failure code 3. After a
failure the remaining intervals are zero-length solves
(no steps) and the failed run's error metrics are `inf`, as in `simulate`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from .._core._metrics import compute_metrics
from .._core._result import Result
from .._core._results import result_code, tree_finite
from .._core._validate import check_integer, check_real
from .._plant._base import plant_reference, plant_units
from ._options import DEFAULT_OPTIONS, Options, Solver, check_horizon
from ._state import check_loop, checks_without_callbacks, packing, traced_once

MAX_SAMPLES = 10_000_000


def check_sampling(t1: float, Ts, noise) -> tuple[float, float]:
    """Validate `Ts` (`0 < Ts <= t1`) and `noise` (`>= 0`); errors name the value."""
    Ts = check_real("sampling period Ts [s]", Ts, lo=0.0, lo_open=True, arg="Ts")
    if Ts > t1:
        raise ValueError(f"sampling period Ts={Ts!r} s must be <= the horizon t1={t1!r} s")
    noise = check_real("measurement noise bound [m]", noise, lo=0.0, arg="noise")
    n = n_samples(t1, Ts)
    if n > MAX_SAMPLES:
        raise ValueError(f"t1/Ts = {t1!r}/{Ts!r} gives {n} samples, more than the limit {MAX_SAMPLES}")
    return Ts, noise


def n_samples(t1: float, Ts: float) -> int:
    """`N = ceil(t1/Ts)` (a ratio within 1e-9 of an integer is taken as that integer)."""
    r = t1 / Ts
    return max(1, int(round(r)) if abs(r - round(r)) < 1e-9 * max(1.0, r) else int(math.ceil(r)))


def _interval_field(t, y, args):
    plant, controller, reference, u_held, x_meas = args
    xp, cs = y
    return plant.dynamics(t, xp, u_held), controller.held_rates(t, x_meas, cs, u_held, plant, reference)


CONTROLLER_UPDATES = ("continuous", "euler", "zoh")
NOISE_MODELS = ("uniform", "gaussian")


class Sensor(eqx.Module):
    """The output measurement of a sampled loop: noise, then quantisation.

    `y_meas = Q(y + noise * w)`, `w` i.i.d. per sample, uniform on [-1, 1]
    (`noise_model="uniform"`, `noise` the bound) or standard normal (`"gaussian"`,
    `noise` the standard deviation). `Q` (when `lsb > 0`) rounds to the nearest of
    the `levels + 1` codes `lo + j lsb`, `j = 0..levels`, saturating at both ends;
    for `bits` over `[lo, hi]`: `levels = 2**bits - 1`, `lsb = (hi - lo)/levels`.
    The numbers are leaves (vmap over them); the noise model is static."""

    noise: jax.Array
    lsb: jax.Array
    lo: jax.Array
    levels: jax.Array
    noise_model: str = eqx.field(static=True, default="uniform")

    def draw(self, key, n):
        if self.noise_model == "gaussian":
            return jax.random.normal(key, (n,), dtype=jnp.float64)
        return jax.random.uniform(key, (n,), dtype=jnp.float64, minval=-1.0, maxval=1.0)

    def measure(self, y, w):
        y = y + self.noise * w
        lsb = jnp.where(self.lsb > 0, self.lsb, 1.0)
        code = jnp.clip(jnp.round((y - self.lo) / lsb), 0.0, self.levels)
        return jnp.where(self.lsb > 0, self.lo + code * lsb, y)


def make_sensor(noise=0.0, noise_model="uniform", bits=None, y_range=None) -> Sensor:
    """A [`Sensor`][] from checked numbers (see `check_sensor`)."""
    if bits is None:
        return Sensor(jnp.asarray(noise, jnp.float64), jnp.zeros(()), jnp.zeros(()), jnp.zeros(()), noise_model)
    lo, hi = y_range
    levels = float(2 ** int(bits) - 1)
    return Sensor(jnp.asarray(noise, jnp.float64), jnp.asarray((hi - lo) / levels), jnp.asarray(float(lo)),
                  jnp.asarray(levels), noise_model)


def check_sensor(plant, reference, t1, noise_model, bits, y_range):
    """Validate the quantiser: `bits` an integer in 1..32, `y_range = (lo, hi)` with
    `lo < hi` containing the reference over `[0, t1]` (default: the plant's
    `output_range()`). Returns `(bits, (lo, hi))` or `(None, None)`."""
    if noise_model not in NOISE_MODELS:
        raise ValueError(f"noise_model must be one of {NOISE_MODELS}; got noise_model={noise_model!r}")
    if bits is None:
        if y_range is not None:
            raise ValueError(f"a quantisation range y_range={y_range!r} needs bits")
        return None, None
    check_integer("quantisation bits", bits, minimum=1, maximum=32, arg="bits")
    if y_range is None:
        y_range = plant.output_range()
        if y_range is None:
            raise ValueError("quantisation needs y_range=(lo, hi): the plant declares no output_range()")
    try:
        lo, hi = (float(v) for v in y_range)
    except (TypeError, ValueError):
        raise ValueError(f"quantisation range must be (lo, hi) numbers; got y_range={y_range!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"quantisation range must be finite with lo < hi; got y_range={y_range!r}")
    ts = np.linspace(0.0, t1, 2001)
    r = np.asarray(jax.vmap(lambda t: reference(t)[0])(jnp.asarray(ts)))
    if r.min() < lo or r.max() > hi:
        raise ValueError(f"quantisation range y_range=({lo!r}, {hi!r}) does not contain the reference, which "
                         f"spans [{r.min()!r}, {r.max()!r}] over [0, {t1!r}] s")
    return int(bits), (lo, hi)


def interval_budget(solver: Solver, Ts: float) -> tuple[int, int]:
    """`(max_steps, fixed_substeps)` per interval."""
    if solver.adaptive:
        if solver.max_steps is not None:
            return solver.max_steps, 0
        # 250e3 steps/s is twice the BSC's average; the first 20 ms need ~10x more.
        return int(math.ceil(2_500_000 * Ts)) + 2_000, 0
    sub = max(1, int(math.ceil(Ts / solver.dt - 1e-9)))
    return sub + 4, sub


def sampled_rollout(plant, controller, reference, t1: float, Ts: float, noise, seed, *,
                    options: Options = DEFAULT_OPTIONS, save_samples: bool = True,
                    controller_update: str = "continuous", sensor: Sensor | None = None, digital=None,
                    structure_Ts: tuple[float, float] | None = None):
    """The traceable core (jit / vmap friendly over everything but `t1`, `Ts`,
    `options`, `save_samples`, `controller_update`, which fix the structure).

    `noise` (bound [m]) and `seed` (integer) may be traced: vmap over them, over
    plant parameters and gains. `sensor` (a [`Sensor`][]) replaces `noise` when
    given. With `controller_update` `"euler"` or `"zoh"` the controller runs as the
    [`DigitalController`][ehsjax.DigitalController] `digital` (built by
    `discretize(controller, plant, reference, Ts, method=controller_update)` when
    None), whose `Ts` may then be traced: `structure_Ts = (Ts_min, Ts_max)` fixes
    the number of samples (`ceil(t1/Ts_min)`), the metric points per interval and
    the step budget (from `Ts_max`); samples past `t1` are zero-length and left out
    of the metrics.

    Returns `(ts_grid, em, code, num_steps, samples)`: `em[:, 0]` the error
    `x1 - x1d` and `em[:, 1]` the applied `u` on `ts_grid`; `samples` a dict
    (`t`, `x` true physical state, `y_meas`, `u` computed, `u_applied`,
    `controller_state`, at each sample, before the sample's update) or None.
    """
    if controller_update not in CONTROLLER_UPDATES:
        raise ValueError(f"controller_update must be one of {CONTROLLER_UPDATES}; got {controller_update!r}")
    is_digital = controller_update != "continuous"
    if is_digital and digital is None:
        from ._discrete import discretize

        digital = discretize(controller, plant, reference, Ts, method=controller_update)
    loop = _loop_of(plant, controller, reference, t1, Ts, options, save_samples, is_digital,
                    make_sensor(noise) if sensor is None else sensor, digital, structure_Ts)
    w = loop.sensor.draw(jax.random.PRNGKey(seed), loop.N)
    ks = jnp.arange(loop.N)
    xp0 = plant.initial_state()
    cs0 = digital.init() if is_digital else controller.init(plant, reference)
    carry0 = (xp0, cs0, jnp.asarray(float(options.solver.dt)), jnp.asarray(0))
    (_, _, _, code), outs = jax.lax.scan(functools.partial(_sample, loop), carry0, (ks, w))
    ts_grid, em = _metric_signals(loop, xp0, ks, outs[0], outs[1])
    samples = None
    if save_samples:
        tk, xk, yk, uk, uak, ck = outs[3]
        samples = {"t": tk, "x": xk, "y_meas": yk, "u": uk, "u_applied": uak, "controller_state": ck}
    return ts_grid, em, code, jnp.sum(outs[2]), samples


@dataclasses.dataclass(frozen=True)
class _Loop:
    """Everything one sample of `sampled_rollout` needs (static numbers, the models, the
    interval solve's pieces; `Tk` and `n_live` may be traced)."""

    plant: object
    controller: object
    reference: object
    digital: object
    sensor: Sensor
    bounds: object
    t1: float
    Tk: object  # the sample period (the digital controller's leaf when digital)
    N: int  # samples run
    n_live: object  # samples inside [0, t1] (the rest are zero-length)
    M: int  # metric points per interval
    frac: jax.Array
    max_steps: int
    fixed_sub: int  # fixed-step solvers: steps per interval
    dsolver: object
    step_ctrl: object
    zfield: object
    scale: object
    unscale: object
    S: jax.Array
    p: int  # physical states
    event: object
    save_samples: bool

    @property
    def is_digital(self) -> bool:
        return self.digital is not None


def _loop_of(plant, controller, reference, t1, Ts, options, save_samples, is_digital, sensor, digital, structure_Ts):
    """The `_Loop` of one rollout: sample counts, budgets and the interval system."""
    solver, bounds = options.solver, options.bounds
    ts_min, ts_max = (Ts, Ts) if structure_Ts is None else structure_Ts
    N = n_samples(t1, ts_min)
    M = max(1, int(math.ceil(ts_max / options.metric_dt - 1e-9)))
    max_steps, fixed_sub = interval_budget(solver, ts_max)
    dsolver, step_ctrl = solver.build()
    Tk = digital.Ts if is_digital else Ts
    n_live = n_samples(t1, Ts) if structure_Ts is None else jnp.ceil(t1 / Tk - 1e-9)
    zfield, scale, unscale, S = _interval_system(plant, controller, reference, is_digital, solver.scaled)
    p = int(jnp.size(plant.initial_state()))
    return _Loop(plant, controller, reference, digital if is_digital else None, sensor, bounds, t1, Tk, N, n_live,
                 M, jnp.arange(1, M + 1, dtype=jnp.float64) / M, max_steps, fixed_sub, dsolver, step_ctrl, zfield,
                 scale, unscale, S, p, _divergence_event(p, bounds), save_samples)


def _interval_system(plant, controller, reference, is_digital, scaled):
    """`(field, scale, unscale, S)` of the flat vector `z = y / S` integrated between samples
    (see `ehsjax._loop._state`): the plant alone for a digital controller, else the plant
    and the controller's states; `S` travels in the solve's args."""
    if is_digital:
        S_p = jnp.asarray(plant.state_scale() if scaled else jnp.ones(int(jnp.size(plant.initial_state()))),
                          jnp.float64)

        def zfield(t, z, args):
            plant_, _, _, u_held, _, S = args
            return plant_.dynamics(t, z * S, u_held) * (1.0 / S)  # one reciprocal per solve, as the loop's field

        return traced_once(zfield), (lambda y: y / S_p), (lambda z: (z * S_p, None)), S_p
    pack = packing(plant, controller, reference, scaled)

    def zfield(t, z, args):
        S = args[-1]
        dy = _interval_field(t, pack.unravel(z * S), args[:-1])
        return ravel_pytree(dy)[0] * (1.0 / S)

    return traced_once(zfield), pack.scale, pack.unscale, pack.S


def _divergence_event(p, bounds):
    """The `diffrax.Event` that stops an interval solve on divergence (None: bounds off)."""
    if not bounds.enabled:
        return None

    def cond_fn(t, z, args, **kwargs):
        plant_, _, ref_, _, _, S = args
        xp_ = z[:p] * S[:p]
        e_ = plant_.to_strict_feedback(xp_)[0] - ref_(t)[0]
        return plant_.diverged(xp_) | ~jnp.all(jnp.isfinite(z)) | ~(jnp.abs(e_) <= bounds.error_bound)

    return diffrax.Event(cond_fn)


def _error_at(p):
    def err_fn(t, z, args):
        plant_, _, ref_, _, _, S = args
        return plant_.to_strict_feedback(z[:p] * S[:p])[0] - ref_(t)[0]

    return err_fn


def _controller_at_sample(loop: _Loop, xp, cs, k, wk):
    """Measure at `t_k`, run the controller: `(u computed, controller's next state or None,
    u applied, the controller's own state, y_meas, x_meas, t_k)`."""
    ta = jnp.minimum(k * loop.Tk, loop.t1)
    y_meas = loop.sensor.measure(xp[0], wk)
    x_meas = xp.at[0].set(y_meas)
    if loop.is_digital:
        d = loop.digital
        u, cs_step = d.step(cs, y_meas if d.output_only else x_meas, k)
        return u, cs_step, (u if d.delay == 0 else cs["u_applied"]), cs["controller"], y_meas, x_meas, ta
    u, _ = loop.controller(ta, x_meas, cs, loop.plant, loop.reference)
    return u, None, u, cs, y_meas, x_meas, ta


def _sample_failed(loop: _Loop, xp, cs, u, ta):
    """Divergence checked at the sample (valid region, finite, error and input bounds)."""
    e = loop.plant.to_strict_feedback(xp)[0] - loop.reference(ta)[0]
    bad = loop.plant.diverged(xp) | ~tree_finite(cs) | ~jnp.isfinite(u)
    if loop.bounds.enabled:
        bad = bad | ~(jnp.abs(e) <= loop.bounds.error_bound) | ~(jnp.abs(u) <= loop.bounds.u_bound)
    return bad


def _solve_interval(loop: _Loop, xp, cs, u_safe, x_meas, t0, tb, ta, dt_guess):
    """One diffrax solve over `[t0, tb]` under the held input (zero-length for a failed run)."""
    if loop.fixed_sub:
        dt0 = (tb - ta) / loop.fixed_sub
    else:
        dt0 = jnp.clip(dt_guess, 1e-12, jnp.maximum(tb - ta, 1e-12))
    y0 = loop.scale(xp) if loop.is_digital else loop.scale((xp, cs))
    ts_save = t0 + (tb - t0) * loop.frac
    with checks_without_callbacks():  # so that JAX's persistent cache can keep the program
        return diffrax.diffeqsolve(
            diffrax.ODETerm(loop.zfield), loop.dsolver, t0=t0, t1=tb, dt0=dt0, y0=y0,
            args=(loop.plant, loop.controller, loop.reference, u_safe, x_meas, loop.S),
            saveat=diffrax.SaveAt(subs=[diffrax.SubSaveAt(ts=ts_save, fn=_error_at(loop.p)),
                                        diffrax.SubSaveAt(t1=True)]),
            stepsize_controller=loop.step_ctrl, max_steps=loop.max_steps, throw=False, event=loop.event,
        )


def _sample(loop: _Loop, carry, inp):
    """One sample of the scan: the controller at `t_k`, then the interval `[t_k, t_{k+1}]`."""
    xp, cs, dt_guess, code = carry
    k, wk = inp
    live = k < loop.n_live
    tb = jnp.minimum((k + 1) * loop.Tk, loop.t1)
    u, cs_step, u_app, ctrl_state, y_meas, x_meas, ta = _controller_at_sample(loop, xp, cs, k, wk)
    code = jnp.where((code == 0) & _sample_failed(loop, xp, cs, u, ta) & live, 1, code)
    alive = (code == 0) & live
    t0 = jnp.where(alive, ta, tb)  # a failed run: zero-length solves from here on
    sol = _solve_interval(loop, xp, cs, jnp.where(alive, u_app, 0.0), x_meas, t0, tb, ta, dt_guess)
    scode = result_code(sol.result)
    xp_new, cs_new = loop.unscale(sol.ys[1][-1])
    if loop.is_digital:
        cs_new = cs_step
    ok_int = alive & (scode == 0)
    code = jnp.where(alive & (scode != 0), scode, code)
    xp_next = jnp.where(ok_int, xp_new, xp)
    cs_next = jax.tree_util.tree_map(lambda a, b: jnp.where(ok_int, a, b), cs_new, cs)
    nacc = sol.stats["num_accepted_steps"]
    dt_next = jnp.where(ok_int & (nacc > 0), (tb - ta) / jnp.maximum(nacc, 1), dt_guess)
    e_out = jnp.where(ok_int, sol.ys[0], jnp.nan)
    u_out = jnp.where(ok_int, jnp.full((loop.M,), u_app), jnp.nan)
    out = (e_out, u_out, sol.stats["num_steps"])
    if loop.save_samples:
        out = out + ((ta, xp, y_meas, u, u_app, ctrl_state),)
    return (xp_next, cs_next, dt_next, code), out


def _metric_signals(loop: _Loop, xp0, ks, e_int, u_int):
    """`(ts_grid, em)`: `t = 0` plus the interval points, error and applied `u` on them."""
    e0 = loop.plant.to_strict_feedback(xp0)[0] - loop.reference(0.0)[0]
    ta = jnp.minimum(ks * loop.Tk, loop.t1)
    tb = jnp.minimum((ks + 1) * loop.Tk, loop.t1)
    ts_grid = jnp.concatenate([jnp.zeros(1), (ta[:, None] + (tb - ta)[:, None] * loop.frac[None, :]).ravel()])
    em = jnp.stack([jnp.concatenate([e0[None], e_int.ravel()]), jnp.concatenate([u_int[0, :1], u_int.ravel()])],
                   axis=1)
    return ts_grid, em


def sampled_metrics(plant, controller, reference, t1, Ts, noise, seed, *, options=DEFAULT_OPTIONS,
                    controller_update="continuous", sensor=None, digital=None, structure_Ts=None):
    """Traceable metrics of one sampled run (vmap this over noise, seed, gains, plant
    parameters, a `Sensor`, a `DigitalController`). Returns `(metrics, code, num_steps)`."""
    steady, transient_end = options.windows(t1)
    ts, em, code, steps, _ = sampled_rollout(plant, controller, reference, t1, Ts, noise, seed, options=options,
                                             save_samples=False, controller_update=controller_update, sensor=sensor,
                                             digital=digital, structure_Ts=structure_Ts)
    return compute_metrics(ts, em[:, 0], em[:, 1], code, steady=steady, transient_end=transient_end), code, steps


@eqx.filter_jit
def _sampled_jit(plant, controller, reference, t1, Ts, sensor, seed, options, save_samples, controller_update,
                 digital):
    steady, transient_end = options.windows(t1)
    ts, em, code, steps, samples = sampled_rollout(plant, controller, reference, t1, Ts, 0.0, seed, options=options,
                                                   save_samples=save_samples, controller_update=controller_update,
                                                   sensor=sensor, digital=digital)
    m = compute_metrics(ts, em[:, 0], em[:, 1], code, steady=steady, transient_end=transient_end)
    return ts, em, code, steps, samples, m


@eqx.filter_jit
def _sampled_batch_jit(plant, controller, reference, t1, Ts, sensors, seeds, options, controller_update, digital):
    def one(sn, sd):
        return sampled_metrics(plant, controller, reference, t1, Ts, 0.0, sd, options=options,
                               controller_update=controller_update, sensor=sn, digital=digital)

    return jax.vmap(one)(sensors, seeds)


@dataclasses.dataclass
class SampledSimulation(Result):
    """Result of [`simulate_sampled`][]."""

    __repr__ = Result.__repr__  # values and units (`summary()`), not the dataclass's shapes

    t_metric: np.ndarray
    error_metric: np.ndarray  # true x1 - x1d on t_metric
    u_metric: np.ndarray  # applied (held) u on t_metric
    samples: dict  # per sample: t, x (true physical state), y_meas, u, controller_state
    metrics: dict
    result: int
    stats: dict
    meta: dict


def _check_update(controller_update):
    if controller_update not in CONTROLLER_UPDATES:
        raise ValueError(f"controller_update must be one of {CONTROLLER_UPDATES}; got {controller_update!r}")


def _check_seed(seed):
    return check_integer("seed", seed, minimum=0, maximum=2**32 - 1, arg="seed")


def check_digital_options(plant, reference, t1, controller_update, delay, noise_model, bits, y_range, u_limit):
    """Validate the digital-loop options before anything is computed (errors name the value)."""
    from ._discrete import check_delay, check_u_limit

    _check_update(controller_update)
    delay = check_delay(delay)
    u_limit = check_u_limit(u_limit)
    if controller_update == "continuous" and (delay != 0 or u_limit is not None):
        raise ValueError(f"a computation delay or input limit needs a digital controller (controller_update 'euler' "
                         f"or 'zoh'); got controller_update='continuous' with delay={delay!r}, u_limit={u_limit!r}")
    bits, y_range = check_sensor(plant, reference, t1, noise_model, bits, y_range)
    return delay, bits, y_range, u_limit


def simulate_sampled(plant, controller, reference=None, t1: float = 3.0, Ts: float = 1e-4, *, noise: float = 0.0,
                     seed: int = 0, options: Options = DEFAULT_OPTIONS, save_samples: bool = True,
                     controller_update: str = "continuous", delay: int = 0, noise_model: str = "uniform",
                     bits: int | None = None, y_range=None, u_limit=None) -> SampledSimulation:
    """Sampled-data simulation of any controller with a zero-order hold on `u`.

    See the module docstring for exactly what is sampled, held and integrated.
    `Ts` is the sampling period [s] (`0 < Ts <= t1`), `noise` the bound [m] of the
    uniform measurement noise on `y` (`>= 0`), `seed` its random seed. The
    `options.solver` integrates each interval (adaptive: the first trial step is the
    previous interval's mean accepted step; fixed: `ceil(Ts/dt)` equal steps);
    `options.metric_dt`, the windows and the bounds are as for `simulate`.

    Digital controller (`controller_update="euler"` or `"zoh"`): the loop runs
    exactly the step of `discretize(controller, plant, reference, Ts,
    method=controller_update, delay=delay, u_limit=u_limit)`; with `delay=1` the
    `u_k` computed from the sample at `t_k` is applied on `[t_{k+1}, t_{k+2})`
    (`0` on the first interval). The sensor: `noise_model` `"uniform"` (`noise`
    the bound) or `"gaussian"` (`noise` the standard deviation), then, when `bits`
    is given, quantisation to `2**bits` levels over `y_range = (lo, hi)` (default
    the plant's `output_range()`; it must contain the reference), see [`Sensor`][].
    """
    reference = plant_reference(plant, reference)
    t1 = check_horizon(t1)
    Ts, noise = check_sampling(t1, Ts, noise)
    seed = _check_seed(seed)
    delay, bits, y_range, u_limit = check_digital_options(plant, reference, t1, controller_update, delay, noise_model,
                                                          bits, y_range, u_limit)
    options.check(t1)
    controller.init(plant, reference)
    check_loop(plant, controller, reference)
    digital = None
    if controller_update != "continuous":
        from ._discrete import discretize

        digital = discretize(controller, plant, reference, Ts, method=controller_update, delay=delay,
                             u_limit=u_limit)
    sensor = make_sensor(noise, noise_model, bits, y_range)
    start = time.perf_counter()
    # sensor numbers and seed as arrays: traced, so new values do not recompile
    out = _sampled_jit(plant, controller, reference, t1, Ts, sensor, jnp.asarray(seed, jnp.uint32), options,
                       save_samples, controller_update, digital)
    out = jax.block_until_ready(out)
    wall = time.perf_counter() - start
    ts, em, code, steps, samples, m = jax.tree_util.tree_map(np.asarray, out)
    metrics = {k: (bool(v) if k == "success" else float(v)) for k, v in m.items()}
    meta = _simulate_meta(plant, controller, t1, Ts, noise, seed, noise_model, bits, y_range, delay, u_limit,
                          controller_update, digital, options, wall)
    return SampledSimulation(ts, em[:, 0], em[:, 1], samples if samples is not None else {}, metrics, int(code),
                             {"num_steps": int(steps)}, meta)


def _simulate_meta(plant, controller, t1, Ts, noise, seed, noise_model, bits, y_range, delay, u_limit,
                   controller_update, digital, options, wall) -> dict:
    """How a `simulate_sampled` run was obtained (JSON-ready)."""
    M = max(1, int(math.ceil(Ts / options.metric_dt - 1e-9)))
    return {
        "Ts": Ts, "n_samples": n_samples(t1, Ts), "noise_bound": noise, "seed": seed,
        "noise_model": ("y_meas = y + w, w ~ U[-noise, noise]" if noise_model == "uniform" else
                        "y_meas = y + w, w ~ N(0, noise^2)") + " i.i.d. per sample (jax.random, PRNGKey(seed))",
        "quantisation": None if bits is None else {
            "bits": bits, "range": list(y_range), "lsb": (y_range[1] - y_range[0]) / (2**bits - 1),
            "rule": "nearest of 2**bits codes lo + j lsb, saturating"},
        "delay_samples": delay, "u_limit": u_limit,
        "hold": "zero-order hold on u",
        "controller_update": controller_update + {
            "continuous": ": controller states integrate continuously on the held sample and the held u",
            "euler": ": digital controller, internal states updated once per sample by forward Euler",
            "zoh": ": digital controller, exact zero-order hold of the parts linear in their own state, the rest "
                   "held over the sample (ehsjax.discretize)"}[controller_update],
        "digital_controller": None if digital is None else digital.describe(),
        "interval_max_steps": interval_budget(options.solver, Ts)[0],
        **options.describe(t1), "metric_grid": f"t=0 plus {M} point(s) per sampling interval",
        "wall_time_s_including_any_compile": wall, "controller": controller.display_name(), "gains": controller.gains(),
        "plant": type(plant).__name__, "plant_parameters": plant.parameters(), "units": plant_units(plant),
    }


def sampled_batch(plant, controller, reference=None, t1: float = 3.0, Ts: float = 1e-4, *, noises=(0.0,),
                  seeds=None, options: Options = DEFAULT_OPTIONS, controller_update: str = "continuous",
                  delay: int = 0, noise_model: str = "uniform", bits: int | None = None, y_range=None,
                  u_limit=None) -> dict:
    """Several noise bounds (and seeds) at one `Ts` in one vmapped, compiled call
    (the other options as for [`simulate_sampled`][]).

    Returns `{"metrics": name -> array, "result": codes, "num_steps": array}`.
    """
    reference = plant_reference(plant, reference)
    t1 = check_horizon(t1)
    noises = [float(v) for v in np.atleast_1d(np.asarray(noises, dtype=np.float64))]
    for nz in noises:
        Ts, _ = check_sampling(t1, Ts, nz)
    seeds = [0] * len(noises) if seeds is None else [_check_seed(int(s)) for s in np.atleast_1d(seeds)]
    if len(seeds) != len(noises):
        raise ValueError(f"need one seed per noise bound; got {len(seeds)} seeds for {len(noises)} bounds")
    delay, bits, y_range, u_limit = check_digital_options(plant, reference, t1, controller_update, delay, noise_model,
                                                          bits, y_range, u_limit)
    options.check(t1)
    controller.init(plant, reference)
    check_loop(plant, controller, reference)
    digital = None
    if controller_update != "continuous":
        from ._discrete import discretize

        digital = discretize(controller, plant, reference, Ts, method=controller_update, delay=delay,
                             u_limit=u_limit)
    sensors = jax.tree_util.tree_map(lambda *a: jnp.stack(a),
                                     *[make_sensor(nz, noise_model, bits, y_range) for nz in noises])
    m, code, steps = _sampled_batch_jit(plant, controller, reference, t1, Ts, sensors,
                                        jnp.asarray(seeds, dtype=jnp.uint32), options, controller_update, digital)
    m, code, steps = jax.tree_util.tree_map(np.asarray, jax.block_until_ready((m, code, steps)))
    return {"metrics": m, "result": code.astype(int), "num_steps": steps}
