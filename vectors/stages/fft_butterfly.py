"""One radix-2 butterfly of the FFT core as a vector stage (``visinav vectors emit fft_butterfly``).

The arithmetic primitive of :mod:`hdl_models.fft` alone - complex multiply by the twiddle, the
exact sums a +- W b, one rounding by F + shift bits, the overflow fit of the stage register and
the block-floating-point magnitude OR - one butterfly per case, for ``hdl_models/rtl/
fp_butterfly.v`` (replayed by ``tb/tb_butterfly.v``). Configuration: the ``[fft]`` section as is
(``size`` sets the twiddle ROM the cases draw from).

Ports (N cases; W_IN = ``fft.input.word``; W_OUT = W_IN, or W_IN + 2 - the register radix-2
stage 0 writes - when ``scaling = UNSCALED``; t = ``twiddle_width``):

==========================  ===  ===========  ==============================================================
port                        dir  format       meaning
==========================  ===  ===========  ==============================================================
a_re, a_im, b_re, b_im      in   ``input``    the butterfly's two operands (stage input registers)
w_re, w_im                  in   s{t}.{t-1}   twiddle ROM words C[k], S[k] = Q(cos 2 pi k/N), Q(-sin 2 pi k/N)
inverse                     in   u1.0         1: multiply by conj(W) (inverse transform)
shift                       in   u2.0         the stage's right shift k (schedule entry / BFP shift)
x_re, x_im, y_re, y_im      out  s{W_OUT}.f   x = fit(rho(a 2**F + W b, F + k)), y = the same with a - W b;
                                              f = input frac: value = raw 2**-f 2**k
overflow                    out  u3.0         out-of-range fits of the four outputs (0..4)
mag_or                      out  u{W_OUT-1}.0 OR of the outputs' one's-complement magnitudes (BFP detector)
==========================  ===  ===========  ==============================================================

The outputs come from the model's own stage loop (``fft_kernels.stage_checked`` on a two-point
block: one butterfly, every output fitted and counted - the path the core takes for every frame
that overflows, and bit-identical to the fast path elsewhere), with the multiplier operands from
the model's twiddle tables (``fft.twiddle_tables``, conjugated for the inverse); the bit-accurate
model has no single-butterfly function, so this is the smallest entry point that isolates one.

Random cases: twiddles drawn from the whole ROM, always including k = 0 (cos 0 saturates to
1 - 2**-(t-1)) and k = N/4 (-j, exact); operands full-range uniform, small Gaussian and the
extremes; the shift over the values the scaling mode uses (SCALED 0..3, block floating point
0..2, UNSCALED 0), so that scaled vectors overflow and exercise WRAP / SATURATE.
"""

from __future__ import annotations

import numpy as np

from fixedpoint import Format
from hdl_models import fft_kernels as K
from hdl_models.fft import twiddle_rom, twiddle_tables
from hdl_models.fft_config import FFTScaling, stage_widths

from ..format import VectorError
from .base import PortSpec, Stage

U1 = Format(1, 0, False)
U2 = Format(2, 0, False)
U3 = Format(3, 0, False)

#: The committed regression sets of this stage (vectors/golden/<name>), see vectors.golden.
GOLDEN = [
    {"name": "fft_butterfly_default", "cases": 256, "seed": 501},
    {"name": "fft_butterfly_scaled_wrap_truncate", "cases": 256, "seed": 502,
     "overrides": {"fft": {"scaling": "SCALED", "rounding": "TRUNCATE", "overflow": "WRAP"}}},
    {"name": "fft_butterfly_scaled_saturate_16", "cases": 256, "seed": 503,
     "overrides": {"fft": {"scaling": "SCALED", "input": "s16.15", "twiddle_width": 16, "size": 256}}},
    {"name": "fft_butterfly_unscaled_12", "cases": 256, "seed": 504,
     "overrides": {"fft": {"scaling": "UNSCALED", "input": "s12.11", "twiddle_width": 10, "size": 64,
                           "transpose_width": 12}}},
]


def widths(cfg) -> tuple[int, int]:
    """(W_IN, W_OUT) of the butterfly the vectors exercise: stage 0 of a pass on ``cfg.input``."""
    w = cfg.input.word
    return w, stage_widths(cfg.scaling, w, cfg.stages)[0]


def shift_range(cfg) -> int:
    """Largest stage shift of the scaling mode: SCALED 3, block floating point 2, UNSCALED 0."""
    return {FFTScaling.SCALED: 3, FFTScaling.BLOCK_FLOATING_POINT: 2, FFTScaling.UNSCALED: 0}[cfg.scaling]


