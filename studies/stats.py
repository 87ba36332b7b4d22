"""Uncertainty of the study's numbers: seeded bootstrap confidence intervals, paired.

Every comparison the study report makes (a design against the reference, one condition against
another) is over *common units*: the same Monte Carlo seeds, the same rendered frames, the same
drawn prior errors. A paired comparison over those units removes what the units share (the
trajectory, the terrain under the camera, the drawn prior), so it resolves design differences
that two unpaired intervals would hide; and when even the paired interval holds both "no
difference" and "beyond the tolerance", the seeds cannot tell the designs apart, and the verdict
says so.

All intervals are percentile bootstrap intervals (Efron & Tibshirani 1993, ch. 13) drawn with an
explicit seed, so the same numbers give the same interval. Non-finite values (a frame in which a
design matched nothing has no σ) are dropped, pairwise for paired statistics; an empty input
gives ``None`` fields, never NaN.

Functions take plain 1-D numpy arrays (or lists) of per-unit values and return plain dicts::

    ci = bootstrap_ci(x)                       # {"est", "lo", "hi", "n"}: median and its 95 % CI
    d = paired_ci(design, ref)                 # median of the paired differences design - ref
    r = paired_ratio_ci(design, ref)           # median(design) / median(ref), units resampled jointly
    c = compare(design, ref, tolerance=0.05)   # "within" / "beyond" / "cannot tell" (relative)
"""

from __future__ import annotations

import math

import numpy as np

#: bootstrap resamples (percentile intervals; 2000 keeps the 2.5 % quantile's Monte Carlo error
#: below ~0.5 % of the interval's width)
N_BOOT = 2000
LEVEL = 0.95
SEED = 0x5EED


def _finite(x) -> np.ndarray:
    a = np.asarray(x, float).ravel()
    return a[np.isfinite(a)]


def _stat_fn(stat):
    if callable(stat):
        return stat
    if stat == "median":
        return lambda a, axis=None: np.median(a, axis=axis)
    if stat == "mean":
        return lambda a, axis=None: np.mean(a, axis=axis)
    raise ValueError(f"stat must be 'median', 'mean' or a function, got {stat!r}")


def _none(n=0) -> dict:
    return {"est": None, "lo": None, "hi": None, "n": int(n)}


def _resample_index(n: int, n_boot: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), n, 0xB007]))
    return rng.integers(0, n, size=(int(n_boot), n))


def _interval(est: float, boots: np.ndarray, level: float, n: int) -> dict:
    boots = boots[np.isfinite(boots)]
    if not boots.size:
        return {"est": float(est) if math.isfinite(est) else None, "lo": None, "hi": None, "n": int(n)}
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(boots, [a, 1.0 - a])
    return {"est": float(est), "lo": float(lo), "hi": float(hi), "n": int(n)}


def bootstrap_ci(x, stat="median", *, level: float = LEVEL, n_boot: int = N_BOOT, seed: int = SEED) -> dict:
    """Point estimate and percentile-bootstrap CI of ``stat`` of the finite values of ``x``.

    Parameters
    ----------
    x : array-like (n,)
        Per-unit values (one per seed or per frame; units as in the caller).
    stat : "median" | "mean" | callable(a, axis=None)
    level : float, confidence level of the two-sided interval (default 0.95)
    n_boot : int, resamples
    seed : int, the resampling seed (the same input and seed give the same interval)

    Returns
    -------
    dict ``est``, ``lo``, ``hi`` (None without data; ``lo``/``hi`` equal ``est`` for one value)
    and ``n`` (finite values used).
    """
    a = _finite(x)
    if not a.size:
        return _none()
    f = _stat_fn(stat)
    est = float(f(a))
    if a.size == 1:
        return {"est": est, "lo": est, "hi": est, "n": 1}
    idx = _resample_index(a.size, n_boot, seed)
    return _interval(est, f(a[idx], axis=1), level, a.size)


def _pairs(a, b) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(a, float).ravel()
    b = np.asarray(b, float).ravel()
    if a.shape != b.shape:
        raise ValueError(f"paired values need the same units: {a.shape} vs {b.shape}")
    ok = np.isfinite(a) & np.isfinite(b)
    return a[ok], b[ok]


