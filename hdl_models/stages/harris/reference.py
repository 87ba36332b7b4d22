"""The Harris corner response in float: OpenCV's ``cornerHarris`` (the pipeline's float path since
the first version, :func:`frontend.harris.harris_response`), read in the contract's units.

Its numbers come from OpenCV's own float code (3 x 3 Sobel of the float32 image scaled by
``1 / (4 block_size)``, float32 box sums, ``R = a c − b² − k (a + c)²``), never from the model.
"""

from __future__ import annotations

import cv2
import numpy as np

from .contract import HarrisConfig, HarrisResult, check_image, value_scale

__all__ = ["harris_response"]


def harris_response(image, cfg: HarrisConfig) -> HarrisResult:
    """The corner response of a 2-D uint8 image (H, W): OpenCV's float32 response, with the scale
    to contract units (``(4 block_size)**4``) beside it."""
    img = check_image(image, cfg)
    r = cv2.cornerHarris(np.ascontiguousarray(img, dtype=np.float32), cfg.block_size, 3, cfg.k,
                         borderType=cv2.BORDER_REFLECT_101)
    return HarrisResult(r, value_scale(cfg.block_size))
