"""Directed case sets for ncc_engine (tests/test_cocotb_ncc.py): real-image cases cut from
scikit-image's lunar photograph, and a seed-ROM cover whose denominators hit every ROM word.

Both return uint8 arrays (templates [n, T, T], windows [n, W, W]); the bench
(``listed_cases_match_the_model``) runs the live model on them, so no expected values are kept.
"""

from __future__ import annotations

import numpy as np

from hdl_models.ncc import NCCConfig, ncc


def moon_cases(seed: int, n: int, T: int, W: int, min_std: float = 8.0) -> tuple:
    """n (template, window) pairs from ``skimage.data.moon()`` (512 x 512, shipped with scikit-image:
    no download), as map-to-frame matching meets them: the window is a W x W crop of the image,
    the template a T x T patch of the same ground inside it, seen in another "frame". As a
    front end picks templates where there is texture (much of the photograph is smooth mare),
    the patch is the first of up to 200 random draws whose grey-level std is >= ``min_std``:

    k % 3 == 0: the image shifted by a random subpixel amount (bilinear, cv2.warpAffine) before
                the patch is cut, plus noise sigma 2: the peak falls between positions;
    k % 3 == 1: the patch itself (a peak of 1.0 at its offset);
    k % 3 == 2: another exposure: gain 0.8..1.2, offset -20..20, Gaussian noise sigma 3.
    """
    import cv2
    import skimage.data

    img = skimage.data.moon()
    assert img.dtype == np.uint8 and img.ndim == 2
    rng = np.random.default_rng(seed)
    ts = np.empty((n, T, T), np.uint8)
    ws = np.empty((n, W, W), np.uint8)
    H, Wd = img.shape
    for k in range(n):
        for _ in range(200):
            r0 = int(rng.integers(1, H - W - 1))
            c0 = int(rng.integers(1, Wd - W - 1))
            dr, dc = (int(v) for v in rng.integers(0, W - T + 1, 2))
            if img[r0 + dr:r0 + dr + T, c0 + dc:c0 + dc + T].std() >= min_std:
                break
        else:
            raise AssertionError(f"no patch of std >= {min_std} in 200 draws")
        ws[k] = img[r0:r0 + W, c0:c0 + W]
        src = img.astype(np.float64)
        if k % 3 == 2:
            src = src * rng.uniform(0.8, 1.2) + rng.uniform(-20, 20) + rng.normal(0, 3, src.shape)
        elif k % 3 == 0:
            sx, sy = rng.uniform(-0.5, 0.5, 2)
            m = np.float64([[1, 0, sx], [0, 1, sy]])
            src = cv2.warpAffine(img, m, (Wd, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
            src = src.astype(np.float64) + rng.normal(0, 2, src.shape)
        patch = src[r0 + dr:r0 + dr + T, c0 + dc:c0 + dc + T]
        ts[k] = np.clip(np.round(patch), 0, 255).astype(np.uint8)
    return ts, ws


def rom_index(den, lut_bits: int, frac: int) -> np.ndarray:
    """The seed-ROM word (0 .. 3 * 2**(L-2) - 1) that rsqrt(max(den, 1)) reads, as
    hdl_models.units.rsqrt.rsqrt_raw and ncc_rsqrt.v address it (x_frac = 0): the top L bits of the
    mantissa m = x * 2**(F - 2k), k = floor(msb(x) / 2), less the unused first quarter."""
    x = np.maximum(np.asarray(den, dtype=np.int64), 1)
    p = np.floor(np.log2(x.astype(np.float64))).astype(np.int64)
    # log2 of a float can be one off next to a power of two: correct p so that 2**p <= x < 2**(p+1)
    p = np.where((np.int64(1) << p) > x, p - 1, p)
    p = np.where((np.int64(1) << (p + 1)) <= x, p + 1, p)
    sh = frac - 2 * (p >> 1)
    m = np.where(sh >= 0, x << np.maximum(sh, 0), x >> np.maximum(-sh, 0))
    return (m >> (frac + 2 - lut_bits)) - (1 << (lut_bits - 2))


def rom_cover_cases(cfg: NCCConfig, seed: int, hits: int = 2, min_score: float = 0.25,
                    pool: int = 6000, max_cases: int = 400) -> tuple:
    """Cases whose denominators read every word of the seed ROM of ``cfg.rsqrt``.

    Every position's den_w and every case's den_t go through the rsqrt unit; a word counts as
    covered once ``hits`` positions read it (through den_w) with |score| >= ``min_score`` (so that
    a wrong word moves a score an LSB or more where the score format resolves it), or once a case's
    den_t reads it (y_t scales every score of its case). Candidates: random windows of graded
    contrast (uniform noise of a random span around a random level), their templates cut out
    with noise, and templates of random contrast; picked greedily, most new cover first.

    Returns (templates, windows, covered) with ``covered`` the boolean per ROM word (all True,
    else AssertionError naming the words left).
    """
    L, F = cfg.rsqrt.lut_bits, cfg.rsqrt.frac
    T, W = cfg.template_size, cfg.window_size
    R = W - T + 1
    words = 3 * (1 << (L - 2))
    rng = np.random.default_rng(seed)
    ts = np.empty((pool, T, T), np.uint8)
    ws = np.empty((pool, W, W), np.uint8)
    for k in range(pool):
        # log-uniform span 1..255: the denominators' mantissas land all over [1, 4) at every scale
        span = int(np.exp(rng.uniform(0, np.log(256))))
        lo = int(rng.integers(0, 256 - span + 1))
        ws[k] = rng.integers(lo, lo + span, (W, W))
        r, c = (int(v) for v in rng.integers(0, R, 2))
        if k % 2:
            ts[k] = np.clip(ws[k, r:r + T, c:c + T] + rng.normal(0, max(span / 8, 0.5), (T, T)), 0, 255).round()
        else:
            tspan = int(np.exp(rng.uniform(0, np.log(256))))
            tlo = int(rng.integers(0, 256 - tspan + 1))
            ts[k] = rng.integers(tlo, tlo + tspan, (T, T))
    res = ncc(ts, ws, cfg, keep_sums=True)
    score = res.score.astype(np.float64) * 2.0 ** -cfg.score_fmt.frac
    iw = rom_index(res.sums["den_w"], L, F).reshape(pool, -1)
    strong = (np.abs(score) >= min_score).reshape(pool, -1)
    it = rom_index(res.sums["den_t"], L, F).reshape(pool)
    # add[k, a]: strong positions of candidate k that read word a
    add = np.zeros((pool, words), np.int64)
    np.add.at(add, (np.repeat(np.arange(pool), iw.shape[1])[strong.ravel()], iw.ravel()[strong.ravel()]), 1)
    count = np.zeros(words, np.int64)
    covered = np.zeros(words, bool)
    chosen = []
    left = np.ones(pool, bool)
    while not covered.all() and len(chosen) < max_cases:
        need = np.where(covered, 0, hits - count)
        gains = np.minimum(add, need).sum(axis=1) + np.where(covered[it], 0, hits)
        gains[~left] = -1
        k = int(gains.argmax())
        if gains[k] <= 0:
            break
        chosen.append(k)
        left[k] = False
        count += add[k]
        covered |= count >= hits
        covered[it[k]] = True
    missing = np.flatnonzero(~covered)
    assert not len(missing), f"{len(missing)} ROM words not covered by {len(chosen)} cases: {missing[:20]}"
    return ts[chosen], ws[chosen], covered
