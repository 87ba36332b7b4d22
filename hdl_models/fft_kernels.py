"""numba kernels of the fixed-point FFT core; the datapath they implement is specified in
:mod:`hdl_models.fft`.

Everything here is raw integer arithmetic (int64 sums and products; no float) with every rounding
point equal to ``shift_round`` and every register to ``fit`` of :mod:`fixedpoint.kernels`.
Implementation notes that do not change a bit:

* A radix-2 DIT stage pairs elements ``h = 2**s`` apart in the bit-reversed buffer ``y``. The model
  runs the first ``zs`` stages on ``z = y[rev]`` (i.e. on the natural-order input), where the same
  butterflies pair elements ``n / 2h`` apart and all the butterflies of a block share one twiddle,
  then gathers once into ``y`` order (into the destination buffer) for the remaining stages. Both
  forms have long contiguous inner loops that LLVM vectorizes; the butterflies and their order of
  evaluation inside a stage are irrelevant to the result (each output is one exact sum, rounded
  once).
* Fast path (:func:`frame_fast`, used by every transform): when every register of the pass fits
  32 bits (decided statically from the configuration, see ``fft.storage_proto``) the multiplier
  operands are marked as 32-bit values, so that the products are single 32 x 32 -> 64 bit
  multiplies (the data stays in int64 words: no conversions in the loop); the rounding
  mode is a compile-time constant with a branch-free HALF_EVEN (2**(sh-1) + 2**63 added once per
  butterfly, the shift a logical one on the offset word, ties cleared to even by a mask); each
  stage's range is tracked as the OR of one's-complement magnitudes (the only thing the block
  exponent and the range check read: its bit length); the twiddles come from compact per-stage
  tables; the stage loops are compiled for 512-bit vectors where the CPU has them.
* The stages first run without per-value overflow handling; a frame in which a value left its
  register (scaled mode only) is re-run with every value fitted and counted by the reference loop
  (:func:`_stages`, :func:`stage_checked`) - the same bits, since fit() is the identity in range.
* An all-zero frame (e.g. the rows of a zero-padded template below the template) transforms to
  zeros with no shift in every mode; it is skipped, which is exact. A frame whose samples beyond
  the first n / 2**p are zero (the template's rows, and its columns in the 2-D column pass)
  meets only zero b operands in its first p stages: they run on the first n / 2**p samples and
  are then replicated (:func:`_replicated_stages`), which is exact too.
* 2-D: the row, column and output passes are :mod:`hdl_models.fft2d_kernels`.
"""

from __future__ import annotations

import numpy as np
from numba import njit, types
from numba.extending import intrinsic

from fixedpoint.jitcache import keyed
from fixedpoint.kernels import HALF_EVEN, SATURATE, TRUNCATE, fit, shift_round

from .units.lod import msb_index

SCALED, UNSCALED, BFP = 0, 1, 2
BFP_GUARD = 2


@njit(cache=True, inline="always")
def ones_magnitude(v):
    """One's-complement magnitude (v, or ~v when negative): what an OR-reduction max detector sees."""
    return v ^ (v >> np.int64(63))


@njit(cache=True, inline="always")
def bitlen(x):
    """Bits of a non-negative integer (0 for 0): the leading-one detector's index plus one
    (:func:`hdl_models.units.lod.msb_index`, the one LOD of the workbench)."""
    x = np.int64(x)
    return np.int64(x > 0) * (msb_index(x) + 1)


@njit(cache=True, inline="always")
def _block(xr, xi, b, L):
    """Views of block b of a stage: its upper half [2bL, 2bL + L) (re, im), then its lower half."""
    base = 2 * L * b
    return xr[base:base + L], xi[base:base + L], xr[base + L:base + 2 * L], xi[base + L:base + 2 * L]