def paired_ci(a, b, stat="median", **kw) -> dict:
    """CI of ``stat`` of the paired differences ``a - b`` over the units where both are finite.

    ``a`` and ``b`` hold the same units in the same order (e.g. seed k of the design and seed k of
    the reference). Returns :func:`bootstrap_ci`'s dict.
    """
    x, y = _pairs(a, b)
    return bootstrap_ci(x - y, stat, **kw)


def paired_ratio_ci(a, b, stat="median", *, level: float = LEVEL, n_boot: int = N_BOOT, seed: int = SEED) -> dict:
    """CI of ``stat(a) / stat(b)`` with the units resampled jointly (paired). None fields when
    the reference's statistic is 0 or there are no pairs."""
    x, y = _pairs(a, b)
    if not x.size:
        return _none()
    f = _stat_fn(stat)
    den = float(f(y))
    if den == 0.0:
        return _none(x.size)
    est = float(f(x)) / den
    if x.size == 1:
        return {"est": est, "lo": est, "hi": est, "n": 1}
    idx = _resample_index(x.size, n_boot, seed)
    fy = f(y[idx], axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(fy != 0, f(x[idx], axis=1) / fy, np.nan)
    return _interval(est, r, level, x.size)


#: the three answers of :func:`compare`
WITHIN, BEYOND, UNRESOLVED = "within", "beyond", "cannot tell"
#: Fewest common units from which :func:`compare` calls a difference shown. With n pairs all of one
#: sign, the percentile bootstrap's CI excludes 0 for any n (two seeds suffice), while the sign test
#: of that outcome has p = 2 * 0.5**n: below 0.05 first at n = 6.
MIN_PAIRS = 6


def compare(a, b, tolerance: float, *, higher_is_worse: bool = True, relative: bool = True, stat="median",
            **kw) -> dict:
    """Is ``a`` within ``tolerance`` of the reference ``b`` (paired over common units)?

    The paired difference ``d = a - b`` (``stat`` of the per-unit differences, with its bootstrap
    CI) is scaled by ``stat(b)`` when ``relative`` (a fraction of the reference), and turned to the
    worse direction (``higher_is_worse``). Then:

    * ``within``: the CI's worse end is at most ``tolerance`` (the seeds show it is no worse than
      that);
    * ``beyond``: the CI's better end is above ``tolerance`` (the seeds show it is worse);
    * ``cannot tell``: the CI holds both, or there are fewer than :data:`MIN_PAIRS` common units;
      the units cannot tell the two apart at this tolerance.

    Returns
    -------
    dict ``verdict``, ``diff`` (the worse-direction difference: est, lo, hi, n; relative or in the
    values' unit), ``ref`` (stat of ``b`` over the pairs), ``significant`` (the CI excludes 0 on the
    worse side).
    """
    x, y = _pairs(a, b)
    if not x.size:
        return {"verdict": UNRESOLVED, "diff": _none(), "ref": None, "significant": False}
    f = _stat_fn(stat)
    ref = float(f(y))
    d = bootstrap_ci(x - y, stat, **kw)
    sign = 1.0 if higher_is_worse else -1.0
    scale = abs(ref) if relative else 1.0
    if scale == 0.0:
        # a zero reference: any worse difference is infinitely relative; compare absolutely
        scale = 1.0
    lo, hi = sorted((sign * d["lo"] / scale, sign * d["hi"] / scale))
    diff = {"est": sign * d["est"] / scale, "lo": lo, "hi": hi, "n": d["n"]}
    if d["n"] < MIN_PAIRS:
        # too few units for any CI to show a difference (see MIN_PAIRS): reported, never decided
        return {"verdict": UNRESOLVED, "diff": diff, "ref": ref, "significant": False}
    if hi <= tolerance:
        v = WITHIN
    elif lo > tolerance:
        v = BEYOND
    else:
        v = UNRESOLVED
    return {"verdict": v, "diff": diff, "ref": ref, "significant": bool(lo > 0.0)}


def fmt_ci(ci: dict | None, fmt: str = "{:.3f}", none: str = "–") -> str:
    """``est [lo, hi]`` for a report (``none`` without data)."""
    if not ci or ci.get("est") is None:
        return none
    if ci.get("lo") is None or ci["lo"] == ci["hi"] == ci["est"]:
        return fmt.format(ci["est"])
    return f"{fmt.format(ci['est'])} [{fmt.format(ci['lo'])}, {fmt.format(ci['hi'])}]"
