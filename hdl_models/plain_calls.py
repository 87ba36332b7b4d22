"""fixedpoint's numba primitives behind plain calls, for the stage kernels (warp, NCC).

Kernels call the primitives through these small wrappers rather than inlining them in numba's IR
(which is slow to compile); LLVM inlines the wrappers and folds the constant formats and modes
of a configuration's kernels.
"""

from __future__ import annotations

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