@njit(cache=True, inline="always")
def _bfly(ar_, ai_, br_, bi_, j, wr, wi, F, sh, w, rnd, ovf, checked):
    """One radix-2 DIT butterfly, in place: (a, b) <- (a + W b, a - W b), each output exact then
    rounded once by ``sh`` bits and (``checked``) fitted into ``w`` bits. Returns (overflows, OR of
    magnitudes). Unchecked, the outputs are stored unfitted; the caller verifies the range."""
    br = br_[j]
    bi = bi_[j]
    tr = br * wr - bi * wi
    ti = br * wi + bi * wr
    ar = ar_[j] << F
    ai = ai_[j] << F
    if checked:
        xr, o1 = fit(shift_round(ar + tr, sh, rnd), w, True, ovf)
        xi, o2 = fit(shift_round(ai + ti, sh, rnd), w, True, ovf)
        yr, o3 = fit(shift_round(ar - tr, sh, rnd), w, True, ovf)
        yi, o4 = fit(shift_round(ai - ti, sh, rnd), w, True, ovf)
        c = np.int64(o1) + np.int64(o2) + np.int64(o3) + np.int64(o4)
    else:
        xr = shift_round(ar + tr, sh, rnd)
        xi = shift_round(ai + ti, sh, rnd)
        yr = shift_round(ar - tr, sh, rnd)
        yi = shift_round(ai - ti, sh, rnd)
        c = np.int64(0)
    ar_[j] = xr
    ai_[j] = xi
    br_[j] = yr
    bi_[j] = yi
    return c, ones_magnitude(xr) | ones_magnitude(xi) | ones_magnitude(yr) | ones_magnitude(yi)


@njit(cache=True, inline="always")
def _stage(xr, xi, L, nblk, twr, twi, F, sh, w, rnd, ovf, checked):
    """One stage: block b pairs elements [2bL, 2bL + L) with [2bL + L, 2bL + 2L); butterfly q = bL + i
    uses twiddle (twr[q], twi[q]). Returns (overflow count, OR of output magnitudes)."""
    # sh = F + k lies in 7..34: the clamp is a no-op that lets LLVM prove 0 < sh < 63, fold
    # shift_round's range branches and vectorize the loop
    sh = max(np.int64(1), min(np.int64(62), sh))
    cnt = np.int64(0)
    orm = np.int64(0)
    for b in range(nblk):
        ar_, ai_, br_, bi_ = _block(xr, xi, b, L)
        wr_ = twr[b * L:b * L + L]
        wi_ = twi[b * L:b * L + L]
        for i in range(L):
            c, o = _bfly(ar_, ai_, br_, bi_, i, wr_[i], wi_[i], F, sh, w, rnd, ovf, checked)
            cnt += c
            orm |= o
    return cnt, orm


# Two compiled forms of the stage loop (each compiled once; more copies, or inlining them into the
# callers, would multiply numba's compile time): unchecked HALF_EVEN - the default - with the
# rounding as a constant, so that shift_round folds and the loop vectorizes; and a checked form
# with every mode a run-time value, for TRUNCATE and for re-running frames that overflowed.
@njit(cache=True)
def _stage_half_even(xr, xi, L, nblk, twr, twi, F, sh, w):
    return _stage(xr, xi, L, nblk, twr, twi, F, sh, w, HALF_EVEN, SATURATE, False)


@njit(cache=True)
def stage_checked(xr, xi, L, nblk, twr, twi, F, sh, w, rnd, ovf):
    """The stage with every output fitted and counted (modes as run-time values)."""
    return _stage(xr, xi, L, nblk, twr, twi, F, sh, w, rnd, ovf, True)


@njit(cache=True)
def _gather(dr, di, sr, si, rev):
    """dr[k] = sr[rev[k]] (and im): z order to y order, into the other buffer (no copy back)."""
    for k in range(dr.size):
        dr[k] = sr[rev[k]]
        di[k] = si[rev[k]]


@njit(cache=True, inline="always")
def _stage_shift(mode, s, shift_sch, w, mag):
    """(right shift, register word) of stage ``s``: the schedule's shift (SCALED), none and a
    growing register (UNSCALED), or the shift that keeps BFP_GUARD bits of headroom above the
    bound ``mag`` of the stage's input (BLOCK_FLOATING_POINT)."""
    if mode == SCALED:
        return np.int64(shift_sch[s]), np.int64(w)
    if mode == UNSCALED:
        return np.int64(0), np.int64(w + s + 2)
    head = (w - 1) - bitlen(mag)
    return np.int64(max(0, BFP_GUARD - head)), np.int64(w)


@njit(cache=True, inline="always")
def _stage_plan(s, zs, n, mode, shift_sch, w, mag):
    """(right shift, register word, L, nblk, perblock) of stage ``s`` (:func:`_stage_shift`): a
    z-order stage (s < zs) pairs elements L = n / 2h apart in h blocks that share one twiddle
    each; a y-order stage pairs them L = h apart in n / 2h blocks (h = 2**s)."""
    k, ws = _stage_shift(mode, s, shift_sch, w, mag)
    h = np.int64(1) << s
    if s < zs:
        return k, ws, n // (2 * h), h, True
    return k, ws, h, n // (2 * h), False


