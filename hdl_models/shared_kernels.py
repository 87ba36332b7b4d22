"""Small numba kernels that several stage kernels call (warp, NCC, FFT matcher).

- fixedpoint's primitives behind plain calls (:func:`requant_sat`, :func:`requant_signed`,
  :func:`shift_round_call`, and :func:`msb`, the leading-one detector of
  :mod:`hdl_models.units.lod`): kernels call the primitives through these small wrappers rather
  than inlining them in numba's IR (which is slow to compile); LLVM inlines the wrappers and
  folds the constant formats and modes of a configuration's kernels.
- :func:`reflect101`: the border rule of the window engines (OpenCV's ``BORDER_REFLECT_101``),
  the Harris engine's and the template pre-filter's.
"""

from __future__ import annotations

from numba import njit

from fixedpoint.kernels import SATURATE, requant, shift_round

from .units.lod import msb_index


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
    """:func:`hdl_models.units.lod.msb_index` (the leading-one detector) behind a plain call."""
    return msb_index(x)


@njit(cache=True, inline="always")
def reflect101(i, n):
    """Index ``i`` of a row of ``n`` samples, mirrored about the edge samples (``|i| < n``):
    ``-1 -> 1``, ``n -> n - 2`` (OpenCV's ``BORDER_REFLECT_101``)."""
    if i < 0:
        return -i
    if i >= n:
        return 2 * n - 2 - i
    return i
