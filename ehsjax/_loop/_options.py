"""How a closed loop is run: solver, divergence bounds, metric grid and windows.

One `Options` object describes it for every loop (`simulate`, `sweep`, `tune`,
`montecarlo`, the sampled-data loop); every result records it (`describe`).
"""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import jax
import numpy as np

from .._core._metrics import steady_window
from .._core._validate import check_integer, check_real
from ._state_major import StateMajorBosh3, StateMajorDopri5, StateMajorDopri8, StateMajorTsit5

# The first-same-as-last explicit methods twice: with ehsjax's layout of the stages
# (cheaper under vmap) and as diffrax's own solvers ("diffrax-" + the name).
_SOLVERS = {
    "tsit5": StateMajorTsit5,
    "dopri5": StateMajorDopri5,
    "dopri8": StateMajorDopri8,
    "bosh3": StateMajorBosh3,
    "diffrax-tsit5": diffrax.Tsit5,
    "diffrax-dopri5": diffrax.Dopri5,
    "diffrax-dopri8": diffrax.Dopri8,
    "diffrax-bosh3": diffrax.Bosh3,
    "heun": diffrax.Heun,
    "ralston": diffrax.Ralston,
    "euler": diffrax.Euler,
    "kvaerno5": diffrax.Kvaerno5,
}


# Where each explicit method's stability function crosses |R(x)| = 1 on the negative
# real axis (computed by one step of y' = x y; tests/test_solver.py checks it).
REAL_STABILITY_BOUNDARY = {"dopri8": 5.16, "tsit5": 3.5, "dopri5": 3.3, "bosh3": 2.51, "heun": 2.0,
                           "ralston": 2.0, "euler": 2.0}
REAL_STABILITY_BOUNDARY.update({f"diffrax-{m}": REAL_STABILITY_BOUNDARY[m]
                                for m in ("dopri8", "tsit5", "dopri5", "bosh3")})


