"""Image-measurement noise models: a stated one, or one measured from closed-loop runs.

A :class:`NoiseModel` gives, for mapped landmarks (``"ml"``) and opportunistic features
(``"of"``), the measurement error statistics as a function of altitude: bias (px, per image
axis), standard deviation σ (px, per axis) and outlier rate. The oracle front end draws its
measurement errors from it, and the filter is told the same σ, so a Monte Carlo run with the
noise measured for a hardware front end reproduces that front end's effect on the landing
without rendering a single image. Files are JSON, schema ``visinav-noise/1``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fixedpoint.errors import WorkbenchError

SCHEMA = "visinav-noise/1"
KINDS = ("ml", "of")


class NoiseModelError(WorkbenchError):
    """A noise model that is malformed or inconsistent."""


#: the largest σ, bias or outlier spread a model may state (px): beyond it no match is a match
MAX_PX = 1e4
#: a noise model is a small file
MAX_FILE_BYTES = 16 << 20


def _real(v) -> bool:
    """A finite real number (not a bool, not a string)."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and bool(np.isfinite(v))


def _short(v) -> str:
    t = str(v)
    return t if len(t) <= 80 else t[:77] + "..."


def _check_meta(meta, where: str) -> dict:
    """The parts of ``meta`` the model reads (per-bin ``correlated_px``, ``sigma_filter_px``,
    ``borrowed_from``) must have the right types; the rest is free-form provenance."""
    if not isinstance(meta, dict):
        raise NoiseModelError(f"{where}: meta must be an object")
    for kind in KINDS:
        bins = meta.get(f"{kind}_bins")
        if bins is None:
            continue
        if not isinstance(bins, list) or not all(isinstance(b, dict) for b in bins):
            raise NoiseModelError(f"{where}: meta.{kind}_bins must be a list of objects")
        for i, b in enumerate(bins):
            for k in ("correlated_px", "sigma_filter_px", "sigma_calibrated_px"):
                v = b.get(k)
                if v is not None and not (_real(v) and 0 <= v <= MAX_PX):
                    raise NoiseModelError(f"{where}: meta.{kind}_bins[{i}].{k} must be a finite number in "
                                          f"0..{MAX_PX:g}, got {_short(v)}")
            v = b.get("borrowed_from")
            if v is not None and (isinstance(v, bool) or not isinstance(v, int)):
                raise NoiseModelError(f"{where}: meta.{kind}_bins[{i}].borrowed_from must be a bin index")
    return meta


@dataclass(frozen=True)
class AltitudeTable:
    """Error statistics in altitude bins ``[edges[i], edges[i+1])`` (m), one row per bin.

    Altitudes beyond the first/last edge take the first/last bin.
    """

    edges: tuple
    sigma_px: tuple
    bias_px: tuple = ()
    outlier_rate: tuple = ()
    count: tuple = ()

    def __post_init__(self):
        # every number is checked for type, finiteness and range: one NaN bias or a bin of zero
        # width would silently make every measurement an outlier and the landing kilometres off
        if not all(_real(e) for e in self.edges):
            raise NoiseModelError(f"altitude edges must be finite numbers: {_short(self.edges)}")
        n = len(self.edges) - 1
        if n < 1 or any(not b > a for a, b in zip(self.edges[:-1], self.edges[1:])):
            raise NoiseModelError(f"altitude edges must be strictly increasing (no empty bin), at least two: "
                                  f"{_short(self.edges)}")
        if self.edges[0] < -1e4 or self.edges[-1] > 1e9:
            raise NoiseModelError(f"altitude edges must lie in -1e4..1e9 m: {_short(self.edges)}")
        if len(self.sigma_px) != n:
            raise NoiseModelError(f"{n} bins but {len(self.sigma_px)} sigma values")
        if not all(_real(s) and 0 < s <= MAX_PX for s in self.sigma_px):
            raise NoiseModelError(f"sigma_px must be finite, > 0 and <= {MAX_PX:g} px: {_short(self.sigma_px)}")
        if self.bias_px and len(self.bias_px) != n:
            raise NoiseModelError(f"{n} bins but {len(self.bias_px)} bias rows")
        for b in self.bias_px:
            if (not isinstance(b, (tuple, list)) or len(b) != 2
                    or not all(_real(v) and abs(v) <= MAX_PX for v in b)):
                raise NoiseModelError(f"bias_px rows must be two finite numbers within +-{MAX_PX:g} px: "
                                      f"{_short(self.bias_px)}")
        if self.outlier_rate and (len(self.outlier_rate) != n
                                  or not all(_real(r) and 0 <= r < 1 for r in self.outlier_rate)):
            raise NoiseModelError(f"outlier_rate needs {n} values in [0, 1): {_short(self.outlier_rate)}")
        if self.count and (len(self.count) != n or not all(isinstance(c, (int, np.integer)) and not
                                                          isinstance(c, bool) and c >= 0 for c in self.count)):
            raise NoiseModelError(f"count needs {n} integers >= 0: {_short(self.count)}")

    def _bin(self, alt: float) -> int:
        return int(np.clip(np.searchsorted(self.edges, alt, side="right") - 1, 0, len(self.sigma_px) - 1))

    def at(self, alt: float) -> tuple[float, np.ndarray, float]:
        """(σ px, bias (2,) px, outlier rate) at altitude ``alt``."""
        i = self._bin(alt)
        bias = np.asarray(self.bias_px[i], dtype=float) if self.bias_px else np.zeros(2)
        rate = float(self.outlier_rate[i]) if self.outlier_rate else 0.0
        return float(self.sigma_px[i]), bias, rate


