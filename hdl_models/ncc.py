"""Bit-accurate zero-mean normalized cross-correlation (NCC) with integer peak and subpixel fit.

``ncc`` searches each template in its window, as the FPGA correlator does for the mapped-landmark
matcher and the feature tracker (the JPL design: up to 100 templates of 21x21 px in 100x100 px
windows per image). For a template t of n = Th * Tw pixels and the window patch p under each
position (i, j) of the (Wh - Th + 1) x (Ww - Tw + 1) score map:

    score = (n Stp - St Sp) / sqrt((n Stt - St**2) (n Spp - Sp**2))

with the exact integer sums St = sum t, Stt = sum t**2, Sp, Spp (box sums of the window, what
the hardware's running column sums produce) and Stp = sum t p (the MAC array). This is OpenCV's
``TM_CCOEFF_NORMED``; a flat window (n Spp - Sp**2 = 0) scores 0, and so does every position of a
flat template.

Datapath, one configuration :class:`NCCConfig` (all integers, int64 raw values):

1. Exact sums and the numerator num = n Stp - St Sp (signed) and denominators
   den_t = n Stt - St**2, den_w = n Spp - Sp**2 (unsigned): all fit ``acc_word`` bits exactly
   (checked: the widest intermediates, n Stp and St Sp, reach 255**2 n**2, 34 bits for 21x21,
   and the signed numerator needs one more: 35 bits, against the DSP48's 48).
2. Normalization through the reciprocal square root unit (``rsqrt``, :mod:`hdl_models.units.rsqrt`):
   1/sqrt(den_t) ~= yt 2**-(F + kt) once per template, 1/sqrt(den_w) ~= yw 2**-(F + kw) per
   position; their product c = requant(yt * yw, F -> F, ``norm_rounding``) is a (F + 2)-bit
   register, and score = requant(num * c, shift F + kt + kw - S, ``score_fmt``,
   ``score_rounding``, ``score_overflow``) with S = score_fmt.frac (a barrel shift by the
   exponents). num * c needs bits(num) + F + 2 bits (57 for 21x21, F = 20).
3. The integer peak: the first maximum of the raw score map in row-major order (argmax).
4. Subpixel refinement on the 3x3 raw scores around the peak (``subpixel``):
   ``PARABOLA``, per axis, offset = (s[-1] - s[+1]) / (2 (s[-1] - 2 s[0] + s[+1])), or
   ``QUADRATIC``, the least-squares quadratic surface on all nine scores, offset = its stationary
   point, with integer moments Sx = sum x s, Sy, Sxy, Dxx = 3 sum x**2 s - 2 sum s, Dyy:
   dx = -(8 Dyy Sx - 6 Sxy Sy) / (16 Dxx Dyy - 9 Sxy**2), dy = -(8 Dxx Sy - 6 Sxy Sx) / (same).
   Each quotient is one exact integer division rounded by ``subpixel_rounding`` into
   ``subpixel_fmt`` (a small sequential divider, once per template). Offsets are clamped to
   [-1, 1] px; a peak on the edge of the score map (no neighbour on an axis), a non-concave fit or
   a flat peak gives offset 0 on that axis, counted in the status.

The model returns :class:`NCCResult`: raw data with formats, and ``status`` (overflow counts per
quantization point, flat windows and templates, subpixel edge/degenerate/clamped counts). The
float reference ``frontend.ncc_ref.ncc`` takes the same arguments and returns the same class with
float64 data.
"""

from __future__ import annotations

import functools

import numpy as np
from numba import njit

from fixedpoint import Rounding
from fixedpoint.jitcache import keyed, pin
from fixedpoint.kernels import fit

from . import parallel
from .contracts.ncc import (CASE_COUNTS, MAX_SUM, NCCConfig, NCCError, NCCResult, Subpixel, assemble_result,
                            check_cfg, check_inputs, exact_bits)
from .shared_kernels import msb, mulu, requant_signed, rsh_c, shift_round_call
from .units.box_sums import running_box_rows
from .units.rsqrt import RsqrtConfig, lut_for, rsqrt_digits_block, rsqrt_unit_raw

