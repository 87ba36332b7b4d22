"""Float reference of the NCC correlator: float64 zero-mean NCC and float subpixel fit.

Same signature and result class as the bit-accurate model :func:`hdl_models.ncc.ncc`. The sums
St, Stt, Sp, Spp, Stp are computed in float64, where every partial sum of 8-bit products is an
integer below 2**53 and therefore exact; the numerator n Stp - St Sp and the denominators are
exact too, so the score num / sqrt(den_t den_w) is the exact zero-mean NCC up to the final
float64 rounding (a few 1e-16). A flat window (den_w = 0) scores 0, as does every position of a
flat template; the peak is the first maximum in row-major order; the subpixel fit is the
configuration's (``PARABOLA`` or ``QUADRATIC``) in float64, with the model's rules (edge or
non-concave: 0; clamped to +-1 px). Input checks, the peak rule and the result are the stage
contract's (:mod:`hdl_models.contracts.ncc`); the numbers are this module's own float64 code.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from fixedpoint.threads import threads_for
from hdl_models.contracts.ncc import (CASE_COUNTS, NCCConfig, NCCResult, Subpixel, assemble_result, check_inputs,
                                      first_max)

#: Multiply-accumulates of float work that pay for waking a worker thread.
MACS_PER_THREAD = 1 << 21


@njit(cache=True)
def _axis(sm, s0, sp):
    den = 2.0 * (sm - 2.0 * s0 + sp)
    if den >= 0.0:
        return 0.0, 1, 0
    v = (sm - sp) / den
    c = 1 if abs(v) > 1.0 else 0
    return min(max(v, -1.0), 1.0), 0, c


@njit(cache=True, parallel=True)
def _kernel(T, Wd, keep, score, counts, sums_case, sums_pos):
    N, th, tw = T.shape
    wh, ww = Wd.shape[1], Wd.shape[2]
    r1, r2 = wh - th + 1, ww - tw + 1
    n = float(th * tw)
    for k in prange(N):
        t = T[k].astype(np.float64)
        w = Wd[k].astype(np.float64)
        st = t.sum()
        stt = (t * t).sum()
        den_t = n * stt - st * st
        ii = np.zeros((wh + 1, ww + 1))
        ii2 = np.zeros((wh + 1, ww + 1))
        for a in range(wh):
            rs = 0.0
            rs2 = 0.0
            for b in range(ww):
                rs += w[a, b]
                rs2 += w[a, b] * w[a, b]
                ii[a + 1, b + 1] = ii[a, b + 1] + rs
                ii2[a + 1, b + 1] = ii2[a, b + 1] + rs2
        acc = np.zeros((r1, r2))
        for a in range(th):
            for b in range(tw):
                tv = t[a, b]
                for i in range(r1):
                    for j in range(r2):
                        acc[i, j] += tv * w[i + a, j + b]
        nflat = 0
        for i in range(r1):
            for j in range(r2):
                sp = ii[i + th, j + tw] - ii[i, j + tw] - ii[i + th, j] + ii[i, j]
                spp = ii2[i + th, j + tw] - ii2[i, j + tw] - ii2[i + th, j] + ii2[i, j]
                num = n * acc[i, j] - st * sp
                den_w = n * spp - sp * sp
                if keep:
                    sums_pos[k, 0, i, j] = sp
                    sums_pos[k, 1, i, j] = spp
                    sums_pos[k, 2, i, j] = acc[i, j]
                    sums_pos[k, 3, i, j] = num
                    sums_pos[k, 4, i, j] = den_w
                if den_w <= 0.0:
                    nflat += 1
                    score[k, i, j] = 0.0
                elif den_t <= 0.0:
                    score[k, i, j] = 0.0
                else:
                    score[k, i, j] = num / np.sqrt(den_t * den_w)
        if keep:
            sums_case[k, 0] = st
            sums_case[k, 1] = stt
            sums_case[k, 2] = den_t
        counts[k, 0] = nflat
        counts[k, 1] = 1 if den_t <= 0.0 else 0


@njit(cache=True)
def _subpixel(score, peak, quadratic, sub, counts):
    """The subpixel fit around each integer peak (``peak`` [N, 2], by the contract's rule)."""
    N, r1, r2 = score.shape
    for k in range(N):
        bi = peak[k, 0]
        bj = peak[k, 1]
        best = score[k, bi, bj]
        dr = 0.0
        dc = 0.0
        nedge = 0
        ndeg = 0
        nclamp = 0
        if not quadratic:
            if 0 < bi < r1 - 1:
                dr, g, c = _axis(score[k, bi - 1, bj], best, score[k, bi + 1, bj])
                ndeg += g
                nclamp += c
            else:
                nedge += 1
            if 0 < bj < r2 - 1:
                dc, g, c = _axis(score[k, bi, bj - 1], best, score[k, bi, bj + 1])
                ndeg += g
                nclamp += c
            else:
                nedge += 1
        elif 0 < bi < r1 - 1 and 0 < bj < r2 - 1:
            sx = 0.0
            sy = 0.0
            sxy = 0.0
            sxx = 0.0
            syy = 0.0
            ss = 0.0
            for a in range(-1, 2):
                for b in range(-1, 2):
                    v = score[k, bi + a, bj + b]
                    ss += v
                    sx += b * v
                    sy += a * v
                    sxy += a * b * v
                    sxx += b * b * v
                    syy += a * a * v
            dxx = 3.0 * sxx - 2.0 * ss
            dyy = 3.0 * syy - 2.0 * ss
            det = 16.0 * dxx * dyy - 9.0 * sxy * sxy
            if det > 0.0 and dxx < 0.0:
                dc = -(8.0 * dyy * sx - 6.0 * sxy * sy) / det
                dr = -(8.0 * dxx * sy - 6.0 * sxy * sx) / det
                nclamp += (abs(dc) > 1.0) + (abs(dr) > 1.0)
                dc = min(max(dc, -1.0), 1.0)
                dr = min(max(dr, -1.0), 1.0)
            else:
                ndeg += 2
        else:
            nedge += 2
        sub[k, 0] = dr
        sub[k, 1] = dc
        counts[k, 4] = nedge
        counts[k, 5] = ndeg
        counts[k, 6] = nclamp


def ncc(templates_u8, windows_u8, cfg: NCCConfig | None = None, *, keep_sums: bool = False) -> NCCResult:
    """Float64 zero-mean NCC of each template over every position of its window.

    Parameters and result as :func:`hdl_models.ncc.ncc`; the result's arrays are float64
    (``peak`` int64) and its formats None. ``keep_sums`` returns the (exact) sums as float64.
    """
    cfg = cfg or NCCConfig()
    t, w, single = check_inputs(templates_u8, windows_u8, cfg)
    N, th, tw = t.shape
    r1, r2 = w.shape[1] - th + 1, w.shape[2] - tw + 1
    score = np.empty((N, r1, r2))
    peak = np.empty((N, 2), np.int64)
    sub = np.empty((N, 2))
    counts = np.zeros((N, len(CASE_COUNTS)), np.int64)
    sums_case = np.zeros((N, 3) if keep_sums else (1, 3))
    sums_pos = np.zeros((N, 5, r1, r2) if keep_sums else (1, 5, 1, 1))
    with threads_for(N * r1 * r2 * th * tw, MACS_PER_THREAD):
        _kernel(t, w, keep_sums, score, counts, sums_case, sums_pos)
    pscore, rows, cols = first_max(score)  # the integer peak
    peak[:, 0] = rows
    peak[:, 1] = cols
    _subpixel(score, peak, cfg.subpixel is Subpixel.QUADRATIC, sub, counts)
    return assemble_result(score, peak, sub, pscore, counts, sums_case, sums_pos, keep_sums, single, None, None)
