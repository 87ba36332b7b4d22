"""Cycles and resources of the Harris engine: a raster stream through line buffers.

Per image of ``W x H`` pixels at ``p = pixels_per_clock``: ``interval = H ceil(W / p)`` clocks;
the first response leaves ``1 + block_size // 2`` rows (the Sobel's row below, the box's half
window) plus the arithmetic's pipeline after its pixel entered. Memories: two image rows for the
Sobel window, ``block_size - 1`` rows of the three row sums for the box's columns. Multipliers
per lane: the three gradient products, ``A C``, ``B²``, ``(A + C)²`` and ``k`` times it.
"""

from __future__ import annotations

import math

from ...resources import Resources
from ...timing import BlockRow
from .. import StageTiming
from .contract import HarrisConfig


def timing(design) -> StageTiming | None:
    """The engine's rows, resources and busy time per frame; None when ``harris.on_fpga`` is false."""
    cfg: HarrisConfig = design.harris
    if not cfg.on_fpga or cfg.images_per_frame == 0:
        return None
    plat = design.platform
    W, H, p = plat.image_width, plat.image_height, cfg.pixels_per_clock
    beats = math.ceil(W / p)
    interval = H * beats
    d = plat.dsp_pipeline
    h = cfg.block_size // 2
    pipe = 2 + d + 2 + 3 * d + 2     # Sobel adders, products, box adders, response products, casts
    latency = interval + (1 + h) * beats + pipe
    dev = plat.spec
    res = Resources()
    b = "harris"
    gb, sb = cfg.grad_bits, cfg.sum_bits
    res.products(b, "gradient products gx², gx gy, gy²", 3 * p, gb, gb, dev.dsp_a, dev.dsp_b)
    res.products(b, "A C, B², (A + C)²", 3 * p, sb + 1, sb + 1, dev.dsp_a, dev.dsp_b)
    res.products(b, "k (A + C)²", p, 2 * sb + 1, cfg.k_frac, dev.dsp_a, dev.dsp_b)
    lut = plat.lutram_max_depth
    res.memory(b, "Sobel line buffers (2 image rows)", beats, 8 * 2 * p, lutram_max_depth=lut)
    row_sum = 2 * gb - 1 + math.ceil(math.log2(cfg.block_size))
    res.memory(b, f"box line buffers ({cfg.block_size - 1} rows of the 3 row sums)", beats,
               3 * row_sum * (cfg.block_size - 1) * p, lutram_max_depth=lut)
    row = BlockRow(f"harris ({W}x{H}, block {cfg.block_size})", "harris", plat.clock_mhz, "platform.clock_mhz",
                   interval, latency, cfg.images_per_frame,
                   formulas={"interval": f"H ceil(W / p) = {H} x ceil({W} / {p})",
                             "latency": f"interval + (1 + block // 2) rows {(1 + h) * beats} + pipeline {pipe}"},
                   notes=[f"{cfg.images_per_frame} image(s) per frame (the OF image, the ML pyramid level); "
                          f"the OF and ML templates wait for their corners"])
    return StageTiming([row], res, row.busy_s, before="of")
