"""The leading-one detector: the index of the most significant set bit of a positive integer.

The normalizer in front of every unit with a mantissa (:mod:`.rsqrt`, :mod:`.recip`) and the
warp's coordinate generator use it. In hardware it is a priority encoder over the input word
(log2(width) levels of 2:1 selections, no multiplier); the model is the same binary search.

Datapath (``x`` an int64, 0 < x < 2**63): six halving steps, 32, 16, 8, 4, 2 and 1 bit wide;
each tests whether the remaining value is at least 2**s and, if so, shifts it right by s and
adds s to the index. The result p satisfies 2**p <= x < 2**(p+1), 0 <= p <= 62 (six bits).
Exact for every positive int64 (``tests/test_units.py`` checks it against Python's
``int.bit_length`` over every power of two and its neighbours and random values); ``x <= 0``
has no leading one and gives 0.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["msb_index"]


@njit(cache=True, inline="always")
def _halve(x, p, s):
    """One step of the leading-one search: (x >> s, p + s) when x >= 2**s, else (x, p)."""
    t = np.int64(x >= (np.int64(1) << s)) * s
    return x >> t, p + t


@njit(cache=True, inline="always")
def msb_index(x):
    """Index of the leading one of x > 0 (2**p <= x < 2**(p+1)); a leading-one detector.

    Written as a branch-free binary search so that loops calling it vectorize.
    """
    x, p = _halve(np.int64(x), np.int64(0), 32)
    x, p = _halve(x, p, 16)
    x, p = _halve(x, p, 8)
    x, p = _halve(x, p, 4)
    x, p = _halve(x, p, 2)
    return p + np.int64(x >= 2)
