"""The Harris corner-response engine, bit-accurate (raw integers; the data path of :mod:`.contract`).

What the RTL must reproduce, per pixel of a raster stream (border: reflect-101 at every window,
as OpenCV's ``BORDER_DEFAULT``):

1. ``gx, gy``: the 3 x 3 Sobel derivatives (``[-1 0 1; -2 0 2; -1 0 1]`` and its transpose), exact
   11-bit signed; cast to ``grad_bits`` (drop ``11 - grad_bits`` LSBs, ``rounding``, saturate).
2. ``gx², gx gy, gy²`` exact.
3. ``A, B, C``: their ``block_size`` x ``block_size`` sums (reflect-101 on the product images),
   exact; cast to ``sum_bits`` (drop :func:`~.contract.sum_shift` LSBs, ``rounding``, saturate).
4. ``R = A C − B² − ((k_raw (A + C)²) >> k_frac)`` (the shift rounds by ``rounding``), exact in
   int64 (the configuration refuses word lengths where it would not be).
5. The output cast: drop ``response_shift`` LSBs (``rounding``), ``overflow`` into
   ``response_bits``; saturated outputs are counted.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fixedpoint.kernels import SATURATE, requant, shift_round

from ...shared_kernels import reflect101
from ...units.box_sums import reflect101_sums
from .contract import (GRAD_EXACT_BITS, HarrisConfig, HarrisResult, check_image, k_raw, response_lsb_exp,
                       sum_shift)

__all__ = ["harris_response", "harris_datapath"]


@njit(cache=True)
def _datapath_kernel(img, block, g_shift, grad_bits, s_shift, sum_bits, kq, k_frac, out_shift, out_bits,
                     rounding, overflow, gx, gy, A, B, C, R, counts):
    H, W = img.shape
    # 1. derivatives and the gradient cast
    for r in range(H):
        ra, rb = reflect101(r - 1, H), reflect101(r + 1, H)
        for c in range(W):
            ca, cb = reflect101(c - 1, W), reflect101(c + 1, W)
            dx = (np.int64(img[ra, cb]) - np.int64(img[ra, ca]) + 2 * (np.int64(img[r, cb]) - np.int64(img[r, ca]))
                  + np.int64(img[rb, cb]) - np.int64(img[rb, ca]))
            dy = (np.int64(img[rb, ca]) - np.int64(img[ra, ca]) + 2 * (np.int64(img[rb, c]) - np.int64(img[ra, c]))
                  + np.int64(img[rb, cb]) - np.int64(img[ra, cb]))
            vx, ox = requant(dx, g_shift, grad_bits, True, rounding, SATURATE)
            vy, oy = requant(dy, g_shift, grad_bits, True, rounding, SATURATE)
            gx[r, c] = vx
            gy[r, c] = vy
            counts[0] += np.int64(ox) + np.int64(oy)
    # 2. the products; 3. their box sums, rows first, then columns (exact integers: any order;
    # the separable unit of hdl_models.units.box_sums)
    h = block // 2
    pxx = gx * gx
    pxy = gx * gy
    pyy = gy * gy
    sxx = np.empty((H, W), np.int64)
    sxy = np.empty((H, W), np.int64)
    syy = np.empty((H, W), np.int64)
    reflect101_sums(pxx, pxy, pyy, h, 1, sxx, sxy, syy)
    reflect101_sums(sxx, sxy, syy, h, 0, pxx, pxy, pyy)
    for r in range(H):
        for c in range(W):
            va, oa = requant(pxx[r, c], s_shift, sum_bits, True, rounding, SATURATE)
            vb, ob = requant(pxy[r, c], s_shift, sum_bits, True, rounding, SATURATE)
            vc, oc = requant(pyy[r, c], s_shift, sum_bits, True, rounding, SATURATE)
            A[r, c] = va
            B[r, c] = vb
            C[r, c] = vc
            counts[1] += np.int64(oa) + np.int64(ob) + np.int64(oc)
            # 4. the response, exact; 5. the output cast
            t = va + vc
            resp = va * vc - vb * vb - shift_round(kq * (t * t), k_frac, rounding)
            v, o = requant(resp, out_shift, out_bits, True, rounding, overflow)
            R[r, c] = v
            counts[2] += np.int64(o)


def harris_datapath(image, cfg: HarrisConfig) -> dict:
    """Every register of the engine for one image: ``gx, gy`` (after the gradient cast), ``A, B, C``
    (after the sum cast) and ``response`` (H, W) int64 raw, and ``status``."""
    img = check_image(image, cfg)
    H, W = img.shape
    out = {n: np.empty((H, W), np.int64) for n in ("gx", "gy", "A", "B", "C", "response")}
    counts = np.zeros(3, np.int64)
    _datapath_kernel(img, cfg.block_size, GRAD_EXACT_BITS - cfg.grad_bits, cfg.grad_bits, sum_shift(cfg), cfg.sum_bits,
                     k_raw(cfg), cfg.k_frac, cfg.response_shift, cfg.response_bits, int(cfg.rounding),
                     int(cfg.overflow), out["gx"], out["gy"], out["A"], out["B"], out["C"], out["response"], counts)
    out["status"] = {"overflow": {"gradient": int(counts[0]), "sum": int(counts[1]), "response": int(counts[2])},
                     "sum_shift": sum_shift(cfg), "lsb_exp": response_lsb_exp(cfg)}
    return out


def harris_response(image, cfg: HarrisConfig) -> HarrisResult:
    """The corner response of a 2-D uint8 image (H, W): raw int64 in units of ``2**lsb_exp``
    (:class:`~.contract.HarrisResult`), with the casts' overflow counts in its status."""
    d = harris_datapath(image, cfg)
    return HarrisResult(d["response"], float(2.0 ** d["status"]["lsb_exp"]), d["status"])
