"""The Harris engine's benchmark cases (``StageSpec.bench``): the model on a real-texture image of
the descent camera's size beside OpenCV's ``cornerHarris``, on one image and on the 80-corner
selection the pipeline runs."""

from __future__ import annotations

import numpy as np

from . import model, reference
from .contract import HarrisConfig


def cases(quick: bool) -> list:
    from vectors.stages.warp import textured_sources

    h, w = (242, 384) if quick else (484, 768)
    img = textured_sources(np.random.default_rng(0), 1, w)[0][:h]
    cfg = HarrisConfig()
    return [{"name": f"harris fixed {w}x{h} (exact words)", "ours": lambda: model.harris_response(img, cfg),
             "peer": "cv2.cornerHarris (float32)", "peer_fn": lambda: reference.harris_response(img, cfg),
             "target": None, "note": "the readable data-path kernel, one thread; OpenCV vectorized"}]
