"""numba kernels of the FFT map matcher (datapath specified in :mod:`hdl_models.fft_match`).

All integer: the block normalizer of the cross power, the score datapath and the peak search.
The box sums and the reciprocal square root are the shared units (:mod:`hdl_models.units.box_sums`,
:mod:`hdl_models.units.rsqrt`).
Rounding points go through :func:`fixedpoint.kernels.shift_round` / ``requant`` / ``fit``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fixedpoint.kernels import HALF_EVEN, SATURATE, TRUNCATE, fit, requant, shift_round

from .fft_kernels import ones_magnitude
from .shared_kernels import muls


@njit(cache=True, nogil=True)
def center_block(lo, hi, I, mean, sh, Ic, x, win):
    """Map rows lo..hi-1 in one pass: Ic = I - mean (int64, the box sums' input), x = Ic << sh
    (the FFT's input word, exact; x's dtype holds it) and win = I as uint8 (the copy a stored
    spectrum keeps)."""
    for r in range(lo, hi):
        a = I[r]
        c = Ic[r]
        d = x[r]
        u = win[r]
        for k in range(a.size):
            v = np.int64(a[k])
            c[k] = v - mean
            d[k] = (v - mean) << sh  # (stored into x's dtype: in range, exact)
            u[k] = np.uint8(v)


@njit(cache=True, nogil=True)
def energy_block(lo, hi, S, Q, n, A, flat):
    """Window rows lo..hi-1 of the map's window energies A = n Q - S**2 (exact: A <= n**2 255**2);
    flat[row] receives the row's count of flat windows (A = 0)."""
    for y in range(lo, hi):
        c = np.int64(0)
        s1 = S[y]
        q1 = Q[y]
        a1 = A[y]
        for x in range(s1.size):
            a = n * q1[x] - s1[x] * s1[x]
            a1[x] = a
            c += np.int64(a == 0)
        flat[y] = c


@njit(cache=True, nogil=True)
def exponent_block(lo, hi, A, k, mfrac):
    """k[i] <- 2 k[i] - mfrac, the matcher's exponent e of the rsqrt unit's k, and 0 where A = 0
    (a flat window), for the flat arrays' items lo..hi-1."""
    for i in range(lo, hi):
        k[i] = 0 if A[i] == 0 else 2 * k[i] - mfrac


@njit(cache=True, inline="always")
def _cross(tr, ti, ir, ii, k):
    """P[k] = conj(T[k]) I[k], exact."""
    return tr[k] * ir[k] + ti[k] * ii[k], tr[k] * ii[k] - ti[k] * ir[k]


@njit(cache=True, nogil=True)
def cross_or_block(lo, hi, tr, ti, ir, ii, W, orm):
    """First pass of the normalizer, rows lo..hi-1 of W samples (flat arrays): orm[row] = OR of
    |P| (one's complement) over the row. The products are recomputed in the second pass rather
    than stored (as the hardware would)."""
    for row in range(lo, hi):
        o = np.int64(0)
        for k in range(row * W, (row + 1) * W):
            a, b = _cross(tr, ti, ir, ii, k)
            o |= ones_magnitude(a) | ones_magnitude(b)
        orm[row] = o


@njit(cache=True, inline="always")
def _normalize(lo, hi, tr, ti, ir, ii, s, w, rnd, out_r, out_i):
    c = np.int64(0)
    s = max(np.int64(0), min(np.int64(62), s))  # a no-op (s <= 2*48 - w < 62) that lets LLVM drop branches
    fast = rnd == HALF_EVEN or rnd == TRUNCATE  # (a constant where the caller passes one)
    for k in range(lo, hi):
        a, b = _cross(tr, ti, ir, ii, k)
        if fast:  # the branch-free requant: the loop vectorizes
            v, o1 = _rq(a, s, w, rnd)
            u, o2 = _rq(b, s, w, rnd)
        else:
            v, o1 = fit(shift_round(a, s, rnd), w, True, SATURATE)
            u, o2 = fit(shift_round(b, s, rnd), w, True, SATURATE)
        out_r[k] = v
        out_i[k] = u
        c += np.int64(o1) + np.int64(o2)
    return c


@njit(cache=True, nogil=True)
def normalize_block(lo, hi, tr, ti, ir, ii, s, w, rnd, W, out_r, out_i, cnt):
    """P_n = fit(rho(conj(T) I, s), w) for rows lo..hi-1 of W samples (flat arrays); cnt[row]
    receives the row's overflows."""
    for row in range(lo, hi):
        a, b = row * W, (row + 1) * W
        if rnd == HALF_EVEN:  # the default, a constant so that the loop vectorizes
            cnt[row] = _normalize(a, b, tr, ti, ir, ii, s, w, HALF_EVEN, out_r, out_i)
        elif rnd == TRUNCATE:
            cnt[row] = _normalize(a, b, tr, ti, ir, ii, s, w, TRUNCATE, out_r, out_i)
        else:
            cnt[row] = _normalize(a, b, tr, ti, ir, ii, s, w, rnd, out_r, out_i)


def cross_shift(orm_total: int, w: int) -> int:
    """Block normalizer shift of the cross power: s = max(0, bitlen + 2 - w) (one bit of headroom,
    so the rounding cannot overflow)."""
    return max(0, int(orm_total).bit_length() + 2 - w)


@njit(cache=True, inline="always")
def _rs(x, sh, rnd):
    """shift_round(x, sh, rnd) for sh <= 62 (sh <= 0: x) and rnd HALF_EVEN or TRUNCATE, branch-free:
    HALF_EVEN as t = x + 2**(sh-1), floor(t / 2**sh), a tie (t a multiple of 2**sh) cleared to even."""
    sa = max(np.int64(0), min(np.int64(62), sh))
    if rnd == HALF_EVEN:
        t = x + ((np.int64(1) << sa) >> np.int64(1))
        q = t >> sa
        if sa > 0 and (t & ((np.int64(1) << sa) - np.int64(1))) == 0:
            q &= np.int64(-2)
        return q
    return x >> sa


@njit(cache=True, inline="always")
def _rq(x, sh, word, rnd):
    """requant(x, sh, word, True, rnd, SATURATE) for |sh| < 63 and rnd HALF_EVEN or TRUNCATE (a
    compile-time constant), branch-free: both directions are computed and one selected.

    Right (sh >= 0): HALF_EVEN as t = x + 2**(sh-1), floor(t / 2**sh), a tie (t a multiple of
    2**sh) cleared to even - shift_round exactly; then saturation. Left (sh < 0): the overflow
    decided on the unshifted value, as requant does."""
    lo = -(np.int64(1) << (word - 1))
    hi = (np.int64(1) << (word - 1)) - np.int64(1)
    q = _rs(x, sh, rnd)
    ovr = q < lo or q > hi
    qv = min(max(q, lo), hi)
    k = max(np.int64(0), min(np.int64(62), -sh))
    ovl = x > (hi >> k) or x < -((-lo) >> k)
    lv = x << k
    if ovl:
        lv = lo if x < 0 else hi
    if sh >= 0:
        return qv, ovr
    return lv, ovl


@njit(cache=True, inline="always")
def _score_consts(s_box, corr_out, k2, rbits, f_s):
    """(K, 1.0 and 1.125 in score units, the final shift, whether C and B are kept) of a score pass."""
    one = np.int64(1) << f_s
    return s_box.shape[1], one, one + (one >> 3), k2 + rbits - 2 - f_s, corr_out.shape[0] > 1


@njit(cache=True, inline="always")
def _scores_fast(lo, hi, c_out, shift_c, corr_word, n, r, s_box, y_i, e_i, y_t, e_t, k2, rbits, f_s, score_word,
                 rnd, narrow, corr_out, b_out, score_out, counts, row_max, row_arg):
    """scores_block for HALF_EVEN / TRUNCATE (``rnd`` a constant): the same values through the
    branch-free :func:`_rq`, so that the row loop vectorizes. The shifts stay far inside
    (-63, 63): |shift_c| is below the correlation word, the normalizer shifts below 64 / 2.
    ``narrow`` (a constant): every operand of the four products fits 32 bits
    (``fft_match.narrow_scores``), which are then 32 x 32-bit ones; the caller keeps no C and B
    with it (untraced)."""
    K, one, lim, sh_t, keep = _score_consts(s_box, corr_out, k2, rbits, f_s)
    keep = keep and not narrow  # (narrow comes with nothing kept: a constant False, the loop branch-free)
    for yy in range(lo, hi):
        c1 = c_out[yy]
        s1 = s_box[yy]
        y1 = y_i[yy]
        e1 = e_i[yy]
        co = corr_out[yy if keep else 0]
        bo = b_out[yy if keep else 0]
        so = score_out[yy]
        cnt_c = np.int64(0)
        cnt_s = np.int64(0)
        for xx in range(K):
            cv, o1 = _rq(c1[xx], shift_c, corr_word, rnd)
            if keep:  # (not kept: not written - a scratch row shared by the threads bounced its
                co[xx] = cv  # cache lines between them, and the pass ran no faster on 2 than on 1)
            cnt_c += np.int64(o1)
            b = muls(n, cv, narrow) - muls(r, s1[xx], narrow)
            if keep:
                bo[xx] = b
            yi = y1[xx]
            bn, o2 = _rq(b, (e_t + e1[xx]) >> 1, k2 + 4, rnd)
            p = _rs(muls(y_t, yi, narrow), rbits, rnd)
            v = _rs(muls(bn, p, narrow), sh_t, rnd)
            av = -v if v < 0 else v
            if av > one:
                v = (one if v > 0 else -one) if av < lim else np.int64(0)
            v, o3 = _rq(v, np.int64(0), score_word, rnd)  # fit
            flat = yi == 0
            so[xx] = 0 if flat else v
            cnt_s += 0 if flat else np.int64(o3)
        counts[yy, 0] = cnt_c
        counts[yy, 1] = cnt_s
        _row_peak(so, yy, row_max, row_arg)


@njit(cache=True, inline="always")
def _row_peak(so, yy, row_max, row_arg):
    """row_max[yy], row_arg[yy]: the largest value of the row and its first column."""
    best = so[0]
    for xx in range(1, so.size):
        best = max(best, so[xx])
    col = 0
    while so[col] != best:
        col += 1
    row_max[yy] = best
    row_arg[yy] = col


@njit(cache=True, nogil=True)
def scores_block(lo, hi, c_out, shift_c, corr_word, n, r, s_box, y_i, e_i, y_t, e_t, k2, rbits, f_s, score_word,
                 rnd, narrow, corr_out, b_out, score_out, counts, row_max, row_arg):
    """The score surface from the raw inverse-FFT output, rows lo..hi-1.

    Per valid position (y, x):
      C  = requant(c_out[y, x], shift_c) into ``corr_word`` bits (the correlation in integer units)
      B  = n C - r S                                       (exact: n * sum (T - mean T) I_window)
      b' = requant(B, (e_t + e_i)/2) into k2 + 4 bits      (saturating)
      p' = rho(y_t y_i, rbits);  t = b' p'
      R  = rho(t, k2 + rbits - 2 - f_s)                    (score raw, f_s fractional bits)
      OpenCV's rule: |R| <= 1 kept, 1 < |R| < 1.125 -> +-1, else 0; a flat window (y_i = 0) -> 0.
    counts[y, 0] / counts[y, 1] receive the row's overflows (correlation / score register);
    row_max[y], row_arg[y] the row's largest score and its first column (for :func:`peaks_rows`).
    ``c_out`` may be wider than the K valid columns. ``corr_out, b_out`` [K, K] receive C and B;
    with one row each nothing is written to them (the values are not kept).
    """
    fast = abs(shift_c) < 62 and sh_ok(k2, rbits, f_s)
    if fast and rnd == HALF_EVEN and narrow:  # (each form a constant mode and width: the loop vectorizes)
        _scores_fast(lo, hi, c_out, shift_c, corr_word, n, r, s_box, y_i, e_i, y_t, e_t, k2, rbits, f_s,
                     score_word, HALF_EVEN, True, corr_out, b_out, score_out, counts, row_max, row_arg)
        return
    if fast and rnd == HALF_EVEN:
        _scores_fast(lo, hi, c_out, shift_c, corr_word, n, r, s_box, y_i, e_i, y_t, e_t, k2, rbits, f_s,
                     score_word, HALF_EVEN, False, corr_out, b_out, score_out, counts, row_max, row_arg)
        return
    if fast and rnd == TRUNCATE:
        _scores_fast(lo, hi, c_out, shift_c, corr_word, n, r, s_box, y_i, e_i, y_t, e_t, k2, rbits, f_s,
                     score_word, TRUNCATE, narrow, corr_out, b_out, score_out, counts, row_max, row_arg)
        return
    K, one, lim, sh_t, keep = _score_consts(s_box, corr_out, k2, rbits, f_s)
    for yy in range(lo, hi):
        cnt_c = np.int64(0)
        cnt_s = np.int64(0)
        ko = yy if keep else 0
        for xx in range(K):
            cv, o1 = requant(c_out[yy, xx], shift_c, corr_word, True, rnd, SATURATE)
            if keep:
                corr_out[ko, xx] = cv
            cnt_c += np.int64(o1)
            b = n * cv - r * s_box[yy, xx]
            if keep:
                b_out[ko, xx] = b
            yi = y_i[yy, xx]
            if yi == 0:
                score_out[yy, xx] = 0
                continue
            bn, o2 = requant(b, (e_t + e_i[yy, xx]) >> 1, k2 + 4, True, rnd, SATURATE)
            p = shift_round(y_t * yi, rbits, rnd)
            v = shift_round(bn * p, sh_t, rnd)
            av = -v if v < 0 else v
            if av > one:
                if av < lim:
                    v = one if v > 0 else -one
                else:
                    v = np.int64(0)
            v, o3 = fit(v, score_word, True, SATURATE)
            score_out[yy, xx] = v
            cnt_s += np.int64(o3)
        counts[yy, 0] = cnt_c
        counts[yy, 1] = cnt_s
        _row_peak(score_out[yy], yy, row_max, row_arg)


@njit(cache=True, inline="always")
def sh_ok(k2, rbits, f_s):
    """The constant shifts of the score datapath lie where _rq is exact (0..62)."""
    sh_t = k2 + rbits - 2 - f_s
    return 0 <= rbits <= 62 and 0 <= sh_t <= 62


@njit(cache=True)
def peaks_rows(score, row_max, row_arg, radius):
    """The contract's peak rule (:func:`hdl_models.contracts.fft_match.peaks`) on ``score``, from
    its per-row maxima and their first columns (as :func:`scores_block` leaves them): the same
    five values, reading only the rows within ``radius`` of the peak."""
    K0, K1 = score.shape
    br = 0
    for y in range(1, K0):
        if row_max[y] > row_max[br]:
            br = y
    bc = row_arg[br]
    best = row_max[br]
    found = False
    second = score[0, 0]
    for y in range(K0):
        if abs(y - br) > radius:
            if not found or row_max[y] > second:
                second = row_max[y]
                found = True
            continue
        for x in range(K1):
            if abs(x - bc) > radius:
                if not found or score[y, x] > second:
                    second = score[y, x]
                    found = True
    return br, bc, best, second, found
