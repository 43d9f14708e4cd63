"""How tuned gains generalise: held-out references and perturbed plants."""

from __future__ import annotations

import numpy as np

from .._core._reference import SineSumReference
from .._loop._continuous import simulate
from .._loop._options import Options
from ._sweep import sweep

HELD_OUT_REFERENCES = (
    {"offset": 0.25, "sines": [{"amplitude": 0.1, "frequency_hz": 0.8, "phase": 0.0}]},
    {"offset": 0.25, "sines": [{"amplitude": 0.12, "frequency_hz": 0.3, "phase": 0.0},
                               {"amplitude": 0.05, "frequency_hz": 1.1, "phase": 1.0}]},
    {"offset": 0.2, "sines": [{"amplitude": 0.15, "frequency_hz": 0.6, "phase": 0.5}]},
)
"""Sum-of-sines references (as `SineSumReference.from_dict` input) never seen in tuning, used to test generalisation."""
PERTURBED = ("m", "beta", "Ct", "b1", "b2", "Fext")


def evaluate_generalisation(plant, before, after, t1: float, *, spread: float = 0.2, options: Options = Options(),
                            references=HELD_OUT_REFERENCES, perturbed=PERTURBED) -> dict:
    """Steady RMS error of the `before` and `after` controllers on the training
    reference, on held-out references, and on plants with each parameter of
    `perturbed` at `1 -+ spread` times its value (vmapped, one compiled call per
    controller)."""
    rows = []

    def row(kind, label, b, a):
        imp = (1 - a / b) if (np.isfinite(a) and np.isfinite(b) and b > 0) else float("nan")
        rows.append({"kind": kind, "case": label, "rms_before": float(b), "rms_after": float(a),
                     "reduction": float(imp)})

    sb = simulate(plant, before, None, t1, options=options)
    sa = simulate(plant, after, None, t1, options=options)
    row("training", "paper reference", sb.metrics["rms_error_steady"], sa.metrics["rms_error_steady"])
    for i, rd in enumerate(references):
        ref = SineSumReference.from_dict(rd)
        b = simulate(plant, before, ref, t1, options=options).metrics["rms_error_steady"]
        a = simulate(plant, after, ref, t1, options=options).metrics["rms_error_steady"]
        row("held-out reference", f"ref{i + 1}: " + " + ".join(
            f"{s['amplitude']:g} sin(2pi {s['frequency_hz']:g} t + {s.get('phase', 0):g})" for s in rd["sines"]), b, a)
    base = plant.parameters()
    cols = {k: [] for k in perturbed}
    labels = []
    for k in perturbed:
        for f in (1 - spread, 1 + spread):
            for kk in perturbed:
                cols[kk].append(base[kk] * (f if kk == k else 1.0))
            labels.append(f"{k} x {f:g}")
    params = {k: np.asarray(v) for k, v in cols.items()}
    rb = sweep(plant, before, params, None, t1, options=options, chunk_size=len(labels), progress=False, with_margins=False)
    ra = sweep(plant, after, params, None, t1, options=options, chunk_size=len(labels), progress=False, with_margins=False)
    for i, lab in enumerate(labels):
        row("perturbed plant", lab, rb.metrics["rms_error_steady"][i], ra.metrics["rms_error_steady"][i])
    return {"rows": rows, "t1": t1, "steady_window": sb.meta["steady_window"], "solver": options.solver.describe()}


