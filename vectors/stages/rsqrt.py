"""The reciprocal-square-root unit as a vector stage: ``x`` -> ``(y, k)`` with
1/sqrt(x) ~= y 2**-(F + k) (:mod:`hdl_models.units.rsqrt`, x_frac = 0, what ncc_engine asks of it).

Configuration: the ``[ncc]`` section; its ``rsqrt`` unit (either ``algorithm``) and, through
``template_size``, the input width XW of the correlator's denominators (``exact_bits(T*T)``: 34
bits for 21 x 21), which is ``rtl/ncc_rsqrt.v``'s XW. Ports: ``x`` [N, L] uXW.0; ``y`` [N, L]
u(F+2).0; ``k`` [N, L] s8.0. Random cases hold every power of two below 2**XW with its neighbours
and the largest value, the rest of random widths; no zero (the unit gives (0, 0) for it, but the
engine never asks: it passes max(den, 1)). NEWTON sets replay through ``tb/tb_ncc_rsqrt.v``
(``visinav vectors replay``).
"""

from __future__ import annotations

import numpy as np

from fixedpoint import Format

from .base import PortSpec, Stage

#: values per case of generated sets
LENGTH = 256
K_FMT = Format(8, 0)


def input_bits(cfg) -> int:
    """XW: bits of the correlator's denominators at the design's template size."""
    from hdl_models.contracts.ncc import exact_bits

    return exact_bits(cfg.template_size * cfg.template_size)["den"][1]


class RsqrtStage(Stage):
    name = "rsqrt"
    section = "ncc"
    description = "the reciprocal-square-root unit alone (ncc.rsqrt, NEWTON or DIGIT_RECURRENCE)"

    def port_specs(self, cfg):
        return [PortSpec("x", "in", Format(input_bits(cfg), 0, signed=False)),
                PortSpec("y", "out", Format(cfg.rsqrt.frac + 2, 0, signed=False)), PortSpec("k", "out", K_FMT)]

    def input_shapes(self, cfg):
        return {"x": ("L",)}

    def random_inputs(self, cfg, cases, rng):
        xw = input_bits(cfg)
        edge = sorted({1, 2, 3, (1 << xw) - 1} | {v for p in range(1, xw) for v in ((1 << p) - 1, 1 << p, (1 << p) + 1)})
        x = np.empty((cases, LENGTH), np.int64)
        for c in range(cases):
            widths = rng.integers(1, xw + 1, LENGTH)
            x[c] = [int(rng.integers(1 << (int(b) - 1), 1 << int(b), dtype=np.int64)) for b in widths]
            x[c, :len(edge)] = edge[:LENGTH]
        return {"x": x}

    def run(self, cfg, inputs):
        from hdl_models.units.rsqrt import rsqrt

        y, k = rsqrt(inputs["x"], 0, cfg.rsqrt)
        return {"y": y, "k": k}, {}


STAGE = RsqrtStage()

#: the committed golden sets of this stage (:mod:`vectors.golden`): the default unit, its digit
#: recurrence, and a narrow two-step NEWTON unit with another rounding
GOLDEN = [
    {"name": "rsqrt_newton", "cases": 2, "seed": 501},
    {"name": "rsqrt_digit_recurrence", "cases": 2, "seed": 502,
     "overrides": {"ncc": {"rsqrt": {"algorithm": "DIGIT_RECURRENCE"}}}},
    {"name": "rsqrt_newton_narrow", "cases": 2, "seed": 503,
     "overrides": {"ncc": {"rsqrt": {"lut_bits": 6, "newton_steps": 2, "frac": 16, "rounding": "HALF_EVEN"}}}},
]
