"""Stage ``warp``: the template warp engine (design section ``[warp]``)."""

from __future__ import annotations

import dataclasses

from ..contracts.warp import WarpConfig
from . import StageSpec


def _datapath(cfg: WarpConfig, bits: int, fft_scaling) -> WarpConfig:
    cf = min(8, bits // 2)
    return dataclasses.replace(cfg, coord_frac=cf, coef_bits=2 * cf, recip=dataclasses.replace(cfg.recip, frac=bits + 8))


def _describe(cfg: WarpConfig) -> dict:
    return {"warp.coord_frac": cfg.coord_frac, "warp.coef_bits": cfg.coef_bits}


STAGE = StageSpec(
    name="warp", description="template warp: fixed-point homography coordinates + bilinear interpolation",
    model="hdl_models.warp", section="warp", config=WarpConfig, reference="frontend.warp_ref",
    vectors="vectors.stages.warp", pipeline=("warp",), datapath=_datapath, describe=_describe)
