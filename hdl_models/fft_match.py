"""Bit-accurate FFT map matcher: zero-mean normalized cross-correlation through the fixed FFT.

The coarse step of the paper's pipeline (and of the Mars 2020 LVS): a T x T template cut from the
descent image and warped to map scale is correlated with an M x M map window in the frequency
domain; the integer peak of the score surface gives the offset of the template's top-left corner
in the map. The surface is that of OpenCV's ``TM_CCOEFF_NORMED`` over the valid placements
(M - T + 1 per axis):

    R(y, x) = sum (T - mean T)(I_w - mean I_w) / sqrt(sum (T - mean T)**2 * sum (I_w - mean I_w)**2)

with I_w the T x T window of the map at (y, x); a flat window scores 0. Every option is a field of
:class:`~hdl_models.fft_config.FFTMatchConfig`; the float reference with the same signatures is
:mod:`frontend.fft_match_ref`.

Datapath (what the RTL must reproduce bit for bit)
--------------------------------------------------
n = T*T, M = 2**m, w = ``fft.input.word``, rho(x, k) = x / 2**k rounded by ``rounding``
(:func:`fixedpoint.kernels.shift_round`), requant/fit as in :mod:`fixedpoint.kernels`.

**Map side** (:func:`map_spectrum`, computed once per map window and stored):

1. mu_I = floor((sum I + M*M/2) / (M*M)) (M*M is a power of two: an adder and a shift);
   I_c = I - mu_I, in -255..255 (s9.0). Removing the mean keeps the map spectrum's DC bin from
   setting the block exponent; the score does not change (it is shift-invariant).
2. FFT input: I_c requantized from s9.0 to s{w}.{w-9} (a left shift by w - 9; for w < 9 a rounded
   right shift), placed as the real part, imaginary part 0; the 2-D FFT core (``fft``) gives the
   map spectrum F_I (raw, ``fft.output_format(2)``, exponent e_I).
3. Box sums over every T x T window of I_c: S = sum I_c, Q = sum I_c**2 (running column sums, exact)
   and the exact window energy A_I = n Q - S**2 >= 0 (= n**2 times the window variance).
4. Reciprocal square root of A_I > 0 (see 6.); A_I = 0 marks a flat window.

**Template side** (:func:`fft_match`):

5. mu_T = floor((sum T + n/2) / n), r = sum T - n mu_T, A_T = n sum T**2 - (sum T)**2 (exact;
   A_T = 0 is a flat template: an error). T' = T - mu_T (s9.0) into s{w}.{w-9} as in 2., at the
   top-left of an M x M zero frame; the FFT core gives F_T (exponent e_T). Since sum T' = r, the
   FFT correlation below is corrected by r S.
6. **rsqrt** (K = ``rsqrt_mantissa_bits``/2, R = ``rsqrt_bits``, P = K + R - 1), for an integer
   A > 0: e = bitlen(A) - 2K rounded up to even, m = A >> e (truncating; A << -e when e < 0), so
   2**(2K-2) <= m < 2**(2K); y = floor(2**P / sqrt(m)) exactly, i.e. isqrt(floor(2**(2P) / m))
   (a divider and a digit-recurrence square root; any implementation giving this floor matches).
   Then 1/sqrt(A) ~= y 2**-(P + e/2) and 2**(R-1) <= y <= 2**R. That is the DIGIT_RECURRENCE
   algorithm of the shared unit (:mod:`hdl_models.units.rsqrt`, mantissa 2K - 2 fractional bits,
   e = 2k - 2K + 2 of its exponent k); ``rsqrt_algorithm`` = NEWTON takes its NEWTON algorithm
   (frac = R) instead, whose y is within the unit's measured error of this one.

**Correlation**:

7. Cross power P = conj(F_T) F_I, exact (2 x (w2 + w2 + 1) bits, w2 the spectrum word). Block
   normalizer: s_P = max(0, bitlen(OR of |components| in one's complement) + 2 - w), P_n =
   fit(rho(P, s_P), w) (one bit of headroom: cannot overflow).
8. Inverse 2-D FFT of P_n on the same core: C_out (raw, exponent e_C); its real part at (y, x) is
   the circular cross-correlation sum_u,v T'(u, v) I_c(y + u, x + v), exact at valid placements.
9. To integer units: with g = f_in - f_out + e for each FFT (input frac f_in, output frac f_out) and
   a = 9 - w, the correlation is C = C_out 2**E, E = g_C + s_P + g_T + g_I + 2a - 2m;
   C = requant(C_out, -E) into the correlation register (``corr_format``, saturating).

**Score** (per valid (y, x)):

10. B = n C - r S (exact), the numerator times n.
11. b' = requant(B, (e_T + e_I)/2) into 2K + 4 bits (saturating; a score >= 8 is garbage anyway);
    p' = rho(y_T y_I, R); t = b' p'; R_raw = rho(t, 2K + R - 2 - f_s), f_s = ``score.frac``.
12. OpenCV's rule: |R_raw| <= 1.0 kept; 1.0 < |R_raw| < 1.125 -> +-1.0; otherwise 0; a flat
    window (A_I = 0) -> 0. fit into ``score`` (saturating, counted).
13. Peak: the largest R_raw, first in row-major order (as ``cv2.minMaxLoc``) -> ``offset``
    (row, col) and ``peak``; ``second``: the largest R_raw more than ``exclusion_radius`` pixels
    (Chebyshev distance) from the peak (0 if none); ``ambiguity = second / peak`` is what a caller
    thresholds to reject an ambiguous match.
"""

