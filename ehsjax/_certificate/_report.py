"""`certify`: the certificate of Theorem 2 for a controller on a plant, as a `Certificate`.

Reads the controller only through `controller.observer_design()` (and `label`), the
plant only through `plant.g_bounds()` and `plant.order`. Steps: read and validate the
inputs, the margins at `Q = I`, the best `Q` (and rescaling) search, the sigma
identity check, the condition entries, Lemma 3's `C`, (70), (71), the rescaled result.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np

from .._core._json import json_ready
from .._core._observer import observer_matrix
from .._core._result import Result
from .._core._validate import check_real
from ._best_q import search_observer_q
from ._conditions import Margins, checked_margins, controller_design, iota_value
from ._lemma3 import lemma3_report

# --------------------------------------------------------------------------------------
# The result
# --------------------------------------------------------------------------------------


@dataclasses.dataclass
class Certificate(Result):
    """Result of `certify`: margins of (72), best `Q`, `Gamma1, Gamma2, C` of (69),
    `T_c` (70), the bound (71), the rescaled observer condition and every assumption.
    `to_dict()` gives JSON-ready values (non-finite numbers as `None`, see `notes`)."""

    __repr__ = Result.__repr__  # values and units (`summary()`), not the dataclass's shapes

    hurwitz: bool
    eigenvalues: np.ndarray
    conditions: list[dict]
    observer_margin_identity_Q: float
    observer_margin_best_Q: float
    best_Q: np.ndarray | None
    observer_margin_upper_bound: float
    sigma_cancels: dict
    Gamma1: float
    Gamma2: float
    C: float
    Tc_bound: float | None
    W_bound: float | None
    rescaled: dict
    assumptions: list[str]
    all_hold: bool
    iota: float
    lambda0: float
    W0: float
    notes: dict

    def to_dict(self) -> dict[str, Any]:
        """Strict JSON values (`json_ready`): non-finite numbers as `None`, explained in `notes`."""
        doc = {
            "hurwitz": self.hurwitz,
            "eigenvalues": [[float(z.real), float(z.imag)] for z in np.asarray(self.eigenvalues)],
            "conditions": self.conditions,
            "observer_margin_identity_Q": self.observer_margin_identity_Q,
            "observer_margin_best_Q": self.observer_margin_best_Q,
            "best_Q": self.best_Q,
            "observer_margin_upper_bound": self.observer_margin_upper_bound,
            "sigma_cancels": self.sigma_cancels,
            "Gamma1": self.Gamma1,
            "Gamma2": self.Gamma2,
            "C": self.C,
            "Tc_bound": self.Tc_bound,
            "W_bound": self.W_bound,
            "rescaled": self.rescaled,
            "assumptions": list(self.assumptions),
            "all_hold": self.all_hold,
            "iota": self.iota,
            "lambda0": self.lambda0,
            "W0": self.W0,
            "notes": self.notes,
        }
        return json_ready(doc)[0]


# --------------------------------------------------------------------------------------
# Step 1: the inputs
# --------------------------------------------------------------------------------------

_DESIGN_ARRAYS = ("kappa", "eta", "gamma", "lam", "theta0", "omega", "l_coeff", "delta", "sigma")


class _Inputs(NamedTuple):
    """What `certify` reads from the controller and the plant, validated."""

    g: dict  # the design's arrays by name (`_DESIGN_ARRAYS`)
    iota_pq: tuple
    iota: float
    n: int
    g_bar: Any  # plant.g_bounds() as a float64 array
    known: np.ndarray
    lambda0: float
    W0: float

    # Read after `margins` has validated the arrays (so a bad shape gets its message).
    @property
    def sigma(self) -> float:
        return float(self.g["sigma"])

    @property
    def omega_bar(self) -> float:
        return float(np.max(np.asarray(self.g["omega"], float)))

    @property
    def args(self) -> tuple:
        """The positional arguments of `margins` (without `Q_chol`, `known`)."""
        g = self.g
        return (g["kappa"], g["eta"], self.iota_pq, g["gamma"], g["lam"], g["omega"],
                g["l_coeff"], g["delta"], g["sigma"], self.g_bar)


def _order(kappa, plant) -> int:
    if np.ndim(kappa) != 1:
        raise ValueError(f"kappa must be a vector; got shape {np.shape(kappa)}")
    n = int(np.shape(kappa)[0])
    if int(plant.order) != n:
        raise ValueError(
            f"controller order {n} does not match plant order {plant.order}"
        )
    return n


def _initial_W(W0) -> tuple[float, list[str]]:
    if W0 is None:
        return 1.0, ["ASSUMED W_n(t0) = 1 (placeholder; pass W0 for the actual initial value)"]
    W0 = check_real("W0", W0, lo=0.0)
    return W0, []


def _read_inputs(controller, plant, lambda0, W0) -> tuple[_Inputs, list[str]]:
    """Validated inputs (order against `plant.order`, `iota`, `lambda0`, `W0`) and the
    assumption made for a missing `W0`."""
    d = controller_design(controller)
    g, iota_pq = {k: getattr(d, k) for k in _DESIGN_ARRAYS}, tuple(d.iota_pq)
    iota = iota_value(iota_pq)
    n = _order(g["kappa"], plant)
    g_bar = jnp.asarray(plant.g_bounds(), dtype=jnp.float64)
    lambda0 = check_real("lambda0", lambda0, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
    W0, assumptions = _initial_W(W0)
    return _Inputs(g, iota_pq, iota, n, g_bar, np.asarray(d.known), lambda0, W0), assumptions


# --------------------------------------------------------------------------------------
# Steps 2-3: the observer condition at Q = I and at the best Q
# --------------------------------------------------------------------------------------


def _best_q(m: Margins, inp: _Inputs, optimise_Q, rescale, steps):
    """The search (`None` when `A` is not Hurwitz or nothing is asked) and the best
    unscaled `Q` (`None` without `optimise_Q`); `Q = I` wins a tie broken by rounding."""
    if not (bool(m.hurwitz) and (optimise_Q or rescale)):
        return None, None
    search = search_observer_q(m.A, inp.sigma, inp.iota, inp.omega_bar, steps)
    if not optimise_Q:
        return search, None
    best = dict(search["unscaled"])
    obs_identity = float(m.observer)
    if obs_identity > best["margin"]:  # only by rounding: Q = I is a start
        best.update(margin=obs_identity, Q=np.eye(inp.n), P=np.asarray(m.P))
    return search, best


def _not_hurwitz_note(m: Margins) -> str:
    return (
        "A of (25) is not Hurwitz (max Re eig = "
        f"{float(m.spectral_abscissa):.6g}): no P > 0 solves A^T P + P A = -Q for any Q > 0; "
        "observer margin = -inf (written as null)"
    )


# --------------------------------------------------------------------------------------
# Step 4: sigma is not a separate degree of freedom
# --------------------------------------------------------------------------------------

_SIGMA_NOTE = (
    "e' = (1/sigma) A e + Phi (25): with M = A/sigma (gains l_k/sigma), the margin at "
    "(l, sigma, Q) equals the margin at (l t/sigma, t, Q t/sigma) for every t > 0, so the best-Q "
    "margin depends on sigma only through l_k(delta)/sigma: sigma is not a separate degree of "
    "freedom of (72). It is not neutral at fixed (l_coeff, delta) (it divides the implemented "
    "gains), and at fixed Q the margin depends on sigma (Q = I at sigma is Q = I/sigma at 1)."
)


def _rel_diff(a, b):
    return abs(a - b) / max(abs(a), abs(b), 1e-300)


def _sigma_factors(best, n):
    """Cholesky factors of the `Q`s checked: `I` and the best `Q` (if factorable)."""
    factors = [np.eye(n)]
    if best is not None:
        try:
            factors.append(np.linalg.cholesky(best["Q"]))
        except np.linalg.LinAlgError:  # best Q numerically singular: check at Q = I only
            pass
    return factors


def _sigma_check(inp: _Inputs, best, hurwitz, steps):
    """Observer margin at `(l, sigma, Q)` against `(l t/sigma, t, Q t/sigma)`, `t = 2 sigma`,
    at `Q = I` and the best `Q`, and the best-`Q` margin re-optimised at `t`."""
    if not hurwitz:
        return {"value": None, "max_rel_diff": None, "note": _SIGMA_NOTE + " Not checked: A not Hurwitz."}
    sigma = inp.sigma
    t = 2.0 * sigma
    kappa, eta, iota_pq, gamma, lam, omega, l_coeff, delta, _, g_bar = inp.args
    l2 = jnp.asarray(l_coeff) * t / sigma
    known = jnp.asarray(inp.known)
    diffs = []
    for Qc in _sigma_factors(best, inp.n):
        m1 = checked_margins(kappa, eta, iota_pq, gamma, lam, omega, l_coeff, delta, sigma, g_bar,
                             Q_chol=Qc, known=known)
        m2 = checked_margins(kappa, eta, iota_pq, gamma, lam, omega, l2, delta, t, g_bar,
                             Q_chol=Qc * math.sqrt(t / sigma), known=known)
        diffs.append(_rel_diff(float(m1.observer), float(m2.observer)))
    if best is not None:
        A2 = observer_matrix(l2, jnp.asarray(delta), jnp.asarray(t), jnp.asarray(g_bar))
        b2 = search_observer_q(A2, t, inp.iota, inp.omega_bar, steps)["unscaled"]
        diffs.append(_rel_diff(best["margin"], b2["margin"]))
    mx = max(diffs)
    return {"value": bool(mx <= 1e-6), "max_rel_diff": mx, "t": t, "note": _SIGMA_NOTE}


# --------------------------------------------------------------------------------------
# Step 5: the condition entries, Gamma1 and Lemma 3
# --------------------------------------------------------------------------------------


def _entry(name, k, margin, applicable):
    e = {
        "name": name,
        "k": k + 1,
        "margin": margin,
        "holds": bool(margin > 0),
        "applicable": applicable,
        "note": "",
    }
    if not applicable:
        e["note"] = (
            "step has no unknown part (omega = gamma = lambda = 0, no network): its estimation "
            "error is identically zero; not applicable"
        )
    return e


def _conditions(m: Margins, obs_best, at_best_q, n) -> list[dict]:
    """One entry per condition of (72) and step: omega, lambda, observer, kappa, kappa_iota."""
    applicable = np.asarray(m.applicable)
    hurwitz = bool(m.hurwitz)
    conditions = [_entry("omega", k, float(m.omega[k]), bool(applicable[k])) for k in range(n)]
    conditions += [_entry("lambda", k, float(m.lambda_[k]), bool(applicable[k])) for k in range(n)]
    conditions.append({
        "name": "observer",
        "k": None,
        "margin": obs_best,
        "holds": bool(hurwitz and obs_best > 0),
        "applicable": True,
        "note": ("at the best Q found" if at_best_q else "at Q = I") + ("" if hurwitz else "; A not Hurwitz"),
    })
    conditions += [_entry("kappa", k, float(m.kappa[k]), True) for k in range(n)]
    conditions += [_entry("kappa_iota", k, float(m.kappa_iota[k]), True) for k in range(n)]
    return conditions


def _lemma3_step(m: Margins, conditions, inp: _Inputs, bounds):
    """`Gamma1` (min over the applicable entries, as (69) prints it), `Gamma2`, and
    Lemma 3's `C`, (70), (71) (`lemma3_report`)."""
    return lemma3_report(
        min(c["margin"] for c in conditions if c["applicable"]),
        float(m.Gamma2),
        iota=inp.iota,
        lam=np.asarray(inp.g["lam"], float),
        gamma=np.asarray(inp.g["gamma"], float),
        g_bar=np.asarray(inp.g_bar),
        theta0=inp.g["theta0"],
        applicable=np.asarray(m.applicable),
        bounds=bounds,
        lambda0=inp.lambda0,
        W0=inp.W0,
    )


