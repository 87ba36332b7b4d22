"""Harris corner selection of template centres (the paper's section III, ML and OF templates).

The matcher needs well-textured, well-spread templates: corners are scored with the Harris
response (OpenCV's ``cornerHarris``), suppressed to local maxima, kept away from the image border
by the template half-size plus the search margin, and then picked best-first per cell of a grid
so that they cover the image (an ML update constrains the pose better when its landmarks are
spread out).
"""

from __future__ import annotations

import cv2
import numpy as np

from fixedpoint.errors import WorkbenchError
from hdl_models.contracts.images import check_u8


class FeatureError(WorkbenchError):
    """Bad input to feature selection (not a 2-D uint8 image, impossible sizes)."""


def harris_response(image: np.ndarray, block_size: int = 5, ksize: int = 3, k: float = 0.04) -> np.ndarray:
    """Harris corner response of a uint8 image, float32 (H, W).

    Parameters
    ----------
    image : (H, W) uint8
    block_size : int
        Side of the window over which the structure tensor is summed, in pixels.
    ksize : int
        Sobel aperture.
    k : float
        Harris' trace weight.
    """
    _check_image(image)
    return cv2.cornerHarris(np.ascontiguousarray(image, dtype=np.float32), block_size, ksize, k)


def select_corners(image: np.ndarray, count: int, *, margin: int = 10, grid: tuple[int, int] = (4, 6),
                   min_distance: int = 9, block_size: int = 5, rel_threshold: float = 1e-3,
                   response=None) -> np.ndarray:
    """Up to ``count`` Harris corners spread over the image, best first, as (row, col) integers.

    Parameters
    ----------
    image : (H, W) uint8
    count : int
        How many corners at most (the paper: up to 80 ML templates per image).
    margin : int
        Corners closer than this to the border are dropped (template half-size + search margin).
    grid : (rows, cols)
        The image is split into this grid; each cell contributes its best corners in turn, so the
        selection covers the image before any cell gives a second one.
    min_distance : int
        Local-maximum suppression radius, pixels.
    rel_threshold : float
        Responses below this fraction of the image's strongest are not corners.
    response : callable or None
        ``response(image)`` -> the corner response (H, W), float or raw integers of one format
        (the selection only compares responses, so their scale does not matter), e.g. the
        pipeline's ``corner_response`` stage (:meth:`frontend.stages.Stages.step`); None:
        :func:`harris_response` with ``block_size``.

    Returns
    -------
    (n, 2) int64 array of (row, col), n <= count.
    """
    _check_image(image)
    if count < 0:
        raise FeatureError(f"count must be >= 0, got {count}")
    h, w = image.shape
    if 2 * margin >= min(h, w):
        raise FeatureError(f"margin {margin} leaves no interior in a {h}x{w} image")
    if count == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if response is None:
        r = harris_response(image, block_size)
    else:
        r = _response_array(response(image), image.shape)
    peak = float(r.max())
    if not peak > 0:
        return np.zeros((0, 2), dtype=np.int64)  # a flat image has no corners
    size = 2 * min_distance + 1
    dil = cv2.dilate(r, np.ones((size, size), np.uint8))
    mask = (r == dil) & (r > rel_threshold * peak)
    mask[:margin, :] = mask[-margin:, :] = False
    mask[:, :margin] = mask[:, -margin:] = False
    rows, cols = np.nonzero(mask)
    if rows.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    pick = spread_select(rows, cols, r[rows, cols], (h, w), grid, count)
    return np.stack([rows[pick], cols[pick]], axis=1).astype(np.int64)


def spread_select(rows, cols, score, shape, grid, count) -> np.ndarray:
    """Indices of up to ``count`` points, best-first in turn per grid cell (a round robin).

    Parameters
    ----------
    rows, cols : (n,) arrays
        Point positions in an image of ``shape`` (H, W), pixels.
    score : (n,) array
        Higher is better; ties keep the input order.
    grid : (rows, cols)
        Cells of the image; every cell gives its best point before any gives its second.

    Returns
    -------
    (m,) int indices into the inputs, m = min(count, n).
    """
    rows = np.asarray(rows)
    cols = np.asarray(cols)
    score = np.asarray(score, dtype=float)
    if rows.size == 0 or count <= 0:
        return np.zeros(0, dtype=np.int64)
    h, w = shape
    gr, gc = grid
    cell = (np.clip(rows, 0, h - 1).astype(np.int64) * gr // h) * gc \
        + (np.clip(cols, 0, w - 1).astype(np.int64) * gc // w)
    order = np.lexsort((-score, cell))  # by cell, best first within a cell
    cell_sorted = cell[order]
    starts = np.r_[0, np.flatnonzero(np.diff(cell_sorted)) + 1]
    rank = np.arange(order.size) - np.repeat(starts, np.diff(np.r_[starts, order.size]))
    return order[np.lexsort((-score[order], rank))][:count].astype(np.int64)


def _response_array(res, shape) -> np.ndarray:
    """A stage's response (an array, or a result with ``.response``) as an array cv2 can dilate:
    float32 as it is, raw integers as float64 (exact below 2**53)."""
    r = np.asarray(getattr(res, "response", res))
    if r.shape != shape:
        raise FeatureError(f"corner response has shape {r.shape}, the image {shape}")
    if np.issubdtype(r.dtype, np.integer):
        if r.size and int(np.max(np.abs(r))) >= 1 << 53:
            raise FeatureError("corner response beyond 2**53: not exact in float64")
        return r.astype(np.float64)
    return r


def _check_image(image):
    check_u8(image, "image", FeatureError, require_array=True)