from __future__ import annotations

import numpy as np

from fixedpoint import Format, Overflow, requantize
from fixedpoint.threads import threads_for

from . import fft_match_kernels as MK
from . import parallel
from .fft import SAMPLES_PER_THREAD, FFTResult, fft2_core
from .contracts.fft_match import (FFTError, FFTMatchConfig, FFTMatchResult, MapSpectrum, check_cfg, check_images,
                                  check_map, check_template, window_copy, match_inputs)
from .fft_config import FFTConfig
from .fft_real import irfft2, rfft2
from .units.box_sums import box_sums_block
from .units.params import RsqrtAlgorithm
from .units.rsqrt import rsqrt, rsqrt_digits_block

__all__ = ["FFTMatchConfig", "FFTMatchResult", "MapSpectrum", "FFTError", "map_spectrum", "fft_match",
           "corr_format", "numerator_format", "narrow_scores", "box_var_format", "check_images", "check_template",
           "check_map"]

_S9 = Format(9, 0)


# -- static formats ------------------------------------------------------------------------------
def corr_format(cfg: FFTMatchConfig) -> Format:
    """Correlation register in integer units: |sum T' I_c| <= n * 255 * 255, plus the sign."""
    n = cfg.template_size ** 2
    return Format((n * 255 * 255).bit_length() + 1, 0)


