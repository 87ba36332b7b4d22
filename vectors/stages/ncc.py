"""The NCC correlator as a vector stage: ``template`` and ``window`` in, scores and peak out.

Ports (contract 2 of docs/architecture.md, first axis the case; T, W the template and window sides, at most
``ncc.template_size`` and ``ncc.window_size``; R = W - T + 1):

- in  ``template`` [N, T, T] u8.0, ``window`` [N, W, W] u8.0.
- out ``score`` [N, R, R] in ``ncc.score_fmt``: zero-mean NCC (OpenCV's TM_CCOEFF_NORMED) of the
  template at each position of the window (top-left corner); a flat window scores 0.
- out ``peak`` [N, 2] (row, col) of the integer peak; ``subpixel`` [N, 2] in
  ``ncc.subpixel_fmt``: (d_row, d_col) of the true peak from ``peak``, px; ``peak_score`` [N].
- out, the exact intermediates of the datapath, for debugging an implementation stage by stage:
  ``sum_t``, ``sum_tt``, ``den_t`` [N] (template sum, sum of squares, n sum t^2 - (sum t)^2) and
  ``sum_w``, ``sum_ww``, ``sum_tw``, ``num``, ``den_w`` [N, R, R] (window box sums, the MAC
  array's sum t*w, numerator n sum tw - sum t sum w, window denominator), in the exact unsigned
  (signed for ``num``) integer formats of a ``ncc.template_size`` template.
- out ``flat`` [N] u16.0: flat-window positions of the case (they score 0).

Seeded random cases: each window is a crop of a real scikit-image texture; the template is cut
from the window around a random position, displaced by a random subpixel shift (bilinear), with
a random gain and offset and sensor noise; every 8th case has a flat band across its window
(flat-window positions), every 16th a flat template (all scores 0).
"""

from __future__ import annotations

import numpy as np

from fixedpoint import Format
from hdl_models.ncc import NCCError, exact_bits, ncc

from ..format import VectorError
from .base import COUNT16, U8, PortSpec, Stage
from .warp import textured_sources



def _shifted(img: np.ndarray, p: np.ndarray, size: int) -> np.ndarray:
    """float64 [size, size]: img bilinear-sampled at (row + p[0], col + p[1]) (numpy, exact IEEE).

    Written in plain float64 numpy, not with an OpenCV warp, so that a seed gives the same bytes
    on every machine (golden sets regenerate bit for bit).
    """
    a = img.astype(np.float64)
    r = np.arange(size) + p[0]
    c = np.arange(size) + p[1]
    r0 = np.clip(np.floor(r).astype(np.int64), 0, img.shape[0] - 2)
    c0 = np.clip(np.floor(c).astype(np.int64), 0, img.shape[1] - 2)
    fr = (r - r0)[:, None]
    fc = (c - c0)[None, :]
    top = a[r0][:, c0] * (1 - fc) + a[r0][:, c0 + 1] * fc
    bot = a[r0 + 1][:, c0] * (1 - fc) + a[r0 + 1][:, c0 + 1] * fc
    return top * (1 - fr) + bot * fr


