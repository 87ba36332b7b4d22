"""Bit-accurate template warping: fixed-point homography coordinates and bilinear interpolation.

``warp`` resamples a source image through a homography, as the FPGA remapper does for each
descent-image template before correlation (and, with a large output, for the map-matching
pre-alignment): dst(y, x) = bilinear src at H * (x, y, 1), x = column, y = row, pixel centres at
integer coordinates, H mapping *output* pixels to *source* pixels. Two blocks, one config
(:class:`WarpConfig`):

**1. Coordinate generator** (``mapping``), from H's raw coefficients h_ij in ``h_fmt``
(s{hw}.{Fh}, default s40.28):

- ``PROJECTIVE``: the numerators U = h00 x + h01 y + h02, V = h10 x + h11 y + h12 and the
  denominator W = h20 x + h21 y + h22 are exact integers of Fh fractional bits. Hardware makes
  them incrementally (add h00 per column, h01 per row: adders only); nothing is dropped on the
  way, so the increments equal the direct products bit for bit, in hw + bits(max(Tx, Ty)) + 1
  bits. Then 1/W through the LUT + Newton reciprocal (``recip``, :mod:`hdl_models.warp_recip`):
  1/W ~= r * 2**-(Fr + e); the numerators are requantized into the multiplier's operand register
  ``num_fmt`` (s{nw}.{Fn}, default s32.8, ``num_rounding``, saturating); and
  X = requant(Un * r, Fn + Fr + e - F) into the coordinate format (``coord_rounding``,
  saturating), the shift by the data-dependent e being a barrel shifter. Two nw x (Fr + 1)-bit
  products per pixel.
- ``AFFINE``: W == 1 (H's last row must be exactly 0, 0, 1; :func:`affine_approximation` makes
  that H on the host from a projective one, as the first-order expansion at the output centre):
  X = requant(U, Fh - F). No divider and no multiplier: adders only.

Coordinates leave in ``coord_fmt`` = s{coord_word}.{coord_frac} (default s21.8: +-4096 px in
1/256 px), x then y; they are the ``coords`` output.

Errors of the generator (F = coord_frac; measured figures: ``frontend.warp_ncc_stats``):

- H quantization (host side, ``h_rounding``): |dh| <= 2**-(Fh+1) per coefficient moves X by
  about 2**-(Fh+1) (|x| + |y| + 1)(1 + |X|) / W: 4e-3 px for a 1024-px output at X ~ 1000,
  below 1e-4 px for a 21-px template (Fh = 28).
- Numerator register: <= 2**-(Fn+1) / W px (0.002 px at Fn = 8).
- Reciprocal: |X| times its relative error (2**-19.9 by default: 0.001 px at 1000 px).
- Final rounding: <= 2**-(F+1) px (1/512 px at F = 8) with a HALF_* mode, < 2**-F with
  TRUNCATE.
- AFFINE only: the Taylor remainder. With d the offset from the expansion point, J the
  Jacobian there and g = (h20, h21) (H normalized to w = 1 at the centre), X_exact - X_affine =
  -(J d)(g . d) / (1 + g . d): the displacement times the relative change of w across it, so it
  grows with the square of the output size. Measured on 500 random 21x21 templates (scale
  0.5-2, any rotation) whose w changes by up to 0.3 % from centre to corner (a 12 deg off-nadir
  descent view): p99 0.024 px, max 0.075 px (99.5 % of interior pixels within 1 grey level of
  the exact warp, against 100 % for PROJECTIVE, whose coordinates stay within 0.0033 px); at
  1 %: p99 0.08 px, max 0.25 px (96 %). For large outputs use PROJECTIVE.

**2. Bilinear interpolation of one pixel** (the block :func:`interpolate` models on its own;
the datapath a Verilog implementation must reproduce bit for bit), from raw coordinates X, Y
(s{coord_word}.F, two's complement) and an 8-bit source of Sx columns, Sy rows:

1. x0 = X >>> F (arithmetic shift: floor), ax = X & (2**F - 1) (F bits, unsigned); y0, ay
   likewise.
2. 1-D weights bx0 = 2**F - ax, bx1 = ax; by0 = 2**F - ay, by1 = ay: u(F+1).F.
3. 2-D weights, C = ``coef_bits``, taps in the order (y0, x0), (y0, x0+1), (y0+1, x0),
   (y0+1, x0+1): w_ab = by_a * bx_b * 2**(C - 2F) (a u(2F+2) product, exact when C >= 2F).
   ``weight_table``:

   - ``PRODUCT`` (default, F = 8, C = 16): exactly these products, u17.16 (w00 = 2**16 at
     integer coordinates, the only value that needs bit 16). With C < 2F each product is
     instead rounded by ``weight_rounding`` to C fractional bits and 2**C - sum is added to the
     largest weight (the first in tap order on ties), so the weights always sum to 2**C.
   - ``OPENCV`` (C >= 2F): OpenCV's BilinearTab_i (``initInterTab2D``): the same products,
     except at ax = ay = 0 where the weights are (2**C - 1, 0, 0, 1) - OpenCV keeps weights in
     a C short, where 2**15 saturates to 32767, and its sum correction adds the missing LSB to
     w11. Every weight then fits u(C).C (u15.15).

   :func:`weight_table` lists the weights of every (ay, ax) for a ROM.
4. Taps p_ab = src[y0 + a, x0 + b] (u8.0), or ``border_value`` when that tap's row or column
   lies outside the source.
5. Products p_ab * w_ab: u8.0 x u(C+1).C -> u(C+9).C; accumulator acc = sum of the four. The
   weights sum to 2**C, so acc <= 255 * 2**C: u(C+8).C holds it exactly (u24.16 by default,
   u23.15 for OpenCV's).
6. dst = requant(acc, C -> 0 fractional bits, u8.0, ``out_rounding``, SATURATE): with the
   default HALF_UP this is (acc + 2**(C-1)) >> C, OpenCV's ``FixedPtCast<int, uchar, 15>``
   for C = 15; saturation cannot occur (acc + 2**(C-1) < 256 * 2**C).

With coord_frac = 5, coef_bits = 15, weight_table OPENCV and out_rounding HALF_UP
(:meth:`WarpConfig.opencv_compatible`; the default keeps 8 coordinate bits, see
``WarpConfig.coord_frac``), this block is exactly ``cv2.remap`` with ``CV_16SC2`` maps and
``INTER_LINEAR``: for the same quantized coordinates (``coords``, whose float maps X/32, Y/32
``cv2.convertMaps`` turns into map1 = (X >> 5, Y >> 5), map2 = (Y & 31) * 32 + (X & 31)) the
outputs agree bit for bit, also with ``BORDER_CONSTANT`` and the same border value (tested on
thousands of random cases).

**Border**: ``border`` counts, per warp, the output pixels whose coordinate lies outside
[0, Sx-1] x [0, Sy-1]: exactly the pixels where ``border_value`` enters the interpolation with a
non-zero weight (OpenCV's table aside, whose 1-LSB w11 at integer coordinates cannot change the
8-bit result).

**Architecture** fields (``pixels_per_clock``, ``clock_mhz``) do not change any value; the
timing and resource models read them from the same configuration.

The model returns :class:`WarpResult`: the data (raw int64 in their formats) and ``status``
(overflow counts per quantization point, border pixels).
"""