class Solver(eqx.Module):
    """How the closed loop is integrated; recorded with every result.

    - `method`: one of `tsit5`, `dopri5`, `dopri8`, `bosh3`, `heun`, `ralston`,
      `euler` (explicit) or `kvaerno5` (implicit). The first four run ehsjax's
      state-major solvers ([`StateMajorDopri8`][ehsjax.StateMajorDopri8] and its
      siblings: diffrax's methods with the stages laid out for vmapped sweeps);
      `diffrax-tsit5`, `diffrax-dopri5`, `diffrax-dopri8` and `diffrax-bosh3` run
      diffrax's own; the rest are diffrax's solvers of those names.
    - Fixed step: give `dt` and leave `rtol`/`atol` as None.
    - Adaptive: give `rtol` and `atol` (PID step-size control); `dt` is then the
      first trial step and `dtmax` caps the step.
    - `max_steps`: the step budget; exhausting it is reported per run (code 2).
    - `stability_fraction` (adaptive explicit methods): the step is capped at this
      fraction of the method's real-axis stability limit over the loop's fastest
      controller-state rate `max |d f_i / d z_i|` at `t = 0` (e.g. `1/tau` of a
      command filter). A saturated filter sits exactly at rest, so the error
      estimate never sees its mode and would let the step grow past the stability
      limit; the solution stays right, but the discrete adjoint of that mode can then
      grow without bound until gradients overflow to NaN. None: no cap.
    - `stall_rate`, `stall_window`, `stall_after` (adaptive methods): a run whose
      steps collapse stops early with code 4 ("stalled") instead of running out of
      its budget: after `stall_after` s of simulated time, more than
      `stall_rate * stall_window` steps within a block of `stall_window` s
      ([`StallGuard`][ehsjax.StallGuard]). The defaults (1.5e7 steps/s over 1 ms
      blocks, from 1 ms on) sit 3.9x above the paper's BSC, the loop with the
      most steps per simulated second (at most 3 858 Dopri8 steps in a 1 ms block
      after its first millisecond). None: no stall check.
    """

    method: str = eqx.field(static=True, default="tsit5")
    dt: float = eqx.field(static=True, default=1e-5)
    rtol: float | None = eqx.field(static=True, default=None)
    atol: float | None = eqx.field(static=True, default=None)
    dtmax: float | None = eqx.field(static=True, default=None)
    max_steps: int | None = eqx.field(static=True, default=None)
    scaled: bool = eqx.field(static=True, default=True)
    stability_fraction: float | None = eqx.field(static=True, default=0.9)
    stall_rate: float | None = eqx.field(static=True, default=1.5e7)
    stall_window: float = eqx.field(static=True, default=1e-3)
    stall_after: float = eqx.field(static=True, default=1e-3)

    def __check_init__(self):
        if self.method not in _SOLVERS:
            raise ValueError(f"unknown solver method {self.method!r}; known: {sorted(_SOLVERS)}")
        check_real("solver dt [s]", self.dt, lo=0.0, lo_open=True)
        if (self.rtol is None) != (self.atol is None):
            raise ValueError(f"give both rtol and atol (adaptive) or neither (fixed step); got rtol={self.rtol}, atol={self.atol}")
        for name in ("rtol", "atol", "dtmax"):
            if getattr(self, name) is not None:
                check_real(f"solver {name}", getattr(self, name), lo=0.0, lo_open=True)
        if self.max_steps is not None:
            check_integer("solver max_steps", self.max_steps, minimum=1)
        f = self.stability_fraction
        if f is not None:
            check_real("solver stability_fraction (or None)", f, lo=0.0, lo_open=True, hi=1.0)
        r = self.stall_rate
        if r is not None:
            check_real("solver stall_rate [steps per second] (or None)", r, lo=0.0, lo_open=True)
        for name in ("stall_window", "stall_after"):
            check_real(f"solver {name} [s]", getattr(self, name), lo=0.0)
        if r is not None and not r * self.stall_window >= 1:
            raise ValueError(f"solver stall_rate * stall_window must allow at least one step; got {r} * {self.stall_window}")

    @property
    def adaptive(self) -> bool:
        return self.rtol is not None

    def steps_budget(self, t1: float) -> int:
        if self.max_steps is not None:
            return self.max_steps
        if self.adaptive:
            # The BSC's first 10 ms alone take up to 1.8e5 steps (Tsit5) / 1.3e5 (Dopri8)
            # at the default tolerances, whatever the horizon; afterwards the loops take
            # 5e3 to 6e4 steps per simulated second. Twice the transient, plus 2.5e5/s.
            return int(250_000 * t1) + 400_000
        return int(math.ceil(t1 / self.dt)) + 16

    def describe(self) -> dict:
        cls = _SOLVERS[self.method]
        d = {"method": self.method, "solver": f"{cls.__module__.split('.')[0]}.{cls.__name__}",
             "states": "scaled: y / S, S = each state's natural size" if self.scaled
             else "unscaled (SI units)"}
        if self.adaptive:
            d.update(rtol=self.rtol, atol=self.atol, dt0=self.dt, dtmax=self.dtmax, controller="PID step size")
            if self.stall_rate is not None:
                d["stall"] = (f"stop (code 4) when a {self.stall_window:g} s block after t = {self.stall_after:g} s "
                              f"takes more than {self.stall_rate:g} steps/s")
            if self.caps_step:
                d["step_cap"] = (f"{self.stability_fraction:g} x real-axis stability limit "
                                 f"{REAL_STABILITY_BOUNDARY[self.method]:g} / fastest controller-state rate")
        else:
            d.update(dt=self.dt, controller="constant step")
        return d

    def text(self) -> str:
        if self.adaptive:
            return (f"{self.method} adaptive rtol={self.rtol:g} atol={self.atol:g}"
                    + (" on scaled states" if self.scaled else ""))
        return f"{self.method} fixed dt={self.dt:g} s"

    @property
    def caps_step(self) -> bool:
        """Whether `build(stiff_rate)` caps the step (adaptive explicit method, fraction set)."""
        return self.adaptive and self.stability_fraction is not None and self.method in REAL_STABILITY_BOUNDARY

    def step_cap(self, stiff_rate):
        """The largest step (traceable): `dtmax`, and `stability_fraction x limit / stiff_rate`."""
        import jax.numpy as jnp

        cap = jnp.inf if self.dtmax is None else self.dtmax
        if not self.caps_step or stiff_rate is None:
            return cap
        rate = jnp.asarray(stiff_rate)
        ok = jnp.isfinite(rate) & (rate > 0)
        lim = self.stability_fraction * REAL_STABILITY_BOUNDARY[self.method] / jnp.where(ok, rate, 1.0)
        return jnp.minimum(cap, jnp.where(ok, lim, jnp.inf))

    def build(self, stiff_rate=None):
        """`(diffrax solver, step-size controller)`; `stiff_rate` (1/s, may be traced) caps
        the adaptive step (see `stability_fraction`)."""
        solver = _SOLVERS[self.method]()
        if self.adaptive:
            dtmax = self.dtmax if not (self.caps_step and stiff_rate is not None) else self.step_cap(stiff_rate)
            ctrl = diffrax.PIDController(rtol=self.rtol, atol=self.atol, dtmax=dtmax)
            if self.stall_rate is not None:
                from ._solver import StallGuard

                ctrl = StallGuard(ctrl, rate=float(self.stall_rate), window=float(self.stall_window),
                                  after=float(self.stall_after))
        else:
            ctrl = diffrax.ConstantStepSize()
        return solver, ctrl


