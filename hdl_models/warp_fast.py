"""The warp's tuned kernels: fast rows, the per-configuration kernels, the work pool's chunks.

The same bits as the spec rows of :mod:`hdl_models.warp_spec` (the datapath of
:mod:`hdl_models.warp`), faster: one vector pass for a row's coordinates, one scalar pass for the
tap loads, one vector pass for the interpolation, 32-bit products and lanes where the
configuration's bounds allow them. A row whose precondition fails (a saturating register, a
change of binade of w along the row, an output beyond 8 bits) falls back to the spec rows.
:func:`kernels` makes a configuration's two kernels, block kernels over output rows that
:func:`run_framed` runs through :func:`hdl_models.parallel.run`.
"""

from __future__ import annotations

import functools

import numpy as np
from numba import njit

from fixedpoint.jitcache import keyed, pin

from . import parallel, scratch
from .contracts.warp import WarpConfig
from .shared_kernels import (load_u16, msb, mulu as _mulu, muls as _muls, rsh_c as _rsh_c, rsh_sum, rsh_v as _rsh_v,
                             shift_round_call)
from .units.recip import recip_lut
from .warp_spec import row_start, spec_rows, weights


@njit(cache=True, inline="always")
def _tap_address(a, b, F, sx, sy, px):
    """Flat index of tap (y0, x0) in the framed source: floors of the coordinates clamped into the frame."""
    x0 = min(max(np.int64(a) >> F, -2), sx) + 2
    y0 = min(max(np.int64(b) >> F, -2), sy) + 2
    return np.int64(np.uint64(np.uint32(y0)) * np.uint64(np.uint32(px))) + x0


@njit(cache=True, inline="always")
def _addresses(X, Y, I, F, sx, sy, px):
    """The tap addresses of a row of 32-bit coordinates, in 32-bit lanes (8 to an AVX2 register).

    The same flat indices as :func:`_tap_address`, for a frame of fewer than 2**31 pixels (the
    caller's ``small``): every intermediate, the clamped floors and y0 * px + x0, fits 32 bits.
    """
    f = np.int32(F)
    lo = np.int32(-2)
    two = np.int32(2)
    sx32 = np.int32(sx)
    sy32 = np.int32(sy)
    px32 = np.int32(px)
    for x in range(X.size):
        x0 = np.int32(min(max(np.int32(X[x] >> f), lo), sx32) + two)
        y0 = np.int32(min(max(np.int32(Y[x] >> f), lo), sy32) + two)
        I[x] = np.int32(y0 * px32) + x0


@njit(cache=True, inline="always")
def _frame_dims(psrc):
    """(rows, cols, row pitch) of the sources framed by :func:`_padded`."""
    return psrc.shape[1] - 4, psrc.shape[2] - 4, psrc.shape[2]


@njit(cache=True, inline="always")
def _row_buffers(nbuf, tx):
    """A thread's row buffers: ``nbuf`` int64 rows, the four tap rows (uint8), the 32-bit X, Y
    rows, the tap addresses and the row of the four taps of each pixel packed into 32 bits."""
    b32 = np.empty((2, tx), np.int32)
    return (np.empty((nbuf, tx), np.int64), np.empty((4, tx), np.uint8), b32[0], b32[1], np.empty(tx, np.int64),
            np.empty(tx, np.uint32))


@njit(cache=True, inline="always")
def _stage_row(xs, ys, X32, Y32, I, F, sx, sy, px):
    """A row's coordinates into the interpolator's 32-bit row buffers, with their tap addresses."""
    for x in range(X32.size):
        a = xs[x]
        b = ys[x]
        X32[x] = a
        Y32[x] = b
        I[x] = _tap_address(a, b, F, sx, sy, px)


@njit(cache=True, inline="always")
def _put_xy(crow, x, a, b, keep):
    """Coordinates (a, b) of pixel x into the interleaved row ``crow`` when ``keep``."""
    if keep:
        crow[2 * x] = a
        crow[2 * x + 1] = b


