"""Accuracy statistics of the fixed-point FFT and FFT matcher against their float references.

What a word-length / scaling study needs, on seeded data:

* :func:`sqnr_db` - signal-to-quantization-noise ratio of any fixed result against a reference;
* :func:`gaussian_input` - raw Gaussian frames at a stated level (default 3 sigma = half full scale,
  -6 dBFS), the data of the SQNR requirements;
* :func:`fft_sqnr` / :func:`fft_study` - SQNR of the bit-accurate FFT against numpy's, overflow
  counts and block exponents, for one configuration or over a list of :class:`FFTConfig`;
* :func:`error_bound` - the worst-case error the twiddle and rounding quantization allow, from a
  transform's status (derivation below);
* :func:`match_cases` / :func:`match_study` - textured template/map pairs cut from real images that
  ship with scikit-image, and the peak agreement of the fixed matcher with the float one and with
  ``cv2.matchTemplate(TM_CCOEFF_NORMED)``, with peak-position errors and overflow counts.

Error bound of a radix-2 DIT transform (``error_bound``)
--------------------------------------------------------
Norms are l2 over a frame's N complex values. Let x_s be the exact result of stages 0..s with
exact twiddles, scaled like the fixed one by 2**-(k_0 + ... + k_s), and e_s the fixed result minus
x_s, in LSBs of stage s. An exact stage maps v to L v with ||L v|| = sqrt(2) ||v|| (each butterfly
[[1, W], [1, -W]] is sqrt 2 times a unitary matrix). The fixed stage computes
2**-k (L + D) (x_{s-1} + e_{s-1}) + r, where D replaces W by W_q - W in the products, so
||D v|| <= sqrt(2) eps ||v|| with eps = max |W_q - W| over the ROM, and r is the rounding of the
2N real outputs, |r_i| <= delta (1/2 for HALF_EVEN, 1 for TRUNCATE). Hence

    ||e_s|| <= 2**-k_s sqrt(2) [ (1 + eps) ||e_{s-1}|| + eps ||x_{s-1}|| ] + delta sqrt(2N),
    ||x_s|| = 2**-k_s sqrt(2) ||x_{s-1}||,            e_{-1} = input error (0 for the row pass).

A 2-D transform chains two such recursions per row and per column; the transpose memory's
rounding (when it drops bits) and the read/output alignments (block floating point) each add
delta sqrt(2N) per frame after scaling the carried error by their power of two, and the columns
combine the rows' errors in Frobenius norm (Minkowski's inequality). The bound holds for every
input as long as nothing overflows; ``tests/test_fft_accuracy.py`` checks it against the measured
error in every mode.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from fixedpoint import Rounding
from fixedpoint.settings import to_dict
from hdl_models.fft import FFTResult, fft, fft2, twiddle_error
from hdl_models.fft_config import FFTConfig, FFTMatchConfig, FFTScaling

__all__ = ["sqnr_db", "gaussian_input", "fft_sqnr", "fft_study", "error_bound", "match_cases",
           "match_study", "match_study_over", "TEXTURE_IMAGES"]


def sqnr_db(reference, test) -> float:
    """10 log10(sum |reference|**2 / sum |test - reference|**2), dB (inf when identical)."""
    ref = np.asarray(reference)
    err = np.asarray(test) - ref
    num = float(np.sum(np.abs(ref) ** 2))
    den = float(np.sum(np.abs(err) ** 2))
    if den == 0.0:
        return math.inf
    return 10.0 * math.log10(num / den) if num > 0 else -math.inf


def gaussian_input(cfg: FFTConfig, shape, rng: np.random.Generator, *, dbfs: float = -6.0,
                   complex_input: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Raw Gaussian samples in ``cfg.input`` whose 3 sigma is ``dbfs`` below full scale.

    Full scale is 2**(word-1) raw; -6 dBFS (default) puts 3 sigma at half of it. Values beyond the
    format saturate (at -6 dBFS none in practice). Returns (re, im); im is zero unless
    ``complex_input``.
    """
    fs = 2.0 ** (cfg.input.word - 1)
    sigma = fs * 10.0 ** (dbfs / 20.0) / 3.0
    lo, hi = cfg.input.min_raw, cfg.input.max_raw
    re = np.clip(np.round(rng.standard_normal(shape) * sigma), lo, hi).astype(np.int64)
    im = (np.clip(np.round(rng.standard_normal(shape) * sigma), lo, hi).astype(np.int64)
          if complex_input else np.zeros(shape, np.int64))
    return re, im


