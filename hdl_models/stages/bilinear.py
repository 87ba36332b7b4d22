"""Stage ``bilinear``: one bilinear interpolation of the warp engine (reads section ``[warp]``)."""

from __future__ import annotations

from . import StageSpec

STAGE = StageSpec(
    name="bilinear", description="bilinear interpolation of one pixel: weights, products, accumulator, rounding",
    model="hdl_models.warp", reads="warp", vectors="vectors.stages.bilinear")
