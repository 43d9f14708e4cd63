"""Controller interface and named gains."""

from __future__ import annotations

import abc
import math
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._core._math import parse_iota


class AbstractController(eqx.Module):
    """A controller with internal states, as a pure function of `(t, x, state)`.

    - `init(plant, reference)` gives the internal state at `t0 = 0` (a pytree);
    - `__call__(t, x, state, plant, reference)` gives `(u, dstate/dt)`; the
      controller only reads what its information pattern allows (documented per
      controller);
    - `diagnostics(...)` gives named internal signals for plots and records.

    Gains are `jnp` array fields: new values never recompile. Vector gains are
    named in files and on the command line by field name plus the paper's 1-based
    step index (`kappa1`, `omega3`), scalars by their field name (`delta`), and
    `iota` as `"p/q"`.
    """

    name: ClassVar[str]
    vector_gains: ClassVar[tuple[str, ...]] = ()
    scalar_gains: ClassVar[tuple[str, ...]] = ()
    # Field name -> public gain name (e.g. `lam` -> `lambda`).
    gain_alias: ClassVar[dict[str, str]] = {}
    # True for laws with the finite-time exponent `iota` (a static `iota_pq` field).
    has_iota: ClassVar[bool] = False
    # The design's name (`ehsjax.CONTROLLERS`) when built by `make_controller`.
    label: str = eqx.field(static=True, default="", kw_only=True)

    def display_name(self) -> str:
        """The design name (`label`), else the law's `name`: what messages and records call it."""
        return self.label or self.name

    @abc.abstractmethod
    def init(self, plant, reference):
        ...

    @abc.abstractmethod
    def __call__(self, t, x, state, plant, reference):
        ...

    def diagnostics(self, t, x, state, plant, reference) -> dict:
        u, _ = self(t, x, state, plant, reference)
        return {"u": u}

    # ---- what loops, analyses and certificates may ask of a controller ------------
    # Whether `diagnostics` carries state estimates `xhat` (in the plant's
    # strict-feedback coordinates), with `theta_hat`, `phi_hat`, `positive_part`.
    estimates_state: ClassVar[bool] = False

    def state_scale(self, plant, reference):
        """The natural size of each internal state (a pytree shaped like `init`), in
        its units; the loops integrate `state / state_scale`. Default: 1 everywhere."""
        return jax.tree_util.tree_map(jnp.ones_like, self.init(plant, reference))

    def held_rates(self, t, x_meas, state, u_held, plant, reference):
        """Internal-state rates between samples of a sampled-data loop, where the
        plant receives the held `u_held` instead of this law's `u` (see
        `ehsjax.simulate_sampled`). Default: the rates do not involve `u`."""
        return self(t, x_meas, state, plant, reference)[1]

    def observer_design(self):
        """The NDSO design the conditions (72) are stated for (an
        `NDSODesign`), or None when this controller has none."""
        return None


    # ---- named gains -----------------------------------------------------------
    def gain_names(self) -> list[str]:
        names = []
        for f in self.vector_gains:
            n = np.shape(getattr(self, f))[0]
            offset = self._gain_index_offset(f)
            pub = self.gain_alias.get(f, f)
            names += [f"{pub}{k + 1 + offset}" for k in range(n)]
        names += list(self.scalar_gains)
        if self.has_iota:
            names.append("iota")
        return names

    def _gain_index_offset(self, field: str) -> int:
        # Filter constants and virtual-control limits belong to x_{k+1,c}: named from 2.
        return 1 if field in ("tau", "vlimit") else 0

    def gains(self) -> dict[str, float | str]:
        """Every gain by name (JSON-ready)."""
        out: dict[str, float | str] = {}
        for f in self.vector_gains:
            arr = np.asarray(getattr(self, f))
            off = self._gain_index_offset(f)
            pub = self.gain_alias.get(f, f)
            for k, v in enumerate(arr):
                out[f"{pub}{k + 1 + off}"] = float(v)
        for f in self.scalar_gains:
            out[f] = float(np.asarray(getattr(self, f)))
        if self.has_iota:
            p, q = self.iota_pq
            out["iota"] = f"{p}/{q}"
        return out

    def with_gains(self, gains: dict) -> AbstractController:
        """A copy with the named gains replaced; unknown names or non-numbers raise."""
        known = set(self.gain_names())
        unknown = [k for k in gains if k not in known]
        if unknown:
            raise ValueError(
                f"unknown gain name(s) {unknown} for controller {self.display_name()!r}; known: {sorted(known)}"
            )
        new = self
        for key, value in gains.items():
            if key == "iota":
                p, q = parse_iota(value)
                new = eqx.tree_at(lambda c: c.iota_pq, new, (p, q))
                continue
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"gain {key!r} must be a number; got {value!r}")
            if not math.isfinite(value) and not (key.startswith("vlimit") and value == math.inf):
                raise ValueError(f"gain {key!r} must be finite; got {value!r}")
            if key in self.scalar_gains:
                # float64, not weakly typed: a weak type would change the trace and recompile
                new = eqx.tree_at(lambda c, f=key: getattr(c, f), new, jnp.asarray(float(value), dtype=jnp.float64))
                continue
            pub = key.rstrip("0123456789")
            field = {v: k for k, v in self.gain_alias.items()}.get(pub, pub)
            idx = int(key[len(pub) :]) - 1 - self._gain_index_offset(field)
            arr = jnp.asarray(getattr(new, field)).at[idx].set(float(value))
            new = eqx.tree_at(lambda c, f=field: getattr(c, f), new, arr)
        # Re-run the constructor checks on the new values.
        type(new).__check_init__(new)
        return new
