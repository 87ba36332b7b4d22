"""The FFT map matcher as a vector stage (``visinav vectors emit fft_match``).

Ports (N cases; M = ``fft_match.fft.vector_size``, T = ``fft_match.vector_template_size``,
K = M - T + 1), outputs in datapath order so that ``check`` names the first block that differs:

=================  ===  ===========  ==================================================================
port               dir  shape        format / meaning
=================  ===  ===========  ==================================================================
template           in   [N, T, T]    u8.0
map                in   [N, M, M]    u8.0
map_mean           out  [N]          u8.0, mu_I removed from the map
map_re, map_im     out  [N, M, M]    map spectrum (``fft.output_format(2)``)
map_exponent       out  [N]          s8.0, its block exponent
box_sum            out  [N, K, K]    S, window sums of the mean-removed map
box_var            out  [N, K, K]    A_I = n Q - S**2 (omitted when wider than 48 bits)
template_mean      out  [N]          u8.0, mu_T
template_re/_im    out  [N, M, M]    template spectrum, ``template_exponent`` [N] s8.0
cross_re/_im       out  [N, M, M]    normalized cross power (``fft.input``), ``cross_shift`` [N] u8.0
corr_fft_re        out  [N, M, M]    real part of the inverse FFT, ``corr_fft_exponent`` [N] s8.0
corr               out  [N, K, K]    correlation in integer units (``corr_format``)
numerator          out  [N, K, K]    B = n C - r S (omitted when wider than 48 bits)
score              out  [N, K, K]    ``fft_match.score``
offset             out  [N, 2]       u16.0, (row, col) of the template's top-left corner at the peak
peak, second       out  [N]          ``fft_match.score``: the peak, and the best outside the exclusion
overflow           out  [N]          u32.0, overflows of all blocks in the case
=================  ===  ===========  ==================================================================

With ``fft_match.real_fft`` the spectra and the cross power are the half plane, bin-major
([N, M/2 + 1, M], element [k, r] bin (r, k); :mod:`hdl_models.fft_real`), and ``corr_fft_re`` holds
the K rows the score reads ([N, K, M]).

Random cases: M x M crops of real images that ship with scikit-image (moon, camera, brick,
gravel), with the template cut from the map, given a gain, an offset and noise; every fourth case
pastes a flat patch into the map (its windows score 0) and every fifth takes the template from
another image (a weak, ambiguous peak).
"""

from __future__ import annotations

import numpy as np

from fixedpoint import Format
from hdl_models.fft_match import box_var_format, corr_format, fft_match, numerator_format

from .base import U8, PortSpec, Stage

S8 = Format(8, 0)
OFFSET_FMT = Format(16, 0, signed=False)
OVERFLOW_FMT = Format(32, 0, signed=False)
IMAGES = ("moon", "camera", "brick", "gravel")


def _box_sum_format(cfg) -> Format:
    n = cfg.template_size ** 2
    return Format((n * 255).bit_length() + 1, 0)


def _storage(fmt: Format) -> Format | None:
    """The port format of an intermediate, or None when it is wider than a port may be (48 bits)."""
    return Format(fmt.word, fmt.frac, fmt.signed) if fmt.word <= 48 else None