def _ideal(re, im, cfg: FFTConfig, ndim: int, inverse: bool) -> np.ndarray:
    x = np.ldexp(re.astype(np.float64), -cfg.input.frac) + 1j * np.ldexp(im.astype(np.float64), -cfg.input.frac)
    axes = (-1,) if ndim == 1 else (-2, -1)
    if inverse:
        return np.fft.ifftn(x, axes=axes) * cfg.size ** ndim
    return np.fft.fftn(x, axes=axes)


def fft_sqnr(cfg: FFTConfig, re, im, *, ndim: int = 2, inverse: bool = False) -> dict:
    """SQNR (dB) of the bit-accurate FFT of raw ``re, im`` against numpy's float64 FFT, with the
    overflow and exponent status. Overflowed frames are included (they are what a design yields)."""
    res = (fft2 if ndim == 2 else fft)(re, im, cfg, inverse=inverse)
    ref = _ideal(np.asarray(re), np.asarray(im), cfg, ndim, inverse)
    val = res.value()
    per = [sqnr_db(r, v) for r, v in zip(ref.reshape((-1,) + ref.shape[-ndim:]),
                                          val.reshape((-1,) + val.shape[-ndim:]))]
    return {"sqnr_db": sqnr_db(ref, val), "sqnr_db_min": float(min(per)) if per else math.inf,
            "frames": len(per), "overflowed_frames": int(np.count_nonzero(res.overflow)),
            "overflows": int(np.sum(res.overflow)), "overflow_by_block": res.status["overflow"],
            "exponent_min": int(np.min(res.exponent)), "exponent_max": int(np.max(res.exponent)),
            "output_format": str(res.fmt)}


def fft_study(configs, *, ndim: int = 2, frames: int = 2, seed: int = 0, dbfs: float = -6.0,
              complex_input: bool = False, size: int | None = None) -> list[dict]:
    """:func:`fft_sqnr` over a list of configurations on the same seeded Gaussian data.

    The same standard-normal draws (seed ``seed``) are scaled to each configuration's input word,
    so the rows differ by design only. ``size`` overrides every configuration's size (e.g. a
    quick study at 256). Returns one dict per configuration: its fields, the SQNR and the status.
    """
    rows = []
    for cfg in configs:
        if size is not None:
            cfg = replace(cfg, size=size, vector_size=size)
        shape = (frames,) + (cfg.size,) * ndim
        re, im = gaussian_input(cfg, shape, np.random.default_rng(seed), dbfs=dbfs, complex_input=complex_input)
        out = fft_sqnr(cfg, re, im, ndim=ndim)
        rows.append({"config": to_dict(cfg), **out})
    return rows


# -- worst-case error bound --------------------------------------------------------------------------
def _delta(cfg: FFTConfig) -> float:
    return 0.5 if cfg.rounding == Rounding.HALF_EVEN else 1.0


def _pass_bound(x_norm: np.ndarray, e_in: np.ndarray, shifts: np.ndarray, eps: float, delta: float, n: int):
    """Vectorized recursion over frames: returns (error bound, exact-signal norm) after the pass,
    both in output LSBs of each frame. ``shifts`` [frames, m]."""
    x = np.asarray(x_norm, dtype=np.float64).copy()
    e = np.asarray(e_in, dtype=np.float64).copy()
    r = delta * math.sqrt(2 * n)
    for s in range(shifts.shape[1]):
        g = np.ldexp(math.sqrt(2.0), -shifts[:, s].astype(np.int64))
        e = g * ((1 + eps) * e + eps * x) + r
        x = g * x
    return e, x


