"""The coarse template pre-filter in float: the pipeline's own (:func:`frontend.ml_matcher.coarse_prefilter`,
OpenCV's ``GaussianBlur`` of the float32 ``ln(1 + g)``), so the float front end correlates exactly
what it did before this stage existed. Nothing of the model is used."""

from __future__ import annotations

from frontend.ml_matcher import CoarseConfig, coarse_prefilter

from .contract import FilterShape, PrefilterConfig, PrefilterResult, check_template, radius

__all__ = ["prefilter"]


def prefilter(template, cfg: PrefilterConfig, *, inner_sigma_px: float = 1.0, outer_sigma_px: float = 4.0,
              clip_sigma: float = 3.0, log: bool = True) -> PrefilterResult:
    """The template (T, T) uint8 as the coarse step correlates it, in float (``cfg`` holds word
    lengths only: the reference ignores it)."""
    shape = FilterShape(inner_sigma_px, outer_sigma_px, clip_sigma, bool(log))
    t = check_template(template, radius(shape.outer_sigma_px))
    cc = CoarseConfig(prefilter="log_dog" if shape.log else "dog", prefilter_inner_sigma_px=shape.inner_sigma_px,
                      prefilter_outer_sigma_px=shape.outer_sigma_px, prefilter_clip_sigma=shape.clip_sigma)
    return PrefilterResult(coarse_prefilter(t, cc))
