"""Float reference of the template warp: float64 bilinear interpolation, exact projective divide.

Same signature and result class as the bit-accurate model :func:`hdl_models.warp.warp`, so the
image pipeline calls either with identical arguments. For each output pixel (x = column,
y = row) the source point is (u/w, v/w) with (u, v, w) = H (x, y, 1) in float64 (no coordinate
quantization, no affine approximation whatever ``cfg.mapping`` says: this is the mathematics the
hardware approximates); the value is the bilinear interpolation of the four neighbouring source
pixels, a neighbour outside the source reading ``cfg.border_value`` (as the model's taps do).
``border`` counts the pixels whose source point lies outside [0, cols-1] x [0, rows-1].

Of the configuration only ``border_value`` is read; the input checks are the stage contract's
(:mod:`hdl_models.contracts.warp`, e.g. :func:`~hdl_models.contracts.warp.normalize_homography`),
so both refuse the same input.
"""

from __future__ import annotations

import numpy as np

from hdl_models.contracts.warp import (WarpConfig, WarpError, WarpResult, broadcast_warps, check_flag, check_out_shape,
                                       check_source, normalize_homography)


def source_points(H, out_shape) -> np.ndarray:
    """Exact source coordinates of every output pixel: float64 [..., rows, cols, 2] (x, y).

    Parameters
    ----------
    H : float array [3, 3] or [N, 3, 3]
        Output pixel (x, y, 1) -> source (u, v, w).
    out_shape : (rows, cols)
    """
    ty, tx = check_out_shape(out_shape)
    h = normalize_homography(H, (ty, tx))
    hb = h.reshape(-1, 3, 3)
    ys, xs = np.mgrid[0:ty, 0:tx].astype(np.float64)
    u = hb[:, 0, 0, None, None] * xs + hb[:, 0, 1, None, None] * ys + hb[:, 0, 2, None, None]
    v = hb[:, 1, 0, None, None] * xs + hb[:, 1, 1, None, None] * ys + hb[:, 1, 2, None, None]
    w = hb[:, 2, 0, None, None] * xs + hb[:, 2, 1, None, None] * ys + hb[:, 2, 2, None, None]
    pts = np.stack([u / w, v / w], axis=-1)
    return pts.reshape(h.shape[:-2] + (ty, tx, 2))


def bilinear(src_u8: np.ndarray, pts: np.ndarray, border_value: float = 0.0,
             which: np.ndarray | None = None) -> np.ndarray:
    """Float64 bilinear interpolation at points [..., 2] (x, y); outside taps read ``border_value``.

    Parameters
    ----------
    src_u8 : [rows, cols], or [S, rows, cols] with ``which``
    pts : float64 [..., 2] (x, y)
    which : int [N] or None
        With a stack of sources, the source each of the N leading entries of ``pts`` reads (all
        warps of a call are then interpolated in one vectorized pass).
    """
    img = np.asarray(src_u8, dtype=np.float64)
    rows, cols = img.shape[-2:]
    flat = img.reshape(-1)
    base = 0 if which is None else (np.asarray(which, np.int64) * (rows * cols)).reshape(
        (-1,) + (1,) * (pts.ndim - 2))
    x = pts[..., 0]
    y = pts[..., 1]
    # far-away points: clip before flooring so the integer taps stay small (they read the border)
    x = np.clip(x, -4.0, cols + 4.0)
    y = np.clip(y, -4.0, rows + 4.0)
    x0 = np.floor(x)
    y0 = np.floor(y)
    fx = x - x0
    fy = y - y0
    x0 = x0.astype(np.int64)
    y0 = y0.astype(np.int64)
    in_x0, in_x1 = (x0 >= 0) & (x0 < cols), (x0 >= -1) & (x0 < cols - 1)
    in_y0, in_y1 = (y0 >= 0) & (y0 < rows), (y0 >= -1) & (y0 < rows - 1)
    cx0, cx1 = np.clip(x0, 0, cols - 1), np.clip(x0 + 1, 0, cols - 1)
    r0, r1 = base + np.clip(y0, 0, rows - 1) * cols, base + np.clip(y0 + 1, 0, rows - 1) * cols

    def tap(inside, idx):
        return np.where(inside, flat[idx], border_value)

    return ((1 - fy) * ((1 - fx) * tap(in_y0 & in_x0, r0 + cx0) + fx * tap(in_y0 & in_x1, r0 + cx1))
            + fy * ((1 - fx) * tap(in_y1 & in_x0, r1 + cx0) + fx * tap(in_y1 & in_x1, r1 + cx1)))


def warp(src_u8, H, out_shape, cfg: WarpConfig | None = None, *, keep_coords: bool = True) -> WarpResult:
    """Float64 warp of ``src_u8`` through homographies ``H`` (the model's signature).

    Parameters
    ----------
    src_u8 : uint8 [rows, cols] or [N, rows, cols]
        Source image(s); one image with H [N, 3, 3] makes N warps of it.
    H : float array [3, 3] or [N, 3, 3]
        Output pixel (x, y, 1) -> source (u, v, w); x = column, y = row.
    out_shape : (rows, cols)
    cfg : WarpConfig
        Only ``border_value`` is used.
    keep_coords : bool
        False leaves ``coords`` None (as the model's).

    Returns
    -------
    WarpResult with float64 ``dst`` (unrounded grey levels) and ``coords`` (exact source points),
    border counts, and formats None.
    """
    cfg = cfg or WarpConfig()
    if not isinstance(cfg, WarpConfig):
        raise WarpError(f"cfg must be a WarpConfig, got {type(cfg).__name__}")
    src = check_source(src_u8)
    ty, tx = check_out_shape(out_shape)
    Ha = np.asarray(H)
    srcb, hb, src_of, single = broadcast_warps(src, Ha, "H")
    pts = source_points(hb, (ty, tx))
    dst = bilinear(srcb, pts, float(cfg.border_value), which=src_of)
    rows, cols = srcb.shape[1:]
    outside = (pts[..., 0] < 0) | (pts[..., 0] > cols - 1) | (pts[..., 1] < 0) | (pts[..., 1] > rows - 1)
    border = outside.sum(axis=(1, 2)).astype(np.int64)
    status = {"overflow": {}, "border_pixels": int(border.sum()), "pixels": int(dst.size)}
    h = normalize_homography(hb, (ty, tx))
    keep = check_flag(keep_coords, "keep_coords")
    if single:
        return WarpResult(dst[0], pts[0] if keep else None, np.asarray(border[0]), h[0], None, None, None, status,
                          {"border": border[0]})
    return WarpResult(dst, pts if keep else None, border, h, None, None, None, status, {"border": border})