# --------------------------------------------------------------------------------------
# Steps 6-7: infeasibility, steps without an unknown part, the rescaled result
# --------------------------------------------------------------------------------------


def _infeasibility_note(m: Margins) -> str:
    return (
        "For every Q, gain and sigma: observer margin <= g_{n-1}^2/(2+iota) - K "
        f"= {float(m.observer_upper_bound_structural):.6g} here (Q_nn = -2 sigma g_{{n-1}} P_{{n-1,n}}); "
        "it is negative whenever omega_bar^2 >= 1/(2+iota), and the omega condition needs "
        "omega_k > (7+iota)/2 at each step with an unknown part, so (72) cannot hold as printed "
        "when any step has an unknown part (module docstring)"
    )


def _closing_assumptions(applicable, n) -> list[str]:
    out = ["t0 = 0: Tc_bound is T_c - t0"]
    if any(not a for a in applicable):
        ks = [k + 1 for k in range(n) if not applicable[k]]
        out.append(
            f"step(s) {ks} have no unknown part (omega = gamma = lambda = 0, no network): their "
            "estimation errors are identically zero; their omega/lambda entries are not applicable"
        )
    return out


def _rescale_explanation() -> str:
    return (
        "Diagonal change of state coordinates x_k -> s_k x_k (s_1 = 1, so y = x_1 is unchanged; a "
        "common factor of all s_k leaves S A S^-1 unchanged, so only the ratios s_k/s_{k+1} matter). "
        "Form (1) is kept: x~_k' = s_k f_k + (g_k s_k/s_{k+1}) x~_{k+1} + s_k d_k, i.e. "
        "g_k -> g_k s_k/s_{k+1}, f_k, d_k, phi_k, phi_bar_k -> s_k (.), theta*_k -> s_k^2 theta*_k, "
        "varpi_{k+1} -> s_{k+1} varpi_{k+1}, observer gains l_k -> s_k l_k, omega_k unchanged; "
        "the NDSO (18), (21), (22) in the new coordinates is the same dynamical system (estimates "
        "scale with s_k), and A of (25) becomes S A S^-1 (same eigenvalues). Of (72) only the "
        "observer condition changes: lambda_min(Q)/sigma - (2+iota)||P||^2 for S A S^-1 and "
        "g_bar -> max_k g_k s_k/s_{k+1}. The backstepping design of Section 4 carried out in the "
        "scaled coordinates is a different controller (its coupling terms, eta z^iota, and the "
        "bounds change), so this is a certificate for that design, reported separately; it never "
        "replaces the unscaled verdict."
    )


