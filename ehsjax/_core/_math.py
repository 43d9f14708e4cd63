"""Smooth stand-ins for the non-smooth functions of the paper.

The paper's laws contain `z**iota` with `iota = p/q` (p, q odd), read as the real
odd root `sign(z) |z|**iota`, and the orifice law contains `sqrt(dp)` of a pressure
drop that changes sign. Both have infinite derivatives at zero, so every gradient
through a zero crossing would be infinite or NaN, and an adaptive solver would see a
non-Lipschitz right-hand side. Each function below equals the exact one away from a
small, explicitly named neighbourhood of zero and is infinitely differentiable
everywhere, so values and derivatives stay consistent (finite differences agree
with autodiff). `sincos` is the sine and cosine of the references in a form XLA
vectorises.
"""

from __future__ import annotations

import math
from fractions import Fraction

import jax
import jax.numpy as jnp

from ._validate import is_integer


def odd_power(z, iota, eps):
    """`sign(z) |z|**iota`, regularised below `|z| ~ eps`.

    Implemented as `z * (z**2 + eps**2) ** ((iota - 1) / 2)`: exact up to a relative
    error of `(1 - iota)/2 * (eps/z)**2` for `|z| >> eps`, linear with slope
    `eps**(iota - 1)` at zero (finite), odd, smooth. The power of the positive
    `z**2 + eps**2` is taken as `exp(a log(.))`: 16.3 against 25.2 ns per f64 element
    for the general `pow` on the CPU (`benchmarks/rhs_cost.py`); the loop's field came
    out bit-equal in both forms (`docs/rhs_cost_ab.json`).
    """
    return z * jnp.exp((0.5 * (iota - 1.0)) * jnp.log(z * z + eps * eps))


def signed_sqrt(dp, dp_lam):
    """`sign(dp) sqrt(|dp|)` for orifice flows, with a laminar region of width `dp_lam`.

    `dp * (dp**2 + dp_lam**2) ** (-1/4)`: relative error `(dp_lam/dp)**2 / 4` for
    `|dp| >> dp_lam`, slope `1/sqrt(dp_lam)` at zero (a laminar orifice), smooth.
    """
    return dp * jax.lax.rsqrt(jnp.sqrt(dp * dp + dp_lam * dp_lam))  # (.)^(-1/4) without `pow`


# pi/2 in three parts (fdlibm's pio2_1, pio2_2, pio2_2t): the first two have 33 significant
# bits, so `k * part` is exact for |k| < 2^20, and the sum equals pi/2 to about 1e-32.
_PIO2 = (1.57079632673412561417e+00, 6.07710050630396597660e-11, 2.02226624879595063154e-21)
_SIN_TAYLOR = tuple((-1.0) ** j / math.factorial(2 * j + 1) for j in range(8))  # r^1 .. r^15
_COS_TAYLOR = tuple((-1.0) ** j / math.factorial(2 * j) for j in range(9))  # r^0 .. r^16


def _even_series(r2, coefficients):
    acc = coefficients[-1]
    for c in reversed(coefficients[:-1]):
        acc = c + r2 * acc
    return acc


def sincos(x):
    """`(sin x, cos x)` of float64 `x`, within 2.3e-16 of libm's for `|x| <= 1e6`
    (`tests/test_reference.py`), from multiplications, additions and selections only.

    XLA's CPU backend calls libm once per element for float64 `sin` and `cos`, and its
    fusion copies such an operation into each consumer: the reference of the paper's loop
    cost five libm calls per evaluation of the right-hand side, about a tenth of a
    64-configuration sweep (`docs/benchmarks.md`, "The sweep against the compiled peer,
    round by round"). This form
    vectorises. The argument is reduced to `r = x - k pi/2`, `|r| <= pi/4`, with pi/2 in
    three parts (exact products for `|k| < 2^20`, i.e. `|x|` up to about 1.6e6), then
    Taylor series to degree 15 and 16 (truncation below 5e-17 on `|r| <= pi/4`), and the
    quadrant `k mod 4` picks signs and roles. `k` is piecewise constant, so derivatives
    are the series' own: within 1.5e-15 of `cos` and `-sin`.
    """
    k = jnp.round(x * (2.0 / math.pi))
    r = ((x - k * _PIO2[0]) - k * _PIO2[1]) - k * _PIO2[2]
    r2 = r * r
    s = r * _even_series(r2, _SIN_TAYLOR)
    c = _even_series(r2, _COS_TAYLOR)
    q = k - 4.0 * jnp.floor(0.25 * k)  # k mod 4, in {0, 1, 2, 3}
    sin = jnp.where(q == 0, s, jnp.where(q == 1, c, jnp.where(q == 2, -s, -c)))
    cos = jnp.where(q == 0, c, jnp.where(q == 1, -s, jnp.where(q == 2, -c, s)))
    return sin, cos


def check_iota(p: int, q: int) -> Fraction:
    """Validate `iota = p/q` with p, q odd positive integers and 1/2 < iota < 1."""
    if not (is_integer(p) and is_integer(q)):
        raise ValueError(f"iota must be given as two odd integers (p, q); got p={p!r}, q={q!r}")
    if p <= 0 or q <= 0 or p % 2 == 0 or q % 2 == 0:
        raise ValueError(f"iota = p/q needs odd positive p and q; got p={p}, q={q}")
    frac = Fraction(p, q)
    if not (Fraction(1, 2) < frac < 1):
        raise ValueError(f"iota = {p}/{q} = {float(frac):.6g} is outside (1/2, 1)")
    return frac


def parse_iota(value) -> tuple[int, int]:
    """Accept `(p, q)`, `"p/q"` or a float equal to a ratio of small odd integers."""
    if isinstance(value, tuple | list) and len(value) == 2:
        p, q = int(value[0]), int(value[1])
        if p != value[0] or q != value[1]:
            raise ValueError(f"iota=(p, q) must be integers; got {value!r}")
    elif isinstance(value, str):
        try:
            ps, qs = value.split("/")
            p, q = int(ps), int(qs)
        except ValueError:
            raise ValueError(f"iota must look like 'p/q'; got {value!r}") from None
    else:
        try:
            f = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"iota must be 'p/q', (p, q) or a number; got {value!r}") from None
        if not jnp.isfinite(f):
            raise ValueError(f"iota must be finite; got {value!r}")
        frac = Fraction(f).limit_denominator(999)
        if abs(float(frac) - f) > 1e-12:
            raise ValueError(f"iota={value!r} is not a ratio of integers with q < 1000")
        p, q = frac.numerator, frac.denominator
        # 3/5 given as 0.6 -> (3, 5); 0.75 -> (3, 4) is then rejected for even q
    check_iota(p, q)
    return p, q