def _narrow_products(lbits: int, steps: int, Fr: int, nw: int) -> bool:
    """Whether every multiplier operand of the reciprocal and the final products fits 32 bits.

    The fast row multiplies with 32 x 32-bit products when this holds: mantissa m in
    [2**Fr, 2**(Fr+1)), seed r0 and the Newton factor 2**(Fr+1) - t in [0, 2**32), the
    reciprocal r and the numerators in [-2**31, 2**31). Bounded per ROM word (t grows with m,
    r with the factor; the bounds allow either rounding of each product).
    """
    if nw > 32 or Fr + 1 > 31 or steps > 1:
        return False
    lut = recip_lut(lbits, Fr)
    if lut.min() < 0 or lut.max() >= 1 << 31:
        return False
    if steps == 0:
        return True
    span = 1 << (Fr + 1 - lbits)
    lo = np.arange(1 << (lbits - 1), 1 << lbits, dtype=np.int64) * span
    hi = lo + (span - 1)
    two = 2 << Fr
    dmax = two - ((lo * lut) >> Fr)
    dmin = two - (((hi * lut) >> Fr) + 1)
    if dmin.min() < 0 or dmax.max() >= 1 << 32:
        return False
    rmax = ((lut * dmax) >> Fr) + 1
    rmin = (lut * dmin) >> Fr
    return bool(rmin.min() >= 0 and rmax.max() < 1 << 31)


@njit(cache=True, inline="always")
def _newton(mm, r, two, steps, Fr, rround, narrow):
    """The reciprocal's Newton steps from seed r for mantissa mm (two = 2**(Fr+1))."""
    for _ in range(steps):
        t = _rsh_c(_mulu(mm, r, narrow), Fr, rround)
        r = _rsh_c(_mulu(r, two - t, narrow), Fr, rround)
    return r


@njit(cache=True, inline="always")
def _ends_inside(u0, v0, h00, h10, last, s, rounding, lo, hi):
    """Whether U and V at both ends of a row (x = 0, ``last``), shifted right by ``s``, lie in
    [lo, hi]: then they do over the whole row (U, V are affine in x, the rounding monotone)."""
    ua = _rsh_c(u0, s, rounding)
    ub = _rsh_c(u0 + h00 * last, s, rounding)
    va = _rsh_c(v0, s, rounding)
    vb = _rsh_c(v0 + h10 * last, s, rounding)
    return min(min(ua, ub), min(va, vb)) >= lo and max(max(ua, ub), max(va, vb)) <= hi


def _padded(src: np.ndarray, value: int) -> np.ndarray:
    """Sources framed by 2 pixels of the border value: every tap of a clamped coordinate is a load.

    A coordinate whose taps lie outside reads the border value; clamping x0 into [-2, cols] (and
    y0 likewise) keeps each tap's inside/outside status, so the interpolator loads its four taps
    from the frame without a test per tap. A scratch memory (``scratch.give_back`` it after use).
    """
    n, r, c = src.shape
    out = scratch.take((n, r + 4, c + 4), np.uint8)
    out[:, 2:-2, 2:-2] = src
    for frame in (out[:, :2], out[:, -2:], out[:, 2:-2, :2], out[:, 2:-2, -2:]):  # (not the interior twice)
        frame.fill(value)
    return out


def run_framed(kernel, srcb: np.ndarray, cfg: WarpConfig, args: tuple, dst: np.ndarray, per_thread: float) -> None:
    """``kernel(lo, hi, framed sources, *args)`` over the output rows of ``dst`` [n, rows, cols]
    through :func:`hdl_models.parallel.run`, one thread per ``per_thread`` output pixels."""
    framed = _padded(srcb, cfg.border_value)
    try:
        parallel.run(kernel, dst.shape[0] * dst.shape[1], framed, *args, work=dst.size, per_thread=per_thread)
    finally:
        scratch.give_back(framed)