__all__ = ["NCCConfig", "NCCError", "NCCResult", "Subpixel", "CASE_COUNTS", "exact_bits", "check_inputs",
           "div_round", "first_max", "subpixel_offsets", "template_sums", "finish_case", "ncc"]

#: Multiply-accumulates that pay for waking a worker thread (about 0.5 ms of work).
MACS_PER_THREAD = 1 << 23


# ---------------------------------------------------------------------------------------------
# primitives missing from fixedpoint


@njit(cache=True)
def div_round(n, d, rounding):
    """n / d rounded to an integer by ``rounding`` (exact; d != 0), as a sequential divider does.

    TRUNCATE is the floor (toward -inf), as everywhere in the number system; the HALF_* modes
    decide ties of the exact quotient as their names say.
    """
    n = np.int64(n)
    d = np.int64(d)
    if d < 0:
        n = -n
        d = -d
    q = n // d  # floor
    r = n - q * d  # 0 <= r < d
    if rounding == 0:
        return q
    two_r = 2 * r
    if two_r > d:
        return q + 1
    if two_r < d:
        return q
    if rounding == 1:  # HALF_UP
        return q + 1
    if rounding == 2:  # HALF_EVEN
        return q + (q & 1)
    return q + 1 if n >= 0 else q  # HALF_AWAY


@njit(cache=True, inline="always")
def first_max(s):
    """(value, row, col) of the first maximum of the 2-D array ``s`` in row-major order (as
    ``cv2.minMaxLoc``): the integer peak of a score surface. The kernel's form of the contract's
    rule, :func:`hdl_models.contracts.ncc.first_max`, and tested against it."""
    best = s[0, 0]
    for i in range(s.shape[0]):  # the maximum (a reduction that vectorizes), then its first place
        for j in range(s.shape[1]):
            best = max(best, s[i, j])
    for i in range(s.shape[0]):
        for j in range(s.shape[1]):
            if s[i, j] == best:
                return best, i, j
    return best, 0, 0


@njit(cache=True)
def _offset(num, den, frac, word, rounding):
    """num / den px into a raw offset of ``frac`` bits, clamped to +-1 px; (raw, clamped, ovf)."""
    raw = div_round(num << frac, den, rounding)
    one = np.int64(1) << frac
    clamped = raw > one or raw < -one
    raw = min(max(raw, -one), one)
    v, o = fit(raw, word, True, 1)
    return v, clamped, o


@njit(cache=True)
def _parabola(sm, s0, sp, P, pw, pround):
    """Parabola through (-1, sm), (0, s0), (1, sp): (raw offset, degenerate, clamped, ovf)."""
    den = 2 * (sm - 2 * s0 + sp)
    if den >= 0:  # not a strict maximum on this axis (flat, or not concave)
        return np.int64(0), True, False, False
    v, c, o = _offset(sm - sp, den, P, pw, pround)
    return v, False, c, o


@njit(cache=True)
def subpixel_offsets(s, bi, bj, best, quadratic, P, pw, pround):
    """Step 4 of the data path: the raw subpixel offsets (d_row, d_col) in ``P`` fractional bits of
    a ``pw``-bit word around the integer peak (bi, bj) of the score map ``s``, and the counts
    (edge, degenerate, clamped, overflow) of the status. Once per template."""
    r1, r2 = s.shape
    nedge = 0
    ndeg = 0
    nclamp = 0
    nsub = 0
    dr = np.int64(0)
    dc = np.int64(0)
    if not quadratic:
        if 0 < bi < r1 - 1:
            dr, g, c, o = _parabola(s[bi - 1, bj], best, s[bi + 1, bj], P, pw, pround)
            ndeg += g
            nclamp += c
            nsub += o
        else:
            nedge += 1
        if 0 < bj < r2 - 1:
            dc, g, c, o = _parabola(s[bi, bj - 1], best, s[bi, bj + 1], P, pw, pround)
            ndeg += g
            nclamp += c
            nsub += o
        else:
            nedge += 1
    elif 0 < bi < r1 - 1 and 0 < bj < r2 - 1:
        sx = np.int64(0)
        sy = np.int64(0)
        sxy = np.int64(0)
        sxx = np.int64(0)
        syy = np.int64(0)
        ss = np.int64(0)
        for a in range(-1, 2):
            for b in range(-1, 2):
                v = s[bi + a, bj + b]
                ss += v
                sx += b * v
                sy += a * v
                sxy += a * b * v
                sxx += b * b * v
                syy += a * a * v
        dxx = 3 * sxx - 2 * ss
        dyy = 3 * syy - 2 * ss
        det = 16 * dxx * dyy - 9 * sxy * sxy
        if det > 0 and dxx < 0:
            dc, c1, o1 = _offset(-(8 * dyy * sx - 6 * sxy * sy), det, P, pw, pround)
            dr, c2, o2 = _offset(-(8 * dxx * sy - 6 * sxy * sx), det, P, pw, pround)
            nclamp += c1 + c2
            nsub += o1 + o2
        else:
            ndeg += 2
    else:
        nedge += 2
    return dr, dc, nedge, ndeg, nclamp, nsub


