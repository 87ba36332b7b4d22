"""The 2-D fixed-point FFT core as a vector stage (``visinav vectors emit fft2``).

Ports (N cases, R = C = ``fft.vector_size``), in datapath order so that ``check`` names the first
block that differs:

==============  ===  ====================  =========================================================
port            dir  shape                 format / meaning
==============  ===  ====================  =========================================================
in_re, in_im    in   [N, R, C]             ``fft.input``
twiddle_re/_im  out  [N, C/2]              the ROM, s{t}.{t-1}, the same in every case (for $readmemh)
row_re, row_im  out  [N, R, C]             row-pass output (pass-1 format), natural order
row_exponent    out  [N, R]                s8.0, block exponent of every row (0 unless BFP)
col_in_re/_im   out  [N, C, R]             column-pass input U[c, r]: transpose memory read aligned
col_exponent    out  [N, C]                s8.0, block exponent of every column transform
out_re, out_im  out  [N, R, C]             ``fft.output_format(2)``, natural order
exponent        out  [N]                   s8.0: X ~= (out_re + j out_im) 2**-frac 2**exponent,
                                           X = numpy.fft.fft2 of the inputs' values
overflow        out  [N]                   u32.0, overflows counted in the case (OVFLO = nonzero)
==============  ===  ====================  =========================================================

Vectors run at ``fft.vector_size`` (default 64): the configuration in the manifest is the one used,
with ``size = vector_size``. Random cases cycle through complex Gaussian noise at -6 dBFS, real
Gaussian noise, a crop of a real image (``skimage.data.moon``), a full-scale complex tone (one
bin), uniform full-range samples (what overflows a scaled schedule) and the negative extreme.
"""

from __future__ import annotations

import numpy as np

from fixedpoint import Format
from hdl_models.fft import fft2, twiddle_rom

from .base import PortSpec, Stage

EXPONENT_FMT = Format(8, 0)
OVERFLOW_FMT = Format(32, 0, signed=False)
KINDS = ("gauss_complex", "gauss_real", "image", "tone", "uniform", "extreme")


class FFT2Stage(Stage):
    name = "fft2"
    section = "fft"
    description = "2-D fixed-point FFT core (row pass, transpose memory, column pass)"

    def config(self, design):
        return design.fft.for_vectors("fft")

    def port_specs(self, cfg):
        i, p1, t, o = cfg.input, cfg.pass1_format(), cfg.transpose_format(), cfg.output_format(2)
        tw = cfg.twiddle_format
        return [PortSpec("in_re", "in", i), PortSpec("in_im", "in", i),
                PortSpec("twiddle_re", "out", tw), PortSpec("twiddle_im", "out", tw),
                PortSpec("row_re", "out", p1), PortSpec("row_im", "out", p1),
                PortSpec("row_exponent", "out", EXPONENT_FMT),
                PortSpec("col_in_re", "out", t), PortSpec("col_in_im", "out", t),
                PortSpec("col_exponent", "out", EXPONENT_FMT),
                PortSpec("out_re", "out", o), PortSpec("out_im", "out", o),
                PortSpec("exponent", "out", EXPONENT_FMT), PortSpec("overflow", "out", OVERFLOW_FMT)]

    def input_shapes(self, cfg):
        return {"in_re": (cfg.size, cfg.size), "in_im": (cfg.size, cfg.size)}

    def random_inputs(self, cfg, cases, rng):
        n = cfg.size
        lo, hi = cfg.input.min_raw, cfg.input.max_raw
        fs = hi + 1
        re = np.zeros((cases, n, n), np.int64)
        im = np.zeros((cases, n, n), np.int64)
        for c in range(cases):
            kind = KINDS[c % len(KINDS)]
            if kind in ("gauss_complex", "gauss_real"):
                re[c] = np.round(rng.standard_normal((n, n)) * fs / 6)
                if kind == "gauss_complex":
                    im[c] = np.round(rng.standard_normal((n, n)) * fs / 6)
            elif kind == "image":
                from skimage.data import moon

                img = moon()
                y, x = (int(v) for v in rng.integers(0, img.shape[0] - n + 1, 2)) if n <= img.shape[0] else (0, 0)
                crop = np.resize(img[y:y + n, x:x + n].astype(np.float64), (n, n))
                re[c] = np.round((crop - 128.0) / 128.0 * fs * 0.9)
            elif kind == "tone":
                k1, k2 = (int(v) for v in rng.integers(0, n, 2))
                r, col = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
                ph = 2 * np.pi * (k1 * r + k2 * col) / n
                re[c] = np.round(0.95 * fs * np.cos(ph) + rng.normal(0, 2, (n, n)))
                im[c] = np.round(0.95 * fs * np.sin(ph) + rng.normal(0, 2, (n, n)))
            elif kind == "uniform":
                re[c] = rng.integers(lo, hi, (n, n), endpoint=True)
                im[c] = rng.integers(lo, hi, (n, n), endpoint=True)
            else:
                re[c] = lo
                im[c, ::2] = lo
                im[c, 1::2] = hi
        return {"in_re": np.clip(re, lo, hi), "in_im": np.clip(im, lo, hi)}

    def run(self, cfg, inputs):
        res = fft2(inputs["in_re"], inputs["in_im"], cfg, trace=True)
        cases = inputs["in_re"].shape[0]
        c, s = twiddle_rom(cfg)
        t = res.trace
        out = {"twiddle_re": np.tile(c, (cases, 1)), "twiddle_im": np.tile(s, (cases, 1)),
               "row_re": t["row_re"], "row_im": t["row_im"], "row_exponent": res.row_exponent,
               "col_in_re": t["col_in_re"], "col_in_im": t["col_in_im"], "col_exponent": res.col_exponent,
               "out_re": res.re, "out_im": res.im, "exponent": res.exponent,
               "overflow": np.minimum(res.overflow, OVERFLOW_FMT.max_raw)}
        status = {"overflow": res.status["overflow"], "exponent": res.status["exponent"],
                  "overflowed_cases": int(np.count_nonzero(res.overflow))}
        return out, status


STAGE = FFT2Stage()

#: committed regression sets (vectors/golden/): the default design, and scaled arithmetic
GOLDEN = [
    {"name": "fft2_default", "cases": 2, "seed": 201},
    {"name": "fft2_unscaled", "cases": 2, "seed": 202, "overrides": {"fft": {"scaling": "UNSCALED"}}},
]
