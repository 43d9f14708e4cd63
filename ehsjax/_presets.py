"""Named controllers and JSON inputs (gains, plant overrides, references)."""

from __future__ import annotations

import json
import math
from pathlib import Path

from ._controller import PID, Backstepping, paper_bases, paper_proposed
from ._plant import ehs_preset
from ._rbf import GaussianRBF

CONTROLLER_NOTES = {
    "pid": "PID of Section 5 (Kp=500, Ki=1e4, Kd=0.01)",
    "bsc": "full-state model-based command-filtered finite-time backstepping of Section 5",
    "proposed": "observer-based norm-estimation RBFNN controller, every gain as printed in Section 5",
    "proposed-limited": (
        "the proposed controller with the virtual controls limited before the command filters "
        "(|x2d| <= 1 m/s, |x3d| <= (Ps - Pt) A1), compensation (38) still driven by the unlimited values"
    ),
    "proposed-revised": (
        "proposed-limited with the step-3 basis width 125 N instead of 20 N (half the 250 N centre spacing), "
        "so that the slope of 0.5 theta3 phi3^T phi3 in xhat3 (about 0.3 theta3/mu3) stays far below the "
        "observer bandwidth delta"
    ),
    "proposed-weights": (
        "proposed-revised with the conventional RBFNN: every weight adapted (14 for the EHS) instead of "
        "the 2 norm estimates"
    ),
}
CONTROLLERS = tuple(CONTROLLER_NOTES)
REVISED_WIDTH3 = 125.0


def force_limit(plant) -> float:
    """The largest load force the cylinder can produce, `(Ps - Pt) A1` [N]."""
    return float((plant.Ps - plant.Pt) * plant.A1)


def make_controller(name: str, plant=None, gains: dict | None = None):
    """A controller by name (see `CONTROLLER_NOTES`), with optional named gains."""
    if name not in CONTROLLER_NOTES:
        raise ValueError(f"unknown controller {name!r}; known: {list(CONTROLLERS)}")
    if name == "pid":
        c = PID()
    elif name == "bsc":
        c = Backstepping()
    elif name == "proposed":
        c = paper_proposed(model=ehs_preset("paper") if plant is None else plant)
    else:
        plant = ehs_preset("paper") if plant is None else plant
        kw = {}
        if name == "proposed-weights":
            kw["adaptive_law"] = "weights"
        if name in ("proposed-revised", "proposed-weights"):
            b = paper_bases()
            kw["bases"] = (b[0], b[1], GaussianRBF(b[2].inputs, b[2].centres, REVISED_WIDTH3))
        c = paper_proposed(vlimit=(1.0, force_limit(plant)), model=plant, **kw)
    if gains:
        c = c.with_gains(gains)
    return c


def load_json_object(path: str | Path, what: str) -> dict:
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{what} file {str(path)!r} does not exist")
    try:
        d = json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{what} file {str(path)!r} is not valid JSON: {e}") from None
    if not isinstance(d, dict):
        raise ValueError(f"{what} file {str(path)!r} must hold a JSON object of name -> value; got {type(d).__name__}")
    return d


def load_gains(path: str | Path) -> dict:
    """A gains file: `{"kappa1": 500, "omega3": 150, "iota": "3/5", ...}`.

    A file written by `ehsjax tune` has the gains under `"gains"` (with the
    controller name under `"controller"`); both forms are accepted.
    """
    d = load_json_object(path, "gains")
    if "gains" in d and isinstance(d["gains"], dict):
        d = d["gains"]
    for k, v in d.items():
        if k == "iota":
            continue
        if k.startswith("vlimit") and v == math.inf:  # "no limit"
            continue
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ValueError(f"gain {k!r} in {str(path)!r} must be a finite number; got {v!r}")
    return d


def load_plant_overrides(path: str | Path) -> dict:
    d = load_json_object(path, "plant")
    for k, v in d.items():
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ValueError(f"plant parameter {k!r} in {str(path)!r} must be a finite number; got {v!r}")
    return d
