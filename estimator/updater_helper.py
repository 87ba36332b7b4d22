"""What the updaters share (OpenVINS ``UpdaterHelper`` style): the update report, the χ² gate's
threshold and the camera-calibration blocks that move every measured pixel.

- :class:`UpdateReport`   — what one :meth:`estimator.ekf.Ekf.update` did
- :func:`chi2_threshold`  — the gate of section IV-F at a confidence and a number of dof
- :class:`PixelConsider`  — camera consider blocks: pixel Jacobians and the online correction
- :class:`Updater`        — what an updater is built from (the ML and OF updaters' base)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from .errors import EstimatorError

__all__ = ["UpdateReport", "PixelConsider", "Updater", "bump", "chi2_threshold"]


@lru_cache(maxsize=512)
def chi2_threshold(confidence: float, dof: int) -> float:
    """The χ² quantile ``confidence`` with ``dof`` degrees of freedom (cached)."""
    from .consistency import chi2_ppf  # scipy.stats.chi2.ppf bit for bit, without importing scipy.stats

    return chi2_ppf(confidence, dof)


def bump(d: dict, key: str, n: int = 1) -> None:
    """``d[key] += n`` (from 0), nothing when ``n`` is 0."""
    if n:
        d[key] = d.get(key, 0) + n


@dataclass
class UpdateReport:
    """What one :meth:`Ekf.update` did.

    Rejection reasons — ML: ``"nan"`` (measurement or landmark not finite), ``"behind"``
    (predicted depth ≤ ``min_depth_m``), ``"outside"`` (predicted far outside the image),
    ``"chi2"`` (Mahalanobis gate). OF tracks: ``"too_short"`` (fewer than
    ``of_min_observations`` usable observations), ``"behind"`` and ``"triangulation"``
    (triangulation failed: negative depth, too little parallax, no convergence), ``"chi2"``.
    ``of_obs_dropped`` counts single OF observations dropped before that: ``"nan"``,
    ``"clone_gone"`` (clone no longer, or not yet, in the window), ``"duplicate"`` (a second
    observation from the same clone).
    """

    t: float
    applied: bool = False
    ml_used: int = 0
    ml_rejected: dict = field(default_factory=dict)
    of_used: int = 0
    of_rejected: dict = field(default_factory=dict)
    of_obs_dropped: dict = field(default_factory=dict)
    rows: int = 0
    rows_compressed: int = 0
    iterations: int = 0
    ml_chi2: list = field(default_factory=list)
    of_chi2: list = field(default_factory=list)
    marginalized: list = field(default_factory=list)
    seconds: float = 0.0
    note: str = ""

    @property
    def ml_rejected_total(self) -> int:
        return sum(self.ml_rejected.values())

    @property
    def of_rejected_total(self) -> int:
        return sum(self.of_rejected.values())


class PixelConsider:
    """The camera consider blocks (:meth:`Ekf.add_camera_consider`): ``[(name, jacobian), ...]``,
    ``jacobian(uv)`` mapping measured pixels (n, 2) to ``∂uv_measured/∂e`` (n, 2, d)."""

    def __init__(self):
        self.blocks: list = []       # [(block name, uv (n, 2) -> (n, 2, d) Jacobian)]

    def add(self, name: str, jacobian) -> None:
        self.blocks.append((name, jacobian))

    def calibrated(self, state, uv: np.ndarray) -> np.ndarray:
        """Measured pixels ``uv`` (n, 2) corrected by the estimated camera blocks: ``uv − J ê``."""
        for name, fn in self.blocks:
            est = state.estimated.get(name)
            if est is not None and len(uv) and np.any(est):
                uv = uv - np.asarray(fn(uv), dtype=np.float64) @ est
        return uv

    def jacobians(self, state, uv: np.ndarray) -> tuple:
        """((name, (n, 2, d)), ...) of the camera consider blocks at measured pixels ``uv`` (n, 2)."""
        out = []
        for name, fn in self.blocks:
            sl = state.block_slice(name)
            J = np.asarray(fn(uv), dtype=np.float64)
            if J.shape != (uv.shape[0], 2, sl.stop - sl.start) or not np.all(np.isfinite(J)):
                raise EstimatorError(f"camera consider {name!r}: its jacobian gave shape {J.shape}, "
                                     f"expected a finite ({uv.shape[0]}, 2, {sl.stop - sl.start}) array")
            out.append((name, J))
        return tuple(out)


class Updater:
    """An updater: turns one kind of measurement into blocks of whitened rows for the joint
    update, reading the state, never changing it.

    Parameters
    ----------
    params : FilterParams
    camera : CameraModel
    pixels : PixelConsider, the camera consider blocks (shared by the ML and OF updaters).
    """

    def __init__(self, params, camera, pixels: PixelConsider):
        self.params = params
        self.camera = camera
        self.pixels = pixels