def _rescaled(m: Margins, inp: _Inputs, search, rescale) -> dict:
    """The best diagonal rescaling's observer margin (reported apart from the verdict)."""
    expl = _rescale_explanation()
    if not rescale:
        return {"done": False, "explanation": expl}
    if not bool(m.hurwitz):
        return {
            "done": False,
            "explanation": expl + " Not searched: A is not Hurwitz (eigenvalues are "
            "invariant under rescaling, so no scaling helps).",
        }
    sigma, iota, omega_bar, n, g = inp.sigma, inp.iota, inp.omega_bar, inp.n, inp.g
    r = search["rescaled"]
    s = r["scaling"]
    l = np.asarray(g["l_coeff"], float) * float(g["delta"]) ** np.arange(1, n + 1)
    a = -float(np.max(np.asarray(m.eigenvalues).real))
    spectral = a**2 / (sigma**2 * (2 + iota))
    ub = (0.0 if omega_bar**2 >= 1.0 / (2.0 + iota) else spectral) - 2 * omega_bar**2 - omega_bar**4
    return {
        "done": True,
        "scaling": s.tolist(),
        "observer_margin": r["margin"],
        "holds": bool(r["margin"] > 0),
        "g_scaled": r["g_scaled"].tolist(),
        "l_scaled": (s * l).tolist(),
        "l_coeff_scaled": (s * np.asarray(g["l_coeff"], float)).tolist(),
        "best_Q_scaled": r["Q"].tolist(),
        "upper_bound_any_scaling": ub,
        "explanation": expl,
    }


