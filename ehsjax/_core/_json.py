"""Strict JSON, the one way ehsjax writes it: numpy and jax values as Python values, every
non-finite number (NaN, +-Infinity, which strict JSON has no spelling for) as null, and a
file written atomically with a note saying which keys were replaced."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ._atomic import atomic_write


def json_ready(doc):
    """`(doc, non_finite)`: `doc` with numpy scalars/arrays as Python values and every
    non-finite float (NaN, +-Infinity) replaced by None; `non_finite` lists the
    dotted key paths that were replaced (`controllers.bsc.max_abs_u`, `history.cost[3]`)."""
    bad: list[str] = []

    def walk(o, where):
        if isinstance(o, dict):
            return {str(k): walk(v, f"{where}.{k}" if where else str(k)) for k, v in o.items()}
        if isinstance(o, list | tuple):
            return [walk(v, f"{where}[{i}]") for i, v in enumerate(o)]
        if isinstance(o, np.ndarray):
            return walk(o.tolist(), where)
        if isinstance(o, bool | np.bool_):
            return bool(o)
        if isinstance(o, int | np.integer):
            return int(o)
        if isinstance(o, float | np.floating):
            if not math.isfinite(float(o)):
                bad.append(where or "(top level)")
                return None
            return float(o)
        if o is None or isinstance(o, str):
            return o
        if isinstance(o, Path):
            return str(o)
        try:  # jax arrays and other array-likes of numbers
            arr = np.asarray(o)
        except Exception:
            return str(o)
        if arr.dtype.kind in "biuf":
            return walk(arr.tolist() if arr.ndim else arr.item(), where)
        return str(o)

    return walk(doc, ""), bad


def strict_json(doc):
    """`(clean, count)`: `json_ready(doc)` with the number of values it replaced, which
    is what a result's `to_dict()` reports in its `notes`."""
    clean, bad = json_ready(doc)
    return clean, len(bad)


def _note(bad: list[str]) -> str:
    shown = ", ".join(bad[:20]) + (f" and {len(bad) - 20} more" if len(bad) > 20 else "")
    return f"{len(bad)} non-finite value(s) (not a number or infinite) written as null: {shown}"


def json_text(doc) -> str:
    """`doc` as indented, strict JSON text: non-finite values are null, and (for a dict)
    a `notes` entry says which keys they were, after any notes `doc` already has."""
    clean, bad = json_ready(doc)
    if bad and isinstance(clean, dict):
        notes = clean.get("notes")
        notes = list(notes) if isinstance(notes, list) else ([] if notes is None else [notes])
        clean["notes"] = notes + [_note(bad)]
    return json.dumps(clean, indent=2, allow_nan=False)


def write_json(path: str | Path, doc) -> str:
    """Write `doc` to `path` as indented, strict JSON (no NaN/Infinity: such values
    become null and a `notes` entry of the document says which keys they were),
    atomically (never half-written, no temporary file left); returns the text written."""
    text = json_text(doc)

    def write(tmp):
        with open(tmp, "w") as f:
            f.write(text)

    atomic_write(path, write, ".json")
    return text
