"""Plain-text table of a stability certificate (application floor: CLI, reports)."""

from __future__ import annotations

import math

import numpy as np

from .._certificate import Certificate


def _num(x) -> str:
    if x is None:
        return "n/a"
    x = float(x)
    return f"{x:.6g}" if math.isfinite(x) else ("-inf" if x < 0 else "inf")


def _condition_lines(cert: Certificate) -> list[str]:
    lines = [f"{'condition':<12} {'k':>3} {'margin':>16} {'holds':>6}  note"]
    for c in cert.conditions:
        k = "-" if c["k"] is None else str(c["k"])
        holds = str(c["holds"]) + ("" if c["applicable"] else "*")
        lines.append(
            f"{c['name']:<12} {k:>3} {_num(c['margin']):>16} {holds:>6}  {c.get('note', '')}"
        )
    lines.append("(* not applicable, excluded from all_hold)")
    return lines


def format_certificate(cert: Certificate) -> str:
    """Plain-text table: each condition of (72) with margin and verdict, then
    `Gamma1, Gamma2, C, T_c, the bound (71)`, the rescaled result and the assumptions."""
    num = _num
    lines = [
        f"A of (25) Hurwitz: {cert.hurwitz}; eigenvalues: "
        + ", ".join(f"{z.real:.6g}{z.imag:+.6g}j" for z in np.asarray(cert.eigenvalues))
    ]
    lines += _condition_lines(cert)
    lines.append(
        f"observer margin at Q = I: {num(cert.observer_margin_identity_Q)}; at best Q: "
        f"{num(cert.observer_margin_best_Q)}; upper bound over all Q: "
        f"{num(cert.observer_margin_upper_bound)}"
    )
    lines.append(
        f"sigma cancels: {cert.sigma_cancels.get('value')} "
        f"(max rel. diff {num(cert.sigma_cancels.get('max_rel_diff'))})"
    )
    lines.append(f"all (72) hold: {cert.all_hold}")
    lines.append(
        f"Gamma1 = {num(cert.Gamma1)}, Gamma2 = {num(cert.Gamma2)}, C = {num(cert.C)}"
    )
    lines.append(
        f"T_c - t0 <= {num(cert.Tc_bound)}  ({cert.notes.get('Tc_bound', '')})"
    )
    lines.append(f"lim W_n <= {num(cert.W_bound)}  ({cert.notes.get('W_bound', '')})")
    r = cert.rescaled
    if r.get("done"):
        lines.append(
            f"rescaled: s = {[float(f'{v:.4g}') for v in r['scaling']]}, observer margin "
            f"{num(r['observer_margin'])} (holds: {r['holds']}); bound over any scaling "
            f"{num(r['upper_bound_any_scaling'])}"
        )
    lines.append("assumptions:")
    lines += [f"  - {a}" for a in cert.assumptions]
    return "\n".join(lines)
