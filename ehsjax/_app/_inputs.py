"""Reading the user's JSON inputs (gains, plant overrides, references, bounds) with errors
that name the file: a missing file, a folder, an unreadable or binary file, invalid JSON,
a value of the wrong kind."""

from __future__ import annotations

import json
import math
from pathlib import Path

from .._core._reference import SineSumReference
from .._core._validate import check_real
from ._io import CLIError


def _read_json(path: str | Path, what: str):
    p = Path(path)
    if not p.exists():
        raise CLIError(f"{what} file {str(path)!r} does not exist")
    if p.is_dir():
        raise CLIError(f"{what} file {str(path)!r} is a folder, not a JSON file")
    try:
        text = p.read_bytes().decode("utf-8")
    except PermissionError:
        raise CLIError(f"{what} file {str(path)!r} is not readable (permission denied)") from None
    except UnicodeDecodeError:
        raise CLIError(f"{what} file {str(path)!r} is not a text (UTF-8 JSON) file; is it a binary file?") from None
    except OSError as e:
        raise CLIError(f"{what} file {str(path)!r} cannot be read: {e.strerror or e}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise CLIError(f"{what} file {str(path)!r} is not valid JSON: {e}") from None


def load_json_object(path: str | Path, what: str) -> dict:
    d = _read_json(path, what)
    if not isinstance(d, dict):
        raise CLIError(f"{what} file {str(path)!r} must hold a JSON object of name -> value; got {type(d).__name__}")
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
        check_real(f"gain {k!r} in {str(path)!r}", v)
    return d


def load_plant_overrides(path: str | Path) -> dict:
    d = load_json_object(path, "plant")
    for k, v in d.items():
        check_real(f"plant parameter {k!r} in {str(path)!r}", v)
    return d


def load_reference(path: str | Path) -> SineSumReference:
    """A sum-of-sines reference file: `{"offset": 0.25, "sines": [{"amplitude": 0.2, "frequency_hz": 0.5}]}`."""
    d = _read_json(path, "reference")
    try:
        return SineSumReference.from_dict(d)
    except ValueError as e:
        raise CLIError(f"reference file {str(path)!r}: {e}") from None


def apply_gains(controller, gains: dict, source: str | None):
    """`controller.with_gains(gains)`; when that fails, an error that names the culprit
    gain, its value and the file (found by applying the gains one at a time)."""
    where = f" in {source!r}" if source else ""
    try:
        return controller.with_gains(gains)
    except ValueError as e:
        known = controller.gain_names()
        for k, v in gains.items():
            if k not in known:
                continue
            try:
                controller.with_gains({k: v})
            except ValueError as e1:
                raise CLIError(f"gain {k} = {v!r}{where} is refused by controller {controller.display_name()!r}: {e1}"
                               ) from None
        raise CLIError(f"gains{where} for controller {controller.display_name()!r}: {e}") from None