from __future__ import annotations

import functools

import numpy as np
from numba import njit

from fixedpoint.kernels import SATURATE, requant, shift_round
from fixedpoint.threads import threads_for

from . import scratch
from .contracts.warp import (Mapping, WarpConfig, WarpError, WarpResult, WeightTable, broadcast_warps, check_cfg,
                             check_flag, check_out_shape, check_source, normalize_homography, output_corners)
from .rsqrt import msb_index
from .warp_recip import lut_for, recip_lut
from .warp_threads import atomic_add, run_shared


# columns of the per-row counters the kernels fill (indices written literally in the kernels)
_C_BORDER, _C_NUM, _C_COORD, _C_DST, _C_BADW = range(5)
_COUNT_NAMES = ("border", "num", "coords", "dst", "w_nonpositive")

#: Output rows per chunk of work a thread claims (warp_threads.run_shared): the last chunk a
#: thread finishes is what the other may wait for (4 rows of 1024 px: about 20 us).
ROWS_PER_TASK = 4

#: Output pixels that pay for waking a worker thread (about 0.5 ms of work).
PIXELS_PER_THREAD = 1 << 16


# ---------------------------------------------------------------------------------------------
# numba kernels


@njit(cache=True)
def _rq(x, shift, word, signed, rounding):
    """A saturating register: :func:`fixedpoint.kernels.requant` behind a plain call.

    Kernels call primitives through these small wrappers rather than inlining them in numba's
    IR (which is slow to compile); LLVM inlines the wrappers and folds the constant formats and
    modes of a configuration's kernels.
    """
    return requant(x, shift, word, signed, rounding, SATURATE)


@njit(cache=True)
def _sr(x, shift, rounding):
    """:func:`fixedpoint.kernels.shift_round` behind a plain call (see :func:`_rq`)."""
    return shift_round(x, shift, rounding)


@njit(cache=True)
def _msb(x):
    return msb_index(x)


@njit(cache=True, inline="always")
def _tap_address(a, b, F, sx, sy, px):
    """Flat index of tap (y0, x0) in the framed source: floors of the coordinates clamped into the frame."""
    x0 = min(max(np.int64(a) >> F, -2), sx) + 2
    y0 = min(max(np.int64(b) >> F, -2), sy) + 2
    return np.int64(np.uint64(np.uint32(y0)) * np.uint64(np.uint32(px))) + x0


@njit(cache=True, inline="always")
def _row_buffers(nbuf, tx):
    """A thread's row buffers: ``nbuf`` int64 rows, the four tap rows (uint8), the 32-bit X, Y
    rows, the tap addresses and the two packed tap-pair rows."""
    b32 = np.empty((2, tx), np.int32)
    return (np.empty((nbuf, tx), np.int64), np.empty((4, tx), np.uint8), b32[0], b32[1], np.empty(tx, np.int64),
            np.empty((2, tx), np.uint16))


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


@njit(cache=True, inline="always")
def _mulu(a, b, narrow):
    """a * b; with ``narrow`` (both known to lie in [0, 2**32)) as a 32 x 32 -> 64-bit product."""
    if narrow:
        return np.int64(np.uint64(np.uint32(a)) * np.uint64(np.uint32(b)))
    return np.int64(a) * np.int64(b)


