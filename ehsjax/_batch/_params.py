"""Addressing parameters by public name: controller gains and plant parameters.

Sweeps, tuning, Monte Carlo and scenario certificates all set values through
`resolve` (names -> locations, checked before compiling) and `configure`
(traceable: works on tracers under `vmap` and `grad`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._core._validate import check_integer

MAX_CONFIGS = 10_000_000


class Address(NamedTuple):
    """Where a named parameter lives: `owner` is "plant" or "controller"."""

    name: str
    owner: str
    field: str
    index: int | None


def resolve(plant, controller, names, *, what: str = "sweep parameter") -> tuple[Address, ...]:
    """Map public names to `Address`es; unknown names raise, naming the set they were looked up in."""
    out = []
    gain_names = set(controller.gain_names()) - {"iota"}
    plant_names = set(plant.parameter_names())
    for name in names:
        if name in gain_names:
            field, idx = controller.gain_address(name)
            out.append(Address(name, "controller", field, idx))
        elif name in plant_names:
            plant.set_parameter(name, plant.parameters()[name])  # raises for names that are not settable
            out.append(Address(name, "plant", name, None))
        else:
            raise ValueError(
                f"unknown {what} {name!r}; controller {controller.display_name()!r} gains: "
                f"{sorted(gain_names)}; plant parameters: {sorted(plant_names)}"
            )
    return tuple(out)


def configure(plant, controller, addresses, values):
    """Set `values` at `addresses` (from `resolve`; traceable: works on tracers under vmap)."""
    for (name, owner, field, idx), v in zip(addresses, values, strict=True):
        if owner == "plant":
            plant = plant.set_parameter(name, v)
        elif idx is None:
            controller = eqx.tree_at(lambda c, f=field: getattr(c, f), controller, jnp.asarray(v, jnp.float64))
        else:
            arr = getattr(controller, field).at[idx].set(v)
            controller = eqx.tree_at(lambda c, f=field: getattr(c, f), controller, arr)
    return plant, controller


def validate_values(plant, controller, addresses, columns):
    """Static checks of every swept value before compiling (by re-running the
    constructors' checks at each parameter's extremes; non-finite values anywhere)."""
    for (name, owner, field, idx), col in zip(addresses, columns, strict=True):
        col = np.asarray(col, dtype=np.float64)
        if col.ndim != 1 or col.size == 0:
            raise ValueError(f"sweep parameter {name!r} needs a non-empty 1-D array of values")
        if not np.all(np.isfinite(col)):
            raise ValueError(f"sweep parameter {name!r} has non-finite values: {col[~np.isfinite(col)][:5].tolist()}")
        for v in (float(col.min()), float(col.max())):
            try:
                if owner == "plant":
                    plant.replace(**{name: v})
                else:
                    controller.with_gains({name: v})
            except ValueError as e:
                raise ValueError(f"sweep parameter {name} = {v:g} is refused: {e}") from None


def parse_range(text: str) -> tuple[str, float, float, int]:
    """`name=lo:hi:count` -> `(name, lo, hi, count)`."""
    try:
        name, rng = text.split("=", 1)
        lo, hi, cnt = rng.split(":")
        lo, hi = float(lo), float(hi)
        cnt = int(cnt)
    except ValueError:
        raise ValueError(f"--param must look like name=lo:hi:count (e.g. kappa1=100:1000:8); got {text!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError(f"range of {name!r} must be finite; got {lo}:{hi}")
    if cnt <= 0:
        raise ValueError(f"count of {name!r} must be positive; got {cnt}")
    if cnt > MAX_CONFIGS:
        raise ValueError(f"count of {name!r} is {cnt}, above the limit of {MAX_CONFIGS} configurations")
    if hi < lo or (hi == lo and cnt > 1):
        raise ValueError(f"range of {name!r} is empty or inverted: {lo}:{hi}")
    return name.strip(), lo, hi, cnt


def grid(ranges: dict[str, tuple[float, float, int]], log: bool = False) -> dict[str, np.ndarray]:
    """Cartesian grid; `ranges[name] = (lo, hi, count)`, log-spaced with `log=True`."""
    total = 1
    for name, (lo, hi, cnt) in ranges.items():
        check_integer(f"count of {name!r}", cnt, minimum=1)
        if log and lo <= 0:
            raise ValueError(f"--log needs positive ranges; {name!r} starts at {lo}")
        total *= int(cnt)  # Python ints: no overflow; checked before anything is allocated
    if total > MAX_CONFIGS:
        counts = " x ".join(str(int(c)) for _, _, c in ranges.values())
        raise ValueError(f"grid of {counts} = {total} configurations exceeds the limit of {MAX_CONFIGS}")
    axes = [np.geomspace(lo, hi, cnt) if log else np.linspace(lo, hi, cnt) for lo, hi, cnt in ranges.values()]
    mesh = np.meshgrid(*axes, indexing="ij")
    return {name: m.ravel() for name, m in zip(ranges, mesh, strict=True)}


def random_samples(ranges: dict[str, tuple[float, float]], n: int, seed: int = 0, log: bool = False):
    """`n` uniform (or log-uniform) samples in the box, reproducible from `seed`."""
    n = check_integer("number of random samples", n, minimum=1)
    if n > MAX_CONFIGS:
        raise ValueError(f"{n} samples exceed the limit of {MAX_CONFIGS}")
    seed = check_integer("seed", seed)
    rng = np.random.default_rng(seed)
    out = {}
    for name, (lo, hi) in ranges.items():
        u = rng.uniform(size=n)
        if log:
            if lo <= 0:
                raise ValueError(f"--log needs positive ranges; {name!r} starts at {lo}")
            out[name] = np.exp(np.log(lo) + u * (np.log(hi) - np.log(lo)))
        else:
            out[name] = lo + u * (hi - lo)
    return out


