"""Small numba kernels that several stage kernels call (warp, NCC, FFT matcher).

- fixedpoint's primitives behind plain calls (:func:`requant_sat`, :func:`requant_signed`,
  :func:`shift_round_call`, and :func:`msb`, the leading-one detector of
  :mod:`hdl_models.units.lod`): kernels call the primitives through these small wrappers rather
  than inlining them in numba's IR (which is slow to compile); LLVM inlines the wrappers and
  folds the constant formats and modes of a configuration's kernels.
- Branch-free forms for vector loops, where a kernel knows its operands' ranges: :func:`mulu`
  and :func:`muls` (unsigned and signed 32 x 32-bit products), :func:`rsh_c`, :func:`rsh_v` and
  :func:`rsh_sum` (rounded right shifts, the integers of ``shift_round`` for |x| < 2**62).
- :func:`load_u16`: two adjacent bytes of a uint8 array in one load (the warp's tap pairs).
- :func:`reflect101`: the border rule of the window engines (OpenCV's ``BORDER_REFLECT_101``),
  the Harris engine's and the template pre-filter's.
"""

from __future__ import annotations

import sys

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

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


@njit(cache=True, inline="always")
def mulu(a, b, narrow):
    """a * b; with ``narrow`` (both known to lie in [0, 2**32)) as a 32 x 32 -> 64-bit product."""
    if narrow:
        return np.int64(np.uint64(np.uint32(a)) * np.uint64(np.uint32(b)))
    return np.int64(a) * np.int64(b)


@njit(cache=True, inline="always")
def muls(a, b, narrow):
    """a * b; with ``narrow`` (both known to lie in [-2**31, 2**31)) as a signed 32 x 32 -> 64-bit
    product (AVX2 has no 64 x 64-bit one: emulated, it takes three multiplies and five more)."""
    if narrow:
        return np.int64(np.int32(a)) * np.int64(np.int32(b))
    return np.int64(a) * np.int64(b)


@njit(cache=True, inline="always")
def rsh_c(x, s, rounding):
    """x / 2**s rounded, s a constant >= 0: :func:`fixedpoint.kernels.shift_round` for
    |x| < 2**62, branch-free."""
    if s <= 0:
        return np.int64(x)
    return rsh_v(x, s, rounding)


@njit(cache=True, inline="always")
def rsh_v(x, s, rounding):
    """x / 2**s rounded for 1 <= s <= 62 (s may vary at run time) and |x| < 2**62.

    floor((x + c) / 2**s) with c = 2**(s-1) (HALF_UP), 2**(s-1) - 1 + (floor(x / 2**s) odd)
    (HALF_EVEN), 2**(s-1) - 1 + (x >= 0) (HALF_AWAY), 0 (TRUNCATE): the same integers as
    :func:`fixedpoint.kernels.shift_round`, without its branches on the shift.
    """
    return rsh_sum(x, s, rounding) >> s


@njit(cache=True, inline="always")
def rsh_sum(x, s, rounding):
    """x + c, the sum whose floor / 2**s is :func:`rsh_v` (its rounding constant c added): for a
    kernel that shifts it itself (e.g. only the low bits of the result are kept)."""
    x = np.int64(x)
    half = np.int64(1) << (s - 1)
    if rounding == 1:
        return x + half
    if rounding == 2:
        return x + (half - 1) + ((x >> s) & 1)
    if rounding == 3:
        return x + (half - 1) + np.int64(x >= 0)
    return x


if sys.byteorder != "little":  # load_u16's byte order
    raise ImportError("hdl_models.shared_kernels.load_u16 assumes a little-endian CPU")


@intrinsic
def load_u16(typingctx, flat, i):
    """``flat[i] | flat[i + 1] << 8`` (uint32) for a 1-D uint8 array, as one unaligned 16-bit load.

    The warp's interpolator reads each pixel's taps as two such pairs (x0, x0 + 1 of rows y0 and
    y0 + 1): two loads instead of four byte loads and their shifts.
    No bounds check (like numba's indexing): the caller keeps ``i + 1`` inside the array. numpy
    has no unaligned view at odd offsets, hence an intrinsic (little-endian: checked at import).
    """
    if not (isinstance(flat, types.Array) and flat.dtype == types.uint8 and flat.ndim == 1
            and isinstance(i, types.Integer)):
        return None

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        idx = context.cast(builder, args[1], signature.args[1], types.intp)
        ptr = builder.bitcast(builder.gep(ary.data, [idx]), ir.IntType(16).as_pointer())
        return builder.zext(builder.load(ptr, align=1), ir.IntType(32))

    return types.uint32(flat, i), codegen