@njit(cache=True, inline="always")
def _muls(a, b, narrow):
    """a * b; with ``narrow`` (both known to lie in [-2**31, 2**31)) as a signed 32 x 32 product."""
    if narrow:
        return np.int64(np.int32(a)) * np.int64(np.int32(b))
    return np.int64(a) * np.int64(b)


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
def _rsh_c(x, s, rounding):
    """x / 2**s rounded, s a constant >= 0: :func:`shift_round` for |x| < 2**62, branch-free."""
    if s <= 0:
        return np.int64(x)
    return _rsh_v(x, s, rounding)


@njit(cache=True, inline="always")
def _rsh_v(x, s, rounding):
    """x / 2**s rounded for 1 <= s <= 62 (s may vary at run time) and |x| < 2**62.

    floor((x + c) / 2**s) with c = 2**(s-1) (HALF_UP), 2**(s-1) - 1 + (floor(x / 2**s) odd)
    (HALF_EVEN), 2**(s-1) - 1 + (x >= 0) (HALF_AWAY), 0 (TRUNCATE): the same integers as
    :func:`fixedpoint.kernels.shift_round`, without its branches on the shift.
    """
    x = np.int64(x)
    half = np.int64(1) << (s - 1)
    if rounding == 1:
        return (x + half) >> s
    if rounding == 2:
        return (x + (half - 1) + ((x >> s) & 1)) >> s
    if rounding == 3:
        return (x + (half - 1) + np.int64(x >= 0)) >> s
    return x >> s


@njit(cache=True, inline="always")
def _final_row(u0, h00, v0, h10, r, e, sh0, per_pixel, X, Y, Fh, Fn, nw, nround, cw, cround):
    """Numerators into their register, times the reciprocal, shifted into the coordinates.

    The shift is sh0 + e[x] when ``per_pixel``, else sh0 for the whole row. Inlined into the
    configuration's kernel so that a constant sh0 folds into the rounding.
    """
    nn = 0
    nc = 0
    for x in range(X.size):
        un, o1 = _rq(u0 + h00 * x, Fh - Fn, nw, True, nround)
        vn, o2 = _rq(v0 + h10 * x, Fh - Fn, nw, True, nround)
        sh = sh0 + e[x] if per_pixel else sh0
        a, o3 = _rq(un * r[x], sh, cw, True, cround)
        b, o4 = _rq(vn * r[x], sh, cw, True, cround)
        X[x] = a
        Y[x] = b
        nn += np.int64(o1) + np.int64(o2)
        nc += np.int64(o3) + np.int64(o4)
    return nn, nc


@njit(cache=True)
def _weights(ax, ay, F, C, table, wround):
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
    w0 = _sr(by0 * bx0, s, wround)
    w1 = _sr(by0 * bx1, s, wround)
    w2 = _sr(by1 * bx0, s, wround)
    w3 = _sr(by1 * bx1, s, wround)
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


def _run_framed(kernel, srcb: np.ndarray, cfg, args: tuple, nchunks: int) -> None:
    """``kernel(framed sources, *args)`` through :func:`warp_threads.run_shared`."""
    framed = _padded(srcb, cfg.border_value)
    try:
        run_shared(kernel, (framed,) + args, nchunks)
    finally:
        scratch.give_back(framed)


def _chunks(dst: np.ndarray) -> int:
    """Work chunks of a kernel call: ROWS_PER_TASK output rows each."""
    rows = dst.shape[0] * dst.shape[1]
    return (rows + ROWS_PER_TASK - 1) // ROWS_PER_TASK


def _key(cfg: WarpConfig) -> tuple:
    """The constants a configuration bakes into its kernels."""
    rc = cfg.recip
    return (cfg.mapping is Mapping.AFFINE, cfg.h_fmt.frac, cfg.num_fmt.word, cfg.num_fmt.frac,
            int(cfg.num_rounding), rc.lut_bits, rc.newton_steps, rc.frac, int(rc.rounding),
            cfg.coord_frac, cfg.coord_word, int(cfg.coord_rounding), cfg.coef_bits,
            0 if cfg.weight_table is WeightTable.OPENCV else 1, int(cfg.weight_rounding),
            int(cfg.out_rounding))