@njit(cache=True, inline="always")
def _stage_data(s, zs, xr, xi, tr, ti, rev):
    """The buffers stage ``s`` works on: ``tr, ti`` (natural order) for the z-order stages, then
    ``xr, xi`` (y order), gathered from ``tr, ti`` on entering stage ``zs``."""
    if s == zs:
        _gather(xr, xi, tr, ti, rev)
    if s < zs:
        return tr, ti
    return xr, xi


@njit(cache=True)
def _stages(xr, xi, tr, ti, m, zs, rev, twr, twi, F, mode, shift_sch, w, rnd, ovf, shifts, orm, checked):
    """All stages of a frame held in ``tr, ti`` (natural order); the result lands in ``xr, xi``.

    The z-order stages run on ``tr, ti``, one gather moves the data into ``xr, xi`` in y order, the
    remaining stages run there. Unchecked, it stops and returns ok = False as soon as a stage wrote
    a value outside its register (the checked re-run then gives the exact fitted result).
    """
    n = np.int64(1) << m
    cnt = np.int64(0)
    total = np.int64(0)
    for s in range(m):
        ar, ai = _stage_data(s, zs, xr, xi, tr, ti, rev)
        k, ws, L, nblk, _ = _stage_plan(s, zs, n, mode, shift_sch, w, orm)
        shifts[s] = k
        total += k
        sh = F + k
        if rnd == HALF_EVEN and not checked:
            c, o = _stage_half_even(ar, ai, L, nblk, twr[s], twi[s], F, sh, ws)
        else:
            c, o = stage_checked(ar, ai, L, nblk, twr[s], twi[s], F, sh, ws, rnd, ovf)
        if not checked and bitlen(o) > ws - 1:
            return cnt, total, False
        cnt += c
        orm = o
    if zs >= m:
        _gather(xr, xi, tr, ti, rev)
    return cnt, total, True


@njit(cache=True, inline="always")
def _zero_frame(xr, xi, shifts, n, m):
    """The transform of an all-zero frame: zeros with no shift in any stage, exact in every mode
    (the skipped frames of the module docstring); returns (overflow count, sum of shifts) = (0, 0)."""
    for k in range(n):
        xr[k] = 0
        xi[k] = 0
    for s in range(m):
        shifts[s] = 0
    return np.int64(0), np.int64(0)


@njit(cache=True)
def frame(sr, si, xr, xi, tr, ti, m, zs, rev, twr, twi, F, mode, shift_sch, w, rnd, ovf, shifts):
    """Transform the natural-order frame ``sr, si`` (values within ``w`` bits) into ``xr, xi``
    (natural-order result); ``tr, ti`` are scratch. The source is only read.

    ``twr, twi`` [m, n/2] are the twiddles of every stage in loop order (z order for s < zs, y order
    after). ``shifts[s]`` receives the right shift of stage s. Returns (overflow count, sum of shifts),
    or (-1, 0) without transforming when a source value does not fit ``w`` bits (the input range
    check comes free with the OR of magnitudes the first stage needs anyway).

    The stages first run without per-value overflow handling, checking each stage's range by its
    OR of magnitudes; only a frame in which some value left its register (possible in scaled mode
    alone) is re-run from the source with every value fitted and counted. Both give the bits of
    the fitted datapath: fit() is the identity on in-range values.
    """
    n = np.int64(1) << m
    orm = np.int64(0)
    nz = np.int64(0)
    for k in range(n):
        a = sr[k]
        b = si[k]
        tr[k] = a
        ti[k] = b
        orm |= ones_magnitude(a) | ones_magnitude(b)
        nz |= a | b
    if bitlen(orm) > w - 1:  # an input outside the w-bit register: the caller reports it
        return np.int64(-1), np.int64(0)
    if nz == 0:  # (not orm: a frame of -1s has magnitude 0 but is not zero)
        return _zero_frame(xr, xi, shifts, n, m)
    cnt, total, ok = _stages(xr, xi, tr, ti, m, zs, rev, twr, twi, F, mode, shift_sch, w, rnd, ovf, shifts,
                             orm, False)
    if not ok:
        tr[:] = sr
        ti[:] = si
        cnt, total, ok = _stages(xr, xi, tr, ti, m, zs, rev, twr, twi, F, mode, shift_sch, w, rnd, ovf, shifts,
                                 orm, True)
    return cnt, total


