"""Cycles and resources of the template pre-filter: two passes over a template buffer.

Per T x T template at ``p = pixels_per_clock``: pass 1 streams the template through the log ROM and
both separable blurs (row taps, then ``2 R`` rows of line buffers for the columns) and sums ``d``
and ``d²``; between the passes the rsqrt unit forms the gain; pass 2 scales the buffered ``d``.
``interval = 2 T ceil(T / p)`` clocks, latency ``interval + R`` rows + the arithmetic. It runs once
per coarse match, in series before the FFT engine's match (an upper bound: an RTL can overlap it
with the previous match).
"""

from __future__ import annotations

import math

from ...resources import Resources
from ...timing import BlockRow
from .. import StageTiming
from .contract import PrefilterConfig, x_bits


def timing(design) -> StageTiming | None:
    """The engine's row, resources and busy time per frame; None unless ``prefilter.on_fpga``."""
    cfg: PrefilterConfig = design.prefilter
    plat = design.platform
    n = plat.fft_matches_per_frame
    if not cfg.on_fpga or n == 0:
        return None
    T, p, R = design.fft_match.template_size, cfg.pixels_per_clock, cfg.max_radius_px
    beats = math.ceil(T / p)
    interval = 2 * T * beats
    d, s = plat.dsp_pipeline, cfg.rsqrt.newton_steps
    latency = interval + R * beats + 2 * d + (2 + 3 * s * d) + 3
    dev = plat.spec
    res = Resources()
    b = "prefilter"
    xb = x_bits(cfg)
    wb = xb + cfg.guard_bits + 1
    taps = 2 * R + 1
    # symmetric taps: (taps + 1) / 2 products per pass and blur
    res.products(b, "row and column taps (2 blurs, symmetric)", 4 * ((taps + 1) // 2) * p, wb + 1,
                 cfg.coef_frac + 1, dev.dsp_a, dev.dsp_b)
    res.products(b, "d² for the variance", p, wb, wb, dev.dsp_a, dev.dsp_b)
    res.products(b, "d G (pass 2)", p, wb, cfg.gain_frac + 24, dev.dsp_a, dev.dsp_b)
    if s:
        res.products(b, "gain rsqrt Newton steps", 3 * s, cfg.rsqrt.frac + 2, cfg.rsqrt.frac + 2, dev.dsp_a, dev.dsp_b)
    lut = plat.lutram_max_depth
    res.memory(b, f"column line buffers (2 blurs x {2 * R} rows)", beats, 2 * 2 * R * wb * p, lutram_max_depth=lut)
    res.memory(b, "template buffer of d (pass 2)", T * T, wb, lutram_max_depth=lut)
    res.memory(b, "ln(1 + g) ROM", 256, xb, lutram_max_depth=lut)
    row = BlockRow(f"prefilter ({T}x{T}, radius {R})", "prefilter", plat.clock_mhz, "platform.clock_mhz", interval,
                   latency, n, formulas={"interval": f"2 T ceil(T / p) = 2 x {T} x ceil({T} / {p})",
                                         "latency": f"interval + R rows {R * beats} + arithmetic"},
                   notes=["one per coarse match, in series before the FFT engine's match (an upper bound)"])
    return StageTiming([row], res, row.busy_s, before="fft")