@functools.lru_cache(maxsize=64)
def _kernels(key: tuple):
    """The warp and interpolation kernels of one configuration: (warp_kernel, interp_kernel).

    Like synthesis, each configuration gets its own datapath: its formats and modes are
    compile-time constants of these kernels (numba freezes closure variables), so the mode
    branches of the primitives fold away and the loops stay lean. numba caches each
    configuration's machine code on disk, keyed by these constants.
    """
    (affine, Fh, nw, Fn, nround, lbits, steps, Fr, rround, F, cw, cround, C, table, wround, oround) = key

    @njit(cache=True)
    def coords_row(h, y, lut, X, Y, m, e, r):
        """Raw source coordinates X, Y of output row y; returns (num, coord, w<=0) counts.

        In passes over row buffers, so that the arithmetic passes vectorize: normalizer and ROM
        address; ROM reads; Newton steps; numerators and final products. u = (h01 y + h02) + h00 x
        equals the hardware's running sum (exact integers) without a loop-carried dependency.
        The reciprocal passes are hdl_models.warp_recip.recip_raw step for step (tested equal).
        """
        tx = X.size
        h00, h01, h02 = h[0, 0], h[0, 1], h[0, 2]
        h10, h11, h12 = h[1, 0], h[1, 1], h[1, 2]
        h20, h21, h22 = h[2, 0], h[2, 1], h[2, 2]
        u0 = h01 * y + h02
        v0 = h11 * y + h12
        nn = 0
        nc = 0
        nbad = 0
        if affine:
            for x in range(tx):
                a, o1 = _rq(u0 + h00 * x, Fh - F, cw, True, cround)
                b, o2 = _rq(v0 + h10 * x, Fh - F, cw, True, cround)
                X[x] = a
                Y[x] = b
                nc += np.int64(o1) + np.int64(o2)
            return nn, nc, nbad
        w0 = h21 * y + h22
        first = np.int64(1) << (lbits - 1)
        for x in range(tx):
            w = w0 + h20 * x
            nbad += np.int64(w <= 0)
            w = max(w, np.int64(1))
            p = _msb(w)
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
                t = _sr(m[x] * r[x], Fr, rround)
                r[x] = _sr(r[x] * (two - t), Fr, rround)
        emin = e[0]
        emax = e[0]
        for x in range(tx):
            emin = min(emin, e[x])
            emax = max(emax, e[x])
        if emin == emax == 0:
            # w in [1, 2) over the whole row (warp() centres it at 1.5): a constant barrel shift,
            # which the compiler folds; the same bits as the general loop
            nn, nc = _final_row(u0, h00, v0, h10, r, r, Fn + Fr - F, False, X, Y, Fh, Fn, nw, nround, cw, cround)
        else:
            nn, nc = _final_row(u0, h00, v0, h10, r, e, Fn + Fr - F, True, X, Y, Fh, Fn, nw, nround, cw, cround)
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
            w0, w1, w2, w3 = _weights(xx & mask, yy & mask, F, C, table, wround)
            acc = np.int64(p0[x]) * w0 + np.int64(p1[x]) * w1 + np.int64(p2[x]) * w2 + np.int64(p3[x]) * w3
            v, o = _rq(acc, C, 8, False, oround)
            dst_row[x] = v
            no += np.int64(o)
            nb += np.int64((xx < 0) | (yy < 0) | (xx > xmax) | (yy > ymax))
        return no, nb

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
    def fast_coords_row(h, y, lut, crow, X, Y, r0, I, sx, sy, px):
        """Fast coordinate row; returns (ok, num, coord overflows). ok False: nothing is valid.

        Preconditions checked on the row's ends (U, V, W are affine, every rounding is monotone):
        w > 0 and one binade of w (the normalizer's shift and e are constant), numerators inside
        their register; the coordinates are checked over the row, unsaturated. U, V, W are the
        hardware's running sums (exact integers, equal to the products of coords_row).
        """
        tx = X.size
        h00, h01, h02 = h[0, 0], h[0, 1], h[0, 2]
        h10, h11, h12 = h[1, 0], h[1, 1], h[1, 2]
        h20, h21, h22 = h[2, 0], h[2, 1], h[2, 2]
        u0 = h01 * y + h02
        v0 = h11 * y + h12
        last = np.int64(tx - 1)
        K = np.int64(1) << (cw - 1)  # a + K in [0, 2**cw) <=> a inside the coordinate format
        cor = np.int64(0)
        if affine:
            ua = _rsh_c(u0, Fh - F, cround)
            ub = _rsh_c(u0 + h00 * last, Fh - F, cround)
            va = _rsh_c(v0, Fh - F, cround)
            vb = _rsh_c(v0 + h10 * last, Fh - F, cround)
            if min(min(ua, ub), min(va, vb)) < lo_c or max(max(ua, ub), max(va, vb)) > hi_c:
                return False, 0, 0
            u = u0
            v = v0
            for x in range(tx):
                a = _rsh_c(u, Fh - F, cround)
                b = _rsh_c(v, Fh - F, cround)
                X[x] = a
                Y[x] = b
                I[x] = _tap_address(a, b, F, sx, sy, px)
                u += h00
                v += h10
        else:
            if not fast_num:
                return False, 0, 0
            w0 = h21 * y + h22
            wa = w0
            wb = w0 + h20 * last
            if wa <= 0 or wb <= 0:
                return False, 0, 0
            p = _msb(wa)
            if _msb(wb) != p:
                return False, 0, 0
            sh = Fn + Fr - F + (p - Fh)
            if sh < 1 or sh > 62:
                return False, 0, 0
            ua = _rsh_c(u0, Fh - Fn, nround)
            ub = _rsh_c(u0 + h00 * last, Fh - Fn, nround)
            va = _rsh_c(v0, Fh - Fn, nround)
            vb = _rsh_c(v0 + h10 * last, Fh - Fn, nround)
            if min(min(ua, ub), min(va, vb)) < lo_n or max(max(ua, ub), max(va, vb)) > hi_n:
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
                    for i in range(x, xe + 1):
                        r0[i] = val
                    x = xe + 1
            two = np.int64(2) << Fr
            u = u0
            v = v0
            w = w0
            for x in range(tx):
                mm = (w << ls) >> rs
                r = r0[x]
                for _ in range(steps):
                    t = _rsh_c(_mulu(mm, r, narrow), Fr, rround)
                    r = _rsh_c(_mulu(r, two - t, narrow), Fr, rround)
                a = _rsh_v(_muls(_rsh_c(u, Fh - Fn, nround), r, narrow), sh, cround)
                b = _rsh_v(_muls(_rsh_c(v, Fh - Fn, nround), r, narrow), sh, cround)
                cor |= (a + K) | (b + K)
                X[x] = a
                Y[x] = b
                I[x] = _tap_address(a, b, F, sx, sy, px)
                u += h00
                v += h10
                w += h20
            if cor >> cw:
                return False, 0, 0
        return True, 0, 0

    @njit(cache=True)
    def fast_interp_row(flat, X, Y, I, T0, T1, dst_row, crow, keep, sx, sy, px):
        """Fast interpolation of one row from X, Y and the tap addresses I; returns (ok, overflows, border).

        With ``keep``, also writes the coordinates X, Y out to ``crow`` (x, y interleaved), in the
        same pass.
        """
        tx = X.size
        upx = np.uint64(px)
        one = np.uint64(1)
        for x in range(tx):  # tap loads (scalar): two 16-bit pairs per pixel
            i = np.uint64(I[x])
            T0[x] = np.uint16(flat[i]) | (np.uint16(flat[i + one]) << np.uint16(8))
            T1[x] = np.uint16(flat[i + upx]) | (np.uint16(flat[i + upx + one]) << np.uint16(8))
        mask = (np.int64(1) << F) - 1
        onef = np.int64(1) << F
        xmax = np.int64(sx - 1) << F
        ymax = np.int64(sy - 1) << F
        uxmax = np.uint64(xmax)
        uymax = np.uint64(ymax)
        nb = 0
        vor = 0
        if lanes32:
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
                t0 = np.int32(T0[x])
                t1 = np.int32(T1[x])
                p0 = np.int32(t0 & np.int32(255))
                p1 = np.int32(t0 >> np.int32(8))
                p2 = np.int32(t1 & np.int32(255))
                p3 = np.int32(t1 >> np.int32(8))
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
                nb += np.int64((np.uint32(xx) > ux32) | (np.uint32(yy) > uy32))
            if vor32 & ~np.int32(255):
                return False, 0, 0
            return True, 0, nb
        for x in range(tx):
            xx = np.int64(X[x])
            yy = np.int64(Y[x])
            _put_xy(crow, x, xx, yy, keep)
            ax = xx & mask
            ay = yy & mask
            t0 = np.int64(T0[x])
            t1 = np.int64(T1[x])
            p0 = t0 & 255
            p1 = t0 >> 8
            p2 = t1 & 255
            p3 = t1 >> 8
            if exact_w:
                # all operands non-negative and below 2**32 (products of 9- and 8-bit values)
                bx0 = onef - ax
                top = _mulu(p0, bx0, True) + _mulu(p1, ax, True)
                bot = _mulu(p2, bx0, True) + _mulu(p3, ax, True)
                acc = (_mulu(onef - ay, top, True) + _mulu(ay, bot, True)) << ws
                if table == 0:
                    acc += np.int64((ax == 0) & (ay == 0)) * (p3 - p0)
            else:
                w0, w1, w2, w3 = _weights(ax, ay, F, C, table, wround)
                acc = p0 * w0 + p1 * w1 + p2 * w2 + p3 * w3
            v = _sr(acc, C, oround)
            vor |= v
            dst_row[x] = v
            # outside [0, max] <=> above max as unsigned (a negative value wraps above 2**63)
            nb += np.int64((np.uint64(xx) > uxmax) | (np.uint64(yy) > uymax))
        if vor & ~np.int64(255):
            return False, 0, 0
        return True, 0, nb

    @njit(cache=True, nogil=True)
    def warp_kernel(psrc, src_of, h, lut, dst, coords, counts, ctl):
        """Warp rows in chunks of ROWS_PER_TASK claimed through ``ctl`` (see warp_threads.run_shared)."""
        n, ty, tx = dst.shape
        nrows = n * ty
        nchunks = (nrows + ROWS_PER_TASK - 1) // ROWS_PER_TASK
        sy, sx, px = psrc.shape[1] - 4, psrc.shape[2] - 4, psrc.shape[2]
        buf, taps, X32, Y32, I, T = _row_buffers(5, tx)
        keep = coords.shape[0] == n  # else the coordinates only pass through a row buffer
        cbuf = np.empty(2 * tx, coords.dtype)
        while True:
            c = atomic_add(ctl, 0, 1)
            if c >= nchunks:
                break
            for g in range(c * ROWS_PER_TASK, min(nrows, (c + 1) * ROWS_PER_TASK)):
                k = g // ty
                y = g - k * ty
                crow = coords[k, y].reshape(-1) if keep else cbuf
                ok, nn, nc = fast_coords_row(h[k], y, lut, crow, X32, Y32, buf[4], I, sx, sy, px)
                nbad = 0
                if not ok:
                    X, Y = buf[0], buf[1]
                    nn, nc, nbad = coords_row(h[k], y, lut, X, Y, buf[2], buf[3], buf[4])
                    _stage_row(X, Y, X32, Y32, I, F, sx, sy, px)
                    for x in range(tx):
                        _put_xy(crow, x, X[x], Y[x], True)
                pimg = psrc[src_of[k]]
                ok, nd, nb = fast_interp_row(pimg.reshape(-1), X32, Y32, I, T[0], T[1], dst[k, y], crow, keep, sx, sy, px)
                if not ok:
                    X, Y = buf[0], buf[1]
                    for x in range(tx):
                        X[x] = X32[x]
                        Y[x] = Y32[x]
                    nd, nb = interp_row(pimg, X, Y, dst[k, y], taps)
                counts[g, 0] = nb
                counts[g, 1] = nn
                counts[g, 2] = nc
                counts[g, 3] = nd
                counts[g, 4] = nbad
            atomic_add(ctl, 1, 1)

    @njit(cache=True, nogil=True)
    def interp_kernel(psrc, src_of, coords, dst, counts, ctl):
        n, ty, tx = dst.shape
        nrows = n * ty
        nchunks = (nrows + ROWS_PER_TASK - 1) // ROWS_PER_TASK
        sy, sx, px = psrc.shape[1] - 4, psrc.shape[2] - 4, psrc.shape[2]
        buf, taps, X32, Y32, I, T = _row_buffers(2, tx)
        while True:
            c = atomic_add(ctl, 0, 1)
            if c >= nchunks:
                break
            for g in range(c * ROWS_PER_TASK, min(nrows, (c + 1) * ROWS_PER_TASK)):
                k = g // ty
                y = g - k * ty
                _stage_row(coords[k, y, :, 0], coords[k, y, :, 1], X32, Y32, I, F, sx, sy, px)
                pimg = psrc[src_of[k]]
                ok, nd, nb = fast_interp_row(pimg.reshape(-1), X32, Y32, I, T[0], T[1], dst[k, y], X32, False, sx, sy, px)
                if not ok:
                    X, Y = buf[0], buf[1]
                    for x in range(tx):
                        X[x] = coords[k, y, x, 0]
                        Y[x] = coords[k, y, x, 1]
                    nd, nb = interp_row(pimg, X, Y, dst[k, y], taps)
                counts[g, 0] = nb
                counts[g, 3] = nd
            atomic_add(ctl, 1, 1)

    return warp_kernel, interp_kernel


