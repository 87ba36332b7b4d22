"""Data-path presets: one word length ``B`` applied consistently to every block of a design.

A co-design study asks "how narrow can the front end's data path be?". Word lengths live in many
fields of a :class:`~hdl_models.config.FrontendConfig` (the FFT's samples, twiddles and transpose
memory, the matcher's score and reciprocal square root, the warp's coordinates and weights, the
correlator's normalization and score); :func:`with_datapath` sets all of them from one ``B`` by
the rules below, so that "the 12-bit design" means one definite design. Nothing else changes:
exact integer sums (``ncc.acc_word``), the host-quantized homography (``warp.h_fmt``) and every
architectural field (parallelism, clocks, device) stay as in the base design.

======================  =============================  =======  =======  =======
block                   field                          B = 16   B = 12   B = 10
======================  =============================  =======  =======  =======
FFT (both cores)        input ``s{B}.{B-1}``           s16.15   s12.11   s10.9
                        twiddle_width, transpose        16       12       10
                        scaling                        given    given    given
fft_match               score ``s{B}.{B-2}``           s16.14   s12.10   s10.8
                        rsqrt_bits ``B + 2``           18       14       12
                        rsqrt_mantissa_bits            20       16       14
warp                    coord_frac ``min(8, B // 2)``  8        6        5
                        coef_bits ``2 coord_frac``     16       12       10
                        recip.frac ``B + 8``           24       20       18
ncc                     rsqrt.frac ``B + 4``           20       16       14
                        score_fmt ``s{B}.{B-2}``       s16.14   s12.10   s10.8
                        subpixel_fmt ``s{B}.{B-4}``    s16.12   s12.8    s10.6
======================  =============================  =======  =======  =======

Why these rules: the samples are 8-bit pixels, so ``B - 8`` bits are what is left for fractions
of a pixel and of a weight; the reciprocals keep a few guard bits more than the values they scale
(their error multiplies every output); the scores keep one integer bit (an exact match scores
+1.0) and the sign. With ``B = 10`` the warp's coordinates are OpenCV's 1/32 px.
"""

from __future__ import annotations

import dataclasses

from fixedpoint import Format
from fixedpoint.errors import ConfigError

from .config import FrontendConfig
from .fft_config import FFTScaling

#: Data-path widths a preset can give: below 8 bits a pixel does not fit; above 18 the matcher's
#: reciprocal square root (``B + 2`` bits of a ``B + 5``-bit mantissa) exceeds the 63-bit products
#: of :class:`~hdl_models.fft_config.FFTMatchConfig`.
DATAPATH_BITS = range(8, 19)


def _scaling(value) -> FFTScaling:
    if isinstance(value, FFTScaling):
        return value
    try:
        return FFTScaling[str(value).upper()]
    except KeyError:
        raise ConfigError(f"fft scaling must be one of {', '.join(s.name for s in FFTScaling)}, got {value!r}") from None


def with_datapath(design: FrontendConfig, bits: int, fft_scaling=None) -> FrontendConfig:
    """``design`` with every data-path word set from ``bits`` (see the module table).

    Parameters
    ----------
    design : FrontendConfig
        The base design (architecture, clocks, device, sums are kept).
    bits : int
        Data-path width B, 8..24.
    fft_scaling : FFTScaling or str or None
        Scaling of both FFT cores (``SCALED`` uses each core's schedule, by default 1 bit per
        stage); None keeps the base design's.

    Returns
    -------
    FrontendConfig, validated by the block configurations themselves (a combination a block
    cannot take raises :class:`~fixedpoint.errors.ConfigError` naming the field).
    """
    if isinstance(bits, bool) or not isinstance(bits, int) or bits not in DATAPATH_BITS:
        raise ConfigError(f"datapath_bits must be an integer in {DATAPATH_BITS.start}..{DATAPATH_BITS.stop - 1}, "
                          f"got {bits!r}")
    B = bits

    def fft(core):
        sc = core.scaling if fft_scaling is None else _scaling(fft_scaling)
        return dataclasses.replace(core, input=Format(B, B - 1), twiddle_width=B, transpose_width=B, scaling=sc)

    fm = design.fft_match
    fm = dataclasses.replace(fm, fft=fft(fm.fft), score=Format(B, B - 2), rsqrt_bits=B + 2,
                             rsqrt_mantissa_bits=2 * ((B + 5) // 2))
    cf = min(8, B // 2)
    wp = design.warp
    wp = dataclasses.replace(wp, coord_frac=cf, coef_bits=2 * cf, recip=dataclasses.replace(wp.recip, frac=B + 8))
    nc = design.ncc
    nc = dataclasses.replace(nc, rsqrt=dataclasses.replace(nc.rsqrt, frac=B + 4, lut_bits=min(nc.rsqrt.lut_bits, B)),
                             score_fmt=Format(B, B - 2), subpixel_fmt=Format(B, B - 4))
    return dataclasses.replace(design, fft=fft(design.fft), fft_match=fm, warp=wp, ncc=nc)


def with_scaling(design: FrontendConfig, fft_scaling) -> FrontendConfig:
    """``design`` with both FFT cores' scaling replaced (word lengths kept)."""
    sc = _scaling(fft_scaling)
    fm = dataclasses.replace(design.fft_match, fft=dataclasses.replace(design.fft_match.fft, scaling=sc))
    return dataclasses.replace(design, fft=dataclasses.replace(design.fft, scaling=sc), fft_match=fm)


def describe_datapath(design: FrontendConfig) -> dict:
    """The data-path words of ``design`` that :func:`with_datapath` sets, as text (for reports)."""
    return {"fft.input": str(design.fft.input), "fft.scaling": design.fft.scaling.name,
            "fft_match.fft.input": str(design.fft_match.fft.input),
            "fft_match.fft.transpose_width": design.fft_match.fft.transpose_width,
            "fft_match.score": str(design.fft_match.score), "warp.coord_frac": design.warp.coord_frac,
            "warp.coef_bits": design.warp.coef_bits, "ncc.rsqrt.frac": design.ncc.rsqrt.frac,
            "ncc.score_fmt": str(design.ncc.score_fmt)}
