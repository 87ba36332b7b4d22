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

from fixedpoint.errors import ConfigError

from . import stages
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
        Data-path width B, 8..18 (:data:`DATAPATH_BITS`).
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
    sc = None if fft_scaling is None else _scaling(fft_scaling)
    # every stage that owns a section sets its own words (its registry entry's ``datapath``)
    new = {spec.section: spec.datapath(getattr(design, spec.section), bits, sc)
           for spec in stages.specs() if spec.datapath is not None}
    return dataclasses.replace(design, **new)


def with_scaling(design: FrontendConfig, fft_scaling) -> FrontendConfig:
    """``design`` with both FFT cores' scaling replaced (word lengths kept)."""
    sc = _scaling(fft_scaling)
    fm = dataclasses.replace(design.fft_match, fft=dataclasses.replace(design.fft_match.fft, scaling=sc))
    return dataclasses.replace(design, fft=dataclasses.replace(design.fft, scaling=sc), fft_match=fm)


def describe_datapath(design: FrontendConfig) -> dict:
    """The data-path words of ``design`` that :func:`with_datapath` sets, as text (for reports)."""
    out = {}
    for spec in stages.specs():
        if spec.describe is not None:
            out.update(spec.describe(getattr(design, spec.section)))
    return out