@njit(cache=True)
def _table_kernel(F, C, table, wround, out):
    one = 1 << F
    for ay in range(one):
        for ax in range(one):
            w0, w1, w2, w3 = _weights(np.int64(ax), np.int64(ay), F, C, table, wround)
            i = ay * one + ax
            out[i, 0] = w0
            out[i, 1] = w1
            out[i, 2] = w2
            out[i, 3] = w3


# ---------------------------------------------------------------------------------------------
# input checking


def affine_approximation(H, out_shape) -> np.ndarray:
    """First-order (affine) approximation of homographies at the output centre (host side).

    X(c + d) ~= X(c) + J d, with c = ((cols-1)/2, (rows-1)/2) and J the Jacobian of
    (u/w, v/w) at c. Returns float64 arrays of H's shape whose last row is (0, 0, 1): what the
    AFFINE coordinate generator takes. The error it makes is the module docstring's.
    """
    ty, tx = check_out_shape(out_shape)
    hn = normalize_homography(H, out_shape).reshape(-1, 3, 3)
    cx, cy = (tx - 1) / 2.0, (ty - 1) / 2.0
    p = hn @ np.array([cx, cy, 1.0])
    w = p[:, 2]
    X, Y = p[:, 0] / w, p[:, 1] / w
    out = np.zeros_like(hn)
    out[:, 0, :2] = (hn[:, 0, :2] - X[:, None] * hn[:, 2, :2]) / w[:, None]
    out[:, 1, :2] = (hn[:, 1, :2] - Y[:, None] * hn[:, 2, :2]) / w[:, None]
    out[:, 0, 2] = X - out[:, 0, 0] * cx - out[:, 0, 1] * cy
    out[:, 1, 2] = Y - out[:, 1, 0] * cx - out[:, 1, 1] * cy
    out[:, 2, 2] = 1.0
    return out.reshape(np.shape(H))


