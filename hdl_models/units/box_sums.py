"""Box sums: exact sums of an image (and of its squares) over rectangular windows.

Two architectures, both exact integers (so any order of the additions gives the same bits):

- **Running column sums** (:func:`running_box_rows`): the hardware's form, column sums over the
  window height updated by one row in and one out, then a sliding sum along the row; one row of
  window sums at a time, without an integral image. The NCC correlator's Sp, Spp, and the FFT
  matcher's map side (S, Q of every T x T placement: :func:`box_sums`, :func:`box_sums_block`, in
  bands of window rows that run in parallel). Word lengths: the partial sums of an M x M image
  of |values| <= V stay below M**2 V**2; int64 is exact for M <= 4096 at V = 255
  (M**2 * 255**2 < 2**63), which the stages' size limits keep.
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

__all__ = ["box_sums", "box_sums_block", "running_box_rows", "reflect101_sums"]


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
    """Rows lo..hi-1 of :func:`box_sums` (a band of window rows, for :func:`hdl_models.parallel.run`):
    :func:`running_box_rows` from window row ``lo`` on."""
    W = img.shape[1]
    cs = np.zeros(W, np.int64)
    cq = np.zeros(W, np.int64)
    for y in range(lo, hi):
        running_box_rows(img, y, t, t, cs, cq, s_out[y], q_out[y], lo)


@njit(cache=True, nogil=True)
def running_box_rows(img, i, h, w, col, col2, s, q, start=0):
    """Row ``i`` of the h x w box sums of ``img`` [R, C] (uint8 or integers) and of its squares:
    s[j], q[j] = the sums over img[i:i + h, j:j + w] for j in [0, C - w] (exact int64).

    ``col, col2`` [C] int64 hold the column sums over rows [i, i + h) between calls: computed
    for i = ``start``, updated by one row in and one out after it (call with i = start,
    start + 1, ...). Each row is then a sliding sum: one add and one subtract per position.
    Exact for any values whose h x w sums of squares stay below 2**63.
    """
    C = img.shape[1]
    if i == start:
        col[:] = 0
        col2[:] = 0
        for a in range(i, i + h):
            for c in range(C):
                v = np.int64(img[a, c])
                col[c] += v
                col2[c] += v * v
    else:
        for c in range(C):
            vin = np.int64(img[i + h - 1, c])
            vout = np.int64(img[i - 1, c])
            col[c] += vin - vout
            col2[c] += vin * vin - vout * vout
    a = np.int64(0)
    b = np.int64(0)
    for c in range(w):
        a += col[c]
        b += col2[c]
    s[0] = a
    q[0] = b
    # unsigned positions: numba's fix-ups for negative indices were 4.8 % of the NCC kernel (perf)
    uw = np.uint64(w)
    one = np.uint64(1)
    for j in range(one, np.uint64(C - w + 1 if C >= w else 1)):
        a += col[j + uw - one] - col[j - one]
        b += col2[j + uw - one] - col2[j - one]
        s[j] = a
        q[j] = b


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
