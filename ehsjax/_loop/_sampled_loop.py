"""`SampledLoop`: the digital sampled loop as an option of the batched tools.

`ehsjax.tune(..., sampled=SampledLoop(Ts=1e-3))` computes its cost from the
sampled loop of [`simulate_sampled`][ehsjax.simulate_sampled] (zero-order hold on
`u`, the plant integrated by diffrax between samples, the controller run as the
[`DigitalController`][ehsjax.DigitalController] step of
[`discretize`][ehsjax.discretize]) instead of the continuous rollout, so that the
gradients flow through the sample scan: through every interval's diffrax solve and
every controller step. `ehsjax.sweep(..., sampled=...)` and
`ehsjax.montecarlo(..., sampled=...)` run every member through the same loop
(`SampledLoop.metrics`, vmapped over the members' gains and plant parameters).
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp

from .._core._validate import check_integer
from ._discrete import DigitalController, check_delay, check_method, check_u_limit, discretize, zoh_gamma
from ._sampled import (
    NOISE_MODELS,
    check_sampling,
    check_sensor,
    make_sensor,
    n_samples,
    sampled_metrics,
    sampled_rollout,
)


@dataclasses.dataclass(frozen=True)
class SampledLoop:
    """The digital loop a batched tool runs instead of the continuous one.

    - `Ts`: sample period [s] (`0 < Ts <= t1`);
    - `method`: `"euler"` or `"zoh"`, the discretisation of [`discretize`][ehsjax.discretize];
    - `delay`: computation delay, 0 or 1 sample (`u_k` applied on `[t_{k+1}, t_{k+2})`);
    - `bits`, `y_range`: output quantisation (as for `simulate_sampled`; `None`: exact `y`).
      The quantiser is piecewise constant in `y`: gradients see it as a constant
      between codes (no gradient flows through the measurement's rounding);
    - `noise`, `noise_model`, `seed`: measurement noise (default none);
    - `u_limit`: input clip `|u_k| <= u_limit` (default none).

    The gains the tool adjusts are those of the continuous controller; the digital
    controller is rebuilt from them inside the traced cost (`discretize` is
    traceable in the gains), so the `zoh` matrices follow the gains too.
    """

    Ts: float
    method: str = "euler"
    delay: int = 0
    bits: int | None = None
    y_range: tuple | None = None
    noise: float = 0.0
    noise_model: str = "uniform"
    seed: int = 0
    u_limit: float | None = None

    def checked(self, plant, controller, reference, t1: float) -> SampledLoop:
        """This loop with every value validated against the plant, controller, reference
        and horizon (a `ValueError` naming the value otherwise)."""
        Ts, noise = check_sampling(t1, self.Ts, self.noise)
        method = check_method(self.method)
        delay = check_delay(self.delay)
        u_limit = check_u_limit(self.u_limit)
        if self.noise_model not in NOISE_MODELS:
            raise ValueError(f"noise_model must be one of {NOISE_MODELS}; got noise_model={self.noise_model!r}")
        bits, y_range = check_sensor(plant, reference, t1, self.noise_model, self.bits, self.y_range)
        seed = self.seed
        check_integer("seed", seed, minimum=0, maximum=2**32 - 1, arg="seed")
        # the digital controller once, concretely: refuses a controller it cannot discretise
        discretize(controller, plant, reference, Ts, method=method, delay=delay, u_limit=u_limit)
        return SampledLoop(Ts, method, delay, bits, y_range, noise, self.noise_model, seed, u_limit)

    def digital(self, plant, controller, reference) -> DigitalController:
        """The `DigitalController` of `discretize` for this loop, built without the
        concrete checks (`checked` did them), so that it traces in the gains."""
        gammas = {}
        if self.method == "zoh":
            gammas = {k: zoh_gamma(A, self.Ts) for k, A in controller.linear_parts(plant, reference).items()}
        return DigitalController(controller, plant, reference, gammas,
                                 None if self.u_limit is None else jnp.asarray(self.u_limit),
                                 jnp.asarray(plant.initial_state(), jnp.float64), jnp.asarray(self.Ts, jnp.float64),
                                 self.method, self.delay, bool(controller.reads_output_only))

    def rollout(self, plant, controller, reference, t1: float, options):
        """Traceable in the plant's and controller's numbers: `(ts, em, code)` of the
        sampled loop (`em[:, 0]` the error, `em[:, 1]` the applied `u` on the grid
        `ts`: `t=0` plus `ceil(Ts/metric_dt)` points per sample interval)."""
        digital = self.digital(plant, controller, reference)
        sensor = make_sensor(self.noise, self.noise_model, self.bits, self.y_range)
        ts, em, code, _, _ = sampled_rollout(plant, controller, reference, t1, self.Ts, self.noise, self.seed,
                                             options=options, save_samples=False, controller_update=self.method,
                                             sensor=sensor, digital=digital)
        return ts, em, code

    def metrics(self, plant, controller, reference, t1: float, options):
        """Traceable in the plant's and controller's numbers (vmap it over them):
        `(metrics, code, num_steps)` of the sampled loop, exactly as `simulate_sampled`
        with these options computes them."""
        digital = self.digital(plant, controller, reference)
        sensor = make_sensor(self.noise, self.noise_model, self.bits, self.y_range)
        return sampled_metrics(plant, controller, reference, t1, self.Ts, self.noise, self.seed, options=options,
                               controller_update=self.method, sensor=sensor, digital=digital)

    def n_metric_points(self, t1: float, metric_dt: float) -> int:
        """Points of the metric grid: `t=0` plus `ceil(Ts/metric_dt)` per sample interval."""
        return 1 + n_samples(t1, self.Ts) * max(1, int(math.ceil(self.Ts / metric_dt - 1e-9)))

    def describe(self, t1: float) -> dict:
        """JSON-ready: what loop was run."""
        return {"Ts": self.Ts, "rate_hz": 1.0 / self.Ts, "n_samples": n_samples(t1, self.Ts),
                "method": self.method, "delay_samples": self.delay, "bits": self.bits,
                "y_range": None if self.y_range is None else list(self.y_range), "noise": self.noise,
                "noise_model": self.noise_model, "seed": self.seed, "u_limit": self.u_limit,
                "loop": "zero-order hold on u, plant integrated by the options' solver between samples, controller "
                        "as the DigitalController step of ehsjax.discretize (rebuilt from the gains inside the cost)"}