def quantize_homography(H, out_shape, cfg: WarpConfig | None = None) -> np.ndarray:
    """The raw coefficients the hardware receives for float homographies ``H`` (host side).

    Normalizes (:func:`normalize_homography`), replaces H by :func:`affine_approximation` when
    ``cfg.mapping`` is AFFINE, and quantizes into ``cfg.h_fmt`` with ``cfg.h_rounding``. A
    coefficient beyond the format's range raises :class:`WarpError` (saturating it would warp
    to the wrong place).
    """
    from fixedpoint import OverflowCounter, quantize

    cfg = check_cfg(cfg)
    h = (affine_approximation(H, out_shape) if cfg.mapping is Mapping.AFFINE
         else normalize_homography(H, out_shape))
    c = OverflowCounter()
    with threads_for(h.size, PIXELS_PER_THREAD):
        raw = quantize(h, cfg.h_fmt, cfg.h_rounding, "SATURATE", counter=c, name="h")
    if c.total:
        big = float(np.max(np.abs(h)))
        raise WarpError(f"homography coefficient {big:.6g} exceeds the range of h_fmt {cfg.h_fmt} "
                        f"(+-{cfg.h_fmt.max_value:.6g}); widen warp.h_fmt's integer bits")
    return raw


def _check_raw_h(hr: np.ndarray, cfg: WarpConfig, ty: int, tx: int) -> None:
    # singular: a float determinant far from zero settles it; near zero, the exact one decides
    hf = hr.astype(np.float64)
    det = np.linalg.det(hf)
    scale = np.prod(np.linalg.norm(hf, axis=2), axis=1)
    for i in np.flatnonzero(~(np.abs(det) > 1e-6 * scale)):
        m = [[int(v) for v in row] for row in hr[i]]
        exact = (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                 + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))
        if exact == 0:
            raise WarpError(f"homography {i} is singular (its raw coefficients have determinant 0)")
    if cfg.mapping is Mapping.AFFINE:
        last = np.array([0, 0, 1 << cfg.h_fmt.frac], dtype=np.int64)
        bad = ~np.all(hr[:, 2] == last, axis=1)
        if bad.any():
            i = int(np.argmax(bad))
            raise WarpError(f"AFFINE mapping needs homographies whose last row is (0, 0, 1); homography {i} "
                            f"has raw {hr[i, 2].tolist()} (build it with affine_approximation(), or use PROJECTIVE)")
    else:
        c = output_corners(ty, tx).astype(np.int64)  # |h| < 2**47 and coordinates < 2**14: exact in int64
        w = hr[:, 2, 0, None] * c[:, 0] + hr[:, 2, 1, None] * c[:, 1] + hr[:, 2, 2, None]
        if not (w > 0).all():
            i, j = (int(v) for v in np.argwhere(~(w > 0))[0])
            raise WarpError(f"homography {i} maps output pixel ({int(c[j, 0])}, {int(c[j, 1])}) to w <= 0 "
                            f"(behind the camera); the reciprocal needs w > 0")
    growth = max(tx, ty).bit_length() + 1
    # |U| <= |h00| tx + |h01| ty + |h02|: must stay exact in the int64 accumulators
    bound = int(np.max(np.abs(hr[:, :, 0]) * (tx - 1) + np.abs(hr[:, :, 1]) * (ty - 1) + np.abs(hr[:, :, 2]), initial=0))
    if bound.bit_length() + 1 > 63:
        raise WarpError(f"the coordinate accumulators would need {bound.bit_length() + 1} bits "
                        f"(h_fmt {cfg.h_fmt} + {growth} growth bits); at most 63 are exact")


