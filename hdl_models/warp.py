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
  bits. Then 1/W through the LUT + Newton reciprocal (``recip``, :mod:`hdl_models.units.recip`):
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

**Modules**: this one is the public API and the host side (the homography the hardware
receives, the status it returns); :mod:`hdl_models.warp_spec` holds the spec rows, the readable
row kernels that mirror the datapath above; :mod:`hdl_models.warp_fast` the tuned rows (the same
bits) and the per-configuration kernels; :mod:`hdl_models.units.recip` the divider and
:mod:`hdl_models.parallel` runs its rows.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fixedpoint.threads import threads_for

from .contracts.warp import (Mapping, WarpConfig, WarpError, WarpResult, WeightTable, broadcast_warps, check_cfg,
                             check_flag, check_out_shape, check_source, normalize_homography, output_corners)
from .warp_fast import kernels, run_framed
from .units.recip import lut_for
from .warp_spec import kernel_key, table_kernel

# columns of the per-row counters the kernels fill (indices written literally in warp_spec / warp_fast)
_C_BORDER, _C_NUM, _C_COORD, _C_DST, _C_BADW = range(5)
_COUNT_NAMES = ("border", "num", "coords", "dst", "w_nonpositive")

#: Output pixels that pay for waking a worker thread (about 0.5 ms of work).
PIXELS_PER_THREAD = 1 << 16


# ---------------------------------------------------------------------------------------------
# host side: the homography the hardware receives, the status it returns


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


@njit(cache=True)
def _raw_h_scan(hr, affine, one, ty, tx):
    """The numeric part of :func:`_check_raw_h` in one pass (numpy's small-array calls cost more
    than the arithmetic): per homography, whether the float determinant leaves it clearly
    non-singular, and the first fault; returns (near_singular [N], code, homography, corner, bound).

    code 0: none; 1: AFFINE with a last row other than (0, 0, 1); 2: w <= 0 at output corner
    ``corner`` (PROJECTIVE; exact in int64: |h| < 2**47, coordinates < 2**14). ``bound`` is
    max |h_i0| (tx - 1) + |h_i1| (ty - 1) + |h_i2| over the rows, in int64 as numpy computes it.
    """
    n = hr.shape[0]
    near = np.zeros(n, np.bool_)
    code = 0
    at = 0
    corner = 0
    bound = np.int64(0)
    cx = (0, tx - 1, 0, tx - 1)
    cy = (0, 0, ty - 1, ty - 1)
    for i in range(n):
        m = hr[i].astype(np.float64)
        det = (m[0, 0] * (m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1]) - m[0, 1] * (m[1, 0] * m[2, 2] - m[1, 2] * m[2, 0])
               + m[0, 2] * (m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]))
        scale = 1.0
        for r in range(3):
            scale *= np.sqrt(m[r, 0] * m[r, 0] + m[r, 1] * m[r, 1] + m[r, 2] * m[r, 2])
        near[i] = not (abs(det) > 1e-6 * scale)
        for r in range(3):
            bound = max(bound, abs(hr[i, r, 0]) * (tx - 1) + abs(hr[i, r, 1]) * (ty - 1) + abs(hr[i, r, 2]))
        if code:
            continue
        if affine:
            if not (hr[i, 2, 0] == 0 and hr[i, 2, 1] == 0 and hr[i, 2, 2] == one):
                code = 1
                at = i
        else:
            for j in range(4):
                if not (hr[i, 2, 0] * cx[j] + hr[i, 2, 1] * cy[j] + hr[i, 2, 2] > 0):
                    code = 2
                    at = i
                    corner = j
                    break
    return near, code, at, corner, bound


def _check_raw_h(hr: np.ndarray, cfg: WarpConfig, ty: int, tx: int) -> None:
    near, code, at, corner, bound = _raw_h_scan(hr, cfg.mapping is Mapping.AFFINE, 1 << cfg.h_fmt.frac, ty, tx)
    # singular: a float determinant far from zero settles it; near zero, the exact one decides
    for i in np.flatnonzero(near):
        m = [[int(v) for v in row] for row in hr[i]]
        exact = (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                 + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))
        if exact == 0:
            raise WarpError(f"homography {i} is singular (its raw coefficients have determinant 0)")
    if code == 1:
        raise WarpError(f"AFFINE mapping needs homographies whose last row is (0, 0, 1); homography {at} "
                        f"has raw {hr[at, 2].tolist()} (build it with affine_approximation(), or use PROJECTIVE)")
    if code == 2:
        c = output_corners(ty, tx)
        raise WarpError(f"homography {at} maps output pixel ({int(c[corner, 0])}, {int(c[corner, 1])}) to w <= 0 "
                        f"(behind the camera); the reciprocal needs w > 0")
    growth = max(tx, ty).bit_length() + 1
    # |U| <= |h00| tx + |h01| ty + |h02|: must stay exact in the int64 accumulators
    bound = int(bound)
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
    table_kernel(F, cfg.coef_bits, 0 if cfg.weight_table is WeightTable.OPENCV else 1, int(cfg.weight_rounding), out)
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
    run_framed(kernels(kernel_key(cfg))[1], srcb, cfg, (src_of, c, dst, counts), dst, PIXELS_PER_THREAD)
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
    return _warp_checked(src, hr, ty, tx, cfg, keep_coords, "H_raw")


def _warp_checked(src, hr, ty, tx, cfg, keep_coords, what):
    """:func:`warp_raw` after its argument checks (``src``, ``cfg``, the output shape and the raw
    coefficients' range already checked: :func:`warp` does not check twice what it made)."""
    srcb, hb, src_of, single = broadcast_warps(src, hr, what)
    _check_raw_h(hb, cfg, ty, tx)
    keep_coords = check_flag(keep_coords, "keep_coords")
    n = hb.shape[0]
    dst = np.empty((n, ty, tx), dtype=np.uint8)  # (u8.0; the coordinates in cfg.coord_dtype)
    coords = np.empty((n if keep_coords else 0, ty, tx, 2), dtype=cfg.coord_dtype)
    counts = np.zeros((n * ty, len(_COUNT_NAMES)), dtype=np.int64)
    run_framed(kernels(kernel_key(cfg))[0], srcb, cfg,
               (src_of, np.ascontiguousarray(hb), lut_for(cfg.recip), dst, coords, counts), dst, PIXELS_PER_THREAD)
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
    # quantize_homography's raw coefficients lie inside h_fmt (it refuses any beyond)
    return _warp_checked(src, quantize_homography(Ha, (ty, tx), cfg), ty, tx, cfg, keep_coords, "H_raw")
