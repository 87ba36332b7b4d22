"""The warp's spec rows: the readable row kernels that mirror the hardware, step for step.

The datapath they implement is specified in :mod:`hdl_models.warp` (its module docstring, "1.
Coordinate generator" and "2. Bilinear interpolation of one pixel"). :func:`spec_rows` makes a
configuration's coordinate row and interpolation row; the tuned rows of
:mod:`hdl_models.warp_fast` compute the same bits faster and fall back to these whenever one of
their preconditions fails (so these rows are also what every unusual row runs).
:func:`weights` is the bilinear weight rule, also read by the fast rows and the weight ROM
(:func:`table_kernel`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fixedpoint.jitcache import keyed

from .contracts.warp import Mapping, WarpConfig, WeightTable
from .shared_kernels import msb, requant_sat, shift_round_call


def kernel_key(cfg: WarpConfig) -> tuple:
    """The constants a configuration bakes into its kernels (the argument of :func:`spec_rows`
    and :func:`hdl_models.warp_fast.kernels`)."""
    rc = cfg.recip
    return (cfg.mapping is Mapping.AFFINE, cfg.h_fmt.frac, cfg.num_fmt.word, cfg.num_fmt.frac,
            int(cfg.num_rounding), rc.lut_bits, rc.newton_steps, rc.frac, int(rc.rounding),
            cfg.coord_frac, cfg.coord_word, int(cfg.coord_rounding), cfg.coef_bits,
            0 if cfg.weight_table is WeightTable.OPENCV else 1, int(cfg.weight_rounding),
            int(cfg.out_rounding))


@njit(cache=True, inline="always")
def row_start(h, y):
    """The column increments and the values at x = 0 of output row y's sums U, V, W (exact):
    (h00, h10, h20, u0, v0, w0), u0 = h01 y + h02, v0 = h11 y + h12, w0 = h21 y + h22."""
    return h[0, 0], h[1, 0], h[2, 0], h[0, 1] * y + h[0, 2], h[1, 1] * y + h[1, 2], h[2, 1] * y + h[2, 2]


@njit(cache=True, inline="always")
def final_row(u0, h00, v0, h10, r, e, sh0, per_pixel, X, Y, Fh, Fn, nw, nround, cw, cround):
    """Numerators into their register, times the reciprocal, shifted into the coordinates.

    The shift is sh0 + e[x] when ``per_pixel``, else sh0 for the whole row. Inlined into the
    configuration's kernel so that a constant sh0 folds into the rounding.
    """
    nn = 0
    nc = 0
    for x in range(X.size):
        un, o1 = requant_sat(u0 + h00 * x, Fh - Fn, nw, True, nround)
        vn, o2 = requant_sat(v0 + h10 * x, Fh - Fn, nw, True, nround)
        sh = sh0 + e[x] if per_pixel else sh0
        a, o3 = requant_sat(un * r[x], sh, cw, True, cround)
        b, o4 = requant_sat(vn * r[x], sh, cw, True, cround)
        X[x] = a
        Y[x] = b
        nn += np.int64(o1) + np.int64(o2)
        nc += np.int64(o3) + np.int64(o4)
    return nn, nc


@njit(cache=True)
def weights(ax, ay, F, C, table, wround):
    """The four bilinear weights (taps 00, 01, 10, 11) of fractions ax, ay (F bits each)."""
    one = np.int64(1) << F
    bx0, bx1 = one - ax, np.int64(ax)
    by0, by1 = one - ay, np.int64(ay)
    if C >= 2 * F:
        s = C - 2 * F
        # OpenCV (table 0): at ax = ay = 0, 2**C saturates to 2**C - 1 in its short and the sum
        # correction puts the missing LSB on w11; written without a branch to keep the loop lean
        z = np.int64((table == 0) & (ax == 0) & (ay == 0))
        return ((by0 * bx0) << s) - z, (by0 * bx1) << s, (by1 * bx0) << s, ((by1 * bx1) << s) + z
    s = 2 * F - C
    w0 = shift_round_call(by0 * bx0, s, wround)
    w1 = shift_round_call(by0 * bx1, s, wround)
    w2 = shift_round_call(by1 * bx0, s, wround)
    w3 = shift_round_call(by1 * bx1, s, wround)
    res = (np.int64(1) << C) - (w0 + w1 + w2 + w3)
    if res != 0:
        m = max(max(w0, w1), max(w2, w3))
        if w0 == m:
            w0 += res
        elif w1 == m:
            w1 += res
        elif w2 == m:
            w2 += res
        else:
            w3 += res
    return w0, w1, w2, w3


def spec_rows(key: tuple):
    """The spec rows of one configuration (a :func:`kernel_key`): (coords_row, interp_row).

    Like synthesis, each configuration gets its own datapath: its formats and modes are
    compile-time constants of these rows (numba freezes closure variables), so the mode
    branches of the primitives fold away. numba caches each configuration's machine code on
    disk, keyed by these constants.
    """
    (affine, Fh, nw, Fn, nround, lbits, steps, Fr, rround, F, cw, cround, C, table, wround, oround) = key

    @njit(cache=True)
    @keyed(key)
    def coords_row(h, y, lut, X, Y, m, e, r):
        """Raw source coordinates X, Y of output row y; returns (num, coord, w<=0) counts.

        In passes over row buffers, so that the arithmetic passes vectorize: normalizer and ROM
        address; ROM reads; Newton steps; numerators and final products. u = (h01 y + h02) + h00 x
        equals the hardware's running sum (exact integers) without a loop-carried dependency.
        The reciprocal passes are hdl_models.units.recip.recip_raw step for step (tested equal).
        """
        tx = X.size
        h00, h10, h20, u0, v0, w0 = row_start(h, y)
        nn = 0
        nc = 0
        nbad = 0
        if affine:
            for x in range(tx):
                a, o1 = requant_sat(u0 + h00 * x, Fh - F, cw, True, cround)
                b, o2 = requant_sat(v0 + h10 * x, Fh - F, cw, True, cround)
                X[x] = a
                Y[x] = b
                nc += np.int64(o1) + np.int64(o2)
            return nn, nc, nbad
        first = np.int64(1) << (lbits - 1)
        for x in range(tx):
            w = w0 + h20 * x
            nbad += np.int64(w <= 0)
            w = max(w, np.int64(1))
            p = msb(w)
            sh = Fr - p
            mm = (w << max(sh, 0)) >> max(-sh, 0)
            m[x] = mm
            e[x] = p - Fh
            X[x] = (mm >> (Fr + 1 - lbits)) - first  # the ROM address, for the next pass
        for x in range(tx):
            r[x] = lut[X[x]]
        two = np.int64(2) << Fr
        for _ in range(steps):
            for x in range(tx):
                t = shift_round_call(m[x] * r[x], Fr, rround)
                r[x] = shift_round_call(r[x] * (two - t), Fr, rround)
        emin = e[0]
        emax = e[0]
        for x in range(tx):
            emin = min(emin, e[x])
            emax = max(emax, e[x])
        if emin == emax == 0:
            # w in [1, 2) over the whole row (warp() centres it at 1.5): a constant barrel shift,
            # which the compiler folds; the same bits as the general loop
            nn, nc = final_row(u0, h00, v0, h10, r, r, Fn + Fr - F, False, X, Y, Fh, Fn, nw, nround, cw, cround)
        else:
            nn, nc = final_row(u0, h00, v0, h10, r, e, Fn + Fr - F, True, X, Y, Fh, Fn, nw, nround, cw, cround)
        if nbad:
            # cannot happen for the homographies warp_raw accepts (w > 0 at the output corners,
            # and w is affine); a safeguard that sends such a pixel far outside, counted
            lim = (np.int64(1) << (cw - 1)) - 1
            for x in range(tx):
                if w0 + h20 * x <= 0:
                    X[x] = lim
                    Y[x] = lim
        return nn, nc, nbad

    @njit(cache=True)
    @keyed(key)
    def interp_row(pimg, X, Y, dst_row, taps):
        """Bilinear interpolation of one output row; returns (output overflows, border pixels).

        Two passes over row buffers: the four tap reads (scalar loads into uint8 buffers), then
        weights, accumulation and rounding (a pass that vectorizes).
        """
        py, px = pimg.shape
        sy, sx = py - 4, px - 4
        flat = pimg.reshape(-1)
        tx = X.size
        p0, p1, p2, p3 = taps[0], taps[1], taps[2], taps[3]
        upx = np.uint64(px)
        one = np.uint64(1)
        for x in range(tx):
            # clamped into the frame, so never negative: unsigned indices skip wraparound code
            x0 = min(max(X[x] >> F, -2), sx) + 2
            y0 = min(max(Y[x] >> F, -2), sy) + 2
            i = np.uint64(y0 * px + x0)
            p0[x] = flat[i]
            p1[x] = flat[i + one]
            p2[x] = flat[i + upx]
            p3[x] = flat[i + upx + one]
        mask = (np.int64(1) << F) - 1
        xmax = np.int64(sx - 1) << F
        ymax = np.int64(sy - 1) << F
        nb = 0
        no = 0
        for x in range(tx):
            xx = X[x]
            yy = Y[x]
            w0, w1, w2, w3 = weights(xx & mask, yy & mask, F, C, table, wround)
            acc = np.int64(p0[x]) * w0 + np.int64(p1[x]) * w1 + np.int64(p2[x]) * w2 + np.int64(p3[x]) * w3
            v, o = requant_sat(acc, C, 8, False, oround)
            dst_row[x] = v
            no += np.int64(o)
            nb += np.int64((xx < 0) | (yy < 0) | (xx > xmax) | (yy > ymax))
        return no, nb

    return coords_row, interp_row


@njit(cache=True)
def table_kernel(F, C, table, wround, out):
    """The weight ROM into ``out`` [2**(2F), 4]: :func:`weights` of every (ay, ax), row ay * 2**F + ax."""
    one = 1 << F
    for ay in range(one):
        for ax in range(one):
            w0, w1, w2, w3 = weights(np.int64(ax), np.int64(ay), F, C, table, wround)
            i = ay * one + ax
            out[i, 0] = w0
            out[i, 1] = w1
            out[i, 2] = w2
            out[i, 3] = w3