# The default, chosen by measurement on the scaled loop (benchmarks/solver_choice.py;
# the accuracy test is tests/test_continuous.py): Dopri8 at rtol = atol = 1e-9 on the
# scaled states keeps the error signal of every loop (PID, BSC, proposed-revised, the
# order-4 valve plant) within 1e-8 m of REFERENCE_SOLVER over 2 s, in the fewest
# wall-seconds of Tsit5 / Dopri5 / Dopri8 at 1e-7..1e-9 (Tsit5 needs 1e-9 for the PID
# and then takes 2.5x the steps of Dopri8 on proposed-revised).
# Fixed steps were rejected: at 1e-5 s the BSC transient (|u| up to 6e4 V against
# near-saturated chamber pressures) is numerically unstable.
DEFAULT_SOLVER = Solver("dopri8", dt=1e-7, rtol=1e-9, atol=1e-9)
"""The default solver (chosen by measurement, see the benchmarks page)."""
# A very tight reference for checks (Dopri8 at rtol 1e-12 exhausts even 1e6 steps on
# the BSC's stiff first 20 ms; Tsit5 at 1e-11 converges, see benchmarks/solver_choice.py).
# diffrax's own Tsit5, so that the reference shares no code with the default's solver.
REFERENCE_SOLVER = Solver("diffrax-tsit5", dt=1e-8, rtol=1e-11, atol=1e-13, max_steps=4_000_000, scaled=False,
                          stall_rate=None)
"""A very tight solver for accuracy checks of the default."""
SCALED_REFERENCE_SOLVER = Solver("dopri8", dt=1e-8, rtol=1e-12, atol=1e-12, max_steps=2_000_000, stall_rate=None)
"""A very tight solver on the scaled states (Dopri8 at rtol = atol = 1e-12), for checks
where `REFERENCE_SOLVER` runs out of steps (the order-4 valve plant over 2 s); what
`tolerance_search` falls back to."""


class Bounds(eqx.Module):
    """Divergence bounds. A run stops early (code 1) when, after an accepted step, the
    plant state leaves its valid region (`plant.diverged`), any state becomes
    non-finite or `|x1 - x1d| > error_bound` (default 1.0, in the output's units: m
    for the EHS). A run whose `|u|` on the metric grid exceeds `u_bound` (default 1e6,
    V for the EHS; the paper's BSC peaks near 6e4 V) is flagged with code 1 after the
    run (checking it during the run would cost a second controller evaluation per step)."""

    error_bound: float = eqx.field(static=True, default=1.0)
    u_bound: float = eqx.field(static=True, default=1e6)
    enabled: bool = eqx.field(static=True, default=True)


class Options(eqx.Module):
    """Everything about *how* a closed loop is run, apart from its horizon.

    - `solver`: a [`Solver`][ehsjax.Solver] (default `DEFAULT_SOLVER`);
    - `bounds`: divergence [`Bounds`][ehsjax.Bounds];
    - `metric_dt`: spacing of the grid the metrics are computed on [s];
    - `steady_start`: start of the steady window [s] (for horizons `t1 <= steady_start`
      the window is `[t1/2, t1]`, stated in every result);
    - `transient_end`: end of the transient window `[0, transient_end]` [s].
    """

    solver: Solver = DEFAULT_SOLVER
    bounds: Bounds = Bounds()
    metric_dt: float = eqx.field(static=True, default=1e-4)
    steady_start: float = eqx.field(static=True, default=2.0)
    transient_end: float = eqx.field(static=True, default=1.0)

    def __check_init__(self):
        if not isinstance(self.solver, Solver):
            raise ValueError(f"options.solver must be an ehsjax.Solver; got {self.solver!r}")
        if not isinstance(self.bounds, Bounds):
            raise ValueError(f"options.bounds must be an ehsjax.Bounds; got {self.bounds!r}")
        for name in ("metric_dt", "steady_start", "transient_end"):
            check_real(f"options.{name} [s]", getattr(self, name), lo=0.0, lo_open=True)

    def check(self, t1: float) -> None:
        """Checks that depend on the horizon, before anything is compiled."""
        if self.metric_dt > t1:
            raise ValueError(f"metric_dt must be in (0, t1={t1}]; got {self.metric_dt!r}")

    def windows(self, t1: float) -> tuple[tuple[float, float], float]:
        """`(steady window, transient end)` for horizon `t1`."""
        return steady_window(t1, self.steady_start), self.transient_end

    def describe(self, t1: float) -> dict:
        """A JSON-ready record of how a run of horizon `t1` is obtained."""
        steady, transient_end = self.windows(t1)
        return {
            "solver": self.solver.describe(),
            "t1": t1,
            "metric_dt": self.metric_dt,
            "steady_window": list(steady),
            "transient_window": [0.0, transient_end],
            "error_bound": self.bounds.error_bound if self.bounds.enabled else None,
        }


DEFAULT_OPTIONS = Options()
"""The default `Options`: `DEFAULT_SOLVER`, default `Bounds`, metrics every 1e-4 s, steady window from 2 s, transient to 1 s."""


def check_horizon(t1) -> float:
    """The horizon `t1` [s] as a float: a finite number > 0 (not an array)."""
    if isinstance(t1, jax.Array | np.ndarray):
        raise ValueError(f"t1 must be a number of seconds; got {t1!r}")
    return check_real("t1 [s]", t1, lo=0.0, lo_open=True)


def metric_grid(t1: float, metric_dt: float) -> np.ndarray:
    """`round(t1/metric_dt) + 1` equally spaced times on `[0, t1]` (both ends included)."""
    n = int(round(t1 / metric_dt))
    return np.linspace(0.0, t1, n + 1)
