"""The register requantizer as a vector stage: ``x`` in ``src`` -> ``y`` in ``dst``.

Ports: ``x`` [N, L] in ``requantizer.src``; ``y`` [N, L] in ``requantizer.dst``; ``overflow`` [N]
u16, the saturations/wraps of each case (the hardware's sticky overflow flag, counted).
Random cases spread values over the whole source range, with the edges, exact ties of the
dropped LSBs, and values beyond the destination range all present.
"""

from __future__ import annotations

import numpy as np

import fixedpoint as fp
from fixedpoint import Format

from .base import PortSpec, Stage

OVERFLOW_FMT = Format(16, 0, signed=False)


class RequantizeStage(Stage):
    name = "requantize"
    section = "requantizer"
    description = "rounding/saturating register requantizer (src -> dst format)"

    def port_specs(self, cfg):
        return [PortSpec("x", "in", cfg.src), PortSpec("y", "out", cfg.dst),
                PortSpec("overflow", "out", OVERFLOW_FMT)]

    def input_shapes(self, cfg):
        return {"x": ("L",)}

    def random_inputs(self, cfg, cases, rng):
        src, dst = cfg.src, cfg.dst
        n = cfg.length
        lo, hi = src.min_raw, src.max_raw
        x = rng.integers(lo, hi, size=(cases, n), endpoint=True, dtype=np.int64)
        shift = src.frac - dst.frac
        # half of each case in and just beyond the destination's range, where rounding and
        # overflow decide; the rest spread over the whole source range
        k = n // 2
        if k:
            span = (dst.max_raw + 2) * (2 ** max(shift, 0))
            center = rng.integers(-span, span, size=(cases, k), endpoint=True)
            x[:, :k] = np.clip(center, lo, hi)
        # exact ties of the dropped bits, and the range edges
        if shift > 0 and n >= 8:
            base = rng.integers(lo >> shift, (hi >> shift), size=(cases, 2), endpoint=False)
            x[:, k:k + 2] = np.clip((base << shift) + (1 << (shift - 1)), lo, hi)
        edges = np.array([lo, hi, 0, min(hi, 1), max(lo, -1)])[: max(0, n - k - 2)]
        x[:, n - len(edges):] = edges
        return {"x": x}

    def run(self, cfg, inputs):
        x = inputs["x"]
        y = np.empty_like(x)
        per_case = np.zeros(x.shape[0], dtype=np.int64)
        counter = fp.OverflowCounter()
        for c in range(x.shape[0]):
            case = fp.OverflowCounter()
            y[c] = fp.requantize(x[c], cfg.src, cfg.dst, cfg.rounding, cfg.overflow, counter=case, name="y")
            per_case[c] = min(case["y"], OVERFLOW_FMT.max_raw)
            counter.add("y", case["y"])
        return {"y": y, "overflow": per_case}, {"overflow": counter.as_dict()}


STAGE = RequantizeStage()


def _golden() -> list:
    sets = [{"name": f"requantize_{rnd.lower()}_{ovf.lower()}", "cases": 4, "seed": 101,
             "overrides": {"requantizer": {"rounding": rnd, "overflow": ovf}}}
            for rnd in ("TRUNCATE", "HALF_UP", "HALF_EVEN", "HALF_AWAY") for ovf in ("WRAP", "SATURATE")]
    sets.append({"name": "requantize_unsigned", "cases": 4, "seed": 102,
                 "overrides": {"requantizer": {"src": "u12.3", "dst": "u8.0", "rounding": "HALF_EVEN"}}})
    sets.append({"name": "requantize_left_shift", "cases": 4, "seed": 103,
                 "overrides": {"requantizer": {"src": "s10.2", "dst": "s12.6", "overflow": "WRAP"}}})
    return sets


#: the committed golden sets of this stage (:mod:`vectors.golden`)
GOLDEN = _golden()
