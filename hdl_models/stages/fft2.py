"""Stage ``fft2``: the 2-D fixed-point FFT core (design section ``[fft]``)."""

from __future__ import annotations

import dataclasses

from fixedpoint import Format

from ..fft_config import FFTConfig, FFTScaling
from . import StageSpec


def fft_core_datapath(core: FFTConfig, bits: int, fft_scaling: FFTScaling | None) -> FFTConfig:
    """An FFT core under the data-path preset ``bits``: input ``s{B}.{B-1}``, twiddles and transpose
    memory ``B`` bits, the scaling given (None keeps the core's); :mod:`hdl_models.presets`."""
    sc = core.scaling if fft_scaling is None else fft_scaling
    return dataclasses.replace(core, input=Format(bits, bits - 1), twiddle_width=bits, transpose_width=bits,
                               scaling=sc)


def _describe(cfg: FFTConfig) -> dict:
    return {"fft.input": str(cfg.input), "fft.scaling": cfg.scaling.name}


STAGE = StageSpec(
    name="fft2", description="2-D fixed-point FFT core (row pass, transpose memory, column pass)",
    model="hdl_models.fft", section="fft", config=FFTConfig, reference="frontend.fft_ref",
    vectors="vectors.stages.fft2", datapath=fft_core_datapath, describe=_describe)
