"""Lemma 3 applied to (69): the constant `C`, the settling time (70), the bound (71).

Pure numpy/`math` on concrete values (after the margins); the unknown bounds
`phi_bar`, `theta_star`, `varpi` of `C` come from the caller or are assumed
placeholders, each assumption written out.
"""

from __future__ import annotations

import math

import numpy as np

_BOUND_KEYS = ("phi_bar", "theta_star", "varpi")


def constant_C(
    iota, lam, gamma, g_bar, phi_bar, theta_star, varpi, applicable
) -> float:
    """`C` of (69).

    `C = 1/2 sum phi_bar_k^2 + sum lambda_k theta*_k^2/(2 gamma_k) + sum_{k<n} g_k varpi_{k+1}
    + sum lambda_k (1 - iota)/(4 gamma_k) + (2n+1)(1 - iota)/2`, the `lambda/gamma` terms
    over steps with an adaptive law (non-applicable steps excluded; an applicable
    step with `gamma_k = 0 < lambda_k` makes `C` infinite).
    """
    lam, gamma = np.asarray(lam, float), np.asarray(gamma, float)
    app = np.asarray(applicable, bool)
    n = lam.shape[0]
    phi_bar, theta_star, varpi = (
        np.asarray(x, float) for x in (phi_bar, theta_star, varpi)
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        t_theta = np.where(
            gamma > 0,
            lam * theta_star**2 / (2 * np.where(gamma > 0, gamma, 1.0)),
            np.where(lam > 0, np.inf, 0.0),
        )
        t_leak = np.where(
            gamma > 0,
            lam * (1 - iota) / (4 * np.where(gamma > 0, gamma, 1.0)),
            np.where(lam > 0, np.inf, 0.0),
        )
    t_theta = np.where(app, t_theta, 0.0)
    t_leak = np.where(app, t_leak, 0.0)
    return float(
        0.5 * np.sum(np.where(app, phi_bar, 0.0) ** 2)
        + np.sum(t_theta)
        + np.sum(np.asarray(g_bar, float) * varpi)
        + np.sum(t_leak)
        + (2 * n + 1) * (1 - iota) / 2
    )


def settling_time_bound(gamma1, gamma2, iota, lambda0, W0) -> tuple[float | None, str]:
    """`T_c - t0` of (70) (Lemma 3 (6) with `beta = (iota+1)/2`), or `None` with the reason."""
    if not (gamma1 > 0 and math.isfinite(gamma1)):
        return (
            None,
            f"Gamma1 = {gamma1:.6g} <= 0 (or not finite): Lemma 3 does not apply, no T_c",
        )
    if not (gamma2 > 0 and math.isfinite(gamma2)):
        return (
            None,
            f"Gamma2 = {gamma2:.6g} <= 0 (or not finite): Lemma 3 does not apply, no T_c",
        )
    one_b = (1.0 - iota) / 2.0
    w = W0**one_b
    t1 = math.log((lambda0 * gamma1 * w + gamma2) / gamma2) / (lambda0 * gamma1 * one_b)
    t2 = math.log((gamma1 * w + lambda0 * gamma2) / (lambda0 * gamma2)) / (
        gamma1 * one_b
    )
    return max(t1, t2), "T_c - t0 from (70)"


def ultimate_bound(gamma1, gamma2, C, iota, lambda0) -> tuple[float | None, str]:
    """`min{C/((1-lambda0) Gamma1), (C/((1-lambda0) Gamma2))^(2/(iota+1))}` of (71), or `None`."""
    if not (gamma1 > 0 and math.isfinite(gamma1)):
        return None, f"Gamma1 = {gamma1:.6g} <= 0 (or not finite): (71) does not apply"
    if not (gamma2 > 0 and math.isfinite(gamma2)):
        return None, f"Gamma2 = {gamma2:.6g} <= 0 (or not finite): (71) does not apply"
    if not math.isfinite(C):
        return None, f"C = {C} is not finite: (71) gives no bound"
    b1 = C / ((1 - lambda0) * gamma1)
    b2 = (C / ((1 - lambda0) * gamma2)) ** (2.0 / (iota + 1.0))
    return min(b1, b2), "lim W_n from (71)"


# --------------------------------------------------------------------------------------
# The unknown bounds of C
# --------------------------------------------------------------------------------------


def _given_bounds(bounds, n) -> dict:
    """The bounds the caller gave, validated (a scalar fills its vector)."""
    unknown = set(bounds) - set(_BOUND_KEYS)
    if unknown:
        raise ValueError(
            f"unknown bounds {sorted(unknown)}; known keys: {list(_BOUND_KEYS)}"
        )
    out = {}
    sizes = {"phi_bar": n, "theta_star": n, "varpi": n - 1}
    for key, size in sizes.items():
        if key in bounds:
            a = np.asarray(bounds[key], dtype=float)
            if a.ndim == 0:
                a = np.full(size, float(a))
            if a.shape != (size,):
                raise ValueError(
                    f"bounds[{key!r}] must have {size} entries; got shape {a.shape}"
                )
            if not np.all(np.isfinite(a)) or np.any(a < 0):
                raise ValueError(
                    f"bounds[{key!r}] must be finite and >= 0; got {a.tolist()}"
                )
            out[key] = a
    return out


def _bounds(bounds, n, applicable, theta0):
    """`phi_bar` (n), `theta_star` (n), `varpi` (n-1) for `C`: given ones, then
    placeholders for the missing ones, with one assumption line each."""
    out = _given_bounds({} if bounds is None else dict(bounds), n)
    assumptions = []
    app = np.asarray(applicable, bool)
    if "phi_bar" not in out:
        out["phi_bar"] = np.where(app, 1.0, 0.0)
        assumptions.append(
            "ASSUMED phi_bar_k (bound of |d phi_k/dt|, Assumption 3; unknown in the paper) = "
            f"{out['phi_bar'].tolist()}: placeholder 1 for steps with an unknown part, 0 for steps "
            "without one"
        )
    if "theta_star" not in out:
        out["theta_star"] = np.asarray(theta0, float)
        assumptions.append(
            "ASSUMED theta*_k (ideal squared weight norm; unknown in the paper) = theta0_k = "
            f"{out['theta_star'].tolist()} (the initial estimate)"
        )
    if "varpi" not in out:
        out["varpi"] = np.ones(n - 1)
        assumptions.append(
            "ASSUMED varpi_{k+1} (command-filter error bounds |x_{k+1,c} - x_{k+1,d}|, Lemma 4; "
            f"unknown in the paper) = {out['varpi'].tolist()}: placeholder 1"
        )
    return out, assumptions


# --------------------------------------------------------------------------------------
# (69)-(71) for the report
# --------------------------------------------------------------------------------------


def _gamma1_note(gamma1) -> str:
    note = (
        "min over the applicable entries of (72) (observer entry at the best Q), as printed in (69). "
        "Note: matching W_n term by term, the e-part of W_n is e^T P e/2, so a consistent rate would "
        "use observer_margin/lambda_max(P), and the theta-part gives lambda_k(1-iota)/2, not "
        "lambda_k(1-iota); this report follows (69) as printed"
    )
    if not gamma1 > 0:
        note += f"; Gamma1 = {gamma1:.6g} <= 0, so Lemma 3, (70) and (71) do not apply"
    return note


def lemma3_report(gamma1, gamma2, *, iota, lam, gamma, g_bar, theta0, applicable, bounds, lambda0, W0):
    """`C` (69), `T_c - t0` (70), the bound (71) from `Gamma1, Gamma2` (floats).

    Returns `(values, notes, assumptions)`: `values` the `Certificate` fields
    `Gamma1, Gamma2, C, Tc_bound, W_bound`; `notes` (keys `Tc_bound, W_bound, Gamma1,
    bounds_used`) and the assumed bounds, in that order."""
    n = np.asarray(lam).shape[0]
    b, assumptions = _bounds(bounds, n, applicable, theta0)
    C = constant_C(iota, lam, gamma, g_bar, b["phi_bar"], b["theta_star"], b["varpi"], applicable)
    notes = {}
    Tc, notes["Tc_bound"] = settling_time_bound(gamma1, gamma2, iota, lambda0, W0)
    Wb, notes["W_bound"] = ultimate_bound(gamma1, gamma2, C, iota, lambda0)
    notes["Gamma1"] = _gamma1_note(gamma1)
    notes["bounds_used"] = {k: v.tolist() for k, v in b.items()}
    values = dict(Gamma1=float(gamma1), Gamma2=gamma2, C=C, Tc_bound=Tc, W_bound=Wb)
    return values, notes, assumptions