@dataclass(frozen=True)
class NoiseModel:
    """Noise of ML and OF measurements vs altitude, and the outliers' spread (px)."""

    ml: AltitudeTable
    of: AltitudeTable
    outlier_px: float = 40.0
    source: str = "stated"
    meta: dict = field(default_factory=dict, hash=False, compare=False)

    @classmethod
    def constant(cls, sigma_px: float = 0.5, outlier_rate: float = 0.0, outlier_px: float = 40.0,
                 of_sigma_px: float | None = None) -> "NoiseModel":
        """The same σ and outlier rate at every altitude."""
        edges = (0.0, 1e6)
        ml = AltitudeTable(edges, (float(sigma_px),), ((0.0, 0.0),), (float(outlier_rate),))
        of = AltitudeTable(edges, (float(of_sigma_px or sigma_px),), ((0.0, 0.0),), (0.0,))
        return cls(ml, of, float(outlier_px), "stated")

    def common_at(self, kind: str, alt: float) -> tuple[float, float]:
        """(σ_c, σ told to a filter) at ``alt``: the per-axis σ of the error that all
        measurements of one image share, and ``sqrt(σ² + n σ_c²)``, as a measured model's
        ``meta`` records them per bin (:mod:`frontend.characterize`); (0, σ) when it has none."""
        tab = self.table(kind)
        sigma = tab.at(alt)[0]
        bins = (self.meta or {}).get(f"{kind}_bins")
        if not bins or len(bins) != len(tab.sigma_px):
            return 0.0, sigma
        b = bins[tab._bin(alt)]
        if b.get("borrowed_from") is not None and 0 <= int(b["borrowed_from"]) < len(bins):
            b = {**bins[int(b["borrowed_from"])], **{k: v for k, v in b.items() if k == "sigma_filter_px"}}
        corr = b.get("correlated_px")
        if corr is None or not np.isfinite(corr) or corr <= 0:
            return 0.0, sigma
        filt = b.get("sigma_filter_px")
        filt = float(filt) if filt is not None and np.isfinite(filt) and filt >= sigma else sigma
        return float(corr), filt

    def table(self, kind: str) -> AltitudeTable:
        if kind not in KINDS:
            raise NoiseModelError(f"kind must be one of {KINDS}, got {kind!r}")
        return getattr(self, kind)

    def to_dict(self) -> dict:
        def tab(t: AltitudeTable):
            return {"edges": list(t.edges), "sigma_px": list(t.sigma_px), "bias_px": [list(b) for b in t.bias_px],
                    "outlier_rate": list(t.outlier_rate), "count": list(t.count)}

        return {"schema": SCHEMA, "source": self.source, "outlier_px": self.outlier_px,
                "ml": tab(self.ml), "of": tab(self.of), "meta": self.meta}

    @classmethod
    def from_dict(cls, d: dict, where: str = "noise model") -> "NoiseModel":
        if not isinstance(d, dict) or d.get("schema") != SCHEMA:
            raise NoiseModelError(f"{where}: schema must be {SCHEMA!r}")

        def seq(t, key, kind, required=False):
            if key not in t and not required:
                return ()
            v = t.get(key)
            if not isinstance(v, (list, tuple)):
                raise NoiseModelError(f"{where}: {kind}.{key} must be a list, got {type(v).__name__}")
            return tuple(tuple(b) if isinstance(b, (list, tuple)) else b for b in v)

        tabs = {}
        for k in KINDS:
            t = d.get(k)
            if not isinstance(t, dict):
                raise NoiseModelError(f"{where}: {k} must be an object with edges and sigma_px")
            try:
                tabs[k] = AltitudeTable(seq(t, "edges", k, True), seq(t, "sigma_px", k, True), seq(t, "bias_px", k),
                                        seq(t, "outlier_rate", k), seq(t, "count", k))
            except NoiseModelError as exc:
                raise NoiseModelError(f"{where}: {k}: {exc}") from None
        opx = d.get("outlier_px", 40.0)
        if not (_real(opx) and 0 < opx <= MAX_PX):
            raise NoiseModelError(f"{where}: outlier_px must be a finite number in (0, {MAX_PX:g}], got {_short(opx)}")
        meta = _check_meta(d.get("meta", {}), where)
        return cls(tabs["ml"], tabs["of"], float(opx), str(d.get("source", "file")), dict(meta))

    @classmethod
    def load(cls, path: str | Path) -> "NoiseModel":
        """The validated noise model in JSON file ``path`` (a plain UTF-8 file, schema
        ``visinav-noise/1``, every number finite and in range); raises :class:`NoiseModelError`
        naming the file."""
        from fixedpoint.files import parse_json, read_text

        p = Path(path)
        # NaN and Infinity are parsed (as Python's json writes them) so that the field that holds
        # one is named by the checks of from_dict, which refuse every non-finite number
        data = parse_json(read_text(p, "noise model file", NoiseModelError, MAX_FILE_BYTES), p, "noise model",
                          NoiseModelError)
        return cls.from_dict(data, str(p))


