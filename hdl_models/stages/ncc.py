"""Stage ``ncc``: the normalized-correlation engine (design section ``[ncc]``)."""

from __future__ import annotations

import dataclasses

from fixedpoint import Format

from ..contracts.ncc import NCCConfig
from . import StageSpec


def _datapath(cfg: NCCConfig, bits: int, fft_scaling) -> NCCConfig:
    return dataclasses.replace(cfg, rsqrt=dataclasses.replace(cfg.rsqrt, frac=bits + 4, lut_bits=min(cfg.rsqrt.lut_bits, bits)),
                               score_fmt=Format(bits, bits - 2), subpixel_fmt=Format(bits, bits - 4))


def _describe(cfg: NCCConfig) -> dict:
    return {"ncc.rsqrt.frac": cfg.rsqrt.frac, "ncc.score_fmt": str(cfg.score_fmt)}


STAGE = StageSpec(
    name="ncc", description="zero-mean normalized cross-correlation, integer peak and subpixel fit",
    model="hdl_models.ncc", section="ncc", config=NCCConfig, reference="frontend.ncc_ref",
    vectors="vectors.stages.ncc", pipeline=("ncc",), datapath=_datapath, describe=_describe,
    stats="frontend.warp_ncc_stats:stage_stats")