def error_bound(re, im, result: FFTResult, cfg: FFTConfig, *, ndim: int | None = None) -> np.ndarray:
    """Worst-case l2 (2-D: Frobenius) error of each frame of ``result``, in units of the values.

    ``re, im`` are the raw inputs the result was computed from; the per-stage shifts and the
    exponents come from the result's status. Compare with ``||result.value() - DFT(x)||``.
    """
    if ndim is None:
        ndim = 2 if result.col_stage_shifts is not None else 1
    n, m = cfg.size, cfg.stages
    eps = twiddle_error(cfg)
    d = _delta(cfg)
    re = np.asarray(re, dtype=np.float64)
    im = np.asarray(im, dtype=np.float64)
    if ndim == 1:
        xr = np.sqrt(np.sum(re ** 2 + im ** 2, axis=-1)).reshape(-1)
        sh = result.stage_shifts.reshape(-1, m)
        e, _ = _pass_bound(xr, np.zeros_like(xr), sh, eps, d, n)
        lsb = np.ldexp(1.0, (result.exponent.reshape(-1) - result.fmt.frac).astype(np.int64))
        return (e * lsb).reshape(result.exponent.shape)
    nf = int(np.prod(result.exponent.shape, dtype=np.int64))
    bfp = cfg.scaling == FFTScaling.BLOCK_FLOATING_POINT
    rows = np.sqrt(np.sum(re ** 2 + im ** 2, axis=-1)).reshape(nf, n)           # input norm per row
    s1 = result.stage_shifts.reshape(nf, n, m)
    s2 = result.col_stage_shifts.reshape(nf, n, m)
    er = result.row_exponent.reshape(nf, n)
    ec = result.col_exponent.reshape(nf, n)
    e1, x1 = _pass_bound(rows.reshape(-1), np.zeros(nf * n), s1.reshape(-1, m), eps, d, n)
    e1 = e1.reshape(nf, n)
    x1 = x1.reshape(nf, n)
    # transpose memory: scale by 2**dshift (exact) or round (+delta per value)
    dshift = cfg.transpose_width - cfg.pass1_format().word
    e1 = e1 * 2.0 ** dshift + (d * math.sqrt(2 * n) if dshift < 0 else 0.0)
    x1 = x1 * 2.0 ** dshift
    # read alignment: row r scaled by 2**-(E1 - e_r), rounded when the shift is positive
    a = (er.max(axis=1, keepdims=True) - er) if bfp else np.zeros_like(er)
    e1 = np.ldexp(e1, -a) + np.where(a > 0, d * math.sqrt(2 * n), 0.0)
    x1 = np.ldexp(x1, -a)
    E_in = np.sqrt(np.sum(e1 ** 2, axis=1))                                      # Frobenius, per frame
    X_in = np.sqrt(np.sum(x1 ** 2, axis=1))
    # column pass: the recursion is linear in (carried error, exact signal, rounding), so each
    # column's bound is G_c e_c + X_c x_c + B_c with sum_c e_c**2 = E_in**2 and sum_c x_c**2 = X_in**2
    b2 = (ec.max(axis=1, keepdims=True) - ec) if bfp else np.zeros_like(ec)
    total = np.zeros(nf)
    for f in range(nf):
        g_c, _ = _pass_bound(np.zeros(n), np.ones(n), s2[f], eps, 0.0, n)
        x_c, _ = _pass_bound(np.ones(n), np.zeros(n), s2[f], eps, 0.0, n)
        r_c, _ = _pass_bound(np.zeros(n), np.zeros(n), s2[f], eps, d, n)
        scale = np.ldexp(1.0, -b2[f])
        rounding = np.sqrt(np.sum((scale * r_c + np.where(b2[f] > 0, d * math.sqrt(2 * n), 0.0)) ** 2))
        total[f] = np.max(scale * g_c) * E_in[f] + np.max(scale * x_c) * X_in[f] + rounding
    lsb = np.ldexp(1.0, (result.exponent.reshape(-1) - result.fmt.frac).astype(np.int64))
    return (total * lsb).reshape(result.exponent.shape)


