"""The Harris engine of a design against OpenCV's float response: what the study records.

Response error relative to each image's strongest response, and the corner agreement: the share
of the float corner selection (:func:`frontend.harris.select_corners`, 80 corners on the
pipeline's grid) that the model's response selects too, at the same positions.
"""

from __future__ import annotations

import numpy as np

from frontend.harris import select_corners
from vectors.stages.warp import textured_sources

from . import model, reference


def stats(design, seed: int, cases: int) -> dict:
    """``harris_response_err_max`` (relative to each image's peak), ``harris_corner_agree`` (0..1)
    and ``harris_overflows`` over ``min(cases, 8)`` seeded 128² real-texture crops."""
    cfg = design.harris
    imgs = textured_sources(np.random.default_rng([seed, 0x4A55]), max(1, min(int(cases), 8)), 128)
    err, agree, total, over = 0.0, 0, 0, 0
    for img in imgs:
        f, x = reference.harris_response(img, cfg), model.harris_response(img, cfg)
        fv = f.response_value
        peak = float(np.max(np.abs(fv)))
        if peak > 0:
            err = max(err, float(np.max(np.abs(fv - x.response_value))) / peak)
        over += sum(x.status["overflow"].values())
        cf = select_corners(img, 80, margin=12, response=lambda im, r=f: r)
        cx = select_corners(img, 80, margin=12, response=lambda im, r=x: r)
        total += len(cf)
        agree += len({tuple(c) for c in cf.tolist()} & {tuple(c) for c in cx.tolist()})
    return {"harris_response_err_max": err, "harris_corner_agree": agree / total if total else 1.0,
            "harris_overflows": int(over)}