@njit(cache=True)
def template_sums(t):
    """(St, Stt) of one template (exact): once per template."""
    st = np.int64(0)
    stt = np.int64(0)
    for a in range(t.shape[0]):
        for b in range(t.shape[1]):
            v = np.int64(t[a, b])
            st += v
            stt += v * v
    return st, stt


@njit(cache=True)
def finish_case(k, s, st, stt, den_t, nflat, nnorm, nsat, quadratic, P, pw, pround, peak, sub, pscore, counts,
                sums_case, keep):
    """Steps 3-4 of case ``k`` from its score map ``s``: the integer peak, the subpixel offsets, the
    template's sums (``keep``) and the case's counts (:data:`CASE_COUNTS` order)."""
    best, bi, bj = first_max(s)
    peak[k, 0] = bi
    peak[k, 1] = bj
    pscore[k] = best
    dr, dc, nedge, ndeg, nclamp, nsub = subpixel_offsets(s, bi, bj, best, quadratic, P, pw, pround)
    sub[k, 0] = dr
    sub[k, 1] = dc
    if keep:
        sums_case[k, 0] = st
        sums_case[k, 1] = stt
        sums_case[k, 2] = den_t
    counts[k, 0] = nflat
    counts[k, 1] = np.int64(den_t <= 0)
    counts[k, 2] = nsat
    counts[k, 3] = nnorm
    counts[k, 4] = nedge
    counts[k, 5] = ndeg
    counts[k, 6] = nclamp
    counts[k, 7] = nsub


@njit(cache=True)
def _mac(t, w, acc):
    """The MAC array: acc[i, j] += sum over the template of t[a, b] * w[i + a, j + b] (exact).

    Accumulated seven (then three, then one) template pixels at a time over whole score rows, so
    that the inner loop is a vectorizable multiply-add of window rows with few accumulator loads
    and stores and few loop starts (seven: 5 % faster than three for 21 x 21 templates).
    ``acc``'s dtype (int32 when the largest sum fits, int64 otherwise) sets the SIMD width;
    the products of two 8-bit pixels are formed in that width.
    """
    th, tw = t.shape
    r1, r2 = acc.shape
    z = acc.dtype.type(0)
    for a in range(th):
        b = 0
        while b + 7 <= tw:
            t0, t1, t2, t3 = z + t[a, b], z + t[a, b + 1], z + t[a, b + 2], z + t[a, b + 3]
            t4, t5, t6 = z + t[a, b + 4], z + t[a, b + 5], z + t[a, b + 6]
            for i in range(r1):
                row = w[i + a]
                arow = acc[i]
                for j in range(r2):
                    arow[j] += (t0 * (z + row[j + b]) + t1 * (z + row[j + b + 1]) + t2 * (z + row[j + b + 2])
                                + t3 * (z + row[j + b + 3]) + t4 * (z + row[j + b + 4]) + t5 * (z + row[j + b + 5])
                                + t6 * (z + row[j + b + 6]))
            b += 7
        while b + 3 <= tw:
            t0 = z + t[a, b]
            t1 = z + t[a, b + 1]
            t2 = z + t[a, b + 2]
            for i in range(r1):
                row = w[i + a]
                arow = acc[i]
                for j in range(r2):
                    arow[j] += t0 * (z + row[j + b]) + t1 * (z + row[j + b + 1]) + t2 * (z + row[j + b + 2])
            b += 3
        while b < tw:
            t0 = z + t[a, b]
            for i in range(r1):
                row = w[i + a]
                arow = acc[i]
                for j in range(r2):
                    arow[j] += t0 * (z + row[j + b])
            b += 1


