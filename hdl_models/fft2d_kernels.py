"""numba kernels of the 2-D fixed-point FFT: the row pass, the column pass and the output alignment.

Each pass transforms its frames with :func:`hdl_models.fft_kernels.frame_fast` (the 1-D fast path,
which falls back to the checked reference loop where a value leaves its register); the datapath
is specified in :mod:`hdl_models.fft`. What is here moves and aligns the data between the passes,
bit for bit as the hardware's transpose memory and block-exponent alignment do:

* the transpose memory and the column results live in panels of B columns (see
  :func:`row_block`), so that no pass walks memory at a 2**k stride;
* the block-floating-point alignments (:func:`_load_aligned`, :func:`rnd_var`) are
  ``shift_round`` of :mod:`fixedpoint.kernels` exactly.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fixedpoint.kernels import fit, shift_round

from .fft_kernels import frame_fast


@njit(cache=True, inline="always")
def _load_aligned(dst, src, e1f, er_f, rnd):
    """dst[r] = src[r] shifted right by e1f - er_f[r], rounded (the BFP read alignment)."""
    for r in range(dst.size):
        # alignment shifts are at most 2 m < 62; the clamp only lets LLVM drop a branch
        dst[r] = shift_round(np.int64(src[r]), min(np.int64(62), e1f - er_f[r]), rnd)


@njit(cache=True, inline="always")
def rnd_var(x, sa, ca, ma):
    """x / 2**sa rounded, branch-free, for a per-value shift 0 <= sa < 63 with precomputed
    ca = 2**(sa-1) - 1 and ma = 1 (HALF_EVEN, sa > 0), or ca = ma = 0 (TRUNCATE, or sa = 0):
    shift_round(x, sa, rounding) exactly."""
    return (x + ca + ((x >> sa) & ma)) >> sa


#: 2-D frames keep the transpose memory and the column-pass results in panels of B columns:
#: P[f, cb, r, cc] holds element (r, cb B + cc), B = 64 bytes / word (one cache line per row of a
#: panel; fewer when N < B). A row of the row pass is written as N/B whole lines, a panel is one
#: contiguous block the column pass reads (its columns are strided inside the cached block), and
#: the output pass reads whole lines of every panel while it writes rows of the natural layout:
#: no access walks memory at a 2**k stride.


#: Rows the row pass transforms before it writes them to the panels: G rows of a panel are G B
#: consecutive words (a run of whole cache lines, not single lines 64 KB apart).
G = 16


@njit(cache=True, nogil=True)
def row_block(lo, hi, xr, xi, pr, pi, yr, yi, keep, proto, m, zs, rev, cwr, cwi, twr, twi, F, mode, shift_sch, w,
              rnd, ovf, d, wt, counts, tcounts, totals, shifts):
    """Row pass of 2-D frames, writing the transpose memory directly.

    ``xr, xi`` [nf, n, n] inputs; ``pr, pi`` [nf, n/B, n, B] (panels) receive M: row r's result
    MSB-aligned into ``wt`` bits (``<< d`` if d >= 0, else rounded by -d bits and fitted, counted in
    ``tcounts``). With ``keep``, ``yr, yi`` receive the row results in natural layout.
    ``counts, tcounts, totals`` [nf*n], ``shifts`` [nf*n, m] as in :func:`hdl_models.fft_kernels.frames_block`; ``proto``
    as in :func:`hdl_models.fft_kernels.frame_fast`. Handles the groups of g = min(G, n) rows lo..hi-1
    (group q: frame q // (n/g), rows (q mod n/g) g ..). ``xr, xi`` may hold only the first
    ``xr.shape[1]`` <= n rows of each frame: the rows below are zero, and are transformed as
    :func:`frame_fast` transforms a zero row (zeros, no shift, no overflow) without being stored.
    """
    n = pr.shape[2]
    nx = xr.shape[1]
    nb = pr.shape[1]
    B = pr.shape[3]
    gs = min(G, n)
    br = np.empty((gs, n), np.int64)
    bi = np.empty((gs, n), np.int64)
    tr = np.empty(n, np.int64)
    ti = np.empty(n, np.int64)
    for q in range(lo, hi):
        f = q // (n // gs)
        r0 = (q - f * (n // gs)) * gs
        for g in range(gs):
            k = f * n + r0 + g
            if r0 + g >= nx:  # an implicit zero row: what frame_fast gives for one
                for c in range(n):
                    br[g, c] = 0
                    bi[g, c] = 0
                for s in range(m):
                    shifts[k, s] = 0
                counts[k] = 0
                totals[k] = 0
                if keep:
                    yr[f][r0 + g] = br[g]
                    yi[f][r0 + g] = bi[g]
                continue
            cnt, tot = frame_fast(xr[f][r0 + g], xi[f][r0 + g], br[g], bi[g], tr, ti, proto, m, zs, rev, cwr, cwi, twr, twi,
                                  F, mode, shift_sch, w, rnd, ovf, shifts[k])
            counts[k] = cnt
            totals[k] = tot
            if keep:
                yr[f][r0 + g] = br[g]
                yi[f][r0 + g] = bi[g]
        # (flat views and one index per word: per-panel views cost more than the copy)
        p1r = pr[f].reshape(nb * n * B)
        p1i = pi[f].reshape(nb * n * B)
        tc = np.int64(0)
        if d >= 0:
            for cb in range(nb):
                for g in range(gs):
                    o = (cb * n + r0 + g) * B
                    for cc in range(B):
                        p1r[o + cc] = np.int64(br[g, cb * B + cc]) << d
                        p1i[o + cc] = np.int64(bi[g, cb * B + cc]) << d
        else:
            for cb in range(nb):
                for g in range(gs):
                    o = (cb * n + r0 + g) * B
                    for cc in range(B):
                        v, o1 = fit(shift_round(np.int64(br[g, cb * B + cc]), -d, rnd), wt, True, ovf)
                        u, o2 = fit(shift_round(np.int64(bi[g, cb * B + cc]), -d, rnd), wt, True, ovf)
                        p1r[o + cc] = v
                        p1i[o + cc] = u
                        tc += np.int64(o1) + np.int64(o2)
        tcounts[f * n + r0] = tc


@njit(cache=True, nogil=True)
def col_block(lo, hi, pr, pi, zr, zi, ur, ui, keep, sa, ca, ma, proto, m, zs, rev, cwr, cwi, twr, twi, F, mode,
              shift_sch, w, rnd, ovf, counts, totals, shifts):
    """Column pass of 2-D frames: reads column c of the panels ``pr, pi`` aligned (row r rounded
    right by sa[f, r] = e1[f] - er[f, r], with ``ca, ma`` of :func:`rnd_var`), transforms it
    (``proto`` as in :func:`hdl_models.fft_kernels.frame_fast`) and writes it into the panels ``zr, zi`` [nf, n/B, n, B]
    (Z[c, r] at [f, c // B, r, c mod B]; not yet aligned across columns). With ``keep``, ``ur, ui``
    receive the aligned column inputs U[f, c, r]. Handles panels q = lo..hi-1 (frame q // (n/B))."""
    n = pr.shape[2]
    nb = pr.shape[1]
    B = pr.shape[3]
    br = np.empty((B, n), np.int64)
    bi = np.empty((B, n), np.int64)
    tr = np.empty(n, np.int64)
    ti = np.empty(n, np.int64)
    sr = np.empty(n, np.int64)
    si = np.empty(n, np.int64)
    for q in range(lo, hi):
        f = q // nb
        cb = q - f * nb
        p2r = pr[f, cb]
        p2i = pi[f, cb]
        saf = sa[f]
        caf = ca[f]
        maf = ma[f]
        for cc in range(B):
            c = cb * B + cc
            k = f * n + c
            for r in range(n):
                sr[r] = rnd_var(np.int64(p2r[r, cc]), saf[r], caf[r], maf[r])
                si[r] = rnd_var(np.int64(p2i[r, cc]), saf[r], caf[r], maf[r])
            if keep:
                ur[f][c] = sr
                ui[f][c] = si
            cnt, tot = frame_fast(sr, si, br[cc], bi[cc], tr, ti, proto, m, zs, rev, cwr, cwi, twr, twi, F, mode, shift_sch,
                                  w, rnd, ovf, shifts[k])
            counts[k] = cnt
            totals[k] = tot
        z2r = zr[f, cb]
        z2i = zi[f, cb]
        for r in range(n):
            dr = z2r[r]
            di = z2i[r]
            for cc in range(B):
                dr[cc] = br[cc, r]
                di[cc] = bi[cc, r]


@njit(cache=True, nogil=True)
def align_block(lo, hi, zr, zi, outr, outi, sa, ca, ma):
    """Rows q = lo..hi-1 of the [nf * n] row space: out[f, r, c] = Z[c, r] (from the panels
    ``zr, zi``) rounded right by sa[f, c] = e2[f] - ec[f, c] (the BFP output alignment; ``ca, ma``
    of :func:`rnd_var`; all-zero shifts copy). An empty ``outi`` receives nothing (real part only)."""
    n = outr.shape[1]
    nb = zr.shape[1]
    B = zr.shape[3]
    real_only = outi.size == 0
    for q in range(lo, hi):
        f = q // n
        r = q - f * n
        o1r = outr[f][r]
        saf = sa[f]
        caf = ca[f]
        maf = ma[f]
        for cb in range(nb):
            sr = zr[f, cb, r]
            for cc in range(B):
                c = cb * B + cc
                o1r[c] = rnd_var(np.int64(sr[cc]), saf[c], caf[c], maf[c])
        if real_only:
            continue
        o1i = outi[f][r]
        for cb in range(nb):
            si = zi[f, cb, r]
            for cc in range(B):
                c = cb * B + cc
                o1i[c] = rnd_var(np.int64(si[cc]), saf[c], caf[c], maf[c])