@njit(cache=True)
def _case_sums(counts, n):
    """The per-row counters [n * ty, k] summed per warp ([n, k]) and in total ([k]).

    A loop, because numpy's axis sums of such narrow arrays took 25 us per warp call.
    """
    rows, k = counts.shape
    ty = rows // n if n else 0
    per = np.zeros((n, k), np.int64)
    for c in range(n):
        for g in range(c * ty, (c + 1) * ty):
            for j in range(k):
                per[c, j] += counts[g, j]
    tot = np.zeros(k, np.int64)
    for c in range(n):
        for j in range(k):
            tot[j] += per[c, j]
    return per, tot


def _status(tot: np.ndarray, pixels: int) -> dict:
    ovf = {"coords": int(tot[_C_COORD]), "dst": int(tot[_C_DST]), "num": int(tot[_C_NUM])}
    return {"overflow": ovf, "border_pixels": int(tot[_C_BORDER]), "w_nonpositive": int(tot[_C_BADW]),
            "pixels": int(pixels)}


def _result(dst, coords, h, cfg, counts, single):
    per, tot = _case_sums(counts, dst.shape[0])
    status = _status(tot, dst.size)
    per_case = {name: per[:, i] for i, name in enumerate(_COUNT_NAMES)}
    border = per[:, _C_BORDER]
    if single:
        dst, border, h = dst[0], border[0], h[0]
        coords = None if coords is None else coords[0]
        per_case = {k: v[0] for k, v in per_case.items()}
    return WarpResult(dst, coords, np.asarray(border), h, cfg.dst_fmt, cfg.coord_fmt, cfg.h_fmt, status, per_case)


# ---------------------------------------------------------------------------------------------
# public API


def weight_table(cfg: WarpConfig | None = None) -> np.ndarray:
    """The bilinear weight ROM: int64 [2**(2F), 4], row ay * 2**F + ax, taps 00, 01, 10, 11.

    With the defaults this is OpenCV's ``BilinearTab_i`` (row 0: 32767, 0, 0, 1).
    """
    cfg = check_cfg(cfg)
    F = cfg.coord_frac
    out = np.empty((1 << (2 * F), 4), dtype=np.int64)
    _table_kernel(F, cfg.coef_bits, 0 if cfg.weight_table is WeightTable.OPENCV else 1, int(cfg.weight_rounding), out)
    return out


