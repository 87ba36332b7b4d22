"""Measured noise of an image front end: ML and OF error distributions from closed-loop runs.

The image front end knows, for every measurement it hands to the filter, how far it is from the
truth the simulator knows (:mod:`frontend.pipeline`: the matched landmark projected with the true
pose; an OF observation against the projection of its true ground point). This module turns
those errors into a :class:`~frontend.noise_model.NoiseModel` (schema ``visinav-noise/1``) per
altitude bin: bias per image axis, σ of the inliers, outlier rate, count. Two uses:

1. the oracle front end loads it (``OracleConfig(noise_model=path)``), so fast Monte Carlo runs
   draw the measured hardware noise without rendering an image;
2. the image front end loads it (``PipelineConfig.noise.noise_model``) to tell the filter the σ it
   actually achieves.

Outliers are classified per bin robustly: an error beyond ``outlier_sigma`` times the bin's
robust σ (1.4826 MAD per axis, at least ``min_outlier_px``) is an outlier; σ and bias come from
the inliers (:func:`frontend.noise_model.measure` on each bin).

Not all of the error is independent between the measurements of one image: map errors (the
DEM's band limit, the relief inside a template, the illumination difference) repeat for every
landmark of a region, and shift all MLs of an image together. Per bin, ``correlated_px`` is the
spread of the per-image mean error beyond what independent errors would give, and
``sigma_filter_px = sqrt(σ² + n σ_c²)`` (n the median measurements per image) is the σ that a
filter treating the errors as independent must be told so that its information about the
image's common error is right. The file keeps both: ``sigma_px`` (what the hardware's errors
look like one by one: what the oracle draws) and, per table, ``sigma_filter_px`` (what the image
front end tells the filter, :func:`filter_sigma_table`).

What the measured σ cannot show: errors that repeat *between* images (the same ground seen again
carries the same map error; matches that lean on the predicted pose err with it). A filter counts
that information again with every image and grows overconfident, however well each image's σ is
measured. :func:`calibrate_filter_sigma` therefore tunes the σ told to the filter by the NEES of
the very runs that measured the errors (covariance tuning by Monte Carlo, per altitude bin), and
the file records the factor and the NEES it came from (``consistency_factor``, ``nees_ratio``,
``sigma_calibrated_px`` in ``meta.ml_bins``; the table's ``sigma_filter_px`` is what an image
front end tells). The oracle keeps telling the uncalibrated ``sigma_filter_px``: its drawn errors
do not repeat between images.

Typical use (what ``visinav descend --characterize FILE`` does)::

    model = noise_model_from_errors(fe.error_table()["ml"], fe.error_table()["of"],
                                    source="fixed front end, short, seed 0")
    write_noise_model(model, "fixed_noise.json")
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from .noise_model import AltitudeTable, NoiseModel, NoiseModelError, measure

#: Altitude bin edges (m) of the ML table: ML phase 2 (1600 -> 230 m) in steps where the
#: camera's ground resolution changes by ~1.4x, and ML phase 1 (3800 -> 3100 m).
ML_EDGES = (0.0, 330.0, 450.0, 600.0, 800.0, 1100.0, 1600.0, 3000.0, 3450.0, 100000.0)
#: Altitude bin edges (m) of the OF table (330 m -> touchdown).
OF_EDGES = (0.0, 25.0, 50.0, 100.0, 165.0, 230.0, 330.0, 100000.0)


def _rows(a, what: str) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.size == 0:
        return np.zeros((0, 3))
    if a.ndim != 2 or a.shape[1] < 3:
        raise NoiseModelError(f"{what} errors must be rows (alt, e_u, e_v[, u, v]), got shape {a.shape}")
    a = a[:, :3]
    return a[np.isfinite(a).all(axis=1)]


def _robust_sigma(e: np.ndarray) -> float:
    med = np.median(e, axis=0)
    return float(np.mean(1.4826 * np.median(np.abs(e - med), axis=0)))


def _correlated(alt: np.ndarray, e: np.ndarray, inl: np.ndarray) -> float:
    """RMS of the per-image mean error beyond independent errors (px); images are the distinct
    altitudes of the rows (every image has its own)."""
    keys, inv = np.unique(alt[inl], return_inverse=True)
    if len(keys) < 3:
        return 0.0
    ei = e[inl]
    n = np.bincount(inv)
    means = np.stack([np.bincount(inv, ei[:, k]) / n for k in range(2)], axis=1)
    var_w = np.mean(np.var(ei, axis=0))
    ok = n >= 3
    if ok.sum() < 3:
        return 0.0
    excess = np.mean(means[ok] ** 2) - var_w * np.mean(1.0 / n[ok])
    return float(np.sqrt(max(excess, 0.0)))


def table_from_errors(rows, edges, outlier_sigma: float = 5.0, min_outlier_px: float = 1.0,
                      min_count: int = 5, what: str = "noise") -> tuple[AltitudeTable, list]:
    """One :class:`AltitudeTable` from error rows (alt, e_u, e_v) and the per-bin extras.

    Bins with fewer than ``min_count`` inlier rows take the statistics of the nearest measured bin
    (and say so in the extras: ``borrowed_from``).

    Returns
    -------
    (table, extras) with extras a list of dicts per bin: ``outlier_px`` (the threshold used),
    ``robust_sigma_px``, ``correlated_px``, ``per_image`` (median measurements per image),
    ``sigma_filter_px``, ``count``, ``borrowed_from`` (or None).
    """
    a = _rows(rows, what)
    edges = tuple(float(x) for x in edges)
    if len(edges) < 2 or list(edges) != sorted(edges):
        raise NoiseModelError(f"altitude edges must be increasing, at least two: {edges}")
    n_bins = len(edges) - 1
    sig, bias, rate, count, extras = [None] * n_bins, [None] * n_bins, [0.0] * n_bins, [0] * n_bins, []
    for i, (lo, hi) in enumerate(zip(edges[:-1], edges[1:])):
        sel = (a[:, 0] >= lo) & (a[:, 0] < hi)
        e, alt = a[sel, 1:3], a[sel, 0]
        count[i] = int(len(e))
        ex = {"alt_lo": lo, "alt_hi": hi, "count": int(len(e)), "borrowed_from": None}
        rs = _robust_sigma(e) if len(e) else 0.0
        thr = max(min_outlier_px, outlier_sigma * rs)
        # a bin is measured when it holds min_count *inliers*: a bin of a few scattered rows
        # borrows like an empty one (before, measure() refused the whole table for it)
        inl = np.linalg.norm(e, axis=1) <= thr
        if int(inl.sum()) >= min_count:
            t = measure(e, alt, (lo, hi), outlier_px=thr)
            sig[i], bias[i], rate[i] = t.sigma_px[0], t.bias_px[0], t.outlier_rate[0]
            corr = _correlated(alt, e, inl)
            per_image = float(np.median(np.unique(alt[inl], return_counts=True)[1]))
            ex.update(outlier_px=thr, robust_sigma_px=rs, correlated_px=corr, per_image=per_image,
                      sigma_filter_px=float(np.sqrt(sig[i] ** 2 + per_image * corr ** 2)))
        extras.append(ex)
    good = [i for i in range(n_bins) if sig[i] is not None]
    if not good:
        raise NoiseModelError(f"{what}: no altitude bin has {min_count} or more measurements ({len(a)} in all): "
                              f"nothing to characterize")
    for i in range(n_bins):
        if sig[i] is None:
            j = min(good, key=lambda g: abs(g - i))
            sig[i], bias[i], rate[i] = sig[j], bias[j], rate[j]
            extras[i]["borrowed_from"] = j
            extras[i]["sigma_filter_px"] = extras[j]["sigma_filter_px"]
    tab = AltitudeTable(edges, tuple(float(s) for s in sig), tuple(tuple(float(v) for v in b) for b in bias),
                        tuple(float(min(r, 0.99)) for r in rate), tuple(count))
    return tab, extras


def noise_model_from_errors(ml_rows, of_rows, *, ml_edges=ML_EDGES, of_edges=OF_EDGES, outlier_sigma: float = 5.0,
                            min_outlier_px: float = 1.0, source: str = "measured", meta: dict | None = None) -> NoiseModel:
    """A :class:`NoiseModel` from the error rows of image front ends.

    Parameters
    ----------
    ml_rows, of_rows : array-like (n, >= 3)
        Rows (alt, e_u, e_v, ...) as :meth:`frontend.pipeline.ImageFrontend.error_table` gives
        (several runs: stacked).
    ml_edges, of_edges : altitude bin edges (m)
    outlier_sigma, min_outlier_px : the robust outlier threshold per bin
    source : str
        What was measured (written into the model).
    meta : dict, extra provenance (front end, design, scenario, seeds)

    Returns
    -------
    NoiseModel; ``outlier_px`` (the spread of the oracle's drawn outliers) is the 95th percentile
    of the outliers' error magnitude, at least 3 px.
    """
    ml_tab, ml_ex = table_from_errors(ml_rows, ml_edges, outlier_sigma, min_outlier_px, what="ML")
    of_tab, of_ex = table_from_errors(of_rows, of_edges, outlier_sigma, min_outlier_px, what="OF")
    a = _rows(ml_rows, "ml")
    big = []
    for ex in ml_ex:
        if ex.get("outlier_px") is None or ex["borrowed_from"] is not None:
            continue
        sel = (a[:, 0] >= ex["alt_lo"]) & (a[:, 0] < ex["alt_hi"])
        n = np.linalg.norm(a[sel, 1:3], axis=1)
        big.extend(n[n > ex["outlier_px"]].tolist())
    # the oracle draws outliers uniformly in +-outlier_px per axis
    outlier_px = float(max(3.0, np.percentile(big, 95) / np.sqrt(2.0))) if big else 40.0
    m = dict(meta or {})
    m.update(generator="frontend.characterize", outlier_sigma=outlier_sigma, min_outlier_px=min_outlier_px,
             ml_bins=ml_ex, of_bins=of_ex, ml_count=int(len(a)), of_count=int(len(_rows(of_rows, "of"))))
    return NoiseModel(ml_tab, of_tab, outlier_px, source, m)


def consistency_factors(nees_rows, edges, dof: int = 3, max_factor: float = 4.0) -> list:
    """Per altitude bin, the factor on the σ told to the filter that the filter's own NEES asks for.

    The truth-based σ describe the errors one image at a time. Errors that repeat between images
    (the same ground seen again carries the same map error; matches that lean on the predicted
    pose err with it) are information a filter counts again with every image, and it grows
    overconfident however well each image's σ is measured. Closed-loop runs with the truth show
    by how much: in a bin whose average NEES is r times its ``dof``, the factor is ``sqrt(r)``
    (at least 1, at most ``max_factor``) - covariance tuning by Monte Carlo, bin by bin.

    Parameters
    ----------
    nees_rows : array-like (n, 4)
        Rows (alt, NEES position, NEES velocity, NEES attitude) of the runs' trajectories.
    edges : altitude bin edges (m)

    Returns
    -------
    list of (factor, mean NEES ratio or None) per bin; bins without rows get (1.0, None).
    """
    a = np.asarray(nees_rows, float)
    if a.ndim != 2 or a.shape[1] != 4:
        raise NoiseModelError(f"NEES rows must be (n, 4): alt, position, velocity, attitude; got {a.shape}")
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (a[:, 0] >= lo) & (a[:, 0] < hi) & np.all(np.isfinite(a[:, 1:]), axis=1)
        if not sel.any():
            out.append((1.0, None))
            continue
        r = float(np.max(np.mean(a[sel, 1:], axis=0)) / dof)
        out.append((float(np.clip(np.sqrt(max(r, 1.0)), 1.0, max_factor)), r))
    return out


def calibrate_filter_sigma(model: NoiseModel, nees_rows, told_rows, kinds=("ml",)) -> NoiseModel:
    """``model`` with the σ an image front end should tell the filter calibrated by the NEES of
    the runs that measured it.

    In each bin: ``sigma_calibrated_px = max(sigma_filter_px, told × factor)``, with ``told`` the
    median σ those runs told the filter (``told_rows``: (alt, σ) per image) and ``factor`` from
    :func:`consistency_factors` (``consistency_factor``, ``nees_ratio`` are recorded in the bins).
    The image front end tells ``sigma_calibrated_px`` (:func:`filter_sigma_table`); the oracle,
    whose drawn errors do not repeat between images, keeps telling ``sigma_filter_px``.
    """
    import copy

    meta = copy.deepcopy(model.meta or {})
    told = np.asarray(told_rows, float).reshape(-1, 2)
    told = told[np.all(np.isfinite(told), axis=1)]
    for kind in kinds:
        bins = meta.get(f"{kind}_bins")
        tab = model.table(kind)
        if not bins or len(bins) != len(tab.sigma_px):
            raise NoiseModelError(f"{kind}: the model has no measured bins to calibrate")
        for b, s, lo, hi, (k, r) in zip(bins, tab.sigma_px, tab.edges[:-1], tab.edges[1:],
                                       consistency_factors(nees_rows, tab.edges)):
            sf = float(b.get("sigma_filter_px", s))
            sel = (told[:, 0] >= lo) & (told[:, 0] < hi)
            t = float(np.median(told[sel, 1])) if sel.any() else sf
            b.update(consistency_factor=k, nees_ratio=r, sigma_told_px=t, sigma_calibrated_px=max(sf, t * k))
    meta["calibrated_by_nees"] = list(kinds)
    import dataclasses

    return dataclasses.replace(model, meta=meta, source=f"{model.source}; filter σ calibrated by NEES")


def write_noise_model(model: NoiseModel, path) -> Path:
    """Write ``model`` as JSON (schema visinav-noise/1) atomically; returns the path.

    A model from :func:`noise_model_from_errors` also gets each table's ``sigma_filter_px``
    (an extra key of the table; readers of the schema that do not know it ignore it)."""
    p = Path(path)
    if p.exists() and p.is_dir():
        raise NoiseModelError(f"noise model path is a directory: {p}")
    d = model.to_dict()
    for kind in ("ml", "of"):
        bins = (model.meta or {}).get(f"{kind}_bins")
        if bins and len(bins) == len(d[kind]["sigma_px"]) and all("sigma_filter_px" in b for b in bins):
            d[kind]["sigma_filter_px"] = [float(b.get("sigma_calibrated_px", b["sigma_filter_px"])) for b in bins]
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=p.parent, suffix=".json.tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(d, fh, indent=2, default=float)
        os.replace(tmp, p)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return p


def load_error_tables(paths) -> dict:
    """Stack the ``frontend_errors.npz`` files that ``visinav descend`` writes per run."""
    ml, of = [], []
    for path in paths:
        try:
            with np.load(path) as z:
                ml.append(np.asarray(z["ml"], float).reshape(-1, 5))
                of.append(np.asarray(z["of"], float).reshape(-1, 5))
        except FileNotFoundError:
            raise NoiseModelError(f"error table not found: {path}") from None
        except (KeyError, ValueError, OSError) as exc:
            raise NoiseModelError(f"{path}: not a front-end error table: {exc}") from None
    return {"ml": np.vstack(ml) if ml else np.zeros((0, 5)), "of": np.vstack(of) if of else np.zeros((0, 5))}


def filter_sigma_table(path, kind: str) -> AltitudeTable | None:
    """The ``sigma_filter_px`` of a noise model file's ``kind`` table (``"ml"``/``"of"``) as an
    :class:`AltitudeTable` (its σ column), or None when the file has none (a stated or older
    model): then ``sigma_px`` is what to tell the filter."""
    model = NoiseModel.load(path)  # validates the file, with its name in any error
    d = json.loads(Path(path).read_text())
    t = d[kind]
    sf = t.get("sigma_filter_px")
    if not sf:
        return None
    tab = model.table(kind)
    try:
        return AltitudeTable(tab.edges, tuple(float(v) for v in sf), tab.bias_px, tab.outlier_rate, tab.count)
    except NoiseModelError as exc:
        raise NoiseModelError(f"{path}: {kind}.sigma_filter_px: {exc}") from None