# -- fast path -------------------------------------------------------------------------------------
# The stage loops below compute the same butterflies as _stage, with four differences that do
# not change a bit: when every stage register of the pass has at most 32 bits the multiplier
# operands are passed through int32 (_op), so that LLVM multiplies with vpmuldq, a single
# 32 x 32 -> 64 bit instruction, instead of a 3-uop 64-bit multiply; the rounding is the
# branch-free form of HALF_EVEN (or TRUNCATE) with the mode a compile-time constant; its shift is
# a logical one on the sum offset by 2**63 (_fin: AVX2 has no 64-bit arithmetic shift); the range
# of a stage is the OR of one's-complement magnitudes (three instructions a value on AVX2, where
# a 64-bit max or min is a compare and a blend each), the only thing the block exponent and the
# range check read. On this machine (AVX2) the last two took a 1024-point frame from 12.7 to
# 9.6 us, the same bits. The twiddles come from compact tables, one word per distinct twiddle of
# a stage (h words for stage s, h = 2**s; see fft._ctables).

@njit(cache=True, inline="always")
def _fin(u, ush, mask, C, rnd):
    """shift_round(s, sh, rnd) from u = s + 2**(sh-1) + 2**63 (HALF_EVEN) or u = s + 2**63
    (TRUNCATE), as uint64 (mod 2**64: exact, s + 2**(sh-1) < 2**63), 1 <= sh <= 62,
    ush = sh, mask = 2**sh - 1, C = 2**(63-sh), branch-free.

    The 2**63 makes the word non-negative, so the shift is a logical one (one instruction on AVX2,
    which has no 64-bit arithmetic shift: emulated, it takes three); a multiple of 2**sh, it
    leaves the low bits - the tie test - alone and comes off the quotient as C. HALF_EVEN:
    floor(t / 2**sh) rounds half up; a tie (s exactly halfway, i.e. t a multiple of 2**sh) made
    it q + 1 - cleared to even: the all-ones tie mask minus one (-2 for a tie, -1 otherwise)
    ANDed in. The 2**(sh-1) + 2**63 is added to a * 2**F once, for both outputs of a butterfly."""
    r = np.int64((u >> ush) - C)
    if rnd == HALF_EVEN:
        tie = np.int64(-1) if (u & mask) == 0 else np.int64(0)
        r &= tie - np.int64(1)
    return r


@njit(cache=True, inline="always")
def _op(v, narrow):
    """A multiplier operand. ``narrow`` (every register of the pass fits 32 bits): v through int32,
    which tells LLVM that only its low 32 bits matter - a single 32 x 32 -> 64 bit multiply
    (vpmuldq) instead of a 64-bit one - while the data stays in int64 words (plain loads and
    stores, no conversions); exact, since v fits."""
    if narrow:
        return np.int64(np.int32(v))
    return np.int64(v)


@njit(cache=True, inline="always")
def _fbfly(ar_, ai_, br_, bi_, i, wr, wi, F, ush, mask, hv, C, rnd, narrow, orm):
    """Butterfly i of a block in place, unchecked, with twiddle (wr, wi); returns ``orm`` ORed
    with the one's-complement magnitudes of its four outputs. ``hv``: 2**63 plus the 2**(sh-1) of
    HALF_EVEN (uint64), see :func:`_fin`."""
    br = _op(br_[i], narrow)
    bi = _op(bi_[i], narrow)
    tr = np.uint64(br * wr - bi * wi)
    ti = np.uint64(br * wi + bi * wr)
    ar = np.uint64(np.int64(ar_[i]) << F) + hv
    ai = np.uint64(np.int64(ai_[i]) << F) + hv
    v1 = _fin(ar + tr, ush, mask, C, rnd)
    v2 = _fin(ai + ti, ush, mask, C, rnd)
    v3 = _fin(ar - tr, ush, mask, C, rnd)
    v4 = _fin(ai - ti, ush, mask, C, rnd)
    ar_[i] = v1
    ai_[i] = v2
    br_[i] = v3
    bi_[i] = v4
    return orm | ones_magnitude(v1) | ones_magnitude(v2) | ones_magnitude(v3) | ones_magnitude(v4)


