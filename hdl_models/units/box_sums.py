"""Box sums: exact sums of an image (and of its squares) over rectangular windows.

Two architectures, both exact integers (so any order of the additions gives the same bits):

- **Integral images** (:func:`integral_images`, :func:`box_sum`): ii[r, c] = sum of img[:r, :c],
  then a window sum is four reads and three adds (the NCC correlator's window sums, Sp, Spp: the
  hardware's running column sums give the same numbers). Word lengths: an integral image of an
  M x M image of |values| <= V needs bitlen(M**2 V**2) bits for the squares; int64 is exact for
  M <= 4096 at V = 255 (M**2 * 255**2 < 2**63), which the stages' size limits keep.
- **Running column sums** (:func:`box_sums`, :func:`box_sums_block`): the FFT matcher's map side
  (S, Q of every T x T placement), in bands of window rows that run in parallel; the same
  integers as the integral images (the partial sums are smaller).
- **Separable line sums with reflect-101 borders** (:func:`reflect101_sums`): the sum of the
  2h + 1 samples around each along one axis, the edges mirrored (OpenCV's ``BORDER_REFLECT_101``);
  run along rows, then columns, it gives the (2h+1) x (2h+1) box sums of the Harris engine
  (:mod:`hdl_models.stages.harris.model`: line buffers and an adder tree in hardware). Exact in
  int64 for any products the Harris configuration admits.

``tests/test_units.py`` checks every function against sums of Python integers.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..shared_kernels import reflect101

__all__ = ["integral_images", "box_sum", "box_sums", "box_sums_block", "reflect101_sums"]


@njit(cache=True, inline="always")
def integral_images(img, ii, jj):
    """Integral images of ``img`` [R, C] and of its squares into ``ii, jj`` [R + 1, C + 1] int64,
    zero in their first row and column: ii[r, c] = sum of img[:r, :c] (exact integers)."""
    for r in range(img.shape[0]):
        rs = np.int64(0)
        rq = np.int64(0)
        for c in range(img.shape[1]):
            v = np.int64(img[r, c])
            rs += v
            rq += v * v
            ii[r + 1, c + 1] = ii[r, c + 1] + rs
            jj[r + 1, c + 1] = jj[r, c + 1] + rq


@njit(cache=True, inline="always")
def box_sum(ii, r, c, h, w):
    """Sum over the h x w box at (r, c) from an integral image ``ii``."""
    return ii[r + h, c + w] - ii[r, c + w] - ii[r + h, c] + ii[r, c]


@njit(cache=True)
def box_sums(img, t, s_out, q_out):
    """Sums of ``img`` and of its squares over every t x t window (valid placements).

    ``img`` [M, M] int64 (|values| <= 255 in the FFT matcher); ``s_out, q_out`` [M-t+1, M-t+1]
    int64. Exact: every partial sum is below M*M*255**2 < 2**63 for M <= 4096. (The window
    rows computed by :func:`box_sums_block`, in one call.)
    """
    box_sums_block(0, s_out.shape[0], img, t, s_out, q_out)


@njit(cache=True, nogil=True)
def box_sums_block(lo, hi, img, t, s_out, q_out):
    """Rows lo..hi-1 of :func:`box_sums` (a band of window rows, for :func:`hdl_models.parallel.run`).

    Separable, exact integers (so the same numbers as the integral images): column sums over the
    t rows of the band's first window row, updated by one row in and one out per window row (the
    running column sums of a line-buffer design); each row of window sums is the difference of a
    prefix sum of the column sums t apart. Every loop but the prefix sum vectorizes.
    """
    W = img.shape[1]
    K = s_out.shape[1]
    cs = np.zeros(W, np.int64)
    cq = np.zeros(W, np.int64)
    ps = np.zeros(W + 1, np.int64)
    pq = np.zeros(W + 1, np.int64)
    if hi <= lo:
        return
    for r in range(lo, lo + t):
        for c in range(W):
            v = np.int64(img[r, c])
            cs[c] += v
            cq[c] += v * v
    for y in range(lo, hi):
        if y > lo:  # slide the column sums down one row
            for c in range(W):
                a = np.int64(img[y + t - 1, c])
                b = np.int64(img[y - 1, c])
                cs[c] += a - b
                cq[c] += a * a - b * b
        for c in range(W):
            ps[c + 1] = ps[c] + cs[c]
            pq[c + 1] = pq[c] + cq[c]
        so = s_out[y]
        qo = q_out[y]
        for x in range(K):
            so[x] = ps[x + t] - ps[x]
            qo[x] = pq[x + t] - pq[x]


@njit(cache=True)
def reflect101_sums(a, b, c, h, axis, out_a, out_b, out_c):
    """Sums of ``a, b, c`` (H, W) over the ``2 h + 1`` samples around each along ``axis``
    (reflect-101 at the ends; ``h`` < the side along ``axis``), into ``out_*``."""
    H, W = a.shape
    for r in range(H):
        for col in range(W):
            sa = np.int64(0)
            sb = np.int64(0)
            sc = np.int64(0)
            for k in range(-h, h + 1):
                rr = reflect101(r + k, H) if axis == 0 else r
                cc = reflect101(col + k, W) if axis == 1 else col
                sa += a[rr, cc]
                sb += b[rr, cc]
                sc += c[rr, cc]
            out_a[r, col] = sa
            out_b[r, col] = sb
            out_c[r, col] = sc
