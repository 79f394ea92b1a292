"""Transcendentals and rounding built from exact IEEE operations only.

Library ``sin``, ``pow`` or ``exp`` (numpy's SIMD loops, OpenCV's kernels, even
the C library behind :mod:`math`) return results that differ in the last bit
from one CPU, instruction set, OS or library version to the next; one such bit
is enough to move an 8-bit pixel across a rounding boundary. Everything here
uses only ``+ - * /``, ``sqrt``, ``floor``/``rint``, ``frexp``/``ldexp`` and
comparisons, each a separate numpy ufunc call (so no compiler can fuse a
multiply and an add), evaluated in a fixed order with fixed float64
coefficients. IEEE-754 defines each of these results exactly, so the functions
return the same bits on every machine. Accuracy is a few float64 ulps, far below
what reaches a float32 or an 8-bit sample.

The rounding rule of the project: round to nearest, ties to even — every 8-bit
value is :func:`unit_to_uint8` of a float32 intensity; :func:`round_half_even_div`
applies the same rule to integer quotients.
"""

from __future__ import annotations

import functools

import numpy as np

#: 2π, π/2, ln 2 and log2(e) as the nearest float64 (Python parses the literals exactly).
TWO_PI = 6.283185307179586
LN2 = 0.6931471805599453
LOG2_E = 1.4426950408889634
SQRT_HALF = 0.7071067811865476

# Taylor coefficients from exact integer factorials, one correctly rounded division each.
_FACT = [1]
for _k in range(1, 24):
    _FACT.append(_FACT[-1] * _k)
_SIN = tuple((-1) ** k / _FACT[2 * k + 1] for k in range(8))  # x - x^3/3! + ... (to x^15)
_COS = tuple((-1) ** k / _FACT[2 * k] for k in range(9))  # 1 - x^2/2! + ... (to x^16)
_EXP = tuple(1 / _FACT[k] for k in range(15))  # e^z to z^14, |z| <= ln2 / 2
_ATANH = tuple(1 / (2 * k + 1) for k in range(12))  # atanh(s)/s to s^22


def _horner(x, coefficients):
    """``c0 + c1 x + c2 x^2 + ...`` by Horner's rule, one multiply then one add per step."""
    result = np.full(np.shape(x), coefficients[-1], dtype=np.float64)
    for c in coefficients[-2::-1]:
        result *= x
        result += c
    return result


def sincos_turns(turns):
    """``(sin(2π t), cos(2π t))`` of angles in turns (1 turn = 360°), float64.

    The argument is reduced exactly to the nearest quarter turn (``t - q/4``, with
    ``q = rint(4 t)``), so the polynomial only sees ``|x| <= π/4``.

    Parameters
    ----------
    turns : array_like
        Angles in turns, any shape.

    Returns
    -------
    sin, cos : numpy.ndarray
        float64, shaped like ``turns``.
    """
    t = np.asarray(turns, dtype=np.float64)
    quarter = np.rint(t * 4.0)
    x = (t - quarter * 0.25) * TWO_PI
    x2 = x * x
    s = x * _horner(x2, _SIN)
    c = _horner(x2, _COS)
    q = np.asarray(quarter, dtype=np.int64) & 3
    sin = np.where(q == 0, s, np.where(q == 1, c, np.where(q == 2, -s, -c)))
    cos = np.where(q == 0, c, np.where(q == 1, -s, np.where(q == 2, -c, s)))
    return sin, cos


_SIN_HALF = tuple((-1) ** k / _FACT[2 * k + 1] for k in range(11))  # to x^21, |x| <= π/2


_SIN_HALF_32 = tuple(np.float32(c) for c in _SIN_HALF[:7])  # to x^13: below float32 rounding


def sin_turns(turns):
    """``sin(2π t)``: ``t`` reduced exactly to ``[-¼, ¼]`` (``sin(π - x) = sin x``), one odd
    polynomial. float32 in, float32 out (a shorter polynomial, accurate to float32); else float64."""
    t = np.asarray(turns)
    single = t.dtype == np.float32
    t = t if single else t.astype(np.float64)
    kind = t.dtype.type
    r = t - np.rint(t)  # [-1/2, 1/2], exact
    half = np.where(r < 0, kind(-0.5), kind(0.5))
    r = np.where(np.abs(r) > kind(0.25), half - r, r)  # [-1/4, 1/4], exact
    x = r * kind(TWO_PI)
    if not single:
        return x * _horner(x * x, _SIN_HALF)
    x2 = x * x
    result = np.full(x.shape, _SIN_HALF_32[-1], np.float32)
    for c in _SIN_HALF_32[-2::-1]:
        result *= x2
        result += c
    return x * result


@functools.lru_cache(maxsize=32)
def power_table(exponent: float, steps: int = 4096):
    """``(steps + 1,)`` float32 table of ``u ** exponent`` at ``u = i / steps`` (:func:`power`; cached,
    read-only)."""
    table = power(np.arange(steps + 1, dtype=np.float64) / steps, exponent).astype(np.float32)
    table.setflags(write=False)
    return table


