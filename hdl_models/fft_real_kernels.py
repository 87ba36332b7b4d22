"""numba kernels of the real-signal 2-D FFT (datapath specified in :mod:`hdl_models.fft_real`).

Every 1-D frame is :func:`hdl_models.fft_kernels.frame_fast`; what is here is the packing of two
real rows into one complex frame and the split of its spectrum (forward), the packing of two
Hermitian rows into one complex frame (inverse), and the memories between the passes. The
transpose memories are panels of B columns as in :mod:`hdl_models.fft2d_kernels` (a panel is one
contiguous block a pass reads a column of; no access walks memory at a 2**k stride). Rounding
points are ``shift_round`` (as ``fft2d_kernels.rnd_var``, the core's two rounding modes) and
``fit`` of :mod:`fixedpoint.kernels` exactly.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fixedpoint.kernels import HALF_EVEN, fit

from .fft2d_kernels import rnd_var
from .fft_kernels import frame_fast


@njit(cache=True, inline="always")
def _frames(n):
    """Two int64 frames of n words (a frame's output, re and im) and the 1-D kernel's scratch."""
    return np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n, np.int64)


@njit(cache=True, inline="always")
def _split(s, k, c, mk):
    """A split sum into the memory's scale: rho(s, k) for k > 0 (``c, mk`` of rnd_var), else the
    exact s << -k; fitted by the caller."""
    if k <= 0:
        return s << -k
    return rnd_var(s, k, c, mk)


@njit(cache=True, inline="always")
def _zero_stats(j, counts, totals, tcounts, shifts):
    """Frame j's statistics as a zero frame's: no overflow, no shift."""
    counts[j] = 0
    totals[j] = 0
    tcounts[j] = 0
    for s in range(shifts.shape[1]):
        shifts[j, s] = 0


#: Frames the forward row pass splits before it writes them to the panels: their 2 GF rows of a
#: panel are consecutive lines (runs of whole lines, not single lines 64 KB apart).
GF = 8


@njit(cache=True, nogil=True)
def split_rows_block(lo, hi, x, zero, pr, pi, proto, m, zs, rev, cwr, cwi, twr, twi, F, mode, shift_sch, w, rnd,
                     ovf, k_t, wt, counts, tcounts, totals, shifts):
    """Forward row pass, the groups q = lo..hi-1 of g = min(GF, N/2) frames (frames qg..qg+g-1);
    frame j: z = x[2j] + i x[2j+1] (rows at or beyond ``x.shape[0]`` are zero: ``zero`` is one
    such row), transformed; its spectrum Z split into the two rows' half spectra,
    S_a = Z[k] + conj Z[-k] and S_b = -i (Z[k] - conj Z[-k]) for k = 0..N/2 (exact: twice X_2j[k],
    X_2j+1[k]), each written into the wt-bit transpose memory rounded right by ``k_t`` = 1 - d
    bits (an exact left shift when k_t <= 0) and fitted. ``pr, pi`` [N/2/B + 1, N, B]: element
    (r, k) at [k // B, r, k mod B]. ``counts, tcounts, totals`` [N/2] and ``shifts`` [N/2, m] per
    frame (counts -1: the input left its register). A frame whose rows both lie at or beyond
    ``x.shape[0]`` is a zero frame: its statistics only, and a group of them is not written to the
    panels - :func:`half_cols_block` reads the rows of no such frame (its ``nrows``)."""
    n = x.shape[1]
    nx = x.shape[0]
    h = n // 2
    nb = pr.shape[0]
    B = pr.shape[2]
    gs = min(GF, h)
    zr, zi, tr, ti = _frames(n)
    br = np.zeros((2 * gs, nb * B), np.int64)  # the group's split rows, padded to whole panels
    bi = np.zeros((2 * gs, nb * B), np.int64)  # (a zero frame's rows hold whatever: never read)
    # the split's rounding: rnd_var's constants for the one shift k_t (HALF_EVEN, k_t > 0: ties to even)
    ct = (np.int64(1) << (k_t - 1)) - 1 if k_t > 0 and rnd == HALF_EVEN else np.int64(0)
    mt = np.int64(1) if k_t > 0 and rnd == HALF_EVEN else np.int64(0)
    for q in range(lo, hi):
        for g in range(gs):
            j = q * gs + g
            a = 2 * j
            sar = br[2 * g]
            sai = bi[2 * g]
            sbr = br[2 * g + 1]
            sbi = bi[2 * g + 1]
            _zero_stats(j, counts, totals, tcounts, shifts)
            if a >= nx:  # both rows zero: a zero frame (zeros, no shift), neither transformed nor read
                continue
            si = x[a + 1] if a + 1 < nx else zero
            cnt, tot = frame_fast(x[a], si, zr, zi, tr, ti, proto, m, zs, rev, cwr, cwi, twr, twi, F, mode, shift_sch,
                                  w, rnd, ovf, shifts[j])
            counts[j] = cnt
            totals[j] = tot
            if cnt < 0:
                continue
            # the split (bin 0 pairs with itself: k' = 0), then the range of the two rows
            for k in range(h + 1):
                kk = (n - k) & (n - 1)  # -k mod N
                sar[k] = _split(zr[k] + zr[kk], k_t, ct, mt)
                sai[k] = _split(zi[k] - zi[kk], k_t, ct, mt)
                sbr[k] = _split(zi[k] + zi[kk], k_t, ct, mt)
                sbi[k] = _split(zr[kk] - zr[k], k_t, ct, mt)
            if k_t > 0:  # (a left shift keeps every value in range)
                tcounts[j] = _fit_frame(sar[:h + 1], sai[:h + 1], wt, ovf) + _fit_frame(sbr[:h + 1], sbi[:h + 1], wt,
                                                                                        ovf)
        r0 = 2 * q * gs
        if r0 >= nx:  # a group of zero frames: nothing to write
            continue
        for cb in range(nb):  # (indexed, not through a view per line: a view costs more than its 16 words)
            for g in range(2 * gs):
                for cc in range(B):
                    pr[cb, r0 + g, cc] = br[g, cb * B + cc]
                    pi[cb, r0 + g, cc] = bi[g, cb * B + cc]


@njit(cache=True, nogil=True)
def half_cols_block(lo, hi, pr, pi, nrows, outr, outi, sa, ca, ma, proto, m, zs, rev, cwr, cwi, twr, twi, F, mode,
                    shift_sch, w, rnd, ovf, counts, totals, shifts):
    """Forward column pass, columns k = lo..hi-1 of the half plane: U[r] = P[r, k] rounded right
    by sa[r] (the read alignment; ``ca, ma`` of ``fft2d_kernels.rnd_var``), transformed into
    ``outr[k], outi[k]`` (int64 [N/2 + 1, N], not yet aligned across columns). Rows at or beyond
    ``nrows`` (the rows of the input's frames) are zero: read as zeros, not from the panels
    (:func:`split_rows_block` does not write whole groups of them)."""
    n = pr.shape[1]
    B = pr.shape[2]
    sr, si, tr, ti = _frames(n)
    for k in range(lo, hi):
        cb = k // B
        cc = k - cb * B
        p2r = pr[cb]
        p2i = pi[cb]
        for r in range(nrows):
            sr[r] = rnd_var(np.int64(p2r[r, cc]), sa[r], ca[r], ma[r])
            si[r] = rnd_var(np.int64(p2i[r, cc]), sa[r], ca[r], ma[r])
        for r in range(nrows, n):
            sr[r] = 0
            si[r] = 0
        cnt, tot = frame_fast(sr, si, outr[k], outi[k], tr, ti, proto, m, zs, rev, cwr, cwi, twr, twi, F, mode,
                              shift_sch, w, rnd, ovf, shifts[k])
        counts[k] = cnt
        totals[k] = tot


@njit(cache=True, nogil=True)
def align_rows_block(lo, hi, sr, si, dr, di, sa, ca, ma):
    """Rows i = lo..hi-1: d[i] = s[i] rounded right by sa[i] (``ca, ma`` of
    ``fft2d_kernels.rnd_var``; the BFP output alignment). An empty ``di`` receives nothing."""
    n = sr.shape[1]
    for i in range(lo, hi):
        s = sa[i]
        c = ca[i]
        mk = ma[i]
        a = sr[i]
        b = dr[i]
        for k in range(n):
            b[k] = rnd_var(np.int64(a[k]), s, c, mk)
        if di.size:
            a = si[i]
            b = di[i]
            for k in range(n):
                b[k] = rnd_var(np.int64(a[k]), s, c, mk)


@njit(cache=True, nogil=True)
def spectrum_rows_block(lo, hi, xr, xi, qr, qi, proto, m, zs, rev, cwr, cwi, twr, twi, F, mode, shift_sch, w, rnd,
                        ovf, d, wt, counts, tcounts, totals, shifts):
    """Inverse pass A, frames k = lo..hi-1 of the half spectrum ``xr, xi`` [N/2 + 1, N] (bin k's
    column, over r), inverse-transformed to G[k, y] and written into the wt-bit transpose memory
    (``<< d`` if d >= 0, else rounded by -d bits and fitted, counted): ``qr, qi``
    [N/B, N/2 + 1, B], element (y, k) at [y // B, k, y mod B]."""
    n = xr.shape[1]
    B = qr.shape[2]
    gr, gi, tr, ti = _frames(n)
    cd = (np.int64(1) << (-d - 1)) - 1 if d < 0 and rnd == HALF_EVEN else np.int64(0)
    md = np.int64(1) if d < 0 and rnd == HALF_EVEN else np.int64(0)
    for k in range(lo, hi):
        cnt, tot = frame_fast(xr[k], xi[k], gr, gi, tr, ti, proto, m, zs, rev, cwr, cwi, twr, twi, F, mode, shift_sch,
                              w, rnd, ovf, shifts[k])
        counts[k] = cnt
        totals[k] = tot
        tc = np.int64(0)
        if cnt < 0:
            tcounts[k] = 0
            continue
        if d < 0:  # rounded into the memory word, fitted and counted
            for y in range(n):
                gr[y] = rnd_var(gr[y], -d, cd, md)
                gi[y] = rnd_var(gi[y], -d, cd, md)
            tc = _fit_frame(gr, gi, wt, ovf)
        dl = max(d, 0)
        for yb in range(n // B):  # (indexed, not through a view per line)
            for yy in range(B):
                qr[yb, k, yy] = gr[yb * B + yy] << dl
                qi[yb, k, yy] = gi[yb * B + yy] << dl
        tcounts[k] = tc


@njit(cache=True, inline="always")
def _fit_frame(vr, vi, w, ovf):
    """Every value of the frame fitted into w bits; returns the count of values that were not (one
    range test of the whole frame first: values out of range are rare)."""
    lo = -(np.int64(1) << (w - 1))
    hi = (np.int64(1) << (w - 1)) - 1
    mx = np.int64(0)
    mn = np.int64(0)
    for q in range(vr.size):
        mx = max(mx, max(vr[q], vi[q]))
        mn = min(mn, min(vr[q], vi[q]))
    if lo <= mn and mx <= hi:
        return np.int64(0)
    c = np.int64(0)
    for q in range(vr.size):
        a, o1 = fit(vr[q], w, True, ovf)
        b, o2 = fit(vi[q], w, True, ovf)
        vr[q] = a
        vi[q] = b
        c += np.int64(o1) + np.int64(o2)
    return c


@njit(cache=True, nogil=True)
def pack_rows_block(lo, hi, qr, qi, outr, sk, ck, mk, proto, m, zs, rev, cwr, cwi, twr, twi, F, mode, shift_sch, w,
                    rnd, ovf, counts, pcounts, totals, shifts):
    """Inverse pass B, output frames j = lo..hi-1 (rows a = 2j, b = 2j + 1): V[q] = (G_a + i G_b)
    at bin q, from the half rows by Hermitian symmetry (the imaginary parts of bins 0 and N/2
    dropped, as a real signal has none), each component one exact sum rounded right by
    sk[k] = 1 + E_A - e_k (``ck, mk`` of ``fft2d_kernels.rnd_var``) and fitted into w bits (counted
    in ``pcounts``); inverse-transformed, its real part row a and its imaginary part row b of
    ``outr`` (int64, raw; a row at or beyond ``outr.shape[0]`` is not written)."""
    hp = qr.shape[1]
    n = 2 * (hp - 1)
    B = qr.shape[2]
    nout = outr.shape[0]
    vr, vi, zr, zi = _frames(n)
    tr, ti = np.empty(n, np.int64), np.empty(n, np.int64)
    for j in range(lo, hi):
        a = 2 * j
        pb = a // B
        ya = a - pb * B
        p2r = qr[pb]
        p2i = qi[pb]
        for k in (0, hp - 1):  # the real bins
            vr[k] = rnd_var(np.int64(p2r[k, ya]), sk[k], ck[k], mk[k])
            vi[k] = rnd_var(np.int64(p2r[k, ya + 1]), sk[k], ck[k], mk[k])
        for k in range(1, hp - 1):
            s = sk[k]
            c = ck[k]
            mm = mk[k]
            ar = np.int64(p2r[k, ya])
            br = np.int64(p2r[k, ya + 1])
            ai = np.int64(p2i[k, ya])
            bi = np.int64(p2i[k, ya + 1])
            vr[k] = rnd_var(ar - bi, s, c, mm)
            vi[k] = rnd_var(ai + br, s, c, mm)
            vr[n - k] = rnd_var(ar + bi, s, c, mm)
            vi[n - k] = rnd_var(br - ai, s, c, mm)
        pcounts[j] = _fit_frame(vr, vi, w, ovf)
        cnt, tot = frame_fast(vr, vi, zr, zi, tr, ti, proto, m, zs, rev, cwr, cwi, twr, twi, F, mode, shift_sch, w, rnd,
                              ovf, shifts[j])
        counts[j] = cnt
        totals[j] = tot
        if a < nout:
            outr[a] = zr
        if a + 1 < nout:
            outr[a + 1] = zi
