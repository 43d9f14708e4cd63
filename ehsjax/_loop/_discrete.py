"""A digital controller: any controller of the package as a pure discrete-time step.

[`discretize`][ehsjax.discretize] turns a controller (with the plant model and the
reference it is designed for) into a [`DigitalController`][ehsjax.DigitalController]
for a sample period `Ts`:

- `init() -> c_0`, the internal state at `t_0 = 0` (a pytree: the controller's own
  state plus `u_applied`, the input the actuator applies over the current sample);
- `step(c_k, y_k, k) -> (u_k, c_{k+1})`, pure: jit-, vmap- and grad-able, with every
  number it needs (gains, RBF centres and widths, NDSO design, filter constants,
  nominal model, reference, the discretisation matrices) inside the object.

**Measurement `y_k`.** For the output-feedback controllers (those declaring
`reads_output_only`: the proposed variants, ADRC) `y_k` is the measured output
`y(t_k)` (a scalar, the plant's physical state 0, in its unit); for the others (the
PID reads the velocity, the BSC the full state, a user's controller by default)
`y_k` is the measured physical state vector, of which the output is entry 0.

**Step** at `t_k = k Ts`: `u_k` is the controller's law at `(t_k, y_k, c_k)`,
clipped to `[-u_limit, u_limit]` when a limit is given; the rates of the internal
states are those of `held_rates` with the input the actuator applies over
`[t_k, t_{k+1})`: `u_k` itself (`delay=0`) or the previous sample's `u_{k-1}`
(`delay=1`, a one-sample computation delay; `u_{-1} = 0`), so that an observer is
driven by the input the plant actually receives. Then the update is

    c_{k+1} = c_k + Gamma f_k,      f_k = the rates at (t_k, y_k, c_k, applied input),

per state block, with

- **`method="euler"`** (forward Euler): `Gamma = Ts I` for every block;
- **`method="zoh"`** (exact zero-order hold of the linear parts): for each block
  the controller declares linear in its own state (`linear_parts`: rate `A c + r`,
  `A` constant), `Gamma = int_0^Ts exp(A s) ds`, computed once when the object is
  built (one matrix exponential of `[[A, I], [0, 0]] Ts`). Because
  `exp(A Ts) = I + Gamma A`, this is `c_{k+1} = exp(A Ts) c_k + Gamma r_k`: the
  exact solution over the sample when `r` (everything else: nonlinear terms,
  other states, measurement, input) is held at its value at the sample. Blocks
  not declared linear are updated by forward Euler.

What `zoh` treats exactly (A) and what it holds (r), per controller:

| controller | exact (A) | held over the sample (r) |
| --- | --- | --- |
| proposed variants | NDSO (18), (21) in `(xhat, eps_hat)`: chain `g_k xhat_{k+1}` (known `g` at the initial output), innovation `-l_k/sigma xhat_1`, `omega` terms; command filters (8) `-chi/tau`; compensation (38) `-kappa zeta`, `+-g zeta_{k+-1}`; adaptive leakage `-lambda theta_hat` (and `-lambda Xi_hat`) | RBF term `0.5 theta_hat phi^T phi`, `g_n u`, `l y/sigma`, the virtual controls, `gamma z phi^T phi` (the theta projection is kept: a zeroed rate stays zero) |
| ADRC | ESO `z' = (A - beta C) z` | `beta y`, `b0(y) u` |
| BSC | command filters, compensation (true `g_1..g_{n-1}` at the initial state) | virtual controls, model terms |
| PID | the integral (`A = 0`: same as Euler) | `x1d - y` |
| a user's controller | what its `linear_parts` declares (default: nothing, so `zoh` = `euler`) | the rest |
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from .._core._validate import check_integer, check_real
from .._plant._base import plant_reference

METHODS = ("euler", "zoh")


def check_period(Ts) -> float:
    return check_real("sample period Ts [s]", Ts, lo=0.0, lo_open=True, arg="Ts")


def check_method(method) -> str:
    if method not in METHODS:
        raise ValueError(f"discretisation method must be one of {METHODS}; got method={method!r}")
    return method


def check_delay(delay) -> int:
    return check_integer("computation delay [samples]", delay, minimum=0, maximum=1, arg="delay")


def check_u_limit(u_limit):
    if u_limit is None:
        return None
    v = check_real("input limit u_limit (inf: none)", u_limit, lo=0.0, lo_open=True, finite=False, arg="u_limit")
    if math.isnan(v):
        raise ValueError(f"input limit u_limit must be > 0 (inf: none); got u_limit={u_limit!r}")
    return v


def _balance(M, sweeps: int = 40):
    """Diagonal `d` (powers of 2) making `D^-1 M D` balanced (row and column norms
    alike, off the diagonal); observer matrices with gains spanning 13 decades
    otherwise overflow the scaling-and-squaring of `expm`. No gradient flows
    through `d`: the identity `expm(M) = D expm(D^-1 M D) D^-1` holds for any `d`."""
    M = jax.lax.stop_gradient(jnp.abs(M))
    M = M * (1.0 - jnp.eye(M.shape[0]))
    d = jnp.ones(M.shape[0], jnp.float64)
    for _ in range(sweeps):
        B = M * d[None, :] / d[:, None]
        c = jnp.sum(B, axis=0)
        r = jnp.sum(B, axis=1)
        ok = (c > 0) & (r > 0)
        f = jnp.where(ok, jnp.exp2(jnp.round(0.5 * jnp.log2(jnp.where(ok, r / c, 1.0)))), 1.0)
        d = d * f
    return d


def zoh_gamma(A, Ts):
    """`int_0^Ts exp(A s) ds` from one matrix exponential of `[[A', I], [0, 0]] Ts`,
    `A' = D^-1 A D` balanced (see `_balance`), `Gamma = D Gamma' D^-1`."""
    A = jnp.asarray(A, jnp.float64)
    m = A.shape[0]
    d = _balance(A)
    Ab = A * d[None, :] / d[:, None]
    aug = jnp.zeros((2 * m, 2 * m), jnp.float64).at[:m, :m].set(Ab).at[:m, m:].set(jnp.eye(m))
    G = jax.scipy.linalg.expm(aug * Ts)[:m, m:]
    return G * d[:, None] / d[None, :]


class DigitalController(eqx.Module):
    """A controller as a discrete-time step at a fixed sample period (see
    [`discretize`][ehsjax.discretize] for what each method does).

    - `init() -> c_0`;
    - `step(c, y, k) -> (u, c_next)` (`k` the sample index, `t_k = k Ts`);
    - `flat_step(c_flat, y, k) -> (u, c_flat_next)` on the state as one float64 vector
      (`ravel_state` / `unravel_state` convert), what the exports use.

    The fields are pytree leaves (gains, model, reference, `Gamma`), so a
    `DigitalController` can be vmapped over and differentiated through; `Ts`,
    `Ts` is a float64 scalar leaf; `method`, `delay`, the measurement kind and the
    block layout are static.
    """

    controller: object
    plant: object
    reference: object
    gammas: dict
    u_limit: object
    x_template: object
    Ts: object  # float64 scalar [s] (a leaf: a batch may hold one per lane)
    method: str = eqx.field(static=True)
    delay: int = eqx.field(static=True)
    output_only: bool = eqx.field(static=True)

    @property
    def n_inputs(self) -> int:
        return 1 if self.output_only else int(np.shape(self.x_template)[0])

    def init(self):
        c = self.controller.init(self.plant, self.reference)
        return {"controller": c, "u_applied": jnp.zeros((), jnp.float64)}

    def measured_state(self, y):
        """The physical state vector the controller's law is handed for measurement `y`."""
        y = jnp.asarray(y, jnp.float64)
        if self.output_only:
            return self.x_template.at[0].set(jnp.reshape(y, ()))
        return jnp.reshape(y, jnp.shape(self.x_template))

    def step(self, c, y, k):
        t = jnp.asarray(k, jnp.float64) * self.Ts
        x = self.measured_state(y)
        cs = c["controller"]
        ctrl, plant, ref = self.controller, self.plant, self.reference
        u, rates = ctrl(t, x, cs, plant, ref)
        if self.u_limit is not None:
            u = jnp.clip(u, -self.u_limit, self.u_limit)
        applied = u if self.delay == 0 else c["u_applied"]
        if self.delay == 1 or self.u_limit is not None:
            rates = ctrl.held_rates(t, x, cs, applied, plant, ref)
        new = {}
        for key, val in cs.items():
            if key in self.gammas:
                flat, unravel = ravel_pytree(val)
                new[key] = unravel(flat + self.gammas[key] @ ravel_pytree(rates[key])[0])
            else:
                new[key] = jax.tree_util.tree_map(lambda a, d: a + self.Ts * d, val, rates[key])
        return u, {"controller": new, "u_applied": jnp.asarray(u, jnp.float64)}

    # ---- the state as one vector ---------------------------------------------------
    def ravel_state(self, c):
        return ravel_pytree(c)[0]

    def unravel_state(self, flat):
        return ravel_pytree(self.init())[1](flat)

    def flat_step(self, c_flat, y, k):
        u, c_next = self.step(self.unravel_state(c_flat), y, k)
        return u, ravel_pytree(c_next)[0]

    def describe(self) -> dict:
        """JSON-ready summary of the design."""
        return {
            "controller": self.controller.display_name(), "gains": self.controller.gains(),
            "plant_model": type(self.plant).__name__, "plant_parameters": self.plant.parameters(),
            "Ts": float(self.Ts), "method": self.method, "delay_samples": self.delay,
            "u_limit": None if self.u_limit is None else float(self.u_limit),
            "measurement": "output y (scalar)" if self.output_only else f"physical state ({self.n_inputs})",
            "exact_blocks": sorted(self.gammas) if self.method == "zoh" else [],
            "state_size": int(self.ravel_state(self.init()).shape[0]),
        }