# ---------------------------------------------------------------------------------------------
# kernels, specialized per configuration


def _narrow_newton(lut: np.ndarray, L: int, steps: int, F: int) -> bool:
    """Whether every product of the rsqrt row's Newton step has operands in [0, 2**31).

    Then the row multiplies 32 x 32 -> 64-bit (a vector instruction; a full 64-bit product has
    none in AVX2) and rounds with the branch-free shift, whose integers equal shift_round's below
    2**62. One step only (a second one's operand is the first one's result). Bounded per ROM word
    a: y = lut[a] for mantissas m in [lo_a, hi_a] (t = rnd(y**2) is one value per word, u =
    rnd(m t) grows with m); every rounding is covered by a margin of 1.
    """
    if steps != 1 or F + 2 > 31:
        return False
    y = lut.astype(np.int64)
    if y.min() < 0 or y.max() >= 1 << 31:
        return False
    span = 1 << (F + 2 - L)
    lo = (np.arange(len(y), dtype=np.int64) + (1 << (L - 2))) * span
    hi = lo + (span - 1)
    t_hi = ((y * y) >> F) + 1
    if t_hi.max() >= 1 << 31:
        return False
    t_lo = (y * y) >> F
    three = 3 << F
    d_lo = three - (((hi * t_hi) >> F) + 1)  # smallest 3 - u of the word
    d_hi = three - ((lo * t_lo) >> F)
    return bool(d_lo.min() >= 0 and d_hi.max() < 1 << 31)


def _key(cfg: NCCConfig) -> tuple:
    rc = cfg.rsqrt
    return (rc.lut_bits, rc.newton_steps, rc.frac, int(rc.rounding), int(cfg.norm_rounding),
            cfg.score_fmt.word, cfg.score_fmt.frac, int(cfg.score_rounding), int(cfg.score_overflow),
            cfg.subpixel is Subpixel.QUADRATIC, cfg.subpixel_fmt.word, cfg.subpixel_fmt.frac,
            int(cfg.subpixel_rounding), cfg.template_size, rc.digits)


