"""How tuned gains generalise: held-out references and perturbed plants."""

from __future__ import annotations

import numpy as np

from .._core._reference import SineSumReference
from .._core._validate import check_spread
from .._loop._continuous import simulate
from .._loop._options import Options
from ._box import default_parameters
from ._sweep import sweep

HELD_OUT_REFERENCES = (
    {"offset": 0.25, "sines": [{"amplitude": 0.1, "frequency_hz": 0.8, "phase": 0.0}]},
    {"offset": 0.25, "sines": [{"amplitude": 0.12, "frequency_hz": 0.3, "phase": 0.0},
                               {"amplitude": 0.05, "frequency_hz": 1.1, "phase": 1.0}]},
    {"offset": 0.2, "sines": [{"amplitude": 0.15, "frequency_hz": 0.6, "phase": 0.5}]},
)
"""Sum-of-sines references (as `SineSumReference.from_dict` input) never seen in tuning, used to test generalisation."""
GENERALISATION_PARAMETERS = ("m", "beta", "Ct", "b1", "b2", "Fext")
"""The EHS parameters the published tuning tables perturbed, kept so they can be run
again: pass it as `perturbed`. The default is the plant's `uncertain_parameters()`."""


def _held_out_for(plant) -> tuple[dict, ...]:
    # The EHS's held-out references where they fit the plant's output range; else three
    # variations of the plant's own reference (half the amplitude at 1.6x its frequency,
    # 0.6x at 0.6x, and the two together), which stay inside its range.
    rng = plant.output_range()
    fits = rng is None or all(
        SineSumReference.from_dict(d).bounds()[0] >= rng[0] and SineSumReference.from_dict(d).bounds()[1] <= rng[1]
        for d in HELD_OUT_REFERENCES)
    ref = plant.default_reference()
    if fits or not isinstance(ref, SineSumReference):
        return HELD_OUT_REFERENCES
    d = ref.to_dict()
    a = [dict(s, amplitude=0.5 * s["amplitude"], frequency_hz=1.6 * s["frequency_hz"]) for s in d["sines"]]
    b = [dict(s, amplitude=0.6 * s["amplitude"], frequency_hz=0.6 * s["frequency_hz"]) for s in d["sines"]]
    return ({"offset": d["offset"], "sines": a}, {"offset": d["offset"], "sines": b},
            {"offset": d["offset"], "sines": [dict(s, amplitude=0.5 * s["amplitude"]) for s in a + b]})


def evaluate_generalisation(plant, before, after, t1: float, *, spread: float = 0.2, options: Options = Options(),
                            references=None, perturbed=None) -> dict:
    """Steady RMS error of the `before` and `after` controllers on the training
    reference, on held-out references, and on plants with each parameter of
    `perturbed` at `1 -+ spread` times its value (vmapped, one compiled call per
    controller). Defaults: `HELD_OUT_REFERENCES` for the EHS, for another plant
    variations of its own reference (half the amplitude at 1.6x the frequency, 0.6x
    at 0.6x, both); `perturbed`: the plant's `uncertain_parameters()`."""
    spread = check_spread(spread)
    if references is None:
        references = _held_out_for(plant)
    if perturbed is None:
        perturbed = default_parameters(plant)
    rows = []

    def row(kind, label, b, a):
        imp = (1 - a / b) if (np.isfinite(a) and np.isfinite(b) and b > 0) else float("nan")
        rows.append({"kind": kind, "case": label, "rms_before": float(b), "rms_after": float(a),
                     "reduction": float(imp)})

    sb = simulate(plant, before, None, t1, options=options)
    sa = simulate(plant, after, None, t1, options=options)
    label = "paper reference" if references is HELD_OUT_REFERENCES else "training reference"
    row("training", label, sb.metrics["rms_error_steady"], sa.metrics["rms_error_steady"])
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
    rb, ra = (sweep(plant, c, params, None, t1, options=options, chunk_size=len(labels), progress=False,
                    with_margins=False) for c in (before, after))
    for i, lab in enumerate(labels):
        row("perturbed plant", lab, rb.metrics["rms_error_steady"][i], ra.metrics["rms_error_steady"][i])
    return {"rows": rows, "t1": t1, "steady_window": sb.meta["steady_window"], "solver": options.solver.describe()}