@functools.lru_cache(maxsize=64)
def kernels(key: tuple):
    """The warp and interpolation kernels of one configuration (a
    :func:`hdl_models.warp_spec.kernel_key`): (warp_kernel, interp_kernel, warp_rows).

    ``warp_rows(lo, hi, psrc, src_of, h, lut, dst, coords, counts, I, small)`` is warp_kernel's
    body with tap addresses ``I`` of the given width (int64 and ``small`` False: the path of a
    framed source of 2**31 pixels or more, exposed so that it can be tested on a small one).

    As the spec rows (:func:`hdl_models.warp_spec.spec_rows`), each configuration gets its own
    machine code, its formats and modes compile-time constants, cached on disk by numba.
    """
    (affine, Fh, nw, Fn, nround, lbits, steps, Fr, rround, F, cw, cround, C, table, wround, oround) = key
    coords_row, interp_row = spec_rows(key)

    # ---- fast rows: one vector pass for the coordinates, one scalar pass for the loads, one vector
    # pass for the interpolation. Same bits as coords_row / interp_row above (the general rows, which
    # a row falls back to when a precondition of the fast one fails).
    fast_num = Fh - Fn >= 0
    lo_c = -(np.int64(1) << (cw - 1))
    hi_c = (np.int64(1) << (cw - 1)) - 1
    lo_n = -(np.int64(1) << (nw - 1))
    hi_n = (np.int64(1) << (nw - 1)) - 1
    narrow = (not affine) and _narrow_products(lbits, steps, Fr, nw)
    exact_w = C >= 2 * F  # weights are exact products: the bilinear sum factors
    ws = C - 2 * F if exact_w else 0
    # ... and with 255 * 2**(2F + ws) below 2**30 every value of the sum fits a 32-bit lane
    # (8 to an AVX2 register instead of 4); the rounding adds at most 2**(C-1)
    lanes32 = exact_w and 8 + 2 * F + ws <= 30 and C <= 30

    @njit(cache=True)
    @keyed(key)
    def fast_coords_row(h, y, lut, crow, X, Y, r0, I, sx, sy, px, small):
        """Fast coordinate row; returns (ok, num, coord overflows). ok False: nothing is valid.

        The tap addresses I follow in a second pass over the 32-bit X, Y (32-bit lanes when the
        frame is ``small``, below 2**31 pixels), which keeps the 64-bit pass short.

        Preconditions checked on the row's ends (U, V, W are affine, every rounding is monotone):
        w > 0 and one binade of w (the normalizer's shift and e are constant), numerators inside
        their register; the coordinates are checked over the row, unsaturated. U, V, W are the
        hardware's running sums (exact integers, equal to the products of coords_row).
        """
        tx = X.size
        h00, h10, h20, u0, v0, w0 = row_start(h, y)
        last = np.int64(tx - 1)
        K = np.int64(1) << (cw - 1)  # a + K in [0, 2**cw) <=> a inside the coordinate format
        cor = np.int64(0)
        if affine:
            if not _ends_inside(u0, v0, h00, h10, last, Fh - F, cround, lo_c, hi_c):
                return False, 0, 0
            u = u0
            v = v0
            for x in range(tx):
                a = _rsh_c(u, Fh - F, cround)
                b = _rsh_c(v, Fh - F, cround)
                X[x] = a
                Y[x] = b
                u += h00
                v += h10
        else:
            if not fast_num:
                return False, 0, 0
            wa = w0
            wb = w0 + h20 * last
            if wa <= 0 or wb <= 0:
                return False, 0, 0
            p = msb(wa)
            if msb(wb) != p:
                return False, 0, 0
            sh = Fn + Fr - F + (p - Fh)
            if sh < 1 or sh > 62:
                return False, 0, 0
            if not _ends_inside(u0, v0, h00, h10, last, Fh - Fn, nround, lo_n, hi_n):
                return False, 0, 0
            ls = max(Fr - p, 0)
            rs = max(p - Fr, 0)
            first = np.int64(1) << (lbits - 1)
            kk = Fr + 1 - lbits
            ja = (((wa << ls) >> rs) >> kk) - first
            jb = (((wb << ls) >> rs) >> kk) - first
            if 8 * (abs(jb - ja) + 1) > tx:
                w = w0
                for x in range(tx):  # the seed ROM (scalar loads)
                    mm = (w << ls) >> rs
                    r0[x] = lut[np.uint64((mm >> kk) - first)]
                    w += h20
            else:
                # the ROM address is monotonic along the row: runs of one word, each ended where
                # w leaves the word's interval (exact integer division)
                x = np.int64(0)
                while x < tx:
                    w = w0 + h20 * x
                    m0 = (w << ls) >> rs
                    j = m0 >> kk
                    if h20 > 0:  # last x with mantissa <= the word's top, i.e. w <= wtop
                        mtop = ((j + 1) << kk) - 1
                        wtop = (((mtop + 1) << rs) - 1) >> ls if ls == 0 else mtop >> ls
                        xe = x + (wtop - w) // h20
                    elif h20 < 0:  # last x with w >= wbot
                        mbot = j << kk
                        wbot = mbot << rs if ls == 0 else ((mbot + (np.int64(1) << ls) - 1) >> ls)
                        xe = x + (w - wbot) // (-h20)
                    else:
                        xe = last
                    xe = min(xe, last)
                    val = lut[np.uint64(j - first)]
                    for i in range(np.uint64(x), np.uint64(xe + 1)):  # (unsigned: no negative-index fix-ups)
                        r0[i] = val
                    x = xe + 1
            two = np.int64(2) << Fr
            u = u0
            v = v0
            w = w0
            uls = np.uint64(ls)
            urs = np.uint64(rs)
            if narrow and sh <= 32 and cw + sh <= 62:
                # The final shift as a logical one: a coordinate is 32 bits, the low 32 bits of
                # the rounded sum shifted right by sh <= 32 are the same either way; its range is
                # checked on the sum instead (a in [-K, K) <=> sum + K 2**sh in [0, 2**(cw+sh));
                # |sum| < 2**62 + 2**sh with narrow products, so nothing overflows).
                ush = np.uint64(sh)
                Ks = K << sh
                ucor = np.uint64(0)
                for x in range(tx):
                    mm = np.int64((np.uint64(w) << uls) >> urs)  # w > 0 over the row: logical
                    r = _newton(mm, r0[x], two, steps, Fr, rround, True)
                    sa = rsh_sum(_muls(_rsh_c(u, Fh - Fn, nround), r, True), sh, cround)
                    sb = rsh_sum(_muls(_rsh_c(v, Fh - Fn, nround), r, True), sh, cround)
                    ucor |= np.uint64(sa + Ks) | np.uint64(sb + Ks)
                    X[x] = np.int32(np.uint64(sa) >> ush)
                    Y[x] = np.int32(np.uint64(sb) >> ush)
                    u += h00
                    v += h10
                    w += h20
                if ucor >> np.uint64(cw + sh):
                    return False, 0, 0
            else:
                for x in range(tx):
                    # w > 0 over the row (checked at its ends): logical shifts, no sign handling
                    mm = np.int64((np.uint64(w) << uls) >> urs)
                    r = _newton(mm, r0[x], two, steps, Fr, rround, narrow)
                    a = _rsh_v(_muls(_rsh_c(u, Fh - Fn, nround), r, narrow), sh, cround)
                    b = _rsh_v(_muls(_rsh_c(v, Fh - Fn, nround), r, narrow), sh, cround)
                    cor |= (a + K) | (b + K)
                    X[x] = a
                    Y[x] = b
                    u += h00
                    v += h10
                    w += h20
                if cor >> cw:
                    return False, 0, 0
        if small:
            _addresses(X, Y, I, F, sx, sy, px)
        else:
            for x in range(tx):
                I[x] = _tap_address(X[x], Y[x], F, sx, sy, px)
        return True, 0, 0

    @njit(cache=True)
    @keyed(key)
    def fast_interp_row(flat, X, Y, I, T, dst_row, crow, keep, sx, sy, px):
        """Fast interpolation of one row from X, Y and the tap addresses I; returns (ok, overflows, border).

        With ``keep``, also writes the coordinates X, Y out to ``crow`` (x, y interleaved), in the
        same pass.
        """
        tx = X.size
        upx = np.uint64(px)
        s8 = np.uint32(8)
        s16 = np.uint32(16)
        for x in range(tx):  # tap loads (scalar): two 16-bit pairs per pixel, one 32-bit store
            i = np.uint64(I[x])
            T[x] = load_u16(flat, i) | (load_u16(flat, i + upx) << s16)
        mask = (np.int64(1) << F) - 1
        onef = np.int64(1) << F
        xmax = np.int64(sx - 1) << F
        ymax = np.int64(sy - 1) << F
        uxmax = np.uint64(xmax)
        uymax = np.uint64(ymax)
        nb = 0
        vor = 0
        if lanes32:
            nb32 = np.int32(0)  # (a 32-bit count keeps the whole pass in 32-bit lanes)
            m32 = np.int32(mask)
            one32 = np.int32(onef)
            ux32 = np.uint32(xmax)
            uy32 = np.uint32(ymax)
            vor32 = np.int32(0)
            for x in range(tx):
                xx = np.int32(X[x])
                yy = np.int32(Y[x])
                _put_xy(crow, x, xx, yy, keep)
                ax = np.int32(xx & m32)
                ay = np.int32(yy & m32)
                tt = T[x]
                p0 = np.int32(tt & np.uint32(255))
                p1 = np.int32((tt >> s8) & np.uint32(255))
                p2 = np.int32((tt >> s16) & np.uint32(255))
                p3 = np.int32(tt >> np.uint32(24))
                bx0 = np.int32(one32 - ax)
                top = np.int32(np.int32(p0 * bx0) + np.int32(p1 * ax))
                bot = np.int32(np.int32(p2 * bx0) + np.int32(p3 * ax))
                acc = np.int32(np.int32(np.int32(one32 - ay) * top) + np.int32(ay * bot))
                acc = np.int32(acc << np.int32(ws))
                if table == 0:
                    acc = np.int32(acc + np.int32((ax == 0) & (ay == 0)) * np.int32(p3 - p0))
                v = np.int32(_rsh_c(acc, C, oround))
                vor32 = np.int32(vor32 | v)
                dst_row[x] = v
                nb32 = np.int32(nb32 + np.int32((np.uint32(xx) > ux32) | (np.uint32(yy) > uy32)))
            if vor32 & ~np.int32(255):
                return False, 0, 0
            return True, 0, np.int64(nb32)
        for x in range(tx):
            xx = np.int64(X[x])
            yy = np.int64(Y[x])
            _put_xy(crow, x, xx, yy, keep)
            ax = xx & mask
            ay = yy & mask
            tt = np.int64(T[x])
            p0 = tt & 255
            p1 = (tt >> 8) & 255
            p2 = (tt >> 16) & 255
            p3 = tt >> 24
            if exact_w:
                # all operands non-negative and below 2**32 (products of 9- and 8-bit values)
                bx0 = onef - ax
                top = _mulu(p0, bx0, True) + _mulu(p1, ax, True)
                bot = _mulu(p2, bx0, True) + _mulu(p3, ax, True)
                acc = (_mulu(onef - ay, top, True) + _mulu(ay, bot, True)) << ws
                if table == 0:
                    acc += np.int64((ax == 0) & (ay == 0)) * (p3 - p0)
            else:
                w0, w1, w2, w3 = weights(ax, ay, F, C, table, wround)
                acc = p0 * w0 + p1 * w1 + p2 * w2 + p3 * w3
            v = shift_round_call(acc, C, oround)
            vor |= v
            dst_row[x] = v
            # outside [0, max] <=> above max as unsigned (a negative value wraps above 2**63)
            nb += np.int64((np.uint64(xx) > uxmax) | (np.uint64(yy) > uymax))
        if vor & ~np.int64(255):
            return False, 0, 0
        return True, 0, nb

    @njit(cache=True)
    @keyed(key)
    def interp_rows(psrc, src, X32, Y32, I, T, buf, taps, dst_row, crow, keep, sx, sy, px):
        """The interpolation of a staged row (X32, Y32 and their tap addresses I) from framed
        source ``src``: the fast row, or the spec row where it fails; returns (overflows, border)."""
        pimg = psrc[src]
        ok, nd, nb = fast_interp_row(pimg.reshape(-1), X32, Y32, I, T, dst_row, crow, keep, sx, sy, px)
        if not ok:
            X, Y = buf[0], buf[1]
            for x in range(X32.size):
                X[x] = X32[x]
                Y[x] = Y32[x]
            nd, nb = interp_row(pimg, X, Y, dst_row, taps)
        return nd, nb

    @njit(cache=True)
    @keyed(key)
    def warp_rows(lo, hi, psrc, src_of, h, lut, dst, coords, counts, I, small):
        """:func:`warp_kernel`'s rows with tap addresses ``I`` (int32 when ``small``, else int64)."""
        n, ty, tx = dst.shape
        sy, sx, px = _frame_dims(psrc)
        buf, taps, X32, Y32, _, T = _row_buffers(5, tx)
        keep = coords.shape[0] == n  # else the coordinates only pass through a row buffer
        cbuf = np.empty(2 * tx, coords.dtype)
        for g in range(lo, hi):
            k, y = divmod(g, ty)
            crow = coords[k, y].reshape(-1) if keep else cbuf
            ok, nn, nc = fast_coords_row(h[k], y, lut, crow, X32, Y32, buf[4], I, sx, sy, px, small)
            nbad = 0
            if not ok:
                X, Y = buf[0], buf[1]
                nn, nc, nbad = coords_row(h[k], y, lut, X, Y, buf[2], buf[3], buf[4])
                _stage_row(X, Y, X32, Y32, I, F, sx, sy, px)
                for x in range(tx):
                    _put_xy(crow, x, X[x], Y[x], True)
            nd, nb = interp_rows(psrc, src_of[k], X32, Y32, I, T, buf, taps, dst[k, y], crow, keep, sx, sy, px)
            counts[g, 0] = nb
            counts[g, 1] = nn
            counts[g, 2] = nc
            counts[g, 3] = nd
            counts[g, 4] = nbad

    @njit(cache=True, nogil=True)
    @keyed(key)
    def warp_kernel(lo, hi, psrc, src_of, h, lut, dst, coords, counts):
        """Warp output rows [lo, hi) of the batch (row g: warp g // ty, row g % ty)."""
        tx = dst.shape[2]
        if psrc.shape[1] * psrc.shape[2] < 1 << 31:  # tap addresses in 32-bit lanes (8 to a register)
            warp_rows(lo, hi, psrc, src_of, h, lut, dst, coords, counts, np.empty(tx, np.int32), True)
        else:
            warp_rows(lo, hi, psrc, src_of, h, lut, dst, coords, counts, np.empty(tx, np.int64), False)

    @njit(cache=True, nogil=True)
    @keyed(key)
    def interp_kernel(lo, hi, psrc, src_of, coords, dst, counts):
        """Interpolate output rows [lo, hi) at given coordinates (rows numbered as in :func:`warp_kernel`)."""
        n, ty, tx = dst.shape
        sy, sx, px = _frame_dims(psrc)
        buf, taps, X32, Y32, I, T = _row_buffers(2, tx)
        for g in range(lo, hi):
            k, y = divmod(g, ty)
            _stage_row(coords[k, y, :, 0], coords[k, y, :, 1], X32, Y32, I, F, sx, sy, px)
            nd, nb = interp_rows(psrc, src_of[k], X32, Y32, I, T, buf, taps, dst[k, y], X32, False, sx, sy, px)
            counts[g, 0] = nb
            counts[g, 3] = nd

    # the same cache entry in every process (fixedpoint.jitcache)
    pin(warp_kernel, f"hdl_models.warp_fast.kernels{key!r}/warp_kernel")
    pin(interp_kernel, f"hdl_models.warp_fast.kernels{key!r}/interp_kernel")
    return warp_kernel, interp_kernel, warp_rows
