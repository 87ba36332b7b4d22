"""Small numba kernels that several stage kernels call (warp, NCC, FFT matcher).

- fixedpoint's primitives behind plain calls (:func:`requant_sat`, :func:`requant_signed`,
  :func:`shift_round_call`, :func:`msb`): kernels call the primitives through these small
  wrappers rather than inlining them in numba's IR (which is slow to compile); LLVM inlines the
  wrappers and folds the constant formats and modes of a configuration's kernels.
- integral images and their box sums (:func:`integral_images`, :func:`box_sum`): the window
  sums of the NCC correlator and of the FFT matcher's normalization.
- :func:`reflect101`: the border rule of the window engines (OpenCV's ``BORDER_REFLECT_101``),
  the Harris engine's and the template pre-filter's.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fixedpoint.kernels import SATURATE, requant, shift_round

from .rsqrt import msb_index


@njit(cache=True)
def requant_sat(x, shift, word, signed, rounding):
    """A saturating register: :func:`fixedpoint.kernels.requant` with SATURATE; (value, overflow)."""
    return requant(x, shift, word, signed, rounding, SATURATE)


@njit(cache=True)
def requant_signed(x, shift, word, rounding, overflow):
    """A signed register: :func:`fixedpoint.kernels.requant` with signed = True; (value, overflow)."""
    return requant(x, shift, word, True, rounding, overflow)


@njit(cache=True)
def shift_round_call(x, shift, rounding):
    """:func:`fixedpoint.kernels.shift_round` behind a plain call."""
    return shift_round(x, shift, rounding)


@njit(cache=True)
def msb(x):
    """:func:`hdl_models.rsqrt.msb_index` (the leading-one detector) behind a plain call."""
    return msb_index(x)


@njit(cache=True, inline="always")
def integral_images(img, ii, jj):
    """Integral images of ``img`` [R, C] and of its squares into ``ii, jj`` [R + 1, C + 1] int64,
    zero in their first row and column: ii[r, c] = sum of img[:r, :c] (exact integers)."""
    for r in range(img.shape[0]):
        rs = np.int64(0)
        rq = np.int64(0)
        for c in range(img.shape[1]):
            v = np.int64(img[r, c])
            rs += v
            rq += v * v
            ii[r + 1, c + 1] = ii[r, c + 1] + rs
            jj[r + 1, c + 1] = jj[r, c + 1] + rq


@njit(cache=True, inline="always")
def box_sum(ii, r, c, h, w):
    """Sum over the h x w box at (r, c) from an integral image ``ii``."""
    return ii[r + h, c + w] - ii[r, c + w] - ii[r + h, c] + ii[r, c]


@njit(cache=True, inline="always")
def reflect101(i, n):
    """Index ``i`` of a row of ``n`` samples, mirrored about the edge samples (``|i| < n``):
    ``-1 -> 1``, ``n -> n - 2`` (OpenCV's ``BORDER_REFLECT_101``)."""
    if i < 0:
        return -i
    if i >= n:
        return 2 * n - 2 - i
    return i
