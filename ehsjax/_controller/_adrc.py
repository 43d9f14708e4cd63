"""Linear active disturbance rejection control (ADRC): an extended-state-observer baseline."""

from __future__ import annotations

import math
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._core._validate import check_integer, check_positive, concrete
from ._base import AbstractController

# Default bandwidths, measured by benchmarks/adrc_bandwidth.py (preset "paper", paper
# reference, t1 = 2 s, default options): the largest omega_o whose peak |u| over [0, t1]
# is no more than proposed-revised's (101.83 V) on the same run, with omega_c = omega_o/4.
# Bisection puts the limit at omega_o = 1951.4 rad/s (peak |u| grows monotonically with
# omega_o between 595 and 3084 rad/s, where the loop succeeds; below, the run overshoots
# the stroke, above, it chatters between the pressure rails); rounded down to 1950.
DEFAULT_OMEGA_O = 1950.0
DEFAULT_OMEGA_C = DEFAULT_OMEGA_O / 4.0


def binomial_gains(omega, order: int):
    """Coefficients `c_1..c_order` of `(s + omega)^order = s^order + c_1 s^(order-1) + ... + c_order`:
    `c_i = C(order, i) omega^i`."""
    return jnp.stack([math.comb(order, i) * omega**i for i in range(1, order + 1)])