# -- matching statistics ----------------------------------------------------------------------------
#: Grayscale textures that ship inside scikit-image (no download): real photographs and terrain.
TEXTURE_IMAGES = ("moon", "camera", "brick", "grass", "gravel", "astronaut", "coffee", "immunohistochemistry")


def _image(name: str) -> np.ndarray:
    import skimage.data as data
    from skimage.color import rgb2gray

    img = getattr(data, name)()
    if img.ndim == 3:
        img = np.round(rgb2gray(img[..., :3]) * 255.0).astype(np.uint8)
    return img


def match_cases(cfg: FFTMatchConfig, cases: int, seed: int, *, images=TEXTURE_IMAGES, noise_sigma: float = 3.0,
                gain=(0.8, 1.2), offset=(-20.0, 20.0), min_std: float = 12.0):
    """Seeded textured cases: (template, map, true (row, col), image name) tuples.

    The map is a random M x M crop of a real image (upsampled by an integer factor when the image
    is smaller than M); the template is cut from it at a random position whose standard deviation
    is at least ``min_std`` (textured), then gets a gain, an offset and Gaussian noise, rounded
    and clipped to 0..255.
    """
    import cv2

    rng = np.random.default_rng(seed)
    M, T = cfg.map_size, cfg.template_size
    cache = {}
    out = []
    while len(out) < cases:
        name = images[len(out) % len(images)]
        if name not in cache:
            img = _image(name)
            f = max(1, math.ceil(M / min(img.shape[:2])))
            if f > 1:
                img = cv2.resize(img, (img.shape[1] * f, img.shape[0] * f), interpolation=cv2.INTER_CUBIC)
            cache[name] = img
        img = cache[name]
        y0 = int(rng.integers(0, img.shape[0] - M + 1))
        x0 = int(rng.integers(0, img.shape[1] - M + 1))
        mp = np.ascontiguousarray(img[y0:y0 + M, x0:x0 + M])
        for _ in range(50):
            ty, tx = (int(v) for v in rng.integers(0, M - T + 1, 2))
            cut = mp[ty:ty + T, tx:tx + T].astype(np.float64)
            if cut.std() >= min_std:
                break
        else:
            continue
        g = rng.uniform(*gain)
        o = rng.uniform(*offset)
        tp = np.clip(np.round(cut * g + o + rng.normal(0.0, noise_sigma, cut.shape)), 0, 255).astype(np.uint8)
        if tp.max() == tp.min():
            continue
        out.append((tp, mp, (ty, tx), name))
    return out


