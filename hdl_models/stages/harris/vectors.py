"""The Harris engine as a vector stage: ``image`` -> every register of the data path.

Ports: ``image`` [N, S, S] u8 (S = ``harris.vector_size``, or any S >= ``block_size + 2`` of a
user's set); ``gx``, ``gy`` [N, S, S] in ``s{grad_bits}.0`` (after the gradient cast); ``A``,
``B``, ``C`` [N, S, S] in ``s{sum_bits}.0`` (after the sum cast); ``response`` [N, S, S] in
``s{response_bits}.0`` (raw; one LSB is ``2**lsb_exp`` response units, in the status);
``overflow`` [N] the saturated registers of each case (16-bit count). The RTL testbench compares
every port, so a mismatch names the first register that differs.

Inputs are crops of real textures (scikit-image), the first of every set a flat image with one
bright square (its corners, edges and flat parts), so every set holds the cases that matter.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fixedpoint import Format
from vectors.format import VectorError
from vectors.stages.base import COUNT16, U8, PortSpec, Stage
from vectors.stages.warp import textured_sources

from .contract import HarrisError, response_lsb_exp, sum_shift
from .model import harris_datapath


#: this stage keeps its committed sets in its own folder (vectors.golden reads it)
GOLDEN_DIR = Path(__file__).resolve().parent / "golden"
GOLDEN = [
    {"name": "harris_default", "cases": 4, "seed": 901},
    {"name": "harris_narrow", "cases": 4, "seed": 902,
     "overrides": {"harris": {"grad_bits": 8, "sum_bits": 16, "response_bits": 20, "response_shift": 4,
                              "rounding": "HALF_UP", "block_size": 3}}},
]


class HarrisStage(Stage):
    name = "harris"
    section = "harris"
    description = "Harris corner response: Sobel derivatives, structure-tensor box sums, det - k trace²"

    def port_specs(self, cfg):
        g, s, r = Format(cfg.grad_bits, 0), Format(cfg.sum_bits, 0), Format(cfg.response_bits, 0)
        return [PortSpec("image", "in", U8), PortSpec("gx", "out", g), PortSpec("gy", "out", g),
                PortSpec("A", "out", s), PortSpec("B", "out", s), PortSpec("C", "out", s),
                PortSpec("response", "out", r), PortSpec("overflow", "out", COUNT16)]

    def input_shapes(self, cfg):
        return {"image": ("S", "S")}

    def random_inputs(self, cfg, cases, rng):
        S = cfg.vector_size
        img = textured_sources(rng, cases, S).astype(np.int64)
        q = S // 4
        img[0] = 20
        img[0, q:S - q, q:S - q] = 230
        return {"image": img}

    def run(self, cfg, inputs):
        imgs = inputs["image"].astype(np.uint8)
        names = ("gx", "gy", "A", "B", "C", "response")
        out = {n: np.empty(imgs.shape, np.int64) for n in names}
        per_case = np.zeros(imgs.shape[0], np.int64)
        total = {"gradient": 0, "sum": 0, "response": 0}
        for k, img in enumerate(imgs):
            try:
                d = harris_datapath(img, cfg)
            except HarrisError as exc:
                raise VectorError(f"stage harris: {exc}") from None
            for n in names:
                out[n][k] = d[n]
            ov = d["status"]["overflow"]
            per_case[k] = min(sum(ov.values()), COUNT16.max_raw)
            for key in total:
                total[key] += ov[key]
        out["overflow"] = per_case
        return out, {"overflow": total, "sum_shift": sum_shift(cfg), "lsb_exp": response_lsb_exp(cfg)}


STAGE = HarrisStage()
