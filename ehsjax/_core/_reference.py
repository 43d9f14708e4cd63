"""Reference trajectories with analytic derivatives."""

from __future__ import annotations

import abc
import json
import math
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._math import sincos
from ._validate import check_finite, check_positive, check_real, concrete

# Highest reference frequency `check_reference` accepts by default [Hz]. The EHS's
# hydraulic natural frequency `sqrt(beta/m (A1^2/V1 + A2^2/V2)) / (2 pi)` is 152 Hz at
# mid-stroke on the paper preset (its minimum; 155 Hz at either end); a reference faster than
# about a third of it asks the cylinder for motion its own oil-spring resonance shapes
# more than any controller does, and the paper's reference is 0.5 Hz. 50 Hz keeps every
# reference a position servo of this size is used for (well under 10 Hz) and refuses
# typos such as `frequency_hz: 500` (meant as rad/s or as a period).
MAX_REFERENCE_HZ = 50.0


class AbstractReference(eqx.Module):
    """What a reference must provide to every loop and tool of ehsjax (a user's own
    reference included):

    - `__call__(t) -> (x1d, x1d', x1d'')`, traceable, exact derivatives (the
      controllers' command filters and (38) use `x1d'`, the BSC `x1d''`);
    - `bounds() -> (min, max)` of `x1d` over all time (concrete values; the range
      check refuses a reference that leaves the output's range);
    - `max_frequency_hz()`: the highest frequency it contains, in Hz (the
      bandwidth check and the design rule compare it with the loop's bandwidth);
    - `to_dict()`: a JSON-ready description recorded with every result.

    Higher derivatives (ADRC of order n needs `x1d^(n)`) come from forward-mode
    differentiation of `x1d''` (`derivatives`); override it for a closed form.
    """

    @abc.abstractmethod
    def __call__(self, t) -> tuple[Array, Array, Array]:
        """`(x1d, x1d', x1d'')` at time `t`."""

    @abc.abstractmethod
    def bounds(self) -> tuple[float, float]:
        """`(min, max)` of `x1d` over all time."""

    @abc.abstractmethod
    def max_frequency_hz(self) -> float:
        """The highest frequency in the reference [Hz] (0 for a constant)."""

    @abc.abstractmethod
    def to_dict(self) -> dict:
        """A JSON-ready description (recorded with every result)."""

    def derivatives(self, t, n: int):
        """`(x1d, x1d', ..., x1d^(n))` at `t`: the first three from `__call__`, higher
        ones by forward-mode differentiation of `x1d''` (exact)."""
        t = jnp.asarray(t, dtype=jnp.float64)
        r = list(self(t))
        for k in range(3, n + 1):
            r.append(_nth_derivative(lambda s: self(s)[2], k - 2)(t))
        return jnp.stack([jnp.asarray(v, dtype=jnp.float64) for v in r[: n + 1]])


def _nth_derivative(f, k: int):
    if k == 0:
        return f
    g = _nth_derivative(f, k - 1)
    return lambda t: jax.jvp(g, (t,), (jnp.ones_like(t),))[1]


class SineSumReference(AbstractReference):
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
        # The angle in turns, less its whole turns: `sincos` then sees |x| <= pi at any t.
        turns = self.frequency_hz * t + self.phase / (2.0 * math.pi)
        s, c = sincos(2.0 * math.pi * (turns - jnp.round(turns)))
        x = self.offset + jnp.sum(self.amplitude * s)
        dx = jnp.sum(self.amplitude * w * c)
        ddx = -jnp.sum(self.amplitude * w * w * s)
        return x, dx, ddx

    def bounds(self) -> tuple[float, float]:
        """`(min, max)` of `x1d` over all time: exact for one sine (and constant terms);
        for several sines the conservative `offset +- sum |a_i|` (it is reached when the
        frequencies are incommensurate, and never exceeded)."""
        off, amp, freq, ph = (concrete(v) for v in (self.offset, self.amplitude, self.frequency_hz, self.phase))
        if off is None or amp is None or freq is None or ph is None:
            raise ValueError("reference bounds need concrete values (not traced ones)")
        still = freq == 0
        centre = float(off) + float(np.sum(amp[still] * np.sin(ph[still])))
        radius = float(np.sum(np.abs(amp[~still])))
        return centre - radius, centre + radius

    def max_frequency_hz(self) -> float:
        """The largest `frequency_hz` [Hz]."""
        f = concrete(self.frequency_hz)
        if f is None:
            raise ValueError("reference frequencies need concrete values (not traced ones)")
        return float(np.max(f)) if f.size else 0.0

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
                vals.append(check_real(f"reference sines[{i}].{key}", s.get(key, 0.0)))
            if vals[1] < 0:
                raise ValueError(f"reference sines[{i}].frequency_hz must be >= 0; got {vals[1]}")
            amps.append(vals[0])
            freqs.append(vals[1])
            phases.append(vals[2])
        return cls(check_real("reference offset", d.get("offset", 0.0)), amps, freqs, phases)

    @classmethod
    def from_json(cls, path: str | Path) -> SineSumReference:
        """Read a reference file (see `from_dict`); every error names the file."""
        p = Path(path)
        if not p.is_file():
            what = "is a folder, not a file" if p.is_dir() else "does not exist"
            raise ValueError(f"reference file {str(path)!r} {what}")
        try:
            d = json.loads(p.read_bytes().decode("utf-8"))
        except UnicodeDecodeError:
            raise ValueError(f"reference file {str(path)!r} is not a text (UTF-8 JSON) file") from None
        except json.JSONDecodeError as e:
            raise ValueError(f"reference file {str(path)!r} is not valid JSON: {e}") from None
        try:
            return cls.from_dict(d)
        except ValueError as e:
            raise ValueError(f"reference file {str(path)!r}: {e}") from None


def check_reference(reference: AbstractReference, stroke: tuple[float, float], *,
                    max_frequency_hz: float | None = MAX_REFERENCE_HZ, unit: str = "m") -> None:
    """Refuse, before anything runs, a reference that leaves the output's range `stroke`
    (`(0, L)` for the EHS: a piston cannot follow it and the run stops at once) or has a
    frequency above `max_frequency_hz` (default `MAX_REFERENCE_HZ`, justified beside it;
    None: no limit). The range is taken as numbers so that this floor needs no plant;
    `unit` is the output's unit, for the message."""
    if not isinstance(reference, AbstractReference):
        raise ValueError(f"reference must be an ehsjax.AbstractReference (e.g. SineSumReference); got {reference!r}")
    lo, hi = (float(v) for v in stroke)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"the output range must be a finite interval (lo, hi) with lo < hi; got {stroke!r}")
    rmin, rmax = reference.bounds()
    if rmin < lo or rmax > hi:
        raise ValueError(
            f"the reference spans [{rmin:.6g}, {rmax:.6g}] {unit} ({reference.to_dict()}), outside the output's "
            f"range [{lo:.6g}, {hi:.6g}] {unit}; the plant cannot follow it: change the reference's offset or "
            "amplitudes (or the plant's range)"
        )
    fmax = float(reference.max_frequency_hz())
    if max_frequency_hz is not None and fmax > max_frequency_hz:
        raise ValueError(
            f"reference frequency_hz {fmax:g} Hz is above this plant's {max_frequency_hz:g} Hz limit; "
            "frequencies are in Hz, not rad/s"
        )


def paper_reference() -> SineSumReference:
    """`x1d = 0.25 + 0.2 sin(pi t)` m, Section 5."""
    return SineSumReference(0.25, [0.2], [0.5], [0.0])