def match_study(cfg: FFTMatchConfig, cases: int = 100, seed: int = 0, *, with_cv2: bool = True,
                cases_list=None, **case_kw) -> dict:
    """Fixed vs float (and vs OpenCV) matching on :func:`match_cases`.

    Returns counts and rates: ``agree_float`` (same integer peak as the float reference),
    ``agree_cv2`` (same peak as ``cv2.matchTemplate(..., TM_CCOEFF_NORMED)``), ``at_truth``
    (fixed peak at the true cut position), the peak-position error in pixels (max, mean, Euclidean)
    of fixed vs float, the peak-value error, overflow totals, and the images used.
    """
    import cv2

    from hdl_models.fft_match import fft_match as fixed_match, map_spectrum as fixed_spectrum
    from frontend.fft_match_ref import fft_match as float_match, map_spectrum as float_spectrum

    cs = cases_list if cases_list is not None else match_cases(cfg, cases, seed, **case_kw)
    agree_f = agree_c = at_truth = 0
    pos_err = []
    val_err = []
    overflow = 0
    records = []
    spectra = {}
    for tp, mp, truth, name in cs:
        key = id(mp)
        if key not in spectra:
            spectra = {key: (fixed_spectrum(mp, cfg), float_spectrum(mp, cfg))}
        fs, gs = spectra[key]
        fx = fixed_match(tp, mp, cfg, fs)
        fl = float_match(tp, mp, cfg, gs)
        agree_f += fx.offset == fl.offset
        at_truth += fx.offset == tuple(truth)
        pos_err.append(math.hypot(fx.offset[0] - fl.offset[0], fx.offset[1] - fl.offset[1]))
        val_err.append(fx.peak_value - fl.peak_value)
        overflow += sum(fx.status["overflow"].values())
        rec = {"image": name, "truth": tuple(truth), "fixed": fx.offset, "float": fl.offset,
               "fixed_peak": fx.peak_value, "float_peak": fl.peak_value, "ambiguity": fx.ambiguity}
        if with_cv2:
            r = cv2.matchTemplate(mp, tp, cv2.TM_CCOEFF_NORMED)
            _, mx, _, loc = cv2.minMaxLoc(r)
            cv_off = (int(loc[1]), int(loc[0]))
            agree_c += fx.offset == cv_off
            rec["cv2"] = cv_off
            rec["cv2_peak"] = float(mx)
        records.append(rec)
    n = len(cs)
    pe = np.asarray(pos_err)
    ve = np.abs(np.asarray(val_err))
    return {"cases": n, "images": sorted({c[3] for c in cs}),
            "agree_float": agree_f, "agree_float_rate": agree_f / n if n else math.nan,
            "agree_cv2": agree_c if with_cv2 else None, "agree_cv2_rate": agree_c / n if (n and with_cv2) else None,
            "at_truth": at_truth, "position_error_max": float(pe.max()) if n else 0.0,
            "position_error_mean": float(pe.mean()) if n else 0.0,
            "peak_value_error_max": float(ve.max()) if n else 0.0,
            "peak_value_error_mean": float(ve.mean()) if n else 0.0,
            "overflows": int(overflow), "records": records}


def match_study_over(configs, *, template_size: int = 64, cases: int = 50, seed: int = 0, with_cv2: bool = True,
                     **case_kw) -> list[dict]:
    """:func:`match_study` for each FFT core in ``configs`` (a list of :class:`FFTConfig`, map window
    = its ``size``), every core on the same seeded cases (drawn once, for the first core's sizes).

    Returns one row per configuration: its fields and the study's rates, errors and overflows
    (without the per-case records).
    """
    configs = list(configs)
    if not configs:
        return []
    first = FFTMatchConfig(template_size=template_size, fft=configs[0])
    cs = match_cases(first, cases, seed, **case_kw)
    rows = []
    for fc in configs:
        cfg = FFTMatchConfig(template_size=template_size, fft=fc)
        if cfg.map_size != first.map_size:
            raise ValueError(f"every configuration must have the same size (map window): {cfg.map_size} != "
                             f"{first.map_size}")
        out = match_study(cfg, cases_list=cs, with_cv2=with_cv2)
        out.pop("records")
        rows.append({"config": to_dict(fc), **out})
    return rows


def match_stage_stats(design, seed: int, cases: int) -> dict:
    """The study's statistics of the FFT matcher of ``design`` against float (registry
    ``StageSpec.stats`` of ``fft_match``): the 2-D SQNR of its core (one 2-D frame, :func:`fft_study`)
    and the matcher at a 256 map window with ``cases`` 64² templates (the same core's word
    lengths and scaling, :func:`match_study_over`). Plain numbers by result key."""
    fcore = design.fft_match.fft
    sq = fft_study([fcore], ndim=2, frames=1, seed=seed)[0]
    small = replace(fcore, size=256, vector_size=min(fcore.vector_size, 256), schedule=(), col_schedule=())
    fm = match_study_over([small], template_size=64, cases=cases, seed=seed, with_cv2=False)[0]
    return {"fft_sqnr_db": float(sq["sqnr_db"]), "fft_overflows": int(sq["overflows"]),
            "fft_match_agree_rate": float(fm["agree_float_rate"]), "fft_match_cases": int(fm["cases"]),
            "fft_match_pos_err_max_px": float(fm["position_error_max"]),
            "fft_match_peak_err_max": float(fm["peak_value_error_max"]), "fft_match_overflows": int(fm["overflows"])}
