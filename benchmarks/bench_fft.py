"""Speed of the bit-accurate FFT and FFT matcher against their float peers, same run.

* fixed 2-D FFT, 1024 x 1024, 16-bit data and twiddles (block floating point, HALF_EVEN) and the
  default design (18-bit), against ``numpy.fft.fft2`` of the same data (complex128);
* the real-signal 2-D FFT of ``fft_match.real_fft`` (:mod:`hdl_models.fft_real`): ``rfft2`` of a real
  1024 x 1024 frame against ``numpy.fft.rfft2``, and ``irfft2`` of its half plane against
  ``numpy.fft.irfft2`` (float64);
* fixed ``fft_match`` of a 128 x 128 template in a 1024 x 1024 map (default design), against the
  same match done with numpy float FFTs (``frontend.fft_match_ref``) and against
  ``cv2.matchTemplate(TM_CCOEFF_NORMED)``; also the per-template cost with a stored map spectrum (the
  OpenCV-peer rows of issue 17, with one thread each too, are ``bench_peers.py``).

Targets (2-core machine): the bit-accurate 2-D FFT at least as fast as numpy.fft.fft2, the
bit-accurate match within 1.5x of the numpy float match. The two cores are shared with other
work, so every figure is the best of several runs, ours and its peers called in turn.
``--quick``: 256 x 256 (64 x 64 template).
"""

from __future__ import annotations

import numpy as np

try:
    from benchmarks.common import best_of_turns, markdown_table, row
except ImportError:  # run as a script from benchmarks/
    from common import best_of_turns, markdown_table, row

from fixedpoint import Format
from hdl_models.fft import FFTConfig, fft2
from hdl_models.fft_config import FFTMatchConfig
from hdl_models.fft_real import irfft2, rfft2


def run(quick: bool = False) -> list[dict]:
    import cv2

    from frontend import fft_match_ref
    from frontend.fft_stats import gaussian_input, match_cases
    from hdl_models import fft_match as fixed_match

    n = 256 if quick else 1024
    t = 64 if quick else 128
    repeat = 5 if quick else 7
    rows = []
    rng = np.random.default_rng(0)
    for label, cfg in (("16-bit BFP", FFTConfig(size=n, input=Format(16, 15), twiddle_width=16, transpose_width=16)),
                       ("default design (18-bit BFP)", FFTConfig(size=n))):
        re, im = gaussian_input(cfg, (n, n), rng)
        fft2(re, im, cfg)  # compile / warm up
        x = (re + 1j * im) * 2.0 ** -cfg.input.frac
        ours, peer = best_of_turns([lambda: fft2(re, im, cfg), lambda: np.fft.fft2(x)], repeat)
        rows.append(row(f"fft2 {n}x{n} {label}", ours, "s", "numpy.fft.fft2 (complex128)", peer,
                        target="<= 1x numpy", note="bit-accurate, overflow/exponent reported"))
    # the real-signal datapath (fft_match.real_fft) on a real frame, and back from its half plane
    cfg = FFTConfig(size=n)
    x, _ = gaussian_input(cfg, (n, n), rng)
    half = rfft2(x, cfg)  # compile / warm up
    xf = x * 2.0 ** -cfg.input.frac
    ours, peer = best_of_turns([lambda: rfft2(x, cfg), lambda: np.fft.rfft2(xf)], repeat)
    rows.append(row(f"rfft2 {n}x{n} default design (real input, half spectrum)", ours, "s",
                    "numpy.fft.rfft2 (float64)", peer, target="<= 1x numpy",
                    note="fft_real: two real rows per frame, N/2 + 1 bins"))
    hr, hi = (np.clip(a, cfg.input.min_raw, cfg.input.max_raw) for a in (half.re, half.im))
    irfft2(hr, hi, cfg)
    hf = (hr + 1j * hi).T * 2.0 ** -cfg.input.frac
    ours, peer = best_of_turns([lambda: irfft2(hr, hi, cfg), lambda: np.fft.irfft2(hf, s=(n, n))], repeat)
    rows.append(row(f"irfft2 {n}x{n} default design (half spectrum to real rows)", ours, "s",
                    "numpy.fft.irfft2 (float64)", peer, target="<= 1x numpy",
                    note="fft_real: two Hermitian rows per frame"))

    cfg = FFTMatchConfig(template_size=t, fft=FFTConfig(size=n))
    tp, mp, truth, _ = match_cases(cfg, 1, seed=1, images=("moon",))[0]
    fixed_match.fft_match(tp, mp, cfg)
    fft_match_ref.fft_match(tp, mp, cfg)
    ours, flt, cvt = best_of_turns([lambda: fixed_match.fft_match(tp, mp, cfg),
                                    lambda: fft_match_ref.fft_match(tp, mp, cfg),
                                    lambda: cv2.matchTemplate(mp, tp, cv2.TM_CCOEFF_NORMED)], repeat)
    same = fixed_match.fft_match(tp, mp, cfg).offset == fft_match_ref.fft_match(tp, mp, cfg).offset
    rows.append(row(f"fft_match {t}x{t} in {n}x{n}", ours, "s", "same match, numpy float FFTs", flt,
                    target="<= 1.5x numpy match", note=f"same peak as float: {same}"))
    rows.append(row(f"fft_match {t}x{t} in {n}x{n}", ours, "s", "cv2.matchTemplate TM_CCOEFF_NORMED", cvt,
                    note="OpenCV: float32, optimized real DFTs, 2 threads"))
    ms_fixed = fixed_match.map_spectrum(mp, cfg)
    ms_float = fft_match_ref.map_spectrum(mp, cfg)
    ours, flt = best_of_turns([lambda: fixed_match.fft_match(tp, mp, cfg, ms_fixed),
                               lambda: fft_match_ref.fft_match(tp, mp, cfg, ms_float)], repeat)
    rows.append(row(f"fft_match {t}x{t} in {n}x{n}, stored map spectrum", ours, "s",
                    "same, numpy float FFTs", flt, target="<= 1.5x numpy match"))
    return rows


if __name__ == "__main__":
    import sys

    print(markdown_table(run(quick="--quick" in sys.argv)))