def discretize(controller, plant, reference=None, Ts: float = 1e-3, *, method: str = "zoh", delay: int = 0,
               u_limit=None, exact=None) -> DigitalController:
    """A [`DigitalController`][ehsjax.DigitalController] for `controller` at sample period `Ts` [s].

    `plant` is the model the controller is built against (its output map, its known
    `g_k`, for the BSC its exact model), `reference` the reference it tracks
    (default: the paper's). `method` is `"euler"` (forward Euler of every internal
    state, the same update as `simulate_sampled(..., controller_update="euler")`)
    or `"zoh"` (exact zero-order hold of every part the controller declares linear
    in its own state, the rest held over the sample); `delay` 0 or 1 sample of
    computation delay (with 1 the controller's rates use the previous sample's
    output, the one the actuator applies); `u_limit` clips `u_k` to
    `[-u_limit, u_limit]` (the clipped value drives the observer). See the module
    documentation of `ehsjax._loop._discrete` for the table of what each method
    treats exactly and what it holds. `exact` (with `zoh`): the names of the
    declared linear blocks to treat exactly (default: all of them); the others are
    updated by forward Euler, e.g. `exact=("chi", "zeta", "theta")` keeps the
    proposed controller's NDSO on Euler.
    """
    Ts = check_period(Ts)
    method = check_method(method)
    delay = check_delay(delay)
    u_limit = check_u_limit(u_limit)
    reference = plant_reference(plant, reference)
    state0 = controller.init(plant, reference)
    if not isinstance(state0, dict):
        raise ValueError(f"controller {controller.display_name()!r}: init must return a dict of states; got "
                         f"{type(state0).__name__}")
    gammas = {}
    if method == "zoh":
        parts = controller.linear_parts(plant, reference)
        if exact is not None:
            unknown = [k for k in exact if k not in parts]
            if unknown:
                raise ValueError(f"exact={tuple(exact)!r} names block(s) {unknown} that {controller.display_name()!r} "
                                 f"does not declare linear (declared: {sorted(parts)})")
            parts = {k: parts[k] for k in exact}
        for key, A in parts.items():
            if key not in state0:
                raise ValueError(f"linear_parts of {controller.display_name()!r} names state {key!r}, which init "
                                 f"does not return (states: {sorted(state0)})")
            m = int(ravel_pytree(state0[key])[0].shape[0])
            A = jnp.asarray(A, jnp.float64)
            if A.shape != (m, m):
                raise ValueError(f"linear_parts[{key!r}] of {controller.display_name()!r} must be {m}x{m}; got "
                                 f"shape {A.shape}")
            gammas[key] = zoh_gamma(A, Ts)
    return DigitalController(
        controller, plant, reference, gammas, None if u_limit in (None, math.inf) else jnp.asarray(u_limit),
        jnp.asarray(plant.initial_state(), jnp.float64), jnp.asarray(Ts, jnp.float64), method, delay, bool(controller.reads_output_only),
    )