# --------------------------------------------------------------------------------------
# certify
# --------------------------------------------------------------------------------------


def certify(
    controller,
    plant,
    *,
    bounds=None,
    lambda0=0.5,
    W0=None,
    optimise_Q=True,
    rescale=True,
    steps: int = 500,
) -> Certificate:
    """Certificate of Theorem 2 for a `Proposed` controller on a plant.

    1. Validates the gains (shapes, order against `plant.order`, finiteness, `iota`),
       `lambda0` in (0, 1) and `W0 >= 0`; raises `ValueError` naming the bad value.
    2. `margins` at `Q = I` (conditions (72), `A` of (25) with `g_bar = plant.g_bounds()`).
    3. With `optimise_Q`, the best `Q` (`best_observer_q`); the `observer` condition
       entry uses the best margin found ((72) asks for some `Q`).
    4. `sigma_cancels`: the observer margin at `(l_coeff, sigma, Q)` equals the one at
       `(l_coeff t/sigma, t, Q t/sigma)`, `t = 2 sigma` (at `Q = I`, the best `Q`, and
       the best `Q` re-optimised); see the docstring of `ehsjax._certificate`.
    5. `Gamma1, Gamma2, C` of (69), `T_c` (70) with `t0 = 0`, the bound (71). The
       unknown bounds `phi_bar` (n), `theta_star` (n), `varpi` (n-1, for
       `varpi_2..varpi_n`) come from `bounds`; missing ones are assumed placeholders,
       each listed in `assumptions`. `W0 = W_n(t0)` defaults to an assumed 1.
    6. With `rescale`, the diagonal state rescaling that maximises the observer
       margin (`rescaled`; never replaces the unscaled verdict).

    Steps with no unknown part (`omega_k = gamma_k = lambda_k = 0` and no network)
    have their `omega`/`lambda` entries marked `applicable: false` and excluded from
    `all_hold` (Hurwitz and every applicable entry holding; see `ehsjax._certificate`).
    """
    inp, assumptions = _read_inputs(controller, plant, lambda0, W0)
    m = checked_margins(*inp.args, known=jnp.asarray(inp.known))
    hurwitz, obs_identity = bool(m.hurwitz), float(m.observer)
    search, best = _best_q(m, inp, optimise_Q, rescale, steps)
    obs_best = obs_identity if best is None else best["margin"]
    notes: dict[str, Any] = {} if hurwitz else {"observer": _not_hurwitz_note(m)}
    sigma_cancels = _sigma_check(inp, best, hurwitz, steps)
    conditions = _conditions(m, obs_best, best is not None, inp.n)
    lemma, lemma_notes, assumed = _lemma3_step(m, conditions, inp, bounds)
    notes.update(lemma_notes, infeasibility=_infeasibility_note(m))
    return Certificate(
        hurwitz=hurwitz,
        eigenvalues=np.asarray(m.eigenvalues),
        conditions=conditions,
        observer_margin_identity_Q=obs_identity,
        observer_margin_best_Q=obs_best,
        best_Q=None if best is None else best["Q"],
        observer_margin_upper_bound=float(m.observer_upper_bound),
        sigma_cancels=sigma_cancels,
        **lemma,
        rescaled=_rescaled(m, inp, search, rescale),
        assumptions=assumptions + assumed + _closing_assumptions(np.asarray(m.applicable), inp.n),
        all_hold=bool(hurwitz and all(c["holds"] for c in conditions if c["applicable"])),
        iota=inp.iota,
        lambda0=inp.lambda0,
        W0=inp.W0,
        notes=notes,
    )