def measure(errors_px: np.ndarray, alt: np.ndarray, edges, outlier_px: float = 3.0) -> AltitudeTable:
    """An :class:`AltitudeTable` from measured errors (n, 2) px at altitudes (n,).

    Errors beyond ``outlier_px`` (Euclidean) count as outliers; σ and bias are taken from the
    inliers (σ per axis averaged, robust to the outliers that a gate would reject anyway).
    """
    e = np.asarray(errors_px, float).reshape(-1, 2)
    a = np.asarray(alt, float).reshape(-1)
    edges = tuple(float(x) for x in edges)
    sig, bias, rate, count = [], [], [], []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (a >= lo) & (a < hi)
        eb = e[sel]
        inl = eb[np.linalg.norm(eb, axis=1) <= outlier_px] if eb.size else eb
        if len(inl) >= 5:
            sig.append(float(max(np.std(inl, axis=0).mean(), 0.02)))
            bias.append(tuple(float(v) for v in inl.mean(axis=0)))
        else:
            sig.append(float("nan"))
            bias.append((0.0, 0.0))
        rate.append(float(1 - len(inl) / len(eb)) if len(eb) else 0.0)
        count.append(int(len(eb)))
    # bins without enough data borrow from their nearest measured neighbour
    good = [i for i, s in enumerate(sig) if np.isfinite(s)]
    if not good:
        raise NoiseModelError("no altitude bin has enough measurements (>= 5) to estimate a noise model")
    for i, s in enumerate(sig):
        if not np.isfinite(s):
            j = min(good, key=lambda g: abs(g - i))
            sig[i], bias[i] = sig[j], bias[j]
    return AltitudeTable(edges, tuple(sig), tuple(bias), tuple(min(r, 0.99) for r in rate), tuple(count))