@functools.lru_cache(maxsize=32)
def _kernel(key: tuple):
    """The correlator kernel of one configuration (formats and modes are compile-time constants).

    Like synthesis: each configuration gets its own datapath, so the mode branches of the
    primitives fold away; numba caches the machine code per configuration on disk.
    """
    (L, steps, F, rround, nround, sw, S, sround, sover, quadratic, pw, P, pround, tmax, DIGITS) = key
    first = 1 << (L - 2)
    # largest rsqrt exponent of a denominator of the design's largest template
    KMAX = (exact_bits(tmax * tmax)["den"][1] - 1) // 2
    FAST = F + 2 * KMAX + 2 <= 63
    LUT = lut_for(RsqrtConfig(L, steps, F, Rounding(rround)))  # the seed ROM, a constant
    NARROW = (not DIGITS) and _narrow_newton(LUT, L, steps, F)
    # every sum (St, Sp, Spp, Stp) and n below 2**31: their products as 32 x 32-bit ones
    NSUMS = MAX_SUM * tmax * tmax < 1 << 31

    @njit(cache=True)
    @keyed(key)
    def rsqrt_row(d, y, k, m):
        """1/sqrt of a row of positive integers d (zeros give 0); in vectorizable passes.

        The datapath of hdl_models.units.rsqrt.rsqrt_raw with x_frac = 0, step for step (tested equal);
        with DIGITS the unit's digit recurrence (M = R = F) over the row.
        """
        n = d.size
        if DIGITS:
            for j in range(n):
                m[j] = max(d[j], np.int64(1))
            rsqrt_digits_block(0, n, m, 0, F, F, y, k)
            return
        for j in range(n):  # (the leading-one detector a pass of its own: both passes vectorize)
            k[j] = msb(max(d[j], np.int64(1))) >> 1
        for j in range(n):
            x = np.uint64(max(d[j], np.int64(1)))
            kk = k[j]
            sh = F - 2 * kk
            mm = np.int64((x << np.uint64(max(sh, 0))) >> np.uint64(max(-sh, 0)))
            m[j] = mm
            y[j] = (mm >> (F + 2 - L)) - first  # ROM address
        for j in range(n):
            y[j] = LUT[np.uint64(y[j])]  # (an address >= 0: unsigned, no negative-index fix-up)
        three = np.int64(3) << F
        if NARROW:  # the same integers, in vector instructions (_narrow_newton)
            for j in range(n):
                yy = y[j]
                t = rsh_c(mulu(yy, yy, True), F, rround)
                u = rsh_c(mulu(m[j], t, True), F, rround)
                y[j] = rsh_c(mulu(yy, three - u, True), F + 1, rround)
            return
        for _ in range(steps):
            for j in range(n):
                yy = y[j]
                t = shift_round_call(yy * yy, F, rround)
                u = shift_round_call(m[j] * t, F, rround)
                y[j] = shift_round_call(yy * (three - u), F + 1, rround)

    @njit(cache=True, nogil=True)
    @keyed(key)
    def kernel(lo, hi, T, Wd, acc_proto, score, peak, sub, pscore, counts, sums_case, sums_pos, keep):
        N, th, tw = T.shape
        wh, ww = Wd.shape[1], Wd.shape[2]
        r1, r2 = wh - th + 1, ww - tw + 1
        n = th * tw
        for k in range(lo, hi):  # templates [lo, hi) (hdl_models.parallel.run)
            t = T[k]
            w = Wd[k]
            # template sums and its normalization, once per template
            st, stt = template_sums(t)
            den_t = n * stt - st * st
            yt, kt = rsqrt_unit_raw(den_t, 0, LUT, L, steps, F, rround, DIGITS)
            # window box sums, a row at a time: the hardware's running column sums
            col = np.empty(ww, np.int64)
            col2 = np.empty(ww, np.int64)
            sp_row = np.empty(r2, np.int64)
            spp_row = np.empty(r2, np.int64)
            # the MAC array: sum t*w per position, accumulated row-wise so the inner loop vectorizes
            acc = np.zeros((r1, r2), acc_proto.dtype)
            _mac(t, w, acc)
            num = np.empty(r2, np.int64)
            den = np.empty(r2, np.int64)
            yw = np.empty(r2, np.int64)
            kw = np.empty(r2, np.int64)
            mw = np.empty(r2, np.int64)
            nflat = 0
            nsat = 0
            nnorm = 0
            for i in range(r1):
                running_box_rows(w, i, th, tw, col, col2, sp_row, spp_row)
                for j in range(r2):
                    sp = sp_row[j]
                    spp = spp_row[j]
                    num[j] = mulu(n, acc[i, j], NSUMS) - mulu(st, sp, NSUMS)
                    den[j] = mulu(n, spp, NSUMS) - mulu(sp, sp, NSUMS)
                if keep:
                    for j in range(r2):
                        sums_pos[k, 0, i, j] = sp_row[j]
                        sums_pos[k, 1, i, j] = spp_row[j]
                        sums_pos[k, 2, i, j] = acc[i, j]
                        sums_pos[k, 3, i, j] = num[j]
                        sums_pos[k, 4, i, j] = den[j]
                rsqrt_row(den, yw, kw, mw)
                srow = score[k, i]
                if FAST:
                    # The barrel shift F + kt + kw - S, written as an exact left shift by
                    # 2 KMAX - kt - kw followed by the constant right shift F + 2 KMAX - S: the
                    # same single rounding, but the rounding shift is a constant. It fits: |num c|
                    # < 2**(F + kt + kw + 1) since |score| <= 1, so the shifted value stays below
                    # 2**(F + 2 KMAX + 1) <= 2**62 (FAST is decided from that bound). Both
                    # roundings are the branch-free shift (the integers of shift_round below
                    # 2**62; 0 <= yt, yw < 2**(F + 1), F <= 28, so yt yw is a 32 x 32-bit
                    # product below 2**58), then the register range: requant_signed.
                    for j in range(r2):
                        flat = den[j] <= 0
                        c, o1 = fit(rsh_c(mulu(yt, yw[j], True), F, nround), F + 3, True, 1)
                        c = 0 if flat else c
                        s, o2 = fit(rsh_c((num[j] * c) << (2 * KMAX - kt - kw[j]), F + 2 * KMAX - S, sround), sw, True,
                                    sover)
                        srow[j] = s
                        nflat += np.int64(flat)
                        nnorm += np.int64(o1)
                        nsat += np.int64(o2)
                else:
                    for j in range(r2):
                        flat = den[j] <= 0
                        c, o1 = requant_signed(yt * yw[j], F, F + 3, nround, 1)
                        c = 0 if flat else c
                        s, o2 = requant_signed(num[j] * c, F + kt + kw[j] - S, sw, sround, sover)
                        srow[j] = s
                        nflat += np.int64(flat)
                        nnorm += np.int64(o1)
                        nsat += np.int64(o2)
            finish_case(k, score[k], st, stt, den_t, nflat, nnorm, nsat, quadratic, P, pw, pround, peak, sub, pscore,
                        counts, sums_case, keep)

    pin(kernel, f"hdl_models.ncc._kernel{key!r}/kernel")  # one cache entry for every process
    return kernel


