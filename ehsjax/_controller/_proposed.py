"""The paper's observer-based RBFNN finite-time output-feedback controller (Sections 3-4)."""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._core._filter import command_filtered_backstepping
from .._core._math import parse_iota
from .._core._observer import NDSODesign, NDSOState, ndso_rhs, observer_gains, observer_matrix, phi_hat
from .._core._rbf import GaussianRBF, positive_part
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


class Proposed(AbstractController):
    """Observer-based norm-estimation RBFNN command-filtered finite-time backstepping.

    Information: the output `y = x1`, the reference, and the `g_k` the plant
    declares known (`known_g`; for the EHS `g1 = 1`, `g2 = 1/m` and `g3` at
    nominal pressures `P1 = P2 = (Ps + Pt)/2`, the mismatch going to the lumped
    disturbance `phi_3`). They are taken from `model` (the nominal plant the
    controller was designed for) when it is set, else from the simulated plant;
    `ehsjax.make_controller` sets it, so that perturbing the simulated plant (a
    sweep, a Monte Carlo run) does not also inform the controller.

    Internal states, for order n:

    - NDSO (18), (21): `xhat` (n), `eps_hat` (n); `phi_hat = eps_hat + omega xhat` (22);
    - norm estimates `theta_hat` (n), adaptive laws (42), (49), (57):
      `theta_hat' = 0.5 gamma z phi^T phi - lambda theta_hat`;
    - command filters (8): `chi` (n-1); compensation (38): `zeta` (n).

    The law at each step is the recursion in `ehsjax._core._filter` with drift
    `0.5 theta_hat_k phi_k^T phi_k + (l_k/sigma)(y - xhat_1) + phi_hat_k`.

    Choices the paper leaves open, stated:

    - (18), (21) are written with `theta*`; only `theta_hat` can be implemented.
    - `theta_hat >= 0` (it estimates a squared norm; Fig. 7 shows it non-negative):
      with `project_theta=True` the update is set to zero when `theta_hat <= 0` and
      the update is negative. With `False`, the law is exactly as printed.
    - A step with no unknown part (the EHS's step 1: `f1 = 0`, `g1 = 1`) is
      configured with no basis (`bases[k] = None`, so `phi^T phi = 0`) and
      `omega_k = 0` (so `phi_hat_k` stays at its initial value 0).
    - Initial states: `xhat = (y(0), 0, ..., 0)`, `phi_hat = 0`, `chi = 0`,
      `zeta = 0` (as (38) states), `theta_hat = theta0`.
    - `vlimit`: magnitude limits on the virtual controls before the filters; `inf`
      (the paper's design) by default. See `proposed_limited`.

    `adaptive_law="weights"` replaces the norm estimation by the conventional
    RBFNN: every weight `Xi_hat_k` adapted (`Xi_hat_k' = gamma_k z_k phi_k -
    lambda_k Xi_hat_k`, 14 weights for the EHS instead of 2 norms) and the network
    term `Xi_hat_k^T phi_k` used where the norm law uses `0.5 theta_hat_k phi^T phi`.
    Initial weights all equal, `sqrt(theta0_k / N_k)`, so `||Xi_hat_k(0)||^2 = theta0_k`.
    """

    name: ClassVar[str] = "proposed"
    vector_gains: ClassVar[tuple[str, ...]] = (
        "kappa", "eta", "gamma", "lam", "theta0", "omega", "l_coeff", "tau", "vlimit", "z_eps",
    )
    has_iota: ClassVar[bool] = True
    scalar_gains: ClassVar[tuple[str, ...]] = ("delta", "sigma")
    gain_alias: ClassVar[dict[str, str]] = {"lam": "lambda"}

    kappa: Float[Array, " n"]
    eta: Float[Array, " n"]
    gamma: Float[Array, " n"]
    lam: Float[Array, " n"]
    theta0: Float[Array, " n"]
    omega: Float[Array, " n"]
    l_coeff: Float[Array, " n"]
    delta: Float[Array, ""]
    sigma: Float[Array, ""]
    tau: Float[Array, " n_minus_1"]
    vlimit: Float[Array, " n_minus_1"]
    z_eps: Float[Array, " n"]
    bases: tuple[GaussianRBF | None, ...]
    iota_pq: tuple[int, int] = eqx.field(static=True)
    project_theta: bool = eqx.field(static=True)
    adaptive_law: str = eqx.field(static=True)
    model: object = None

    def __init__(
        self,
        kappa,
        eta,
        gamma,
        lam,
        theta0,
        omega,
        l_coeff,
        delta,
        sigma,
        bases,
        iota=(3, 5),
        tau=1e-4,
        vlimit=jnp.inf,
        z_eps=1e-9,
        project_theta=True,
        adaptive_law="norm",
        model=None,
        label: str = "proposed",
    ):
        self.label = str(label)
        self.kappa, n = step_gains(kappa)
        self.eta = vec(eta, n, "eta")
        self.gamma = vec(gamma, n, "gamma")
        self.lam = vec(lam, n, "lambda")
        self.theta0 = vec(theta0, n, "theta0")
        self.omega = vec(omega, n, "omega")
        self.l_coeff = vec(l_coeff, n, "l_coeff (observer gain coefficients)")
        self.delta = jnp.asarray(delta, dtype=jnp.float64)
        self.sigma = jnp.asarray(sigma, dtype=jnp.float64)
        self.tau, self.vlimit, self.z_eps = filter_gains(n, tau, vlimit, z_eps)
        bases = tuple(bases)
        if len(bases) != n:
            raise ValueError(f"need one basis (or None) per step: {n}; got {len(bases)}")
        self.bases = bases
        self.iota_pq = parse_iota(iota)
        self.project_theta = bool(project_theta)
        if adaptive_law not in ("norm", "weights"):
            raise ValueError(f"adaptive_law must be 'norm' or 'weights'; got {adaptive_law!r}")
        self.adaptive_law = adaptive_law
        self.model = model

    def __check_init__(self):
        n = self.order
        check_step_gains(self)
        check_positive("gamma (learning rate)", self.gamma, allow_zero=True)
        check_positive("lambda (leakage)", self.lam, allow_zero=True)
        check_positive("theta0 (initial norm estimate)", self.theta0, allow_zero=True)
        check_positive("omega (disturbance observer gain)", self.omega, allow_zero=True)
        check_positive("l_coeff (observer gain coefficients)", self.l_coeff)
        check_positive("delta (observer bandwidth)", self.delta)
        check_positive("sigma", self.sigma)
        check_filter_gains(self)
        for k, b in enumerate(self.bases):
            if b is not None and max(b.inputs) >= n:
                raise ValueError(
                    f"basis of step {k + 1} reads input index {max(b.inputs)} but the order is {n}"
                )
        _check_hurwitz(self)

    @property
    def order(self) -> int:
        return int(self.kappa.shape[0])

    @property
    def iota(self) -> float:
        p, q = self.iota_pq
        return p / q

    estimates_state: ClassVar[bool] = True

    def observer_design(self) -> NDSODesign:
        known = (self.omega == 0) & (self.gamma == 0) & (self.lam == 0)
        known = known & jnp.asarray([b is None for b in self.bases])
        return NDSODesign(self.kappa, self.eta, tuple(self.iota_pq), self.gamma, self.lam, self.theta0,
                          self.omega, self.l_coeff, self.delta, self.sigma, known)

    def held_rates(self, t, x_meas, state, u_held, plant, reference):
        """Between samples the NDSO is driven by the applied `u_held`, not by the `u`
        this law gives at `(t, x_meas, state)`: in (18), (21) `u` enters only through
        `g_n u` in the last channel, so `xhat_n' += g_n (u_held - u)` and
        `eps_hat_n' -= omega_n g_n (u_held - u)` (with the known `g_n` this controller uses)."""
        u_int, dcs = self(t, x_meas, state, plant, reference)
        y = plant.to_strict_feedback(x_meas)[0]
        g_n = (plant if self.model is None else self.model).known_g(y, state["ndso"].xhat)[-1]
        delta = g_n * (u_held - u_int)
        nd = dcs["ndso"]
        nd = NDSOState(nd.xhat.at[-1].add(delta), nd.eps_hat.at[-1].add(-self.omega[-1] * delta))
        return {**dcs, "ndso": nd}

    def observer_gains(self):
        """`l_k(delta) / sigma`."""
        return observer_gains(self.l_coeff, self.delta, self.sigma)

    reads_output_only: ClassVar[bool] = True

    def linear_parts(self, plant, reference) -> dict:
        """The parts linear in their own state (for `ehsjax.discretize`, method `zoh`):
        the NDSO (18), (21) in `(xhat, eps_hat)` (chain `g_k xhat_{k+1}` with the known
        `g` at the initial output, innovation `-(l_k/sigma) xhat_1`, the `omega` terms),
        the command filters `-chi/tau`, the compensation (38) `-kappa zeta +- g zeta`,
        the leakage `-lambda theta_hat` (and `-lambda Xi_hat` for `adaptive_law="weights"`)."""
        n = self.order
        y0 = plant.to_strict_feedback(plant.initial_state())[0]
        xhat0 = jnp.zeros(n).at[0].set(y0)
        g = (plant if self.model is None else self.model).known_g(y0, xhat0)
        chain = jnp.diag(g[:-1], k=1)
        Lfirst = jnp.zeros((n, n)).at[:, 0].set(self.observer_gains())
        W = jnp.diag(self.omega)
        I = jnp.eye(n)
        ndso = jnp.block([[chain - Lfirst + W, I], [-W @ (chain + W), -W]])
        out = {"ndso": ndso, **filter_linear_parts(self.kappa, self.tau, g), "theta": -jnp.diag(self.lam)}
        if self.adaptive_law == "weights":
            lam = jnp.concatenate([jnp.full((0 if b is None else b.n_nodes,), self.lam[k])
                                   for k, b in enumerate(self.bases)])
            out["weights"] = -jnp.diag(lam)
        return out

    def init(self, plant, reference):
        check_order(self, plant)
        n = self.order
        y0 = plant.to_strict_feedback(plant.initial_state())[0]
        xhat = jnp.zeros(n).at[0].set(y0)
        state = {"ndso": NDSOState(xhat, -self.omega * xhat), "theta": self.theta0, **filter_init(n)}
        if self.adaptive_law == "weights":
            state["weights"] = tuple(
                jnp.zeros(0) if b is None else jnp.full((b.n_nodes,), jnp.sqrt(self.theta0[k] / b.n_nodes))
                for k, b in enumerate(self.bases)
            )
        return state

    def state_scale(self, plant, reference):
        """`xhat_k`, `zeta_k` like `x_k`; `eps_hat_k` like `max(omega_k, 1) x_k`
        (`eps_hat = phi_hat - omega xhat`); `theta_hat_k` like `theta0_k` (1 where 0);
        `chi_k` like `x_{k+1}`; RBF weights like `sqrt(theta0_k / N_k)`; sizes from
        `plant.strict_feedback_scale()`."""
        sf = plant.strict_feedback_scale()
        theta = jnp.where(self.theta0 > 0, self.theta0, 1.0)
        out = {"ndso": NDSOState(sf, jnp.maximum(self.omega, 1.0) * sf), "theta": theta, **filter_scale(sf)}
        if self.adaptive_law == "weights":
            out["weights"] = tuple(
                jnp.zeros(0) if b is None else jnp.full((b.n_nodes,), jnp.sqrt(theta[k] / b.n_nodes))
                for k, b in enumerate(self.bases)
            )
        return out

    def _phi_sq(self, v):
        return jnp.stack(
            [jnp.zeros(()) if b is None else b.phi_sq(v) for b in self.bases]
        )

    def _law(self, t, x, state, plant, reference):
        y = plant.to_strict_feedback(x)[0]
        ndso = state["ndso"]
        xhat = ndso.xhat
        v = xhat.at[0].set(y)  # network inputs (y, xhat_2, ..., xhat_n), eq. (10)
        x1d, dx1d, _ = reference(t)
        g = (plant if self.model is None else self.model).known_g(y, xhat)
        if self.adaptive_law == "weights":
            phis = [None if b is None else b(v) for b in self.bases]
            phisq = jnp.stack([jnp.zeros(()) if p is None else jnp.dot(p, p) for p in phis])
            pp = jnp.stack([jnp.zeros(()) if p is None else jnp.dot(w, p)
                            for p, w in zip(phis, state["weights"], strict=True)])
        else:
            phis = None
            phisq = self._phi_sq(v)
            pp = positive_part(state["theta"], phisq)
        gains = self.observer_gains()
        ph = phi_hat(ndso, self.omega)
        drift = pp + gains * (y - xhat[0]) + ph
        out = command_filtered_backstepping(
            v, x1d, dx1d, drift, g, lambda numer: g[-1], state["chi"], state["zeta"],
            self.kappa, self.eta, self.iota, self.z_eps, self.tau, self.vlimit,
        )
        return out, y, g, pp, phisq, gains, ph, phis

    def __call__(self, t, x, state, plant, reference):
        out, y, g, pp, phisq, gains, _, phis = self._law(t, x, state, plant, reference)
        dndso = ndso_rhs(state["ndso"], y, out.u, pp, g, gains, self.omega)
        theta = state["theta"]
        rate = 0.5 * self.gamma * out.z * phisq - self.lam * theta
        if self.project_theta:
            rate = jnp.where((theta <= 0) & (rate < 0), 0.0, rate)
        dstate = {"ndso": dndso, "theta": rate, "chi": out.chi_dot, "zeta": out.zeta_dot}
        if self.adaptive_law == "weights":
            dstate["theta"] = jnp.zeros_like(theta)
            dstate["weights"] = tuple(
                jnp.zeros(0) if p is None else self.gamma[k] * out.z[k] * p - self.lam[k] * state["weights"][k]
                for k, p in enumerate(phis)
            )
        return out.u, dstate

    def diagnostics(self, t, x, state, plant, reference) -> dict:
        out, y, g, pp, phisq, gains, ph, _ = self._law(t, x, state, plant, reference)
        return {
            "u": out.u,
            "xhat": state["ndso"].xhat,
            "theta_hat": state["theta"],
            "phi_hat": ph,
            "positive_part": pp,
            "alpha": out.alpha,
            "s": out.s,
            "z": out.z,
        }


# One compiled program per order instead of its operations compiled one by one on their
# first use.
_observer_matrix_compiled = jax.jit(observer_matrix)


def _check_hurwitz(c: Proposed):
    import numpy as np

    from .._core._validate import concrete

    l_coeff, delta, sigma = concrete(c.l_coeff), concrete(c.delta), concrete(c.sigma)
    if l_coeff is None or delta is None or sigma is None:
        return
    # Structure of (25) with unit g: Hurwitz iff s^n + l1 s^(n-1) + ... + ln is.
    A = np.asarray(_observer_matrix_compiled(jnp.asarray(l_coeff), jnp.asarray(delta), jnp.asarray(sigma),
                                             jnp.ones(len(l_coeff) - 1)))
    eig = np.linalg.eigvals(A)
    if not np.all(eig.real < 0):
        raise ValueError(
            f"observer matrix A of (25) with l_coeff={l_coeff.tolist()}, delta={float(delta)} is not "
            f"Hurwitz (eigenvalues {np.round(eig, 6).tolist()}); the NDSO would diverge"
        )
