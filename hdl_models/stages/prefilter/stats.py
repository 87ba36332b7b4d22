"""The template pre-filter of a design against the pipeline's float pre-filter: what the study
records. On seeded 128² real-texture templates with the pipeline's default filter: the largest
output difference (u8 levels), the share of output pixels that agree exactly, saturated outputs,
and the normalized correlation of the two outputs (what the FFT matcher's score sees)."""

from __future__ import annotations

import numpy as np

from vectors.stages.warp import textured_sources

from . import model, reference


def stats(design, seed: int, cases: int) -> dict:
    """``prefilter_diff_max`` (levels), ``prefilter_equal_rate`` (0..1), ``prefilter_overflows``,
    ``prefilter_corr_min`` (the lowest NCC of model against reference output) over
    ``min(cases, 8)`` templates."""
    cfg = design.prefilter
    side = min(128, cfg.max_template_px)
    tpls = textured_sources(np.random.default_rng([seed, 0x0D06]), max(1, min(int(cases), 8)), side)
    dmax, eq, tot, over, corr = 0, 0, 0, 0, 1.0
    for t in tpls:
        f = reference.prefilter(t, cfg).image.astype(np.float64)
        x = model.prefilter(t, cfg)
        g = x.image.astype(np.float64)
        dmax = max(dmax, int(np.max(np.abs(f - g))))
        eq += int(np.sum(f == g))
        tot += f.size
        over += x.status["overflow"]["output"]
        a, b = f - f.mean(), g - g.mean()
        den = float(np.sqrt(np.sum(a * a) * np.sum(b * b)))
        if den > 0:
            corr = min(corr, float(np.sum(a * b)) / den)
    return {"prefilter_diff_max": dmax, "prefilter_equal_rate": eq / tot, "prefilter_overflows": int(over),
            "prefilter_corr_min": corr}