# ---------------------------------------------------------------------------------------------
# public API


def ncc(templates_u8, windows_u8, cfg: NCCConfig | None = None, *, keep_sums: bool = False) -> NCCResult:
    """Bit-accurate zero-mean NCC of each template over every position of its window.

    Parameters
    ----------
    templates_u8 : uint8 [N, Th, Tw] or [Th, Tw], or a sequence of equal-sized 2-D arrays
    windows_u8 : uint8 [N, Wh, Ww] or [Wh, Ww], or a sequence; window k goes with template k
    cfg : NCCConfig
    keep_sums : bool
        Also return the exact intermediates (``NCCResult.sums``), as the vector ports do.

    Returns
    -------
    NCCResult: raw scores [N, Wh-Th+1, Ww-Tw+1] in ``cfg.score_fmt``, integer peaks (row, col),
    raw subpixel offsets (d_row, d_col) in ``cfg.subpixel_fmt``, and the status.
    """
    cfg = check_cfg(cfg)
    t, w, single = check_inputs(templates_u8, windows_u8, cfg)
    N, th, tw = t.shape
    r1, r2 = w.shape[1] - th + 1, w.shape[2] - tw + 1
    n = th * tw
    # the MAC accumulators are int32 when the largest sum fits (faster SIMD), else int64
    acc_proto = np.zeros(1, np.int32 if MAX_SUM * n < 2 ** 31 else np.int64)
    score = np.empty((N, r1, r2), np.int64)
    peak = np.empty((N, 2), np.int64)
    sub = np.empty((N, 2), np.int64)
    pscore = np.empty(N, np.int64)
    counts = np.zeros((N, len(CASE_COUNTS)), np.int64)
    sums_case = np.zeros((N, 3) if keep_sums else (1, 3), np.int64)
    sums_pos = np.zeros((N, 5, r1, r2) if keep_sums else (1, 5, 1, 1), np.int64)
    parallel.run(_kernel(_key(cfg)), N, t, w, acc_proto, score, peak, sub, pscore, counts, sums_case, sums_pos,
                 keep_sums, work=N * r1 * r2 * n, per_thread=MACS_PER_THREAD)
    return assemble_result(score, peak, sub, pscore, counts, sums_case, sums_pos, keep_sums, single,
                   cfg.score_fmt, cfg.subpixel_fmt)