def interpolate(src_u8, coords_raw, cfg: WarpConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear interpolation at given raw coordinates (the interpolator block alone).

    Parameters
    ----------
    src_u8 : uint8 [rows, cols] or [N, rows, cols]
    coords_raw : int array [..., Ty, Tx, 2]
        Raw source coordinates (x, y) in ``cfg.coord_fmt``; with a batch of sources, the first
        axis is the batch.
    cfg : WarpConfig

    Returns
    -------
    (dst, border) : raw u8 values (uint8, coords' shape without the last axis) and the count
        of border pixels per image (int64 [N], or a 0-d array for one image).
    """
    from fixedpoint.errors import FixedPointError
    from fixedpoint.ops import as_raw

    cfg = check_cfg(cfg)
    src = check_source(src_u8)
    try:
        with threads_for(np.size(coords_raw), 4 * PIXELS_PER_THREAD):
            c = as_raw(coords_raw, cfg.coord_fmt, "coords")
    except FixedPointError as exc:
        raise WarpError(str(exc)) from None
    if c.ndim < 3 or c.shape[-1] != 2:
        raise WarpError(f"coords must be [..., rows, cols, 2], got shape {c.shape}")
    single = src.ndim == 2 and c.ndim == 3
    if src.ndim == 3:
        if c.ndim != 4 or c.shape[0] != src.shape[0]:
            raise WarpError(f"a batch of {src.shape[0]} images needs coords [{src.shape[0]}, rows, cols, 2], got {c.shape}")
        src_of = np.arange(src.shape[0], dtype=np.int64)
        srcb = src
    else:
        c = c[None] if c.ndim == 3 else c
        src_of = np.zeros(c.shape[0], dtype=np.int64)
        srcb = src[None]
    dst = np.empty(c.shape[:-1], dtype=np.uint8)
    counts = np.zeros((dst.shape[0] * dst.shape[1], len(_COUNT_NAMES)), dtype=np.int64)
    with threads_for(dst.size, PIXELS_PER_THREAD):
        _run_framed(_kernels(_key(cfg))[1], srcb, cfg, (src_of, c, dst, counts), _chunks(dst))
    border = counts[:, _C_BORDER].reshape(dst.shape[0], dst.shape[1]).sum(axis=1)
    if single:
        return dst[0], np.asarray(border[0])
    return dst, border


def warp_raw(src_u8, H_raw, out_shape, cfg: WarpConfig | None = None, *, keep_coords: bool = True) -> WarpResult:
    """Warp with homographies given as raw coefficients in ``cfg.h_fmt`` (what the FPGA gets).

    Parameters
    ----------
    src_u8 : uint8 [rows, cols] or [N, rows, cols]
        Source image(s). One image with H [N, 3, 3] makes N warps of that image.
    H_raw : int array [3, 3] or [N, 3, 3]
        Raw coefficients (see :func:`quantize_homography`); output (x, y, 1) -> source.
    out_shape : (rows, cols)
    cfg : WarpConfig
    keep_coords : bool
        Return the coordinates (the ``coords`` port, default); False leaves ``coords`` None, as
        a front end that only needs the image does (the coordinate array is most of a warp's
        output bytes; every other output is the same).

    Returns
    -------
    WarpResult with raw dst (u8.0), coords (cfg.coord_fmt), border counts and status.
    """
    from fixedpoint.errors import FixedPointError
    from fixedpoint.ops import as_raw

    cfg = check_cfg(cfg)
    src = check_source(src_u8)
    ty, tx = check_out_shape(out_shape)
    try:
        with threads_for(np.size(H_raw), PIXELS_PER_THREAD):
            hr = as_raw(H_raw, cfg.h_fmt, "homography raw coefficients")
    except FixedPointError as exc:
        raise WarpError(str(exc)) from None
    srcb, hb, src_of, single = broadcast_warps(src, hr, "H_raw")
    _check_raw_h(hb, cfg, ty, tx)
    n = hb.shape[0]
    dst = np.empty((n, ty, tx), dtype=np.uint8)  # (u8.0; the coordinates in cfg.coord_dtype)
    coords = np.empty((n if check_flag(keep_coords, "keep_coords") else 0, ty, tx, 2), dtype=cfg.coord_dtype)
    counts = np.zeros((n * ty, len(_COUNT_NAMES)), dtype=np.int64)
    with threads_for(dst.size, PIXELS_PER_THREAD):
        _run_framed(_kernels(_key(cfg))[0], srcb, cfg, (src_of, np.ascontiguousarray(hb), lut_for(cfg.recip), dst,
                                                        coords, counts), _chunks(dst))
    return _result(dst, coords if keep_coords else None, hb, cfg, counts, single)


def warp(src_u8, H, out_shape, cfg: WarpConfig | None = None, *, keep_coords: bool = True) -> WarpResult:
    """Bit-accurate warp of ``src_u8`` through float homographies ``H``.

    The float H is prepared as the host would (:func:`quantize_homography`: normalized to w = 1.5
    at the output centre, affine-approximated for AFFINE, quantized into ``h_fmt``), then warped
    by :func:`warp_raw`. ``frontend.warp_ref.warp`` takes the same arguments.

    Parameters
    ----------
    src_u8 : uint8 [rows, cols] or [N, rows, cols]
    H : float array [3, 3] or [N, 3, 3]
        Output pixel (x, y, 1) -> source (u, v, w); x = column, y = row.
    out_shape : (rows, cols)
    cfg : WarpConfig

    keep_coords : bool
        As in :func:`warp_raw`.

    Returns
    -------
    WarpResult (raw integer data with their formats, status).
    """
    cfg = check_cfg(cfg)
    src = check_source(src_u8)
    ty, tx = check_out_shape(out_shape)
    Ha = np.asarray(H)
    if Ha.shape[-2:] != (3, 3) or Ha.ndim not in (2, 3):
        raise WarpError(f"H must be [3, 3] or [N, 3, 3], got shape {Ha.shape}")
    broadcast_warps(src, Ha, "H")  # shape agreement first, for a clear message
    return warp_raw(src, quantize_homography(Ha, (ty, tx), cfg), (ty, tx), cfg, keep_coords=keep_coords)
