"""Stage ``fft_match``: the FFT map matcher (design section ``[fft_match]``)."""

from __future__ import annotations

import dataclasses

from fixedpoint import Format

from ..fft_config import FFTMatchConfig
from . import StageSpec
from .fft2 import fft_core_datapath


def _datapath(cfg: FFTMatchConfig, bits: int, fft_scaling) -> FFTMatchConfig:
    return dataclasses.replace(cfg, fft=fft_core_datapath(cfg.fft, bits, fft_scaling), score=Format(bits, bits - 2),
                               rsqrt_bits=bits + 2, rsqrt_mantissa_bits=2 * ((bits + 5) // 2))


def _describe(cfg: FFTMatchConfig) -> dict:
    return {"fft_match.fft.input": str(cfg.fft.input), "fft_match.fft.transpose_width": cfg.fft.transpose_width,
            "fft_match.score": str(cfg.score)}


STAGE = StageSpec(
    name="fft_match", description="FFT map matcher: zero-mean normalized cross-correlation and its peak",
    model="hdl_models.fft_match", section="fft_match", config=FFTMatchConfig, reference="frontend.fft_match_ref",
    vectors="vectors.stages.fft_match", pipeline=("map_spectrum", "fft_match"), datapath=_datapath, describe=_describe,
    stats="frontend.fft_stats:match_stage_stats")