@njit(cache=True, inline="always")
def _fstage(xr, xi, L, nblk, twr, twi, perblock, F, sh, rnd, narrow):
    """One stage, unchecked (as _stage with checked=False); block b pairs [2bL, 2bL + L) with
    [2bL + L, 2bL + 2L); its butterfly i uses twiddle b (``perblock``) or i. Returns the OR of the
    one's-complement magnitudes of its outputs (the bit length of their largest, as ``_stage``)."""
    sh = max(np.int64(1), min(np.int64(62), sh))  # sh = F + k lies in 7..34: lets LLVM drop checks
    ush = np.uint64(sh)
    mask = (np.uint64(1) << ush) - np.uint64(1)
    top = np.uint64(1) << np.uint64(63)
    hv = top + (np.uint64(1) << (ush - np.uint64(1))) if rnd == HALF_EVEN else top
    C = np.uint64(1) << (np.uint64(63) - ush)
    orm = np.int64(0)
    for b in range(nblk):
        ar_, ai_, br_, bi_ = _block(xr, xi, b, L)
        if perblock:  # one twiddle for the block, loaded once
            wr = np.int64(twr[b])
            wi = np.int64(twi[b])
            for i in range(L):
                orm = _fbfly(ar_, ai_, br_, bi_, i, wr, wi, F, ush, mask, hv, C, rnd, narrow, orm)
        else:
            for i in range(L):
                orm = _fbfly(ar_, ai_, br_, bi_, i, np.int64(twr[i]), np.int64(twi[i]), F, ush, mask, hv, C, rnd,
                             narrow, orm)
    return orm


@intrinsic
def _wide_vectors(typingctx):
    """Ask LLVM to vectorize the calling function with 512-bit vectors where the CPU has them.

    Its cost model keeps 256-bit vectors on AVX-512 CPUs by default (``prefer-vector-width``); the
    stage loops are integer work with no frequency penalty, and twice the lanes per instruction
    makes them ~1.4x faster. A no-op on CPUs without AVX-512 (the attribute only caps the width)."""
    def codegen(context, builder, signature, args):
        set.add(builder.function.attributes, '"prefer-vector-width"="512"')  # (llvmlite knows no such name)
        return context.get_dummy_value()
    return types.void(), codegen


def _fstage_variant(rnd, narrow):
    """:func:`_fstage` compiled for one rounding mode and multiplier width (compile-time
    constants), its loops vectorized 512 bits wide where the CPU has them."""
    @njit(cache=True)
    @keyed((rnd, narrow))
    def fstage(xr, xi, L, nblk, twr, twi, perblock, F, sh):
        _wide_vectors()
        return _fstage(xr, xi, L, nblk, twr, twi, perblock, F, sh, rnd, narrow)
    return fstage


_fstage_he = _fstage_variant(HALF_EVEN, False)
_fstage_he32 = _fstage_variant(HALF_EVEN, True)
_fstage_tr = _fstage_variant(TRUNCATE, False)
_fstage_tr32 = _fstage_variant(TRUNCATE, True)


@njit(cache=True, inline="always")
def _leading_stages(tr, ti, n, m, zs):
    """How many leading stages of the natural-order frame ``tr, ti`` see only zeros as their b
    operand: p (<= zs, z order) with every non-zero sample among the first n / 2**p (0 if the
    last sample is non-zero, the usual case, at the cost of one test). The halves are tested
    as OR reductions, which vectorize (a sample-by-sample scan from the top did not)."""
    if tr[n - 1] != 0 or ti[n - 1] != 0:
        return np.int64(0)
    p = np.int64(0)
    while p < zs:
        lo = n >> (p + 1)
        hi = n >> p
        nz = np.int64(0)
        for j in range(lo, hi):
            nz |= tr[j] | ti[j]
        if nz != 0:
            break
        p += 1
    return p


