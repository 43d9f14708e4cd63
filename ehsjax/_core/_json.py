"""Strict JSON: numpy values as Python values, non-finite numbers as null."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np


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