def random_ncc_cases(rng: np.random.Generator, cases: int, template: int, window: int,
                     noise: float = 2.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Seeded templates [N, T, T], windows [N, W, W] (uint8) and the true template positions.

    The template is the window resampled (bilinear) at a random real position p = (row, col) of
    its top-left corner, times a gain in [0.8, 1.2], plus an offset in [-20, 20] and Gaussian
    noise of ``noise`` grey levels; the returned positions are those p (float64 [N, 2]).
    """
    windows = textured_sources(rng, cases, window)
    templates = np.empty((cases, template, template), np.uint8)
    truth = np.empty((cases, 2))
    r = window - template
    for k in range(cases):
        p = rng.uniform(0.0, r, 2) if r > 0 else np.zeros(2)
        truth[k] = p
        t = _shifted(windows[k], p, template)
        t = t * rng.uniform(0.8, 1.2) + rng.uniform(-20, 20) + rng.normal(0.0, noise, t.shape)
        templates[k] = np.clip(np.round(t), 0, 255).astype(np.uint8)
    return templates, windows, truth


#: The committed regression sets of this stage (vectors/golden/<name>), see vectors.golden.
GOLDEN = [
    {"name": "ncc_default", "cases": 2, "seed": 401},
    {"name": "ncc_small_quadratic", "cases": 16, "seed": 402,
     "overrides": {"ncc": {"template_size": 9, "window_size": 24}}},
    {"name": "ncc_small_parabola", "cases": 16, "seed": 403,
     "overrides": {"ncc": {"template_size": 9, "window_size": 24, "subpixel": "PARABOLA"}}},
]


class NCCStage(Stage):
    name = "ncc"
    section = "ncc"
    description = "zero-mean normalized cross-correlation, integer peak and subpixel fit"

    @staticmethod
    def _exact(cfg, key):
        signed, bits = exact_bits(cfg.template_size ** 2)[key]
        return Format(bits, 0, signed)

    def port_specs(self, cfg):
        s, sq, den, num = (self._exact(cfg, k) for k in ("sum", "sum_sq", "den", "num"))
        return [PortSpec("template", "in", U8), PortSpec("window", "in", U8),
                PortSpec("score", "out", cfg.score_fmt), PortSpec("peak", "out", cfg.peak_fmt),
                PortSpec("subpixel", "out", cfg.subpixel_fmt), PortSpec("peak_score", "out", cfg.score_fmt),
                PortSpec("sum_t", "out", s), PortSpec("sum_tt", "out", sq), PortSpec("den_t", "out", den),
                PortSpec("sum_w", "out", s), PortSpec("sum_ww", "out", sq), PortSpec("sum_tw", "out", sq),
                PortSpec("num", "out", num), PortSpec("den_w", "out", den),
                PortSpec("flat", "out", COUNT16)]

    def random_inputs(self, cfg, cases, rng):
        T, W = cfg.template_size, cfg.window_size
        t, w, _ = random_ncc_cases(rng, cases, T, W)
        for k in range(cases):
            if k % 8 == 7:  # a flat band: the positions inside it are flat windows
                r0 = int(rng.integers(0, W - min(W, T + 2) + 1))
                w[k, r0:r0 + T + 2, :] = int(rng.integers(0, 256))
            if k % 16 == 15:
                t[k] = int(rng.integers(0, 256))
        return {"template": t.astype(np.int64), "window": w.astype(np.int64)}

    def validate_inputs(self, cfg, inputs):
        out = super().validate_inputs(cfg, inputs)
        t, w = out["template"], out["window"]
        if t.ndim != 3 or t.shape[1] != t.shape[2]:
            raise VectorError(f"stage ncc: input template must be [N, T, T], got shape {list(t.shape)}")
        if w.ndim != 3 or w.shape[1] != w.shape[2]:
            raise VectorError(f"stage ncc: input window must be [N, W, W], got shape {list(w.shape)}")
        if t.shape[1] > w.shape[1]:
            raise VectorError(f"stage ncc: template {t.shape[1]}x{t.shape[1]} is larger than its window "
                              f"{w.shape[1]}x{w.shape[1]}")
        if t.shape[1] > cfg.template_size or w.shape[1] > cfg.window_size:
            raise VectorError(f"stage ncc: template {t.shape[1]} / window {w.shape[1]} px exceed the design's "
                              f"ncc.template_size {cfg.template_size} / ncc.window_size {cfg.window_size}")
        return out

    def run(self, cfg, inputs):
        try:
            res = ncc(inputs["template"].astype(np.uint8), inputs["window"].astype(np.uint8), cfg, keep_sums=True)
        except NCCError as exc:
            raise VectorError(f"stage ncc: {exc}") from None
        outputs = {"score": res.score, "peak": res.peak, "subpixel": res.subpixel, "peak_score": res.peak_score,
                   **res.sums, "flat": np.minimum(res.per_case["flat_windows"], COUNT16.max_raw)}
        status = {"overflow": res.status["overflow"],
                  **{k: v for k, v in res.status.items() if k != "overflow"}}
        return outputs, status


STAGE = NCCStage()
