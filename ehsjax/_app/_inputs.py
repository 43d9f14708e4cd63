"""Reading the user's JSON inputs (gains, plant overrides, bounds) with errors that name the file."""

from __future__ import annotations

import json
import math
from pathlib import Path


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