class FFTMatchStage(Stage):
    name = "fft_match"
    section = "fft_match"
    description = "FFT map matcher: zero-mean normalized cross-correlation and its peak"

    def config(self, design):
        return design.fft_match.for_vectors()

    def port_specs(self, cfg):
        spec = cfg.fft.output_format(2)
        specs = [PortSpec("template", "in", U8), PortSpec("map", "in", U8),
                 PortSpec("map_mean", "out", U8), PortSpec("map_re", "out", spec), PortSpec("map_im", "out", spec),
                 PortSpec("map_exponent", "out", S8), PortSpec("box_sum", "out", _box_sum_format(cfg))]
        bv = _storage(box_var_format(cfg))
        if bv is not None:
            specs.append(PortSpec("box_var", "out", bv))
        specs += [PortSpec("template_mean", "out", U8), PortSpec("template_re", "out", spec),
                  PortSpec("template_im", "out", spec), PortSpec("template_exponent", "out", S8),
                  PortSpec("cross_re", "out", cfg.fft.input), PortSpec("cross_im", "out", cfg.fft.input),
                  PortSpec("cross_shift", "out", U8), PortSpec("corr_fft_re", "out", spec),
                  PortSpec("corr_fft_exponent", "out", S8), PortSpec("corr", "out", corr_format(cfg))]
        nf = _storage(numerator_format(cfg))
        if nf is not None:
            specs.append(PortSpec("numerator", "out", nf))
        specs += [PortSpec("score", "out", cfg.score), PortSpec("offset", "out", OFFSET_FMT),
                  PortSpec("peak", "out", cfg.score), PortSpec("second", "out", cfg.score),
                  PortSpec("overflow", "out", OVERFLOW_FMT)]
        return specs

    def input_shapes(self, cfg):
        return {"template": (cfg.template_size, cfg.template_size), "map": (cfg.map_size, cfg.map_size)}

    def random_inputs(self, cfg, cases, rng):
        import skimage.data as data

        M, T = cfg.map_size, cfg.template_size
        imgs = [getattr(data, name)() for name in IMAGES]
        tpl = np.zeros((cases, T, T), np.int64)
        mps = np.zeros((cases, M, M), np.int64)
        for c in range(cases):
            img = imgs[c % len(imgs)]
            reps = -(-M // min(img.shape))  # tile small images up to the map size
            big = np.tile(img, (reps, reps)) if reps > 1 else img
            y0, x0 = (int(v) for v in rng.integers(0, big.shape[0] - M + 1, 2))
            mp = big[y0:y0 + M, x0:x0 + M].astype(np.int64)
            if c % 4 == 3 and M >= 2 * T:  # a flat patch: windows inside it have zero variance
                py, px = (int(v) for v in rng.integers(0, M - T - T // 2 + 1, 2))
                mp[py:py + T + T // 2, px:px + T + T // 2] = int(rng.integers(0, 256))
            src = imgs[(c + 1) % len(imgs)] if c % 5 == 4 else mp
            for _ in range(100):
                ty, tx = (int(v) for v in rng.integers(0, min(src.shape) - T + 1, 2))
                cut = src[ty:ty + T, tx:tx + T].astype(np.float64)
                if cut.std() > 8:
                    break
            g = rng.uniform(0.8, 1.2)
            o = rng.uniform(-20, 20)
            t = np.clip(np.round(cut * g + o + rng.normal(0, 3, cut.shape)), 0, 255).astype(np.int64)
            if t.max() == t.min():
                t[0, 0] = (t[0, 0] + 1) % 256
            tpl[c] = t
            mps[c] = mp
        return {"template": tpl, "map": mps}

    def run(self, cfg, inputs):
        tp, mp = inputs["template"], inputs["map"]
        n = tp.shape[0]
        names = [s.name for s in self.port_specs(cfg) if s.dir == "out"]
        out = {k: [] for k in names}
        totals = {}
        for c in range(n):
            r = fft_match(tp[c], mp[c], cfg, trace=True)
            t = r.trace
            vals = {"map_mean": t["map_mean"], "map_re": t["map_re"], "map_im": t["map_im"],
                    "map_exponent": t["map_exponent"], "box_sum": t["box_sum"], "box_var": t["box_var"],
                    "template_mean": t["template_mean"], "template_re": t["template_re"],
                    "template_im": t["template_im"], "template_exponent": t["template_exponent"],
                    "cross_re": t["cross_re"], "cross_im": t["cross_im"], "cross_shift": t["cross_shift"],
                    "corr_fft_re": t["corr_re"], "corr_fft_exponent": t["corr_fft_exponent"], "corr": t["corr"],
                    "numerator": t["numerator"], "score": r.score, "offset": np.array(r.offset, np.int64),
                    "peak": r.peak, "second": r.second,
                    "overflow": min(sum(r.status["overflow"].values()), OVERFLOW_FMT.max_raw)}
            for k in names:
                out[k].append(np.asarray(vals[k], dtype=np.int64))
            for k, v in r.status["overflow"].items():
                totals[k] = totals.get(k, 0) + int(v)
        arrays = {k: np.stack(v) for k, v in out.items()}
        return arrays, {"overflow": totals}


STAGE = FFTMatchStage()

#: committed regression sets (vectors/golden/): the default design
GOLDEN = [
    {"name": "fft_match_default", "cases": 2, "seed": 301},
]
