"""Step-size control pieces of ehsjax's loops, usable in any `diffrax.diffeqsolve`."""

from __future__ import annotations

from collections.abc import Callable

import diffrax
import equinox as eqx
import jax.numpy as jnp

from .._core._validate import check_real


class StallGuard(diffrax.AbstractAdaptiveStepSizeController):
    """Wraps an adaptive step-size controller and stops a solve that stalls.

    A solve stalls when its steps collapse: the stepping goes on, but simulated
    time hardly advances (a chattering switch, a loop about to diverge). After the
    first `after` seconds of simulated time (an initial transient may legitimately
    need tiny steps), the guard counts steps (accepted and rejected) in consecutive
    blocks of simulated time; a block that needs more than `rate * window` steps
    before `window` seconds have passed stops the solve with
    `diffrax.RESULTS.dt_min_reached` (ehsjax reports it as code 4, "stalled").
    Everything else is the wrapped controller's. Per solve, so under `vmap` each
    member stops on its own.

    **Arguments:**

    - `controller`: e.g. `diffrax.PIDController(rtol=1e-9, atol=1e-9)`.
    - `rate`: steps per simulated second that count as a stall (sustained over a block).
    - `window`: block length [s of simulated time].
    - `after`: no check before this time [s].
    """

    controller: diffrax.AbstractAdaptiveStepSizeController
    rate: float = eqx.field(static=True, default=1.5e7)
    window: float = eqx.field(static=True, default=1e-3)
    after: float = eqx.field(static=True, default=1e-3)

    @property
    def rtol(self):  # pyright: ignore[reportIncompatibleVariableOverride]
        return self.controller.rtol

    @property
    def atol(self):  # pyright: ignore[reportIncompatibleVariableOverride]
        return self.controller.atol

    @property
    def norm(self) -> Callable:  # pyright: ignore[reportIncompatibleVariableOverride]
        return self.controller.norm

    def __check_init__(self):
        for name in ("rate", "window", "after"):
            check_real(f"StallGuard {name}", getattr(self, name), lo=0.0)
        if not self.rate * self.window >= 1:
            raise ValueError(f"StallGuard rate * window must allow at least one step; got {self.rate} * {self.window}")

    def wrap(self, direction):
        return eqx.tree_at(lambda s: s.controller, self, self.controller.wrap(direction))

    def init(self, terms, t0, t1, y0, dt0, args, func, error_order):
        tnext, inner = self.controller.init(terms, t0, t1, y0, dt0, args, func, error_order)
        # The first block that counts starts at `after`: until then the count starts far
        # below the limit and the block's start lies one window before `after`.
        start = jnp.asarray(self.after - self.window, dtype=jnp.result_type(float))
        return tnext, (inner, start, jnp.asarray(-(2**30), dtype=jnp.int32))

    def adapt_step_size(self, t0, t1, y0, y1_candidate, args, y_error, error_order, controller_state):
        inner, start, count = controller_state
        keep, next_t0, next_t1, made_jump, inner, result = self.controller.adapt_step_size(
            t0, t1, y0, y1_candidate, args, y_error, error_order, inner)
        new_block = next_t0 - start >= self.window
        count = jnp.where(new_block, jnp.int32(0), count + jnp.int32(1))
        start = jnp.where(new_block, next_t0, start)
        stalled = count > int(self.rate * self.window)
        result = diffrax.RESULTS.where(stalled, diffrax.RESULTS.dt_min_reached, result)
        return keep, next_t0, next_t1, made_jump, (inner, start, count), result
