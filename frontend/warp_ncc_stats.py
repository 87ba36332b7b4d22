"""Accuracy statistics of the fixed-point warp and NCC against their float references.

For studies of word lengths and modes: each function takes the cases and the configurations,
runs the bit-accurate model (``hdl_models``) and the float reference (``frontend``) on the same
input, and returns plain dicts of numbers (JSON-ready). The seeded case generators give inputs
whose truth is known:

- :func:`warp_cases`: real-texture sources and random plausible homographies;
- :func:`ncc_cases`: templates cut from real-texture windows at random real positions;
- :func:`subpixel_cases`: windows and templates rendered from one smooth analytic texture
  (a sum of plane waves) at positions shifted by known subpixel amounts, so the true offset is
  exact and not an artefact of an interpolator.

:func:`study` runs them all for one pair of configurations.
"""

from __future__ import annotations

import numpy as np

from hdl_models import ncc as ncc_fixed
from hdl_models import warp as warp_fixed
from hdl_models.ncc import NCCConfig, NCCError
from hdl_models.warp import WarpConfig

from . import ncc_ref, warp_ref


def _rng(seed) -> np.random.Generator:
    return seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)


def _dist(x: np.ndarray) -> dict:
    """mean, std, 99th percentile of |x|, max |x| and count of a sample."""
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    if x.size == 0:
        return {"n": 0, "mean": None, "std": None, "p99_abs": None, "max_abs": None}
    return {"n": int(x.size), "mean": float(x.mean()), "std": float(x.std()),
            "p99_abs": float(np.percentile(np.abs(x), 99)), "max_abs": float(np.abs(x).max())}


# ---------------------------------------------------------------------------------------------
# seeded cases


def warp_cases(n: int, seed=0, src_size: int = 64, out_size: int = 21, perspective: float = 0.01):
    """Real-texture sources uint8 [n, S, S] and float homographies [n, 3, 3] (seeded)."""
    from vectors.stages.warp import random_homographies, textured_sources

    rng = _rng(seed)
    src = textured_sources(rng, n, src_size)
    H = random_homographies(rng, n, out_size, src_size, perspective=perspective)
    return src, H


def ncc_cases(n: int, seed=0, template: int = 21, window: int = 100, noise: float = 2.0):
    """Templates, windows (uint8) and true template positions (row, col) in the window (seeded).

    See :func:`vectors.stages.ncc.random_ncc_cases` (real textures, bilinear subpixel shift,
    gain, offset, noise).
    """
    from vectors.stages.ncc import random_ncc_cases

    return random_ncc_cases(_rng(seed), n, template, window, noise)


def smooth_texture(rng: np.random.Generator, waves: int = 32, fmin: float = 0.02, fmax: float = 0.1):
    """A smooth analytic texture: returns ``f(rows, cols) -> float64 grey levels``.

    A sum of ``waves`` plane waves with spatial frequencies between ``fmin`` and ``fmax`` cycles
    per pixel, random directions and phases, scaled to grey levels around 128 (std about 45).
    ``rows`` and ``cols`` are real coordinate arrays: the texture can be sampled anywhere, so a
    shifted rendering is an exact shift.
    """
    f = rng.uniform(fmin, fmax, waves)
    th = rng.uniform(0.0, 2 * np.pi, waves)
    ph = rng.uniform(0.0, 2 * np.pi, waves)
    amp = rng.normal(0.0, 1.0, waves)
    amp *= 45.0 / np.sqrt(0.5 * np.sum(amp ** 2))
    fy, fx = f * np.sin(th), f * np.cos(th)

    def render(rows, cols):
        rows = np.asarray(rows, np.float64)[..., None]
        cols = np.asarray(cols, np.float64)[..., None]
        return 128.0 + np.sum(amp * np.cos(2 * np.pi * (fy * rows + fx * cols) + ph), axis=-1)

    return render