@njit(cache=True, inline="always")
def _round_run(tr, ti, L, k, rnd):
    """tr[:L], ti[:L] rounded right by k bits in place; returns the magnitude bound of the result
    (the OR of one's-complement magnitudes, as the fast stages track it). HALF_EVEN and TRUNCATE
    (compile-time constants) branch-free, so that the loop vectorizes: (x + 2**(k-1) - 1 + bit k
    of x) >> k is x / 2**k rounded half to even (``fft2d_kernels.rnd_var``); x >> k truncates."""
    k = max(np.int64(0), min(np.int64(62), k))  # (k <= 3 here: lets LLVM drop shift_round's range branches)
    fast = rnd == HALF_EVEN or rnd == TRUNCATE
    c = (np.int64(1) << k >> np.int64(1)) - np.int64(1) if rnd == HALF_EVEN and k > 0 else np.int64(0)
    mk = np.int64(1) if rnd == HALF_EVEN and k > 0 else np.int64(0)
    orm = np.int64(0)
    for j in range(L):
        if fast:
            a = (tr[j] + c + ((tr[j] >> k) & mk)) >> k
            b = (ti[j] + c + ((ti[j] >> k) & mk)) >> k
        else:
            a = shift_round(tr[j], k, rnd)
            b = shift_round(ti[j], k, rnd)
        tr[j] = a
        ti[j] = b
        orm |= ones_magnitude(a) | ones_magnitude(b)
    return orm


@njit(cache=True)
def _replicated_stages(tr, ti, p, n, mode, shift_sch, w, rnd, shifts, mag):
    """The first p z-order stages of a frame whose samples beyond the first L = n / 2**p are zero
    (:func:`_leading_stages`), exactly: stage s pairs elements n / 2**(s+1) apart, so its b
    operands are zeros, and both outputs of a butterfly are rho(a 2**F, F + k_s) = rho(a, k_s)
    (the same rational, rounded once by the same rule). After p stages, element j holds u[j mod L],
    u the first L samples rounded stage by stage; the shifts k_s see the same values (copies and
    zeros), so they and the range checks are those of the full stages. In place on ``tr, ti``;
    returns (sum of shifts, magnitude bound of the last output, ok) - ok False when a stage
    wrote a value outside its register (the caller re-runs the frame checked)."""
    L = n >> p
    total = np.int64(0)
    for s in range(p):
        k, ws = _stage_shift(mode, s, shift_sch, w, mag)
        shifts[s] = k
        total += k
        if rnd == HALF_EVEN:  # (the mode a constant: the loop vectorizes)
            mag = _round_run(tr, ti, L, k, HALF_EVEN)
        elif rnd == TRUNCATE:
            mag = _round_run(tr, ti, L, k, TRUNCATE)
        else:
            mag = _round_run(tr, ti, L, k, rnd)
        if bitlen(mag) > ws - 1:
            return total, mag, False
    c = L  # doubling copies [0, c) -> [c, 2c): no copy reads what it writes, so they vectorize
    while c < n:
        _copy_run(tr, ti, c)
        c *= 2
    return total, mag, True


@njit(cache=True, inline="always")
def _copy_run(tr, ti, c):
    """tr[c:2c] = tr[:c] (and ti), element by element."""
    dr = tr[c:2 * c]
    di = ti[c:2 * c]
    for j in range(c):
        dr[j] = tr[j]
        di[j] = ti[j]


@njit(cache=True)
def _fstages(xr, xi, tr, ti, m, zs, rev, cwr, cwi, F, mode, shift_sch, w, rnd, shifts, mag, narrow):
    """All stages of the frame in ``tr, ti`` (natural order), unchecked, result in ``xr, xi``
    (as _stages). ``mag``: magnitude bound of the input (max, not OR: the same bit length).
    Returns (sum of shifts, ok); ok is False as soon as a stage wrote a value outside its register.
    The leading stages of a frame whose tail is zero (a zero-padded template's rows and columns)
    run as :func:`_replicated_stages`, the same bits."""
    n = np.int64(1) << m
    p = _leading_stages(tr, ti, n, m, zs)
    total = np.int64(0)
    if p > 0:
        total, mag, ok = _replicated_stages(tr, ti, p, n, mode, shift_sch, w, rnd, shifts, mag)
        if not ok:
            return total, False
    for s in range(p, m):
        ar, ai = _stage_data(s, zs, xr, xi, tr, ti, rev)
        h = np.int64(1) << s
        o = h - 1  # stage s's compact twiddles: cwr[o:o + h]
        k, ws, L, nblk, pb = _stage_plan(s, zs, n, mode, shift_sch, w, mag)
        shifts[s] = k
        total += k
        if narrow:
            if rnd == HALF_EVEN:
                mag = _fstage_he32(ar, ai, L, nblk, cwr[o:o + h], cwi[o:o + h], pb, F, F + k)
            else:
                mag = _fstage_tr32(ar, ai, L, nblk, cwr[o:o + h], cwi[o:o + h], pb, F, F + k)
        elif rnd == HALF_EVEN:
            mag = _fstage_he(ar, ai, L, nblk, cwr[o:o + h], cwi[o:o + h], pb, F, F + k)
        else:
            mag = _fstage_tr(ar, ai, L, nblk, cwr[o:o + h], cwi[o:o + h], pb, F, F + k)
        if bitlen(mag) > ws - 1:
            return total, False
    if zs >= m:
        _gather(xr, xi, tr, ti, rev)
    return total, True


