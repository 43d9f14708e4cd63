"""Full-state, model-based command-filtered finite-time backstepping (BSC) of Section 5."""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._core._filter import command_filtered_backstepping
from .._core._math import parse_iota
from .._core._validate import check_positive
from ._base import AbstractController
from ._recursion import (
    check_filter_gains,
    check_order,
    check_step_gains,
    filter_gains,
    filter_init,
    filter_linear_parts,
    filter_scale,
    step_gains,
    vec,
)


class Backstepping(AbstractController):
    """The "ideal model-based BSC" benchmark of Section 5.

    Information: the full physical state and the exact model (`f_k`, `g_k`, `d_k`
    of (1) from `plant.true_terms`). The law is the recursion of `ehsjax._core._filter`
    with drift `f_k + d_k`, finite-time terms `eta_k z_k^iota`, command filters (8)
    and compensation (38) - the same structure as the proposed controller, so the
    two differ only in what they know.

    Deviation, stated: `u = N / g_n` with `g_n` floored at `g_floor` times its value
    at nominal pressures (`plant.g3_nominal` for the EHS): the true `g3` reaches zero
    when a chamber touches supply or tank pressure (it does in the first 20 ms from
    the paper's initial state), and `u` would be unbounded there.

    **Gains** (Section 5): `kappa = (500, 300, 1500)`, `eta = (2, 1, 1)`,
    `iota = 3/5`, filter constants `tau = (1e-4, 1e-4)` (the paper's `varpi_{k,c}`).
    """

    name: ClassVar[str] = "bsc"
    vector_gains: ClassVar[tuple[str, ...]] = ("kappa", "eta", "tau", "vlimit", "z_eps")
    has_iota: ClassVar[bool] = True
    scalar_gains: ClassVar[tuple[str, ...]] = ("g_floor",)

    kappa: Float[Array, " n"]
    eta: Float[Array, " n"]
    tau: Float[Array, " n_minus_1"]
    vlimit: Float[Array, " n_minus_1"]
    z_eps: Float[Array, " n"]
    g_floor: Float[Array, ""]
    iota_pq: tuple[int, int] = eqx.field(static=True)

    def __init__(
        self,
        kappa=(500.0, 300.0, 1500.0),
        eta=(2.0, 1.0, 1.0),
        iota=(3, 5),
        tau=1e-4,
        vlimit=jnp.inf,
        z_eps=1e-9,
        g_floor=0.05,
        label: str = "bsc",
    ):
        self.label = str(label)
        self.kappa, n = step_gains(kappa)
        self.eta = vec(eta, n, "eta")
        self.tau, self.vlimit, self.z_eps = filter_gains(n, tau, vlimit, z_eps)
        self.g_floor = jnp.asarray(g_floor, dtype=jnp.float64)
        self.iota_pq = parse_iota(iota)

    def __check_init__(self):
        check_step_gains(self)
        check_filter_gains(self)
        check_positive("g_floor", self.g_floor)

    @property
    def order(self) -> int:
        return int(self.kappa.shape[0])

    @property
    def iota(self) -> float:
        p, q = self.iota_pq
        return p / q

    def init(self, plant, reference):
        check_order(self, plant)
        return filter_init(self.order)

    def linear_parts(self, plant, reference) -> dict:
        """Command filters `-chi/tau` and compensation (38) `-kappa zeta +- g zeta`
        (true `g_1..g_{n-1}` at the initial state), for `ehsjax.discretize` (`zoh`)."""
        x0 = plant.initial_state()
        g = plant.true_terms(0.0, x0, 1.0)[1]
        return filter_linear_parts(self.kappa, self.tau, g)

    def state_scale(self, plant, reference):
        """Filtered virtual controls `chi_k` like `x_{k+1}`, compensations `zeta_k` like `x_k`
        (sizes from `plant.strict_feedback_scale()`)."""
        return filter_scale(plant.strict_feedback_scale())

    def _law(self, t, x, state, plant, reference):
        xs = plant.to_strict_feedback(x)
        x1d, dx1d, _ = reference(t)
        f, g, d = plant.true_terms(t, x, 1.0)
        _, g_neg, _ = plant.true_terms(t, x, -1.0)
        g_nom = _g_last_nominal(plant, xs)

        def g_last(numer):
            gn = jnp.where(numer >= 0, g[-1], g_neg[-1])
            return jnp.maximum(gn, self.g_floor * g_nom)

        return command_filtered_backstepping(
            xs, x1d, dx1d, f + d, g, g_last, state["chi"], state["zeta"],
            self.kappa, self.eta, self.iota, self.z_eps, self.tau, self.vlimit,
        )

    def __call__(self, t, x, state, plant, reference):
        out = self._law(t, x, state, plant, reference)
        return out.u, {"chi": out.chi_dot, "zeta": out.zeta_dot}

    def diagnostics(self, t, x, state, plant, reference) -> dict:
        out = self._law(t, x, state, plant, reference)
        return {"u": out.u, "alpha": out.alpha, "s": out.s, "z": out.z}


def _g_last_nominal(plant, xs):
    # The last known g is the one at nominal conditions (for the EHS: g3 at P1 = P2 = (Ps + Pt)/2).
    return plant.known_g(xs[0], xs)[-1]