def subpixel_cases(n: int, seed=0, template: int = 21, window: int = 41, noise: float = 1.0):
    """Cases with known subpixel offsets: templates, windows (uint8) and true positions [n, 2].

    Each case draws a smooth texture (:func:`smooth_texture`); the window samples it on the
    integer grid, the template at the grid shifted by the true position p = (row, col) of its
    top-left corner, p = an integer at least 2 px from the score-map edge plus a uniform
    subpixel part in [-0.5, 0.5). Both get Gaussian noise of ``noise`` grey levels and 8-bit
    rounding.
    """
    rng = _rng(seed)
    r = window - template
    if r < 4:
        raise NCCError(f"windows must be at least template + 4 px for subpixel cases, got {template}, {window}")
    t = np.empty((n, template, template), np.uint8)
    w = np.empty((n, window, window), np.uint8)
    truth = np.empty((n, 2))
    gw = np.mgrid[0:window, 0:window].astype(np.float64)
    gt = np.mgrid[0:template, 0:template].astype(np.float64)
    for k in range(n):
        tex = smooth_texture(rng)
        p = rng.integers(2, r - 1, 2) + rng.uniform(-0.5, 0.5, 2)
        truth[k] = p
        wv = tex(gw[0], gw[1]) + rng.normal(0.0, noise, (window, window))
        tv = tex(gt[0] + p[0], gt[1] + p[1]) + rng.normal(0.0, noise, (template, template))
        w[k] = np.clip(np.round(wv), 0, 255).astype(np.uint8)
        t[k] = np.clip(np.round(tv), 0, 255).astype(np.uint8)
    return t, w, truth


# ---------------------------------------------------------------------------------------------
# warp


def warp_error(src, H, out_shape, cfg: WarpConfig | None = None, margin: float = 1.0) -> dict:
    """Fixed warp against the float reference, in grey levels, on interior pixels.

    Interior: output pixels whose exact source point lies at least ``margin`` px inside the
    source (border handling is exact in both and not what is measured).

    Returns
    -------
    dict: ``pixels`` (interior), ``within_1`` (fraction with |fixed - float| <= 1 grey level),
    ``error`` (distribution of fixed - float: n, mean, std, p99_abs, max_abs), ``coord_error``
    (fixed - exact source coordinates, px, both axes pooled), ``border_fixed``/``border_float``
    and the fixed model's ``overflow``.
    """
    cfg = cfg or WarpConfig()
    fx = warp_fixed.warp(src, H, out_shape, cfg)
    fl = warp_ref.warp(src, H, out_shape, cfg)
    pts = fl.coords
    rows, cols = np.asarray(src).shape[-2:]
    inside = ((pts[..., 0] >= margin) & (pts[..., 0] <= cols - 1 - margin)
              & (pts[..., 1] >= margin) & (pts[..., 1] <= rows - 1 - margin))
    err = (fx.dst_value - fl.dst)[inside]
    cerr = (fx.coords_value - fl.coords)[inside]
    return {"pixels": int(inside.sum()), "within_1": float(np.mean(np.abs(err) <= 1.0)) if err.size else None,
            "error": _dist(err), "coord_error": _dist(cerr),
            "border_fixed": int(np.sum(fx.border)), "border_float": int(np.sum(fl.border)),
            "overflow": fx.status["overflow"]}


# ---------------------------------------------------------------------------------------------
# ncc


def ncc_score_error(templates, windows, cfg: NCCConfig | None = None) -> dict:
    """Fixed NCC scores against the float64 (exact-sum) reference, all positions.

    Returns ``error`` (distribution of fixed - float), ``within_2**-10`` (fraction), and the
    fixed model's status.
    """
    cfg = cfg or NCCConfig()
    fx = ncc_fixed.ncc(templates, windows, cfg)
    fl = ncc_ref.ncc(templates, windows, cfg)
    err = fx.score_value - fl.score
    return {"error": _dist(err), "within_2**-10": float(np.mean(np.abs(err) <= 2.0 ** -10)),
            "status": fx.status}


def opencv_score_error(templates, windows, cfg: NCCConfig | None = None, min_std: float = 16.0) -> dict:
    """Fixed NCC scores against ``cv2.matchTemplate(TM_CCOEFF_NORMED)`` (float32).

    OpenCV's float32 sums lose accuracy on near-flat windows (measured against the exact NCC
    on real-texture cases, its error grows like 0.005 / std of the window patch: up to 0.01 below
    1 grey level, 6e-4 at 8, 3e-4 at 16), so only positions whose window patch has a standard deviation of
    at least ``min_std`` grey levels are compared (``compared`` counts them).
    """
    import cv2

    cfg = cfg or NCCConfig()
    t = np.asarray(templates)
    w = np.asarray(windows)
    fx = ncc_fixed.ncc(t, w, cfg, keep_sums=True)
    n = float(t.shape[-1] * t.shape[-2])
    std = np.sqrt(np.maximum(fx.sums["den_w"].astype(np.float64), 0.0)) / n
    cv = np.stack([cv2.matchTemplate(w[k], t[k], cv2.TM_CCOEFF_NORMED) for k in range(t.shape[0])])
    keep = std >= min_std
    err = (fx.score_value - cv)[keep]
    return {"compared": int(keep.sum()), "positions": int(keep.size), "error": _dist(err)}