def numerator_format(cfg: FFTMatchConfig) -> Format:
    """Wide format of B = n C - r S (an intermediate; may exceed 48 bits for large templates)."""
    n = cfg.template_size ** 2
    bits = (n * (1 << (corr_format(cfg).word - 1)) + (n // 2) * n * 255).bit_length() + 1
    return Format.wide(bits, 0)


def box_var_format(cfg: FFTMatchConfig) -> Format:
    """Window energy A_I = n Q - S**2 <= n**2 * 255**2 (unsigned)."""
    n = cfg.template_size ** 2
    return Format.wide((n * n * 255 * 255).bit_length(), 0, signed=False)


def narrow_scores(cfg: FFTMatchConfig) -> bool:
    """Whether every operand of the score datapath's products (n C, r S, y_T y_I, b' p') lies in
    [-2**31, 2**31), statically: C in ``corr_format`` (saturated), |r| <= n and |S| <= 255 n (a
    residual and a box sum of T x T values within 255 of their mean), y <= 2**R (the digit
    recurrence's floor(2**R / sqrt(m)), m >= 1; the Newton unit is not bounded here), b' saturated
    into 2K + 4 bits, p' <= 2**R + 1. The kernel then multiplies 32 x 32 bits (the same products)."""
    n = cfg.template_size ** 2
    return (corr_format(cfg).word <= 32 and 255 * n < 2 ** 31 and cfg.rsqrt_mantissa_bits + 4 <= 32
            and cfg.rsqrt_algorithm is RsqrtAlgorithm.DIGIT_RECURRENCE and cfg.rsqrt_bits <= 29)


def _to_fft_input(x9: np.ndarray, fft_cfg: FFTConfig, rounding) -> np.ndarray:
    """s9.0 samples MSB-aligned into the FFT's input word: s9.0 -> s{w}.{w-9} (the same values)."""
    w = fft_cfg.input.word
    if w >= 9:  # the exact left shift requantize gives (|x| <= 255 fits s9.0 and so s{w}.{w-9})
        return np.left_shift(x9, w - 9, dtype=np.int64)
    return requantize(x9, _S9, Format(w, w - 9), rounding, Overflow.SATURATE)


def _g(res: FFTResult, fft_cfg: FFTConfig) -> int:
    """log2 of the weight of an output LSB in units of input LSBs: f_in - f_out + exponent."""
    return fft_cfg.input.frac - res.fmt.frac + int(res.exponent)


# -- map side ------------------------------------------------------------------------------------
def map_spectrum(map_u8, cfg: FFTMatchConfig) -> MapSpectrum:
    """The stored map-side data of a window: spectrum, box sums, window energies and their rsqrt.

    Parameters
    ----------
    map_u8 : [M, M] integer image, values 0..255 (M = ``cfg.fft.size``)
    cfg : FFTMatchConfig

    Returns
    -------
    MapSpectrum (raw integers).
    """
    cfg = check_cfg(cfg)
    with threads_for(cfg.map_size ** 2, SAMPLES_PER_THREAD):
        return _map_spectrum(check_map(map_u8, cfg, as_int64=False), cfg)


def _map_spectrum(I: np.ndarray, cfg: FFTMatchConfig) -> MapSpectrum:
    """The map side of a checked map window ``I`` (any integer dtype, values 0..255)."""
    M, t = cfg.map_size, cfg.template_size
    n = t * t
    I = np.ascontiguousarray(I)
    mean = (int(I.sum(dtype=np.int64)) + M * M // 2) >> (2 * cfg.fft.stages)
    w = cfg.fft.input.word
    if w >= 9:  # centred, into the FFT's word (the exact left shift of _to_fft_input) and copied, in one pass
        # (x in int32 words: |x| < 2**(w-1), w <= 32; the transforms read either width)
        Ic, x, win = np.empty((M, M), np.int64), np.empty((M, M), np.int32), np.empty((M, M), np.uint8)
        parallel.run(MK.center_block, M, I, mean, w - 9, Ic, x, win, work=M * M, per_thread=SAMPLES_PER_THREAD)
        win.flags.writeable = False
    else:
        Ic = I.astype(np.int64) - mean
        x, win = _to_fft_input(Ic, cfg.fft, cfg.rounding), window_copy(I)
    # (the stored spectrum in int32 words when its format fits them, as the template's: the cross
    # power's products are then 32 x 32-bit ones, half the memory read per match; the same bits)
    sdt = np.int32 if cfg.fft.output_format(2).word <= 32 else np.int64
    spec = (rfft2(x, cfg.fft, out_dtype=sdt) if cfg.real_fft
            else fft2_core(x, np.zeros_like(x), cfg.fft, out_dtype=sdt, raw=True))
    K = M - t + 1
    # (S, y and e, read by every match's score pass, in int32 words where their registers fit
    # them - timing_fft's widths: S <= 255 n, y <= 2**R, e small; the same values)
    S = np.empty((K, K), np.int32 if (255 * n).bit_length() + 1 <= 32 else np.int64)
    Q = np.empty((K, K), np.int64)
    parallel.run(box_sums_block, K, Ic, t, S, Q, work=M * M, per_thread=SAMPLES_PER_THREAD)
    A = np.empty((K, K), np.int64)
    flat = np.empty(K, np.int64)
    parallel.run(MK.energy_block, K, S, Q, n, A, flat, work=K * K, per_thread=SAMPLES_PER_THREAD)
    y, e = _rsqrt_energies(A, cfg, M * M)
    status = {"overflow": {"map_fft": int(spec.overflow)}, "exponent": {"map": int(spec.exponent)},
              "flat_windows": int(flat.sum())}
    return MapSpectrum(spec.re, spec.im, spec.fmt, int(spec.exponent), mean, S, A, y, e, cfg, win, status)


# -- the match -----------------------------------------------------------------------------------
def fft_match(template_u8, map_u8, cfg: FFTMatchConfig, map_spectrum: MapSpectrum | None = None, *,
              trace: bool = False) -> FFTMatchResult:
    """Bit-accurate FFT normalized cross-correlation of a template with a map window.

    Parameters
    ----------
    template_u8 : [T, T] integer image, 0..255 (T = ``cfg.template_size``)
    map_u8 : [M, M] integer image, 0..255, or None when ``map_spectrum`` is given
    cfg : FFTMatchConfig
    map_spectrum : MapSpectrum, optional
        From :func:`map_spectrum` of this map under this configuration (the stored spectrum the
        hardware would reuse); computed here when None.
    trace : bool
        Keep the intermediate arrays in ``result.trace``.

    Returns
    -------
    FFTMatchResult: ``offset`` (row, col), ``peak``/``second`` raw in ``cfg.score``, the raw score
    surface [M-T+1, M-T+1], status.
    """
    cfg = check_cfg(cfg)
    with threads_for(cfg.map_size ** 2, SAMPLES_PER_THREAD):
        return _fft_match(template_u8, map_u8, cfg, map_spectrum, trace)


def _fft_match(template_u8, map_u8, cfg: FFTMatchConfig, map_spectrum, trace: bool) -> FFTMatchResult:
    Tm, ms = match_inputs(template_u8, map_u8, cfg, map_spectrum, _map_spectrum, fixed=True)
    fc = cfg.fft
    M, t = cfg.map_size, cfg.template_size
    n = t * t
    w = fc.input.word

    # 5. template: mean, residual, energy, zero-mean samples into the FFT
    st = int(Tm.sum())
    mu_t = (st + n // 2) // n
    r = st - n * mu_t
    a_t = n * int((Tm * Tm).sum()) - st * st
    # (inside the matcher the spectra and the cross power are held in int32 words when their
    # formats fit them, and only the real part of the correlation is written: the same bits)
    # (and the FFT is handed the template's t rows of the frame: the zero rows below it are
    # transformed as zero rows, without being stored)
    narrow = not trace and fc.output_format(2).word <= 32
    odt = np.int32 if narrow else np.int64
    rows = None if trace else t
    frame = np.zeros((M if trace and not cfg.real_fft else t, M), np.int64)
    with threads_for(t * t, SAMPLES_PER_THREAD):  # (waking threads for a template costs more than it saves)
        frame[:t, :t] = _to_fft_input(Tm - mu_t, fc, cfg.rounding)
    if cfg.real_fft:  # (the template's t rows: the frames below it are zero frames)
        ft = rfft2(frame, fc, out_dtype=odt)
    else:
        ft = fft2_core(frame, np.zeros_like(frame), fc, out_dtype=odt, raw=True, rows=rows)
    y_t, e_t = (int(v) for v in _rsqrt_scalar(a_t, cfg))

    # 7. cross power, block normalized into the FFT's input word (on the half plane with real_fft)
    nr = ft.re.shape[0]  # rows of the plane: M, or the M/2 + 1 bins of the half plane
    spec = (ft.re.reshape(-1), ft.im.reshape(-1), ms.re.reshape(-1), ms.im.reshape(-1))
    orm = np.empty(nr, np.int64)  # one entry per row
    parallel.run(MK.cross_or_block, nr, *spec, M, orm, work=nr * M, per_thread=SAMPLES_PER_THREAD)
    s_p = MK.cross_shift(int(np.bitwise_or.reduce(orm)), w)
    pdt = np.int32 if not trace and w <= 32 else np.int64
    pr = np.empty(nr * M, pdt)
    pi = np.empty(nr * M, pdt)
    cnt = np.empty(nr, np.int64)
    parallel.run(MK.normalize_block, nr, *spec, s_p, w, int(cfg.rounding), M, pr, pi, cnt, work=nr * M,
                 per_thread=SAMPLES_PER_THREAD)
    ov_p = int(cnt.sum())
    # 8. inverse FFT
    pr = pr.reshape(nr, M)
    pi = pi.reshape(nr, M)
    K = M - t + 1
    if cfg.real_fft:  # only the rows the score reads
        corr = irfft2(pr, pi, fc, rows=K, out_dtype=odt)
    else:
        corr = fft2_core(pr, pi, fc, inverse=True, real_only=not trace, raw=True, out_dtype=odt)
    # 9. exponent of the correlation in integer units
    a = 9 - w
    E = _g(corr, fc) + s_p + _g(ft, fc) + (fc.input.frac - ms.fmt.frac + ms.exponent) + 2 * a - 2 * fc.stages
    cfmt = corr_format(cfg)
    c_int = np.empty((K if trace else 1, K), np.int64)  # (one scratch row each unless traced)
    b = np.empty((K if trace else 1, K), np.int64)
    sc = np.empty((K, K), np.int64)
    counts = np.zeros((K, 2), np.int64)
    row_max = np.empty(K, np.int64)
    row_arg = np.empty(K, np.int64)
    parallel.run(MK.scores_block, K, corr.re, -E, cfmt.word, n, r, ms.box_sum, ms.rsqrt_y, ms.rsqrt_e, y_t, e_t,
                 cfg.rsqrt_mantissa_bits, cfg.rsqrt_bits, cfg.score.frac, cfg.score.word, int(cfg.rounding),
                 not trace and narrow_scores(cfg),  # (traced: the 64-bit products, which the tests compare)
                 c_int, b, sc, counts, row_max, row_arg, work=M * M, per_thread=SAMPLES_PER_THREAD)
    ov_c, ov_s = (int(v) for v in counts.sum(axis=0))
    row, col, peak, second, found = MK.peaks_rows(sc, row_max, row_arg, cfg.exclusion_radius)
    status = {
        "overflow": {"template_fft": int(ft.overflow), "map_fft": ms.status["overflow"]["map_fft"],
                     "cross_power": int(ov_p), "correlation_fft": int(corr.overflow),
                     "correlation": int(ov_c), "score": int(ov_s)},
        "exponent": {"template": int(ft.exponent), "map": int(ms.exponent), "correlation": int(corr.exponent)},
        "cross_shift": s_p, "corr_exponent": int(E), "template_mean": int(mu_t), "template_residual": int(r),
        "map_mean": int(ms.mean), "flat_windows": ms.status["flat_windows"],
    }
    tr = {}
    if trace:
        tr = {"template_re": ft.re, "template_im": ft.im, "spectrum_format": ft.fmt,
              "template_exponent": int(ft.exponent), "map_re": ms.re, "map_im": ms.im,
              "map_exponent": int(ms.exponent), "cross_re": pr, "cross_im": pi, "cross_shift": s_p,
              "corr_re": corr.re, "corr_im": corr.im, "corr_fft_format": corr.fmt,
              "corr_fft_exponent": int(corr.exponent), "corr": c_int, "numerator": b, "box_sum": ms.box_sum,
              "box_var": ms.box_var, "template_mean": int(mu_t), "map_mean": int(ms.mean)}
    return FFTMatchResult((int(row), int(col)), int(peak), int(second) if found else 0, sc, cfg.score,
                          status, tr)


def _rsqrt_energies(A: np.ndarray, cfg: FFTMatchConfig, samples: int) -> tuple[np.ndarray, np.ndarray]:
    """(y, e) of the energies A >= 0 by the rsqrt unit of ``cfg.rsqrt_algorithm``, in the matcher's
    exponent e = 2k - (2K - 2) of the unit's k (y = e = 0 where A = 0, a flat window)."""
    mfrac = cfg.rsqrt_mantissa_bits - 2
    if cfg.rsqrt_algorithm is RsqrtAlgorithm.NEWTON:
        y, k = rsqrt(A, 0, cfg.newton_unit())
        k = np.ascontiguousarray(k, dtype=np.int64)  # (updated in place through a flat view)
    else:  # (y <= 2**R and k in int32 words when R fits them)
        dt = np.int32 if cfg.rsqrt_bits + 1 <= 32 else np.int64
        y = np.empty(A.shape, dt)
        k = np.empty(A.shape, dt)
        parallel.run(rsqrt_digits_block, A.size, A.reshape(-1), 0, mfrac, cfg.rsqrt_bits, y.reshape(-1), k.reshape(-1),
                     work=samples, per_thread=SAMPLES_PER_THREAD)
    parallel.run(MK.exponent_block, A.size, A.reshape(-1), k.reshape(-1), mfrac, work=samples,
                 per_thread=SAMPLES_PER_THREAD)
    return y, k


def _rsqrt_scalar(a: int, cfg: FFTMatchConfig):
    """The rsqrt unit on one value (the template energy), through the same kernel."""
    y, e = _rsqrt_energies(np.array([a], np.int64), cfg, 1)
    return int(y[0]), int(e[0])
