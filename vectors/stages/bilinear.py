"""The bilinear interpolation of one pixel as a vector stage (``visinav vectors emit bilinear``).

The per-pixel arithmetic of the template warp (:mod:`hdl_models.warp`, "Bilinear interpolation
of one pixel": the weights, the four products, the accumulator and the final rounding), one pixel
per case, for ``hdl_models/rtl/fp_bilinear.v`` (replayed by ``tb/tb_bilinear.v``). The tap fetch
(address x0 = X >>> F, the border substitution) is the memory side of the warp and is covered by
the ``warp`` stage's vectors. Configuration: the ``[warp]`` section as is.

Ports (N cases; F = ``warp.coord_frac``, C = ``warp.coef_bits``):

=========  ===  ============  ====================================================================
port       dir  format        meaning
=========  ===  ============  ====================================================================
ax, ay     in   u{F}.{F}      the fractional bits of the source coordinates X, Y (X & (2**F - 1))
taps       in   u8.0 [N, 4]   src[y0, x0], src[y0, x0+1], src[y0+1, x0], src[y0+1, x0+1]
weights    out  u{C+1}.{C}    [N, 4] the 2-D weights w00, w01, w10, w11 (they sum to 2**C)
dst        out  u8.0          the interpolated pixel
=========  ===  ============  ====================================================================

Both outputs come from the model's own functions: ``weights`` is the row ay * 2**F + ax of
:func:`hdl_models.warp.weight_table` (the weight ROM / products of ``warp.weight_table``), ``dst``
is :func:`hdl_models.warp.interpolate` (the interpolator block alone) run on a 2 x 2 source image
holding the taps, at the raw coordinate (ax, ay): x0 = y0 = 0, so the four taps are the image and
no border enters. The model has no single-pixel function; this is its smallest entry point.

Random cases: the corners of the fraction square (0, 0), (0, max), (max, 0), (max, max), the
half (2**(F-1), 2**(F-1)) and (1, 0), then uniform fractions; taps uniform over 0..255 with some
cases all 0, all 255, and 0/255 checkerboards (the largest products).
"""

from __future__ import annotations

import numpy as np

from fixedpoint import Format
from hdl_models.warp import WarpError, interpolate, weight_table

from ..format import VectorError
from .base import U8, PortSpec, Stage


#: The committed regression sets of this stage (vectors/golden/<name>), see vectors.golden.
GOLDEN = [
    {"name": "bilinear_default", "cases": 512, "seed": 601},
    {"name": "bilinear_opencv", "cases": 512, "seed": 602,
     "overrides": {"warp": {"coord_frac": 5, "coord_word": 18, "coef_bits": 15, "weight_table": "OPENCV",
                            "out_rounding": "HALF_UP"}}},
    {"name": "bilinear_rounded_weights", "cases": 512, "seed": 603,
     "overrides": {"warp": {"coef_bits": 12, "weight_rounding": "HALF_UP", "out_rounding": "HALF_EVEN"}}},
    {"name": "bilinear_truncate", "cases": 512, "seed": 604,
     "overrides": {"warp": {"coord_frac": 6, "coef_bits": 9, "weight_rounding": "TRUNCATE",
                            "out_rounding": "TRUNCATE"}}},
]


class BilinearStage(Stage):
    name = "bilinear"
    section = "warp"
    description = "bilinear interpolation of one pixel: weights, products, accumulator, rounding"

    def port_specs(self, cfg):
        F, C = cfg.coord_frac, cfg.coef_bits
        frac = Format(F, F, False)
        return [PortSpec("ax", "in", frac), PortSpec("ay", "in", frac), PortSpec("taps", "in", U8),
                PortSpec("weights", "out", Format(C + 1, C, False)), PortSpec("dst", "out", U8)]

    def random_inputs(self, cfg, cases, rng):
        top = (1 << cfg.coord_frac) - 1
        ax = rng.integers(0, top, size=cases, endpoint=True, dtype=np.int64)
        ay = rng.integers(0, top, size=cases, endpoint=True, dtype=np.int64)
        fixed = np.array([[0, 0], [0, top], [top, 0], [top, top], [(top + 1) // 2, (top + 1) // 2], [1, 0]],
                         dtype=np.int64)[:cases]
        ax[:len(fixed)], ay[:len(fixed)] = fixed[:, 0], fixed[:, 1]
        taps = rng.integers(0, 255, size=(cases, 4), endpoint=True, dtype=np.int64)
        kind = rng.integers(0, 16, size=cases)
        taps[kind == 0] = 255
        taps[kind == 1] = 0
        taps[kind == 2] = np.array([255, 0, 0, 255])
        taps[kind == 3] = np.array([0, 255, 255, 0])
        return {"ax": ax, "ay": ay, "taps": taps}

    def validate_inputs(self, cfg, inputs):
        out = super().validate_inputs(cfg, inputs)
        n = out["ax"].shape[0]
        if out["ax"].shape != (n,) or out["ay"].shape != (n,):
            raise VectorError(f"stage bilinear: ax and ay must be [N], got {list(out['ax'].shape)} and "
                              f"{list(out['ay'].shape)}")
        if out["taps"].shape != (n, 4):
            raise VectorError(f"stage bilinear: taps must be [N, 4], got {list(out['taps'].shape)}")
        return out

    def run(self, cfg, inputs):
        F = cfg.coord_frac
        ax, ay, taps = inputs["ax"], inputs["ay"], inputs["taps"]
        n = ax.shape[0]
        weights = weight_table(cfg)[ay * (1 << F) + ax]
        src = taps.reshape(n, 2, 2).astype(np.uint8)  # [[p00, p01], [p10, p11]]
        coords = np.stack([ax, ay], axis=-1).reshape(n, 1, 1, 2)  # (x, y) raw: the fraction, x0 = y0 = 0
        try:
            dst, border = interpolate(src, coords, cfg)
        except WarpError as exc:
            raise VectorError(f"stage bilinear: {exc}") from None
        if int(np.sum(border)):
            raise VectorError("stage bilinear: a tap fell outside the 2 x 2 source (model changed?)")
        return {"weights": weights, "dst": dst.reshape(n)}, {"pixels": int(n)}


STAGE = BilinearStage()
