"""numba primitives of the number system, for stage kernels to call inside their loops.

All values are raw integers (int64). Modes are passed as the integer values of
:class:`fixedpoint.Rounding` (TRUNCATE=0, HALF_UP=1, HALF_EVEN=2, HALF_AWAY=3) and
:class:`fixedpoint.Overflow` (WRAP=0, SATURATE=1), since numba kernels take plain integers.

Scalar primitives:

``shift_round(x, shift, rounding)``
    x * 2**-shift rounded to an integer (shift >= 0). What a register does when it drops
    ``shift`` LSBs. Exact for any int64 ``x`` (formats up to 63 bits, signed or unsigned).
``wrap(x, word, signed)`` / ``saturate(x, lo, hi)``
    Overflow handling into a ``word``-bit two's-complement (or unsigned) range.
``fit(x, word, signed, overflow)`` -> (value, overflowed)
    Overflow handling by mode, reporting whether the value was out of range.
``requant(x, shift, word, signed, rounding, overflow)`` -> (value, overflowed)
    Change of format: ``shift`` = src.frac - dst.frac (negative: shift left, exactly).
``quant(x, frac, word, signed, rounding, overflow)`` -> (value, overflowed)
    A float64 (finite) into raw integers of format (word, frac).

Array forms (``requant_array``, ``quant_array``) write into ``out`` and return the overflow count.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

TRUNCATE, HALF_UP, HALF_EVEN, HALF_AWAY = 0, 1, 2, 3
WRAP, SATURATE = 0, 1


@njit(cache=True, inline="always")
def shift_round(x, shift, rounding):
    """Round x / 2**shift to an integer (shift >= 0, any int64 x above -2**63)."""
    x = np.int64(x)
    if shift <= 0:
        return x
    if shift >= 63:
        # |x| < 2**63, so x / 2**shift lies in (-1, 1): the result is -1, 0 or 1 and only the
        # sign, exact halves (|x| = 2**62 at shift 63) and "more than half" matter.
        half = np.int64(1) << 62
        if rounding == TRUNCATE:
            return np.int64(-1) if x < 0 else np.int64(0)
        if shift > 63:
            return np.int64(0)  # |x / 2**shift| < 1/2
        if x > half:
            return np.int64(1)
        if x == half:
            return np.int64(0) if rounding == HALF_EVEN else np.int64(1)
        if x == -half:
            return np.int64(-1) if rounding == HALF_AWAY else np.int64(0)
        return np.int64(0)
    one = np.int64(1)
    q = x >> shift  # arithmetic shift: floor
    if rounding == TRUNCATE:
        return q
    rem = x - (q << shift)  # 0 <= rem < 2**shift
    half = one << (shift - 1)
    if rounding == HALF_UP:
        return q + one if rem >= half else q
    if rounding == HALF_EVEN:
        if rem > half or (rem == half and (q & one) == one):
            return q + one
        return q
    # HALF_AWAY: ties go up for x >= 0, down (stay at floor) for x < 0
    if rem > half or (rem == half and x >= 0):
        return q + one
    return q


@njit(cache=True, inline="always")
def wrap(x, word, signed):
    """Keep the low ``word`` bits of x (two's complement when signed)."""
    mask = (np.int64(1) << word) - np.int64(1)
    v = np.int64(x) & mask
    if signed and (v >> (word - 1)) & np.int64(1):
        v -= np.int64(1) << word
    return v


@njit(cache=True, inline="always")
def saturate(x, lo, hi):
    """Clamp x into [lo, hi]."""
    if x < lo:
        return np.int64(lo)
    if x > hi:
        return np.int64(hi)
    return np.int64(x)


@njit(cache=True, inline="always")
def range_of(word, signed):
    """(lo, hi) raw range of a word-bit format."""
    if signed:
        hi = (np.int64(1) << (word - 1)) - np.int64(1)
        return -hi - np.int64(1), hi
    return np.int64(0), (np.int64(1) << word) - np.int64(1)


@njit(cache=True, inline="always")
def fit(x, word, signed, overflow):
    """Overflow handling of x into word bits; returns (value, overflowed)."""
    lo, hi = range_of(word, signed)
    if x < lo or x > hi:
        if overflow == SATURATE:
            return saturate(x, lo, hi), True
        return wrap(x, word, signed), True
    return np.int64(x), False


@njit(cache=True, inline="always")
def requant(x, shift, word, signed, rounding, overflow):
    """Requantize raw x by ``shift`` = src.frac - dst.frac into (word, signed).

    A right shift rounds by ``rounding``; a left shift is exact, with the overflow decided on
    the unshifted value so that no bit is lost in the int64 (shift left by up to 4096 is fine).
    Returns (value, overflowed).
    """
    if shift >= 0:
        return fit(shift_round(x, shift, rounding), word, signed, overflow)
    k = -shift
    lo, hi = range_of(word, signed)
    if k >= 63:
        over = x != 0
    else:
        # raw * 2**k > hi  <=>  raw > floor(hi / 2**k);  raw * 2**k < lo  <=>  raw < ceil(lo / 2**k)
        over = x > (hi >> k) or x < -((-lo) >> k)
    if not over:
        return np.int64(x) << k, False
    if overflow == SATURATE:
        return (lo if x < 0 else hi), True
    if k >= word:
        return np.int64(0), True
    # (x * 2**k) mod 2**word == (x mod 2**(word-k)) * 2**k
    low = np.int64(x) & ((np.int64(1) << (word - k)) - np.int64(1))
    return wrap(low << k, word, signed), True


@njit(cache=True, inline="always")
def quant(x, frac, word, signed, rounding, overflow):
    """Quantize finite float64 x into raw integers of format (word, frac); (value, overflowed).

    x * 2**frac is exact in float64 (a power-of-two scaling) as long as the result is a normal
    number, and ``y - floor(y)`` is exact, so the rounding decision is exact; values beyond the
    int64 range are reduced with ``fmod``, which is exact too, so that WRAP keeps the right low
    bits of any float. When the scaling would underflow into the subnormals (very negative
    ``frac``: -0.5 at frac -1100 is 0 in float64, whose floor is not -1) or overflow to inf, the
    value is taken apart into its integer significand and exponent and requantized exactly
    (:func:`quant_exact`).
    """
    y = np.ldexp(x, frac)
    if not (np.isfinite(y) and (np.abs(y) >= _TINY or x == 0.0)):
        return quant_exact(x, frac, word, signed, rounding, overflow)
    fl = np.floor(y)
    r = y - fl
    up = False
    if rounding == HALF_UP:
        up = r >= 0.5
    elif rounding == HALF_EVEN:
        up = r > 0.5 or (r == 0.5 and np.fmod(fl, 2.0) != 0.0)
    elif rounding == HALF_AWAY:
        up = r > 0.5 or (r == 0.5 and y > 0.0)
    if up:
        fl += 1.0
    lo, hi = range_of(word, signed)
    if fl < lo or fl > hi:
        if overflow == SATURATE:
            return (lo if fl < lo else hi), True
        m = np.fmod(fl, np.ldexp(1.0, word))  # exact; |m| < 2**word <= 2**48
        return wrap(np.int64(m), word, signed), True
    return np.int64(fl), False


#: the smallest normal float64: a power-of-two scaling that lands at or above it is exact
_TINY = 2.2250738585072014e-308


@njit(cache=True)
def quant_exact(x, frac, word, signed, rounding, overflow):
    """:func:`quant` in integers: x = M * 2**E with M the 53-bit significand (exact, ``frexp``),
    so x * 2**frac = M * 2**(E + frac), which :func:`requant` rounds and fits exactly for any
    exponent. Returns (value, overflowed)."""
    if x == 0.0:
        return np.int64(0), False
    m, e = math.frexp(x)
    M = np.int64(math.ldexp(m, 53))  # |M| < 2**53, exact
    return requant(M, 53 - e - frac, word, signed, rounding, overflow)


@njit(cache=True, inline="always")
def _round_right(x, shift, rounding):
    """Branch-free right shift with rounding for 1 <= shift <= 62 (vectorizes in array loops)."""
    q = x >> shift
    rem = x & ((np.int64(1) << shift) - np.int64(1))
    half = np.int64(1) << (shift - 1)
    if rounding == HALF_UP:
        return q + np.int64(rem >= half)
    if rounding == HALF_EVEN:
        return q + np.int64((rem > half) | ((rem == half) & ((q & np.int64(1)) == np.int64(1))))
    if rounding == HALF_AWAY:
        return q + np.int64((rem > half) | ((rem == half) & (x >= 0)))
    return q


@njit(cache=True, parallel=True)
def requant_array(x, shift, word, signed, rounding, overflow, out):
    """Array form of :func:`requant` over flat int64 arrays; returns the overflow count.

    The common case, a right shift by 1..62 (or none), runs a branch-free loop per mode so that
    it vectorizes; other shifts take the general scalar path.
    """
    n = x.size
    count = 0
    lo, hi = range_of(word, signed)
    if 0 <= shift <= 62:
        for i in prange(n):
            v = _round_right(x[i], shift, rounding) if shift > 0 else x[i]
            o = (v < lo) | (v > hi)
            if overflow == SATURATE:
                r = min(max(v, lo), hi)
            else:
                r = wrap(v, word, signed)
            out[i] = r
            count += np.int64(o)
        return count
    for i in prange(n):
        v, o = requant(x[i], shift, word, signed, rounding, overflow)
        out[i] = v
        count += np.int64(o)
    return count


@njit(cache=True, parallel=True)
def quant_array(x, frac, word, signed, rounding, overflow, out):
    """Array form of :func:`quant` over flat float64 arrays; returns the overflow count.

    For |frac| <= 960 the power-of-two scaling is a multiplication (exact: no float64 value of
    interest under- or overflows by it) and the loop is branch-free on the in-range path.
    """
    n = x.size
    count = 0
    lo, hi = range_of(word, signed)
    flo, fhi = np.float64(lo), np.float64(hi)
    if abs(frac) <= 960:
        scale = np.ldexp(1.0, frac)
        for i in prange(n):
            y = x[i] * scale
            fl = np.floor(y)
            r = y - fl
            if rounding == HALF_UP:
                fl += np.float64(r >= 0.5)
            elif rounding == HALF_EVEN:
                fl += np.float64((r > 0.5) | ((r == 0.5) & (np.fmod(fl, 2.0) != 0.0)))
            elif rounding == HALF_AWAY:
                fl += np.float64((r > 0.5) | ((r == 0.5) & (y > 0.0)))
            # in range and exactly scaled (a normal result, or zero from zero): the fast path
            if flo <= fl <= fhi and (np.abs(y) >= _TINY or x[i] == 0.0):
                out[i] = np.int64(fl)
            else:
                v, o = quant(x[i], frac, word, signed, rounding, overflow)
                out[i] = v
                count += np.int64(o)
        return count
    for i in prange(n):
        v, o = quant(x[i], frac, word, signed, rounding, overflow)
        out[i] = v
        count += np.int64(o)
    return count


@njit(cache=True, parallel=True)
def range_violations(x, lo, hi):
    """How many elements of flat int64 ``x`` lie outside [lo, hi]; the first such index or -1."""
    n = x.size
    count = 0
    for i in prange(n):
        if x[i] < lo or x[i] > hi:
            count += 1
    first = -1
    if count:
        for i in range(n):
            if x[i] < lo or x[i] > hi:
                first = i
                break
    return count, first
