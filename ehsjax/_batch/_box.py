"""The box of plant parameters that Monte Carlo runs, scenario certificates, falsification
and robust tuning draw from: one builder, one rule for the default list of parameters."""

from __future__ import annotations

import math

import numpy as np

from .._core._validate import check_spread
from ._params import resolve, validate_values


def default_parameters(plant) -> tuple[str, ...]:
    """The parameters drawn when none are named, by every tool (Monte Carlo, scenario
    certificates, falsification, robust tuning, the generalisation check): the plant's
    own `uncertain_parameters()`. A study that used another list names it explicitly
    (`ehsjax.SCENARIO_PARAMETERS`, `ehsjax.GENERALISATION_PARAMETERS`), so its numbers can be run again."""
    return tuple(plant.uncertain_parameters())


def _checked_names(plant, names) -> list[str]:
    names = list(default_parameters(plant) if names is None else names)
    if not names:
        raise ValueError("give at least one plant parameter to draw")
    if len(set(names)) != len(names):
        raise ValueError(f"plant parameters are repeated: {names}")
    base = plant.parameters()
    for n in names:
        if n not in base:
            raise ValueError(f"{n!r} is not a parameter of {type(plant).__name__}; known: {sorted(base)}")
        plant.set_parameter(n, base[n])  # raises for a name that is not settable
    return names


def _override(name, pair) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in pair)
    except (TypeError, ValueError):
        raise ValueError(f"box[{name!r}] must be a pair (lo, hi) of numbers; got {pair!r}") from None
    return lo, hi


def parameter_box(plant, spread: float = 0.2, names=None, box=None) -> dict[str, tuple[float, float]]:
    """`name -> (lo, hi)` for each of `names` (default: `plant.uncertain_parameters()`):
    `[v (1 - spread), v (1 + spread)]` around the plant's value `v` (ends ordered for a
    negative `v`), or `box[name] = (lo, hi)` where given.

    Checks, naming the value: `spread` in (0, 1) (`check_spread`), at least one name,
    no repeats, each a settable parameter of the plant, every override among the
    names, ends finite and `lo <= hi`."""
    spread = check_spread(spread)
    names = _checked_names(plant, names)
    box = {} if box is None else dict(box)
    extra = sorted(set(box) - set(names))
    if extra:
        raise ValueError(f"box overrides {extra} are not among the drawn parameters {names}")
    base = plant.parameters()
    out = {}
    for n in names:
        if n in box:
            lo, hi = _override(n, box[n])
        else:
            a, b = base[n] * (1.0 - spread), base[n] * (1.0 + spread)
            lo, hi = min(a, b), max(a, b)
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise ValueError(f"box of {n!r} must be finite; got ({lo}, {hi})")
        if lo > hi:
            raise ValueError(f"box of {n!r} is inverted: lo={lo:g} > hi={hi:g}")
        out[n] = (lo, hi)
    return out


def box_addresses(plant, controller, box):
    """The `Address`es of the box's plant parameters, after the plant's own
    constructor checks at the box's ends (e.g. a mass <= 0 raises here)."""
    addrs = resolve(plant, controller, list(box), what="plant parameter")
    clash = [a.name for a in addrs if a.owner != "plant"]
    if clash:
        raise ValueError(f"{clash} name both a plant parameter and a gain of {controller.display_name()!r}: ambiguous")
    validate_values(plant, controller, addrs, [np.array(v) for v in box.values()])
    return addrs