def peak_agreement(templates, windows, cfg: NCCConfig | None = None, margin: float = 2.0 ** -9) -> dict:
    """How often the fixed model's integer peak is the float reference's.

    A case is unambiguous when the float best score exceeds the second-best position's by more
    than ``margin`` (a difference the fixed score error cannot overturn). Returns ``cases``,
    ``unambiguous``, ``agree`` (among the unambiguous), ``rate`` and ``agree_all`` (all cases).
    """
    cfg = cfg or NCCConfig()
    fx = ncc_fixed.ncc(templates, windows, cfg)
    fl = ncc_ref.ncc(templates, windows, cfg)
    s = fl.score.reshape(fl.score.shape[0], -1)
    top2 = np.sort(s, axis=1)[:, -2:]
    unamb = (top2[:, 1] - top2[:, 0]) > margin
    same = np.all(fx.peak == fl.peak, axis=1)
    nu = int(unamb.sum())
    return {"cases": int(s.shape[0]), "unambiguous": nu, "agree": int(np.sum(same & unamb)),
            "rate": float(np.sum(same & unamb) / nu) if nu else None, "agree_all": float(np.mean(same))}


def subpixel_error(templates, windows, truth, cfg: NCCConfig | None = None, implementation: str = "fixed") -> dict:
    """Location error (peak + subpixel - true position), px, of one implementation.

    ``implementation`` is ``"fixed"`` (hdl_models) or ``"float"`` (frontend). Returns the
    distribution of the errors of both axes pooled (``error``: n, mean, std, p99_abs, max_abs),
    per axis (``row``, ``col``) and the fraction of cases whose integer peak is the rounded truth.
    """
    cfg = cfg or NCCConfig()
    if implementation not in ("fixed", "float"):
        raise NCCError(f"implementation must be 'fixed' or 'float', got {implementation!r}")
    res = (ncc_fixed if implementation == "fixed" else ncc_ref).ncc(templates, windows, cfg)
    truth = np.asarray(truth, np.float64)
    err = res.location - truth
    return {"error": _dist(err), "row": _dist(err[:, 0]), "col": _dist(err[:, 1]),
            "integer_peak_correct": float(np.mean(np.all(res.peak == np.round(truth), axis=1)))}


# ---------------------------------------------------------------------------------------------
# all of it


def study(seed: int = 0, quick: bool = False, warp_cfg: WarpConfig | None = None,
          ncc_cfg: NCCConfig | None = None) -> dict:
    """Every statistic of this module on seeded cases, for one pair of configurations."""
    n_warp, n_ncc = (100, 50) if quick else (1000, 400)
    rng = np.random.default_rng(seed)
    warp_cfg = warp_cfg or WarpConfig()
    ncc_cfg = ncc_cfg or NCCConfig()
    src, H = warp_cases(n_warp, rng, warp_cfg.src_size, warp_cfg.out_size)
    T = (warp_cfg.out_size, warp_cfg.out_size)
    t, w, truth = ncc_cases(n_ncc, rng, ncc_cfg.template_size, ncc_cfg.window_size)
    ts, ws, truth_s = subpixel_cases(n_ncc, rng, ncc_cfg.template_size, min(ncc_cfg.window_size, ncc_cfg.template_size + 20))
    return {
        "warp": warp_error(src, H, T, warp_cfg),
        "ncc_score": ncc_score_error(t, w, ncc_cfg),
        "ncc_vs_opencv": opencv_score_error(t, w, ncc_cfg),
        "peak_agreement": peak_agreement(t, w, ncc_cfg),
        "subpixel_fixed": subpixel_error(ts, ws, truth_s, ncc_cfg, "fixed"),
        "subpixel_float": subpixel_error(ts, ws, truth_s, ncc_cfg, "float"),
        "cases": {"warp": n_warp, "ncc": n_ncc, "seed": seed},
    }


def stage_stats(design, seed: int, cases: int) -> dict:
    """The study's statistics of the warp and the correlator of ``design`` against float
    (registry ``StageSpec.stats`` of ``ncc``): :func:`study` in its quick size on one seeded stream,
    the warp's cases first (the warp engine feeds the correlator, so the two are measured
    together; ``cases`` is the FFT matcher's count and not used here). Plain values by result key."""
    wn = study(seed=seed, quick=True, warp_cfg=design.warp, ncc_cfg=design.ncc)
    return {"warp": wn["warp"], "ncc_score": wn["ncc_score"], "ncc_peak": wn["peak_agreement"],
            "subpixel_fixed": wn["subpixel_fixed"], "subpixel_float": wn["subpixel_float"]}
