"""The template pre-filter's benchmark cases (``StageSpec.bench``): the engine on the coarse step's
128² template beside the pipeline's float pre-filter (OpenCV's GaussianBlur of float32)."""

from __future__ import annotations

import numpy as np

from . import model, reference
from .contract import PrefilterConfig


def cases(quick: bool) -> list:
    from vectors.stages.warp import textured_sources

    tpl = textured_sources(np.random.default_rng(0), 1, 128)[0]
    cfg = PrefilterConfig()
    return [{"name": "prefilter fixed 128x128 (log DoG, σ 1 / 4)", "ours": lambda: model.prefilter(tpl, cfg),
             "peer": "float pre-filter (cv2.GaussianBlur float32)", "peer_fn": lambda: reference.prefilter(tpl, cfg),
             "target": None, "note": "the engine's two passes incl. the rsqrt gain"}]
