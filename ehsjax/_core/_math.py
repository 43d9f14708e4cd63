"""Smooth stand-ins for the non-smooth functions of the paper.

The paper's laws contain `z**iota` with `iota = p/q` (p, q odd), read as the real
odd root `sign(z) |z|**iota`, and the orifice law contains `sqrt(dp)` of a pressure
drop that changes sign. Both have infinite derivatives at zero, so every gradient
through a zero crossing would be infinite or NaN, and an adaptive solver would see a
non-Lipschitz right-hand side. Each function below equals the exact one away from a
small, explicitly named neighbourhood of zero and is infinitely differentiable
everywhere, so values and derivatives stay consistent (finite differences agree
with autodiff). `sincos` is the sine and cosine of the references, and `vector_log`
the logarithm of the odd powers, in forms XLA vectorises.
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
    for the general `pow` on the CPU (`benchmarks/rhs_cost.py`; the loop's field came
    out bit-equal in both forms, `docs/rhs_cost_ab.json`), with the logarithm
    `vector_log`, which XLA vectorises.
    """
    return z * jnp.exp((0.5 * (iota - 1.0)) * vector_log(z * z + eps * eps))


# ln 2 in two parts (fdlibm's ln2_hi, ln2_lo): the first has 32 significant bits, so
# `k * _LN2[0]` is exact for every binary exponent `k` of a float64.
_LN2 = (6.93147180369123816490e-01, 1.90821492927058770002e-10)
_ATANH_SERIES = tuple(2.0 / (2 * j + 1) for j in range(11))  # log m = s * sum_j c_j s^(2j), s^1 .. s^21


@jax.custom_jvp
def _vector_log(x):
    """`log(x)` of float64 `x` from bit operations, multiplications, additions, one
    division and selections: within 3 ulp of numpy's for normal `x > 0`, `inf` at `inf`,
    `-inf` at 0 (and, as XLA's CPU `log`, at subnormals where the backend flushes them to
    zero), NaN below 0 and at NaN (`tests/test_plant.py`). Its derivative is `1 / x`.

    XLA's CPU backend calls libm once per element for a float64 `log`, as for `sin`
    (see `sincos`); this form vectorises (`proposed-revised`'s odd powers take three
    logarithms per evaluation of the right-hand side; `docs/benchmarks.md`, "The sweep
    against the compiled peer, round by round"). `x = m 2^k` with `m` in
    `[sqrt(1/2), sqrt(2)]` from the exponent bits; `log m = 2 atanh(s)`,
    `s = (m - 1) / (m + 1)`, `|s| <= 0.172`, by its series to `s^21` (truncation below
    1e-18); `log x = k ln 2 + log m` with ln 2 in two parts. The C export writes it as
    `log` (`ehsjax._loop._cgen`).
    """
    tiny = x < 2.2250738585072014e-308  # below the normal numbers: scaled up by 2^54 first
    xs = jnp.where(tiny, x * 2.0**54, x)
    bits = jax.lax.bitcast_convert_type(xs, jnp.int64)
    k = jax.lax.shift_right_arithmetic(bits, jnp.int64(52)) - jnp.where(tiny, 1023 + 54, 1023)
    m = jax.lax.bitcast_convert_type((bits & 0x000FFFFFFFFFFFFF) | 0x3FF0000000000000, jnp.float64)  # [1, 2)
    big = m > math.sqrt(2.0)
    m = jnp.where(big, 0.5 * m, m)
    k = (k + big.astype(jnp.int64)).astype(jnp.float64)
    s = (m - 1.0) / (m + 1.0)
    acc = _even_series(s * s, _ATANH_SERIES)
    out = k * _LN2[0] + (k * _LN2[1] + s * acc)
    out = jnp.where(x == jnp.inf, jnp.inf, out)
    out = jnp.where(xs == 0.0, -jnp.inf, out)  # zero, and subnormals where they are flushed to zero
    return jnp.where((x < 0) | jnp.isnan(x), jnp.nan, out)


@_vector_log.defjvp
def _vector_log_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    return _vector_log(x), dx / x


# A named call in the jaxpr (XLA inlines it), which the C generator writes as `log`.
vector_log = jax.jit(_vector_log)
VECTOR_LOG_CALL = _vector_log.__name__  # the call's name in a jaxpr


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
