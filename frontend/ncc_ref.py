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


#: The 3 x 3 neighbourhood of a peak: (row, col) offsets in row-major order.
_NEIGHBOURS = np.array([(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)])

#: Least squares of the quadratic surface c0 + c1 x + c2 y + c3 x**2 + c4 x y + c5 y**2
#: (x = col, y = row) on the 3 x 3 neighbourhood: coefficients = _LSQ @ scores, [6, 9].
_LSQ = np.linalg.pinv(np.column_stack([np.ones(9), _NEIGHBOURS[:, 1], _NEIGHBOURS[:, 0], _NEIGHBOURS[:, 1] ** 2,
                                       _NEIGHBOURS[:, 0] * _NEIGHBOURS[:, 1], _NEIGHBOURS[:, 0] ** 2]))


def _clamped(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Offsets clamped to +-1 px, and whether each was."""
    return np.clip(d, -1.0, 1.0), (np.abs(d) > 1.0).astype(np.int64)


def _subpixel(score: np.ndarray, peak: np.ndarray, quadratic: bool, sub: np.ndarray, counts: np.ndarray) -> None:
    """The subpixel fit around each integer peak (``peak`` [N, 2], by the contract's rule), in
    float64 numpy: the vertex of the parabola through the peak and its two neighbours on each
    axis (``PARABOLA``), or of the least-squares quadratic surface on its 3 x 3 neighbourhood
    (``QUADRATIC``). An edge peak, or a fit that is not concave, gives 0; offsets are clamped to
    +-1 px (counts 4, 5, 6: edge, degenerate, clamped)."""
    N, r1, r2 = score.shape
    k = np.arange(N)
    bi, bj = peak[:, 0], peak[:, 1]
    inner = np.stack([(bi > 0) & (bi < r1 - 1), (bj > 0) & (bj < r2 - 1)], axis=1)  # [N, (row, col)]
    sub[:] = 0.0
    if not quadratic:
        s0 = score[k, bi, bj]
        up, down = np.clip(bi - 1, 0, r1 - 1), np.clip(bi + 1, 0, r1 - 1)  # (read only where inner)
        left, right = np.clip(bj - 1, 0, r2 - 1), np.clip(bj + 1, 0, r2 - 1)
        for axis, (sm, sp) in enumerate(((score[k, up, bj], score[k, down, bj]),
                                         (score[k, bi, left], score[k, bi, right]))):
            curv = sm - 2.0 * s0 + sp  # the parabola's second difference: < 0 where it is concave
            ok = inner[:, axis] & (curv < 0.0)
            d, c = _clamped(np.where(ok, (sm - sp) / np.where(ok, 2.0 * curv, -1.0), 0.0))
            sub[:, axis] = d
            counts[:, 4] += ~inner[:, axis]
            counts[:, 5] += inner[:, axis] & ~ok
            counts[:, 6] += c * ok
        return
    both = inner.all(axis=1)
    counts[:, 4] = np.where(both, 0, 2)
    idx = np.flatnonzero(both)
    if idx.size == 0:
        return
    nb = score[idx[:, None], bi[idx, None] + _NEIGHBOURS[:, 0], bj[idx, None] + _NEIGHBOURS[:, 1]]  # [n, 9]
    c = nb @ _LSQ.T  # [n, 6]
    hess = np.stack([np.stack([2.0 * c[:, 3], c[:, 4]], axis=1), np.stack([c[:, 4], 2.0 * c[:, 5]], axis=1)], axis=1)
    concave = (hess[:, 0, 0] < 0.0) & (np.linalg.det(hess) > 0.0)  # a maximum: negative definite
    counts[idx[~concave], 5] = 2
    top = idx[concave]
    if top.size:
        xy = np.linalg.solve(hess[concave], -c[concave, 1:3, None])[..., 0]  # the vertex (x, y) = (col, row)
        dc, c1 = _clamped(xy[:, 0])
        dr, c2 = _clamped(xy[:, 1])
        sub[top, 0] = dr
        sub[top, 1] = dc
        counts[top, 6] = c1 + c2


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