@njit(cache=True)
def frame_fast(sr, si, xr, xi, tr, ti, proto, m, zs, rev, cwr, cwi, twr, twi, F, mode, shift_sch, w, rnd, ovf,
               shifts):
    """:func:`frame` on the fast path: the natural-order frame ``sr, si`` (int64, only read) into
    ``xr, xi`` (natural order); ``tr, ti`` int64 scratch; ``proto``: an int32 array when every
    register of the pass fits 32 bits (the narrow multiplier), int64 otherwise. ``cwr, cwi``
    are the compact twiddle tables (fft._ctables), ``twr, twi`` the full ones (fft._tables), used
    only by the checked re-run of a frame that overflowed. Same returns as :func:`frame`."""
    n = np.int64(1) << m
    mx = np.int64(0)
    mn = np.int64(-1)
    nz = np.int64(0)
    for k in range(n):
        a = np.int64(sr[k])
        b = np.int64(si[k])
        tr[k] = a  # (copied before the checks: tr is scratch)
        ti[k] = b
        mx = max(mx, max(a, b))
        mn = min(mn, min(a, b))
        nz |= a | b
    mag = max(mx, ~mn)
    if bitlen(mag) > w - 1:  # an input outside the w-bit register: the caller reports it
        return np.int64(-1), np.int64(0)
    if nz == 0:  # (not mag: a frame of -1s has magnitude 0 but is not zero)
        return _zero_frame(xr, xi, shifts, n, m)
    total, ok = _fstages(xr, xi, tr, ti, m, zs, rev, cwr, cwi, F, mode, shift_sch, w, rnd, shifts, mag,
                         proto.itemsize == 4)
    if ok:
        return np.int64(0), total
    # a value left its register (scaled mode): re-run with every value fitted and counted
    x64r = np.empty(n, np.int64)
    x64i = np.empty(n, np.int64)
    t64r = np.empty(n, np.int64)
    t64i = np.empty(n, np.int64)
    for k in range(n):
        t64r[k] = sr[k]
        t64i[k] = si[k]
    cnt, total, ok = _stages(x64r, x64i, t64r, t64i, m, zs, rev, twr, twi, F, mode, shift_sch, w, rnd, ovf,
                             shifts, mag, True)
    for k in range(n):
        xr[k] = x64r[k]
        xi[k] = x64i[k]
    return cnt, total


@njit(cache=True, nogil=True)
def frames_block(lo, hi, re, im, proto, m, zs, rev, cwr, cwi, twr, twi, F, mode, shift_sch, w, rnd, ovf, counts,
                 totals, shifts):
    """Transform rows lo..hi-1 of ``re, im`` ([frames, n] int64, in place); ``proto`` as in
    :func:`frame_fast`.

    ``counts[f]``: overflows of frame f; ``totals[f]``: its summed stage shifts; ``shifts[f, s]``.
    Releases the GIL: the callers run disjoint blocks on a thread pool.
    """
    n = re.shape[1]
    tr = np.empty(n, np.int64)
    ti = np.empty(n, np.int64)
    xr = np.empty(n, np.int64)
    xi = np.empty(n, np.int64)
    for f in range(lo, hi):
        rr = re[f]
        ri = im[f]
        cnt, tot = frame_fast(rr, ri, xr, xi, tr, ti, proto, m, zs, rev, cwr, cwi, twr, twi, F, mode, shift_sch, w, rnd,
                              ovf, shifts[f])
        counts[f] = cnt
        totals[f] = tot
        if cnt >= 0:
            for k in range(n):
                rr[k] = xr[k]
                ri[k] = xi[k]