class ADRC(AbstractController):
    """Linear ADRC of order `n`: an order-(n+1) linear extended state observer (ESO)
    on the output and a bandwidth-parametrised state feedback with feed-forward.

    The output of a strict-feedback plant (1) of order n obeys `y^(n) = F + b u`,
    with `b = g_1 g_2 ... g_n` and `F` everything else (the drifts `f_k`, `d_k` and
    their derivatives). ADRC uses a nominal `b0` and lumps `F + (b - b0) u` into one
    "total disturbance" `z_{n+1}` that the ESO estimates.

    **ESO** (`eps = y - z_1`), gains from `(s + omega_o)^(n+1)`:

    - `z_i' = z_{i+1} + beta_i eps` for `i = 1..n-1`,
    - `z_n' = z_{n+1} + b0 u + beta_n eps`,
    - `z_{n+1}' = beta_{n+1} eps`,
    - `beta_i = C(n+1, i) omega_o^i`, so the estimation error obeys
      `e' = (A - beta C) e + (0, ..., 0, dF/dt)` with every eigenvalue of
      `A - beta C` at `-omega_o` ([`ADRC.eso_matrix`][]).

    `z_i` estimates `y^(i-1)` (output derivatives, not the strict-feedback states:
    for the EHS `z_3 = x3/m - (b1 v + b2 tanh(b3 v) + Fext)/m`), so
    `estimates_state` is False.

    **Law**, gains from `(s + omega_c)^n`, reference `r_i = x1d^(i-1)`:

    - `v = x1d^(n) + sum_{i=1..n} k_i (r_i - z_i)`, `k_i = C(n, i-1) omega_c^(n-i+1)`,
    - `u = (v - z_{n+1}) / b0`,

    so with exact estimates the tracking error obeys `(s + omega_c)^n e = 0`. The
    feed-forward `x1d''' ...` beyond the reference's own `(x1d, x1d', x1d'')` is
    obtained by differentiating the reference (forward-mode autodiff; exact for
    `SineSumReference`).

    **Input gain.** `b0 = b0_scale * prod_k known_g_k(y)` of `model` (the nominal
    plant; else the simulated plant), evaluated at the measured output at every
    instant, in the ESO and in the law alike. For the EHS that is
    `g1 g2 g3 = g3(y, P1 = P2 = (Ps + Pt)/2) / m`, the same `g3` at nominal pressures
    the proposed controller uses; it varies by 4.5 % over the stroke (through the
    chamber volumes), so it is kept position-dependent rather than frozen, and
    what differs from the true `g3` (pressures, sign of `u`) goes into `z_{n+1}`.
    `known_g(y, xhat)` is handed `xhat = (z_1, ..., z_n)`; the plants in ehsjax
    read only `y` there.

    Information: the output `y = x1`, the reference (and its derivatives), the known
    `g_k` - the proposed controller's information pattern. Internal state: `z`
    (n+1), starting at `(y(0), 0, ..., 0)`.

    **Arguments:**

    - `omega_o`: observer bandwidth [rad/s], > 0.
    - `omega_c`: controller bandwidth [rad/s], > 0 (the usual rule is
      `omega_o = 3..5 omega_c`).
    - `b0_scale`: multiplies the nominal `b0` (1: the nominal model; nonzero, and
      with the sign of the plant's `b`).
    - `order`: `n`, the plant order it is built for (static; 3 for the EHS).
    - `model`: the nominal plant the known `g_k` are taken from (None: the simulated one).
    - `label`: name in tables and legends.

    Defaults: `omega_o = 1950` rad/s, `omega_c = omega_o/4 = 487.5` rad/s, by the
    measured rule of `benchmarks/adrc_bandwidth.py`: the largest `omega_o` whose
    peak `|u|` on the paper preset and reference is no more than
    `proposed-revised`'s (see `DEFAULT_OMEGA_O`). Measured there (t1 = 4 s, steady
    window [2, 4] s, default options): max |e| 7.6e-5 m against proposed-revised's
    4.6e-7 m, at 6.4e3 solver steps per simulated second against 7.8e4. The
    residual is the ESO's lag behind a fast total disturbance: `F` is dominated by
    the hydraulic stiffness term `-(A1^2/V1 + A2^2/V2) beta v / m` (about 9.5e5 v
    m/s^3), and the error scales about as `1/(omega_o omega_c^3)`.
    """

    name: ClassVar[str] = "adrc"
    scalar_gains: ClassVar[tuple[str, ...]] = ("omega_o", "omega_c", "b0_scale")

    omega_o: Float[Array, ""]
    omega_c: Float[Array, ""]
    b0_scale: Float[Array, ""]
    n: int = eqx.field(static=True)
    model: object = None

    def __init__(self, omega_o=DEFAULT_OMEGA_O, omega_c=DEFAULT_OMEGA_C, b0_scale=1.0, order: int = 3,
                 model=None, label: str = "adrc"):
        self.n = check_integer("ADRC order", order, minimum=1)
        self.omega_o = jnp.asarray(omega_o, dtype=jnp.float64)
        self.omega_c = jnp.asarray(omega_c, dtype=jnp.float64)
        self.b0_scale = jnp.asarray(b0_scale, dtype=jnp.float64)
        self.model = model
        self.label = str(label)

    def __check_init__(self):
        if self.n < 1:
            raise ValueError(f"ADRC order must be an integer >= 1; got order={self.n!r}")
        for k in ("omega_o", "omega_c", "b0_scale"):
            if jnp.shape(getattr(self, k)) != ():
                raise ValueError(f"ADRC gain {k} must be a scalar; got shape {jnp.shape(getattr(self, k))}")
        check_positive("ADRC omega_o (observer bandwidth)", self.omega_o)
        check_positive("ADRC omega_c (controller bandwidth)", self.omega_c)
        b = concrete(self.b0_scale)
        if b is not None and not (np.isfinite(b) and b != 0):
            raise ValueError(f"ADRC b0_scale must be finite and nonzero; got b0_scale={float(b)!r}")

    # ---- gains -------------------------------------------------------------------------
    @property
    def order(self) -> int:
        """`n`, the plant order this ADRC is built for (the static field `n`)."""
        return self.n

    def eso_gains(self) -> Float[Array, " n_plus_1"]:
        """`beta_1..beta_{n+1}` of `(s + omega_o)^(n+1)`."""
        return binomial_gains(self.omega_o, self.order + 1)

    def feedback_gains(self) -> Float[Array, " n"]:
        """`k_1..k_n` (`k_i` multiplies the error in `y^(i-1)`) of `(s + omega_c)^n`."""
        return binomial_gains(self.omega_c, self.order)[::-1]

    reads_output_only: ClassVar[bool] = True

    def linear_parts(self, plant, reference) -> dict:
        """The ESO is linear in `z` (for `ehsjax.discretize`, method `zoh`):
        `z' = (A - beta C) z + beta y + b0 u e_n`."""
        return {"z": self.eso_matrix()}

    def eso_matrix(self) -> Float[Array, "n_plus_1 n_plus_1"]:
        """`A - beta C` of the estimation error (A: the shift of an (n+1)-integrator chain)."""
        m = self.order + 1
        A = jnp.eye(m, k=1)
        return A - jnp.outer(self.eso_gains(), jnp.eye(m)[0])

    # ---- the law -----------------------------------------------------------------------
    def init(self, plant, reference):
        if plant.order != self.order:
            raise ValueError(
                f"controller {self.display_name()!r} was built for order {self.order} (its `order` field) but "
                f"the plant has order {plant.order}; use ADRC(order={plant.order}, ...)"
            )
        y0 = plant.to_strict_feedback(plant.initial_state())[0]
        return {"z": jnp.zeros(self.order + 1).at[0].set(y0)}

    def state_scale(self, plant, reference):
        """`z_k ~ y^(k-1)`: `(g_1..g_{k-1}) x_k` from `plant.strict_feedback_scale()`;
        the total disturbance like `b0` times the plant's input scale."""
        sf = plant.strict_feedback_scale()
        y0 = plant.to_strict_feedback(plant.initial_state())[0]
        g = (plant if self.model is None else self.model).known_g(y0, sf)
        chain = jnp.concatenate([jnp.ones(1), jnp.cumprod(g[:-1])]) * sf
        dist = jnp.abs(self.b0_scale * jnp.prod(g)) * plant.input_scale()
        return {"z": jnp.concatenate([chain, dist[None]])}

    def _b0(self, y, z, plant):
        g = (plant if self.model is None else self.model).known_g(y, z[: self.order])
        return self.b0_scale * jnp.prod(g)

    def _law(self, t, x, state, plant, reference):
        n = self.order
        y = plant.to_strict_feedback(x)[0]
        z = state["z"]
        b0 = self._b0(y, z, plant)
        r = reference.derivatives(t, n)
        v = r[n] + jnp.dot(self.feedback_gains(), r[:n] - z[:n])
        u = (v - z[n]) / b0
        return u, y, z, b0

    def _eso_rate(self, y, z, b0, u):
        n = self.order
        drive = jnp.concatenate([z[1:], jnp.zeros(1)]).at[n - 1].add(b0 * u)
        return drive + self.eso_gains() * (y - z[0])

    def __call__(self, t, x, state, plant, reference):
        u, y, z, b0 = self._law(t, x, state, plant, reference)
        return u, {"z": self._eso_rate(y, z, b0, u)}

    def held_rates(self, t, x_meas, state, u_held, plant, reference):
        """Between samples the ESO is driven by the applied `u_held` (it enters only
        through `b0 u` in `z_n'`)."""
        _, y, z, b0 = self._law(t, x_meas, state, plant, reference)
        return {"z": self._eso_rate(y, z, b0, u_held)}

    def diagnostics(self, t, x, state, plant, reference) -> dict:
        u, y, z, b0 = self._law(t, x, state, plant, reference)
        n = self.order
        return {
            "u": u,
            "eso": z,  # (yhat, yhat', ..., yhat^(n-1), total disturbance)
            "output_derivatives_hat": z[:n],
            "total_disturbance_hat": z[n],
            "b0": b0,
        }