def power_unit(u, exponent: float, steps: int = 4096):
    """``u ** exponent`` for ``u`` in ``[0, 1]`` by linear interpolation in :func:`power_table`
    (exact operations; error below 1e-5 for exponents up to ~30), float32."""
    table, rise = _power_steps(float(exponent), steps)
    position = np.clip(np.asarray(u, dtype=np.float32), 0, 1) * np.float32(steps)
    below = np.minimum(position.astype(np.int32), steps - 1)  # truncation = floor (position >= 0)
    t = position - below.astype(np.float32)
    return (
        np.take(table, below) + np.take(rise, below) * t
    )  # take: the gather of table[below], faster


@functools.lru_cache(maxsize=32)
def _power_steps(exponent: float, steps: int):
    """:func:`power_table` and its steps ``table[i + 1] - table[i]`` (the float32 difference
    :func:`power_unit` would take per pixel), both read-only."""
    table = power_table(exponent, steps)
    rise = table[1:] - table[:-1]
    rise.setflags(write=False)
    return table, rise


def sincos_degrees(degrees):
    """``(sin, cos)`` of angles in degrees, float64 (see :func:`sincos_turns`)."""
    return sincos_turns(np.asarray(degrees, dtype=np.float64) / 360.0)


def log2(x):
    """Base-2 logarithm of positive ``x`` (float64): exponent from ``frexp`` plus an
    ``atanh`` series of the mantissa in ``[√½, √2)``."""
    x = np.asarray(x, dtype=np.float64)
    mantissa, exponent = np.frexp(x)
    low = mantissa < SQRT_HALF
    mantissa = np.where(low, mantissa * 2.0, mantissa)
    exponent = exponent - low.astype(exponent.dtype)
    s = (mantissa - 1.0) / (mantissa + 1.0)
    ln_mantissa = (s * 2.0) * _horner(s * s, _ATANH)
    return exponent.astype(np.float64) + ln_mantissa * LOG2_E


def exp2(y):
    """``2 ** y`` (float64): ``ldexp`` of a Taylor series on ``|y - rint(y)| <= ½``."""
    y = np.asarray(y, dtype=np.float64)
    whole = np.rint(y)
    z = (y - whole) * LN2
    return np.ldexp(_horner(z, _EXP), whole.astype(np.int64).astype(np.int32))


def exp(x):
    """``e ** x`` (float64) as ``2 ** (x log2 e)``."""
    return exp2(np.asarray(x, dtype=np.float64) * LOG2_E)


def log(x):
    """Natural logarithm of positive ``x`` (float64)."""
    return log2(x) * LN2


def power(x, exponent):
    """``x ** exponent`` for ``x >= 0`` (float64); ``0 ** e`` is 0 for ``e > 0``.

    Parameters
    ----------
    x : array_like
        Non-negative bases.
    exponent : float or array_like
        Exponents (any real).

    Returns
    -------
    numpy.ndarray
        float64, broadcast of the two.
    """
    x = np.asarray(x, dtype=np.float64)
    positive = x > 0
    safe = np.where(positive, x, 1.0)
    out = exp2(np.asarray(exponent, dtype=np.float64) * log2(safe))
    return np.where(positive, out, 0.0)


def round_half_even_div(numerator, denominator: int):
    """``numerator / denominator`` rounded to the nearest integer, ties to even (integers in, int64 out).

    Parameters
    ----------
    numerator : numpy.ndarray
        Non-negative integer array.
    denominator : int
        Positive.
    """
    numerator = np.asarray(numerator, dtype=np.int64)
    quotient, remainder = np.divmod(numerator, int(denominator))
    twice = remainder * 2
    up = (twice > denominator) | ((twice == denominator) & ((quotient & 1) == 1))
    return quotient + up


def unit_to_uint8(image):
    """Float intensities in ``[0, 1]`` to uint8: ``rint(clip(x, 0, 1) * 255)``, ties to even.

    ``x * 255`` is one correctly rounded float multiply in the dtype of ``image``; NaN maps to 0.
    """
    image = np.asarray(image)
    scaled = image * image.dtype.type(255)  # clip(x, 0, 1) · 255 = clip(x · 255, 0, 255)
    np.fmax(scaled, 0, out=scaled)  # fmax: NaN -> 0
    np.minimum(scaled, 255, out=scaled)
    return np.rint(scaled, out=scaled).astype(np.uint8)


def standard_normal(rng, size):
    """Standard normal draws (float64) by the Box–Muller transform of ``rng.random`` pairs.

    numpy's ``Generator.normal`` / ``standard_normal`` use a ziggurat whose rejection steps call
    the C library's ``exp`` and ``log``, whose last bit may differ between platforms; here the
    uniforms are numpy's (exact: bits of the stream scaled by a power of two) and :func:`log` and
    :func:`sincos_turns` are this module's, so the draws are the same everywhere.

    Parameters
    ----------
    rng : numpy.random.Generator
        Consumes ``2 * ceil(n / 2)`` doubles for ``n`` draws.
    size : int or tuple of int
        Shape of the result.
    """
    shape = (int(size),) if np.ndim(size) == 0 else tuple(int(s) for s in size)
    n = int(np.prod(shape, dtype=np.int64))
    pairs = (n + 1) // 2
    u1 = 1.0 - rng.random(pairs)  # (0, 1]: log is finite
    u2 = rng.random(pairs)
    radius = np.sqrt(-2.0 * log(u1))
    sin, cos = sincos_turns(u2)
    return np.concatenate([radius * cos, radius * sin])[:n].reshape(shape)
