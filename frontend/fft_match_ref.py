"""Float reference of the FFT map matcher, with the signatures of :mod:`hdl_models.fft_match`.

``fft_match(template_u8, map_u8, cfg, map_spectrum=None)`` computes OpenCV's ``TM_CCOEFF_NORMED``
surface in float64 the same way the hardware does - zero-mean template, cross-correlation through
numpy FFTs of the M x M window (real transforms), normalization by the window's exact box sums, OpenCV's rule for
scores beyond 1, the contract's peak rule - and returns the same
:class:`~hdl_models.contracts.fft_match.FFTMatchResult` (float ``peak``/``second``/``score``,
``score_format = None``), so a pipeline reads ``offset``, ``peak_value`` and ``ambiguity``
identically from either implementation.
"""

from __future__ import annotations

import numpy as np

from hdl_models.contracts.fft_match import (FFTMatchConfig, FFTMatchResult, MapSpectrum, check_cfg, check_map,
                                            window_copy, match_inputs, peaks)

__all__ = ["map_spectrum", "fft_match"]


def _box(img: np.ndarray, t: int) -> np.ndarray:
    """Sums over every t x t window (valid placements) by an int64 integral image."""
    ii = np.zeros((img.shape[0] + 1, img.shape[1] + 1), np.int64)
    ii[1:, 1:] = img.cumsum(0).cumsum(1)
    return ii[t:, t:] - ii[:-t, t:] - ii[t:, :-t] + ii[:-t, :-t]


def map_spectrum(map_u8, cfg: FFTMatchConfig) -> MapSpectrum:
    """Float64 spectrum of the mean-removed map window and its exact window energies.

    ``box_sum`` holds sums of the map itself (int64) and ``box_var`` the exact n Q - S**2 (int64),
    so that flat windows are recognized exactly, as in the hardware.
    """
    cfg = check_cfg(cfg)
    return _map_spectrum(check_map(map_u8, cfg), cfg)


def _map_spectrum(I: np.ndarray, cfg: FFTMatchConfig) -> MapSpectrum:
    t = cfg.template_size
    n = t * t
    mean = float(I.mean())
    F = np.fft.fft2(I - mean)
    S = _box(I, t)
    Q = _box(I * I, t)
    A = n * Q - S * S
    status = {"overflow": {}, "exponent": {}, "flat_windows": int(np.count_nonzero(A == 0))}
    return MapSpectrum(F.real, F.imag, None, 0, mean, S, A, None, None, cfg, window_copy(I), status)


def fft_match(template_u8, map_u8, cfg: FFTMatchConfig, map_spectrum: MapSpectrum | None = None, *,
              trace: bool = False) -> FFTMatchResult:
    """Float64 FFT normalized cross-correlation (see :func:`hdl_models.fft_match.fft_match`)."""
    cfg = check_cfg(cfg)
    Tm, ms = match_inputs(template_u8, map_u8, cfg, map_spectrum, _map_spectrum, fixed=False)
    M, t = cfg.map_size, cfg.template_size
    n = t * t
    st = int(Tm.sum())
    a_t = n * int((Tm * Tm).sum()) - st * st
    # Real transforms of the zero-padded template: the rfft runs over its t non-zero rows only
    # (zero-padding to M inside), and a real map's spectrum is Hermitian, so its left half
    # carries the correlation (3x fewer flops than the full complex pair; same float64 maths).
    h = M // 2 + 1
    ft = np.fft.fft(np.fft.rfft(Tm - st / n, n=M, axis=1), n=M, axis=0)
    c = np.fft.irfft2(np.conj(ft) * (ms.re[:, :h] + 1j * ms.im[:, :h]), s=(M, M))
    K = M - t + 1
    num = c[:K, :K]
    den = np.sqrt(float(a_t) * ms.box_var.astype(np.float64)) / n
    flat = ms.box_var == 0
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(flat, 0.0, num / np.where(flat, 1.0, den))
    # OpenCV's rule for |num| >= den: within 12.5 % it is +-1, beyond it numerical garbage, 0
    a = np.abs(r)
    r = np.where(a <= 1.0, r, np.where(a < 1.125, np.sign(r), 0.0))
    row, col, peak, second, found = peaks(r, cfg.exclusion_radius)
    status = {"overflow": {}, "exponent": {}, "flat_windows": ms.status["flat_windows"],
              "template_mean": st / n, "map_mean": ms.mean}
    if trace:
        pad = np.zeros((M, M))
        pad[:t, :t] = Tm - st / n
        ft = np.fft.fft2(pad)
    tr = {"template_re": ft.real, "template_im": ft.imag, "corr": num} if trace else {}
    return FFTMatchResult((int(row), int(col)), float(peak), float(second) if found else 0.0, r, None, status, tr)
