"""Stage ``fft_butterfly``: one radix-2 butterfly of the FFT core (reads section ``[fft]``)."""

from __future__ import annotations

from . import StageSpec

STAGE = StageSpec(
    name="fft_butterfly",
    description="one radix-2 FFT butterfly: twiddle multiply, rounding, overflow fit, BFP magnitude",
    model="hdl_models.fft_kernels", reads="fft", vectors="vectors.stages.fft_butterfly")