class FFTButterflyStage(Stage):
    name = "fft_butterfly"
    section = "fft"
    description = "one radix-2 FFT butterfly: twiddle multiply, rounding, overflow fit, BFP magnitude"

    def port_specs(self, cfg):
        w_in, w_out = widths(cfg)
        fin = cfg.input
        fo = Format(w_out, fin.frac)
        tw = cfg.twiddle_format
        return [PortSpec("a_re", "in", fin), PortSpec("a_im", "in", fin),
                PortSpec("b_re", "in", fin), PortSpec("b_im", "in", fin),
                PortSpec("w_re", "in", tw), PortSpec("w_im", "in", tw),
                PortSpec("inverse", "in", U1), PortSpec("shift", "in", U2),
                PortSpec("x_re", "out", fo), PortSpec("x_im", "out", fo),
                PortSpec("y_re", "out", fo), PortSpec("y_im", "out", fo),
                PortSpec("overflow", "out", U3), PortSpec("mag_or", "out", Format(w_out - 1, 0, False))]

    def random_inputs(self, cfg, cases, rng):
        lo, hi = cfg.input.min_raw, cfg.input.max_raw
        ops = {}
        for name in ("a_re", "a_im", "b_re", "b_im"):
            x = rng.integers(lo, hi, size=cases, endpoint=True, dtype=np.int64)
            small = rng.random(cases) < 0.25
            x[small] = np.clip(np.round(rng.standard_normal(int(small.sum())) * (hi + 1) / 8), lo, hi).astype(np.int64)
            ext = rng.random(cases) < 0.06
            x[ext] = rng.choice(np.array([lo, hi, 0, -1], dtype=np.int64), int(ext.sum()))
            ops[name] = x
        half = cfg.size // 2
        k = rng.integers(0, half, size=cases, dtype=np.int64)
        k[: min(cases, 4)] = np.array([0, half // 2, 0, half // 2])[: min(cases, 4)]
        c, s = twiddle_rom(cfg)
        inverse = rng.integers(0, 2, size=cases, dtype=np.int64)
        inverse[: min(cases, 4)] = np.array([0, 0, 1, 1])[: min(cases, 4)]
        shift = rng.integers(0, shift_range(cfg) + 1, size=cases, dtype=np.int64)
        return {**ops, "w_re": c[k], "w_im": s[k], "inverse": inverse, "shift": shift}

    def validate_inputs(self, cfg, inputs):
        out = super().validate_inputs(cfg, inputs)
        c, s = twiddle_rom(cfg)
        for name, a in out.items():
            if a.ndim != 1:
                raise VectorError(f"stage fft_butterfly: input {name} must be [N], got shape {list(a.shape)}")
        # a twiddle pair must be a ROM entry of this core: the multiplier operands come from the ROM
        rom = {(int(x), int(y)): i for i, (x, y) in enumerate(zip(c, s))}
        for i, (x, y) in enumerate(zip(out["w_re"], out["w_im"])):
            if (int(x), int(y)) not in rom:
                raise VectorError(f"stage fft_butterfly: case {i}: (w_re, w_im) = ({int(x)}, {int(y)}) is not a "
                                  f"word of the {cfg.size}-point twiddle ROM (t = {cfg.twiddle_width})")
        if int(out["shift"].max(initial=0)) > shift_range(cfg):
            raise VectorError(f"stage fft_butterfly: shift above {shift_range(cfg)} cannot occur under "
                              f"scaling {cfg.scaling.name}")
        return out

    def run(self, cfg, inputs):
        w_in, w_out = widths(cfg)
        F = cfg.twiddle_width - 1
        m = cfg.stages
        c, s = twiddle_rom(cfg)
        index = {(int(x), int(y)): i for i, (x, y) in enumerate(zip(c, s))}
        # the multiplier's operands, as the model's stage loops use them: row m-1 of its tables
        # holds the twiddle of ROM index k at position k (conj(W) for the inverse)
        tables = {inv: twiddle_tables(cfg.size, cfg.twiddle_width, cfg.twiddle_rounding, bool(inv))
                  for inv in (0, 1)}
        n = inputs["a_re"].shape[0]
        out = {p: np.empty(n, np.int64) for p in ("x_re", "x_im", "y_re", "y_im", "overflow", "mag_or")}
        xr = np.empty(2, np.int64)
        xi = np.empty(2, np.int64)
        tr = np.empty(1, np.int64)
        ti = np.empty(1, np.int64)
        rnd, ovf = int(cfg.rounding), int(cfg.overflow)
        for i in range(n):
            kk = index[(int(inputs["w_re"][i]), int(inputs["w_im"][i]))]
            twr, twi, _ = tables[int(inputs["inverse"][i])]
            tr[0] = twr[m - 1][kk]
            ti[0] = twi[m - 1][kk]
            xr[0], xr[1] = inputs["a_re"][i], inputs["b_re"][i]
            xi[0], xi[1] = inputs["a_im"][i], inputs["b_im"][i]
            cnt, orm = K.stage_checked(xr, xi, 1, 1, tr, ti, F, F + int(inputs["shift"][i]), w_out, rnd, ovf)
            out["x_re"][i], out["y_re"][i] = xr[0], xr[1]
            out["x_im"][i], out["y_im"][i] = xi[0], xi[1]
            out["overflow"][i] = cnt
            out["mag_or"][i] = orm
        return out, {"overflow": {"butterfly": int(out["overflow"].sum())}, "w_in": w_in, "w_out": w_out}


STAGE = FFTButterflyStage()
