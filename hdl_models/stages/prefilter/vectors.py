"""The template pre-filter as a vector stage: a template and the coefficient registers the host
loads -> every register of the engine's data path.

Ports: ``template`` [N, S, S] u8 (S = ``prefilter.vector_size``); ``taps_inner``, ``taps_outer``
[N, 2 R + 1] in ``u(coef_frac + 1).0`` (each blur's taps, zero-padded symmetric to the engine's
``R = max_radius_px``); ``c`` [N] in u25.0 (``round(127 / clip_sigma 2**16)``); ``log`` [N] u1
(1: ``ln(1 + g)``, 0: grey levels); out ``inner``, ``outer`` [N, S, S] (the blurs, raw, signed
``x_bits + guard_bits + 1``), ``d`` [N, S, S] (their difference), ``G`` [N] u48.0 (the gain,
``gain_frac`` fractional bits), ``image`` [N, S, S] u8, ``overflow`` [N] u16 (saturated outputs).

Cases: the first flat (no variance: ``G = 0``, all 128), the second a vertical step edge, the rest
real-texture crops (scikit-image); the pipeline's default filter (σ 1 and 4 px, clip 3, log) on
most, other σ, clips and the plain DoG on every fourth.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fixedpoint import Format
from vectors.format import VectorError
from vectors.stages.base import COUNT16, U8, PortSpec, Stage
from vectors.stages.warp import textured_sources

from .contract import FilterShape, PrefilterError, kernel_taps, x_bits
from .model import gain_constant, prefilter_raw


GOLDEN_DIR = Path(__file__).resolve().parent / "golden"
GOLDEN = [
    {"name": "prefilter_default", "cases": 6, "seed": 911},
    {"name": "prefilter_narrow", "cases": 6, "seed": 912,
     "overrides": {"prefilter": {"log_frac": 5, "coef_frac": 10, "guard_bits": 1, "gain_frac": 10,
                                 "rounding": "TRUNCATE", "rsqrt": {"lut_bits": 6, "frac": 12}}}},
]


def _padded(q: np.ndarray, R: int) -> np.ndarray:
    out = np.zeros(2 * R + 1, np.int64)
    r = len(q) // 2
    out[R - r:R + r + 1] = q
    return out


class PrefilterStage(Stage):
    name = "prefilter"
    section = "prefilter"
    description = "coarse template pre-filter: ln ROM, difference of Gaussians, normalization to u8"

    def port_specs(self, cfg):
        taps = Format(cfg.coef_frac + 1, 0, False)
        blur = Format(x_bits(cfg) + cfg.guard_bits + 1, 0)
        return [PortSpec("template", "in", U8), PortSpec("taps_inner", "in", taps), PortSpec("taps_outer", "in", taps),
                PortSpec("c", "in", Format(25, 0, False)), PortSpec("log", "in", Format(1, 0, False)),
                PortSpec("inner", "out", blur), PortSpec("outer", "out", blur), PortSpec("d", "out", blur),
                PortSpec("G", "out", Format(48, 0, False)), PortSpec("image", "out", U8),
                PortSpec("overflow", "out", COUNT16)]

    def input_shapes(self, cfg):
        n = 2 * cfg.max_radius_px + 1
        return {"template": ("S", "S"), "taps_inner": (n,), "taps_outer": (n,), "c": (), "log": ()}

    def random_inputs(self, cfg, cases, rng):
        S, R = cfg.vector_size, cfg.max_radius_px
        tpl = textured_sources(rng, cases, S).astype(np.int64)
        tpl[0] = 97
        if cases > 1:
            tpl[1] = 40
            tpl[1, :, S // 2:] = 200
        ti = np.zeros((cases, 2 * R + 1), np.int64)
        to = np.zeros_like(ti)
        c = np.zeros(cases, np.int64)
        lg = np.ones(cases, np.int64)
        for k in range(cases):
            shape = FilterShape()
            if k % 4 == 3:
                inner = float(rng.uniform(0.6, 1.5))
                outer = float(min(rng.uniform(2.0, 4.0), (R - 0.5) / 4.0))
                shape = FilterShape(inner, max(outer, inner + 0.5), float(rng.uniform(2.0, 4.0)), bool(k % 8 == 3))
            ti[k] = _padded(kernel_taps(shape.inner_sigma_px, cfg.coef_frac), R)
            to[k] = _padded(kernel_taps(shape.outer_sigma_px, cfg.coef_frac), R)
            c[k] = gain_constant(shape.clip_sigma)
            lg[k] = int(shape.log)
        return {"template": tpl, "taps_inner": ti, "taps_outer": to, "c": c, "log": lg}

    def run(self, cfg, inputs):
        tpl = inputs["template"]
        N = tpl.shape[0]
        out = {n: np.empty(tpl.shape, np.int64) for n in ("inner", "outer", "d", "image")}
        out["G"] = np.zeros(N, np.int64)
        out["overflow"] = np.zeros(N, np.int64)
        total = 0
        flat = 0
        for k in range(N):
            try:
                dp = prefilter_raw(tpl[k].astype(np.uint8), cfg, inputs["taps_inner"][k], inputs["taps_outer"][k],
                                   int(inputs["c"][k]), bool(inputs["log"][k]))
            except PrefilterError as exc:
                raise VectorError(f"stage prefilter: case {k}: {exc}") from None
            for n in ("inner", "outer", "d"):
                out[n][k] = dp[n]
            out["image"][k] = dp["image"]
            out["G"][k] = dp["G"]
            ov = dp["status"]["overflow"]["output"]
            out["overflow"][k] = min(ov, COUNT16.max_raw)
            total += ov
            flat += int(dp["status"]["flat"])
        return out, {"overflow": {"output": total}, "flat_templates": flat}


STAGE = PrefilterStage()
