"""One design rule for any plant of class (1): the proposed controller and the
baselines (PID, BSC, ADRC) from the plant, its ranges and two bandwidths."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from .._controller import ADRC, PID, AbstractController, Backstepping, Proposed
from .._core._rbf import GaussianRBF
from .._core._validate import check_integer, check_real, concrete, is_integer
from .._plant._base import check_known_g_on_range, check_plant
from ._linear import linearise

DESIGN_KINDS = ("proposed", "pid", "bsc", "adrc")
"""What [`design`][ehsjax.design] builds."""

# The rule's fixed ratios, each justified on docs/own-plant.md ("The rule, step by step").
OBSERVER_RATIO = 4.0  # default observer bandwidth / loop bandwidth
FILTER_RATIO = 5.0  # command-filter bandwidth 1/tau / observer bandwidth
FINITE_TIME_CROSSOVER = 1e-6  # |z_k| / range_k below which the finite-time term dominates
THETA0_RATIO = 0.1  # theta0_k / (bandwidth * range_k)
ADAPTATION_TIME = 1000.0  # closed-loop time constants for theta_hat to move by theta0 at 1 % error
LEAKAGE_RATIO = 1e-6  # lambda / bandwidth
OMEGA_RATIO = 0.1  # omega_k / bandwidth
VLIMIT_RATIO = 3.0  # virtual-control limits / largest |x_{k+1}| of the range
REFERENCE_RATIO = 5.0  # bandwidth / (2 pi f_max of the reference), at least
PID_PHASE_MARGIN_DEG = 60.0
PID_MAX_LEAD_DEG = 60.0
PID_INTEGRAL_DECADE = 10.0  # Ti * crossover
PID_GAIN_MARGIN = 3.0  # see `design`: the EHS PID breaks at 0.44 of its linearised limit (docs/design_rule.json)


def _ranges(plant, x_range, u_range):
    n = plant.order
    rng = plant.operating_range() if x_range is None else x_range
    if rng is None:
        raise ValueError(f"{type(plant).__name__} states no operating_range(): pass x_range=(lo, hi), each of "
                         f"length {n}, the box of x1..x{n} it is operated in")
    lo, hi = (np.asarray(concrete(jnp.asarray(v, jnp.float64)), dtype=np.float64) for v in rng)
    if lo.shape != (n,) or hi.shape != (n,):
        raise ValueError(f"x_range needs lo and hi of shape ({n},); got {lo.shape} and {hi.shape}")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo < hi)):
        raise ValueError(f"x_range must be finite with lo < hi; got lo={lo.tolist()}, hi={hi.tolist()}")
    urng = plant.input_range() if u_range is None else u_range
    if urng is not None:
        ulo, uhi = (float(v) for v in urng)
        if not (math.isfinite(ulo) and math.isfinite(uhi) and ulo < uhi):
            raise ValueError(f"u_range must be finite with lo < hi; got {urng!r}")
        urng = (ulo, uhi)
    return lo, hi, urng


def _check_design_inputs(plant, lo, hi, bandwidth, reference):
    n = plant.order
    x0 = np.asarray(plant.to_strict_feedback(plant.initial_state()), dtype=np.float64)
    outside = [k + 1 for k in range(n) if not (lo[k] <= x0[k] <= hi[k])]
    if outside:
        raise ValueError(f"the initial state x(0) = {x0.tolist()} lies outside the operating range in "
                         f"x{outside} (lo={lo.tolist()}, hi={hi.tolist()})")
    check_known_g_on_range(plant, (lo, hi))
    if reference is not None:
        rmin, rmax = reference.bounds()
        if rmin < lo[0] or rmax > hi[0]:
            raise ValueError(f"the reference spans [{rmin:.6g}, {rmax:.6g}], outside the operating range of x1 "
                             f"[{lo[0]:.6g}, {hi[0]:.6g}]")
        w_ref = 2.0 * math.pi * float(reference.max_frequency_hz())
        if w_ref * REFERENCE_RATIO > bandwidth:
            raise ValueError(f"the reference's fastest component ({w_ref:.4g} rad/s) is faster than bandwidth "
                             f"{bandwidth:g} rad/s / {REFERENCE_RATIO:g} allows: raise the bandwidth to at least "
                             f"{REFERENCE_RATIO * w_ref:.4g} rad/s or slow the reference")


def _exact_steps(plant) -> set[int]:
    steps = set(plant.exact_steps())
    bad = [k for k in steps if not (is_integer(k) and 1 <= k <= plant.order)]
    if bad:
        raise ValueError(f"{type(plant).__name__}.exact_steps() must give steps in 1..{plant.order}; got {bad}")
    # Step 1 is always treated so: from y alone no observer can tell an unknown f_1 from
    # g_1 x_2, so a disturbance estimate there only biases xhat_2 (see `design`).
    return steps | {1}


def _finite_time_gains(kappa, half):
    iota = 3.0 / 5.0
    return kappa * (FINITE_TIME_CROSSOVER * half) ** (1.0 - iota)


def _observer_coefficients(plant, lo, hi):
    # (s + delta)^n for the NDSO error with the known g at the range's centre:
    # l_k = C(n, k) / (g_1 ... g_{k-1}).
    n = plant.order
    centre = 0.5 * (lo + hi)
    g = np.asarray(plant.known_g(jnp.asarray(centre[0]), jnp.asarray(centre)), dtype=np.float64)
    return [math.comb(n, k) / float(np.prod(g[: k - 1])) for k in range(1, n + 1)]


def _filter_constant(plant, lo, hi, observer_bandwidth):
    # faster than the observer and than the recursion's own oscillation: the couplings
    # g_{k-1} z_k - g_{k-1} z_{k-1} of the error dynamics ring at sqrt(sum g_k^2), k < n
    centre = 0.5 * (lo + hi)
    g = np.asarray(plant.known_g(jnp.asarray(centre[0]), jnp.asarray(centre)), dtype=np.float64)
    ring = float(np.sqrt(np.sum(g[:-1] ** 2)))
    return 1.0 / (FILTER_RATIO * max(observer_bandwidth, ring))


def _limits(lo, hi):
    return VLIMIT_RATIO * np.maximum(np.abs(lo[1:]), np.abs(hi[1:]))


def _bases(plant, lo, hi, exact, nodes):
    out = []
    half = 0.5 * (hi - lo)
    centre = 0.5 * (lo + hi)
    for k in range(1, plant.order + 1):
        if k in exact:
            out.append(None)
            continue
        inputs = tuple(range(k))
        c = centre[:k, None] + half[:k, None] * np.linspace(-1.0, 1.0, nodes)[None, :]
        out.append(GaussianRBF(inputs, c, 1.0 / (nodes - 1), scale=half[:k]))
    return tuple(out)


def _proposed(plant, lo, hi, bandwidth, observer_bandwidth, nodes, label):
    n = plant.order
    exact = _exact_steps(plant)
    half = 0.5 * (hi - lo)
    unknown = np.array([0.0 if k in exact else 1.0 for k in range(1, n + 1)])
    kappa = np.full(n, bandwidth)
    theta0 = unknown * THETA0_RATIO * bandwidth * half
    # 0.5 gamma (0.01 r_k) = theta0_k w_c / ADAPTATION_TIME: theta_hat moves by theta0 in that many time constants
    gamma = unknown * 2.0 * theta0 * bandwidth / (ADAPTATION_TIME * 0.01 * half)
    return Proposed(
        kappa=kappa,
        eta=_finite_time_gains(kappa, half),
        gamma=gamma,
        lam=unknown * LEAKAGE_RATIO * bandwidth,
        theta0=theta0,
        omega=unknown * max(OMEGA_RATIO * bandwidth, 4.0),
        l_coeff=_observer_coefficients(plant, lo, hi),
        delta=observer_bandwidth,
        sigma=1.0,
        bases=_bases(plant, lo, hi, exact, nodes),
        iota=(3, 5),
        tau=_filter_constant(plant, lo, hi, observer_bandwidth),
        vlimit=_limits(lo, hi),
        z_eps=1e-9 * half,
        model=plant,
        label=label,
    )


def _pid(plant, bandwidth, label):
    lin = linearise(plant)
    pm = math.radians(PID_PHASE_MARGIN_DEG)
    lead = math.radians(PID_MAX_LEAD_DEG)
    ws = np.geomspace(bandwidth * 1e-4, bandwidth, 161)
    Gs = lin.frequency_response(ws)
    phase = np.unwrap(np.angle(Gs))  # continuous from the lowest frequency
    phase -= 2.0 * math.pi * np.round((phase[0] - np.angle(Gs[0])) / (2.0 * math.pi))
    for w, G, ph in zip(ws[::-1], Gs[::-1], phase[::-1], strict=True):
        if abs(G) == 0.0:
            continue
        # phase the PID must add at w for the phase margin; the integral's corner sits a
        # decade below the crossover (Ti = 10 / w) and the derivative gives the rest
        need = (-math.pi + pm) - float(ph)
        if need > lead:
            continue
        Ti = PID_INTEGRAL_DECADE / w
        Td = max(0.0, (math.tan(need) + 1.0 / (w * Ti)) / w) if need > -math.pi / 2 else 0.0
        Kp = 1.0 / (abs(G) * abs(complex(1.0, w * Td - 1.0 / (w * Ti))))
        Ki, Kd = Kp / Ti, Kp * Td
        if _pid_stable(lin, Kp, Ki, Kd) and _pid_stable(lin, *(PID_GAIN_MARGIN * k for k in (Kp, Ki, Kd))):
            return PID(Kp, Ki, Kd, label=label), float(w)
    raise ValueError(f"no PID crossover at or below {bandwidth:g} rad/s gives a stable linearised loop with "
                     f"{PID_PHASE_MARGIN_DEG:g} degrees of phase margin and a gain margin of {PID_GAIN_MARGIN:g} "
                     f"for {type(plant).__name__}")


def _pid_stable(lin, Kp, Ki, Kd) -> bool:
    # u = Kp e + Ki q + Kd e', q' = e, e = -dy (the ideal derivative reads C A dx)
    A, B, C = lin.A, lin.B, lin.C
    K = -(Kp * C + Kd * C @ A)
    top = np.concatenate([A + B @ K, Ki * B], axis=1)
    bottom = np.concatenate([-C, np.zeros((1, 1))], axis=1)
    eig = np.linalg.eigvals(np.concatenate([top, bottom], axis=0))
    # modes the output cannot see (e.g. a pressure level) may sit on the imaginary axis
    return bool(np.all(eig.real < 1e-9 * max(1.0, float(np.max(np.abs(eig))))))


def design(plant, kind: str = "proposed", *, bandwidth: float, observer_bandwidth: float | None = None,
           x_range=None, u_range=None, reference=None, nodes: int = 7,
           label: str | None = None) -> AbstractController:
    """A controller for any plant of class (1), by one rule, from two intent-level knobs.

    **Arguments:**

    - `plant`: an [`AbstractPlant`][ehsjax.AbstractPlant] (the nominal model the
      controller may know: its `known_g`, ranges and scales).
    - `kind`: `"proposed"` (the paper's observer-based RBFNN controller), `"pid"`,
      `"bsc"` (full-state model-based backstepping) or `"adrc"`.
    - `bandwidth`: the closed-loop bandwidth `w_c` [rad/s].
    - `observer_bandwidth`: `w_o` [rad/s] of the NDSO (and ADRC's ESO); default `4 w_c`.
    - `x_range`: `(lo, hi)` of the coordinates `x1..xn` the plant is operated in;
      default `plant.operating_range()`.
    - `u_range`: `(lo, hi)` of the input; default `plant.input_range()` (checked
      to be a finite interval; the rule neither uses nor enforces it: its designs
      do not saturate the input).
    - `reference`: optional; when given, it is checked against the range and the
      bandwidth (its fastest component must be at least 5 times slower than `w_c`).
    - `nodes`: RBF nodes per step (default 7).
    - `label`: the name results and figures give it (default `"<kind> (design rule)"`).

    **The rule**, each gain with the reason and the measurement behind it:
    [Your own plant](own-plant.md#the-rule-step-by-step); its ratios are the
    constants at the top of this module.

    **Returns:** the controller (a `Proposed`, `PID`, `Backstepping` or `ADRC`).

    Refused before anything is built (ValueError naming the value): a known `g_k`
    zero, negative or non-finite anywhere on the range, ranges that do not contain
    the initial state or the reference, a reference too fast for `w_c`, bandwidths
    that are not positive or an observer not faster than the loop.
    """
    if kind not in DESIGN_KINDS:
        raise ValueError(f"unknown design kind {kind!r}; known: {list(DESIGN_KINDS)}")
    check_plant(plant)
    bandwidth = check_real("bandwidth [rad/s]", bandwidth, lo=0.0, lo_open=True)
    if observer_bandwidth is None:
        observer_bandwidth = OBSERVER_RATIO * bandwidth
    observer_bandwidth = check_real("observer_bandwidth [rad/s]", observer_bandwidth, lo=0.0, lo_open=True)
    if observer_bandwidth <= bandwidth:
        raise ValueError(f"observer_bandwidth {observer_bandwidth:g} rad/s must exceed bandwidth {bandwidth:g} rad/s "
                         "(the observer must be faster than the loop it feeds)")
    nodes = check_integer("nodes", nodes, minimum=2)
    lo, hi, _ = _ranges(plant, x_range, u_range)
    _check_design_inputs(plant, lo, hi, bandwidth, reference)
    label = f"{kind} (design rule)" if label is None else str(label)
    if kind == "proposed":
        return _proposed(plant, lo, hi, bandwidth, observer_bandwidth, nodes, label)
    if kind == "adrc":
        return ADRC(omega_o=observer_bandwidth, omega_c=bandwidth, order=plant.order, model=plant, label=label)
    if kind == "bsc":
        half = 0.5 * (hi - lo)
        kappa = np.full(plant.order, bandwidth)
        return Backstepping(kappa=kappa, eta=_finite_time_gains(kappa, half), iota=(3, 5),
                            tau=_filter_constant(plant, lo, hi, observer_bandwidth),
                            vlimit=_limits(lo, hi), z_eps=1e-9 * half, label=label)
    return _pid(plant, bandwidth, label)[0]
