"""Reference trajectories with analytic derivatives."""

from __future__ import annotations

import json
import math
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._validate import check_finite, check_positive


class SineSumReference(eqx.Module):
    """`x1d(t) = offset + sum_i a_i sin(2 pi f_i t + phase_i)` with exact derivatives.

    The paper's reference (Section 5) is `0.25 + 0.2 sin(pi t)`: one sine of
    amplitude 0.2 m at 0.5 Hz, see [`paper_reference`][].
    """

    offset: Float[Array, ""]
    amplitude: Float[Array, " m"]
    frequency_hz: Float[Array, " m"]
    phase: Float[Array, " m"]

    def __init__(self, offset, amplitude, frequency_hz, phase=None):
        amplitude = jnp.atleast_1d(jnp.asarray(amplitude, dtype=jnp.float64))
        frequency_hz = jnp.atleast_1d(jnp.asarray(frequency_hz, dtype=jnp.float64))
        phase = (
            jnp.zeros_like(amplitude)
            if phase is None
            else jnp.atleast_1d(jnp.asarray(phase, dtype=jnp.float64))
        )
        if not (amplitude.shape == frequency_hz.shape == phase.shape):
            raise ValueError(
                "reference amplitude, frequency_hz and phase need equal lengths; got "
                f"{amplitude.shape}, {frequency_hz.shape}, {phase.shape}"
            )
        self.offset = jnp.asarray(offset, dtype=jnp.float64)
        self.amplitude = amplitude
        self.frequency_hz = frequency_hz
        self.phase = phase

    def __check_init__(self):
        check_finite("reference offset", self.offset)
        check_finite("reference amplitude", self.amplitude)
        check_finite("reference phase", self.phase)
        check_positive("reference frequency_hz", self.frequency_hz, allow_zero=True)

    def __call__(self, t) -> tuple[Array, Array, Array]:
        """Return `(x1d, x1d', x1d'')` at time `t`."""
        w = 2.0 * math.pi * self.frequency_hz
        arg = w * t + self.phase
        s, c = jnp.sin(arg), jnp.cos(arg)
        x = self.offset + jnp.sum(self.amplitude * s)
        dx = jnp.sum(self.amplitude * w * c)
        ddx = -jnp.sum(self.amplitude * w * w * s)
        return x, dx, ddx

    def to_dict(self) -> dict:
        return {
            "offset": float(self.offset),
            "sines": [
                {"amplitude": float(a), "frequency_hz": float(f), "phase": float(p)}
                for a, f, p in zip(self.amplitude, self.frequency_hz, self.phase, strict=True)
            ],
        }

    @classmethod
    def from_dict(cls, d: dict) -> SineSumReference:
        if not isinstance(d, dict) or "sines" not in d:
            raise ValueError(
                'a reference must be {"offset": x, "sines": [{"amplitude": a, '
                f'"frequency_hz": f, "phase": p}}, ...]}}; got {d!r}'
            )
        allowed = {"offset", "sines"}
        extra = set(d) - allowed
        if extra:
            raise ValueError(f"unknown reference keys {sorted(extra)}; allowed: {sorted(allowed)}")
        sines = d["sines"]
        if not isinstance(sines, list) or not sines:
            raise ValueError(f"reference 'sines' must be a non-empty list; got {sines!r}")
        amps, freqs, phases = [], [], []
        for i, s in enumerate(sines):
            if not isinstance(s, dict):
                raise ValueError(f"reference sines[{i}] must be an object; got {s!r}")
            bad = set(s) - {"amplitude", "frequency_hz", "phase"}
            if bad:
                raise ValueError(f"unknown keys {sorted(bad)} in reference sines[{i}]")
            for key in ("amplitude", "frequency_hz"):
                if key not in s:
                    raise ValueError(f"reference sines[{i}] lacks {key!r}")
            vals = []
            for key in ("amplitude", "frequency_hz", "phase"):
                v = s.get(key, 0.0)
                if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                    raise ValueError(f"reference sines[{i}].{key} must be a finite number; got {v!r}")
                vals.append(float(v))
            if vals[1] < 0:
                raise ValueError(f"reference sines[{i}].frequency_hz must be >= 0; got {vals[1]}")
            amps.append(vals[0])
            freqs.append(vals[1])
            phases.append(vals[2])
        off = d.get("offset", 0.0)
        if isinstance(off, bool) or not isinstance(off, int | float) or not math.isfinite(off):
            raise ValueError(f"reference offset must be a finite number; got {off!r}")
        return cls(float(off), amps, freqs, phases)

    @classmethod
    def from_json(cls, path: str | Path) -> SineSumReference:
        try:
            d = json.loads(Path(path).read_text())
        except json.JSONDecodeError as e:
            raise ValueError(f"reference file {path} is not valid JSON: {e}") from None
        return cls.from_dict(d)


def paper_reference() -> SineSumReference:
    """`x1d = 0.25 + 0.2 sin(pi t)` m, Section 5."""
    return SineSumReference(0.25, [0.2], [0.5], [0.0])
