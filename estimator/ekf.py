"""The paper's EKF (Algorithm 1, section IV): propagation, augmentation, ML and OF updates.

:class:`Ekf` owns a :class:`~estimator.state.State` and drives it with the functions of
:mod:`estimator.state_helper`. Typical use by a front end (one image)::

    ekf.propagate_to(t_img, imu_t, imu_wm, imu_am)   # IMU samples up to the image time
    cid = ekf.augment(t_img)                          # clone the camera pose (eqs. 12–13)
    ...                                               # d IMU steps later (footnote 1):
    rep = ekf.update(ml=[(cid, uv, p_LinG)], of=ended_tracks)

All measurements are pixels (see :mod:`estimator.measurements`); ``sigma_px`` is the
per-coordinate image noise σ_im in pixels.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Iterable, Sequence

import numpy as np

from sim.quaternion import qmul_kernel, qnormalize_kernel, quat_to_rot_kernel, skew_kernel, small_angle_quat_kernel

from .blas import single_threaded_blas
from .errors import EstimatorError, ImuGapError, ImuOrderError, ImuValueError, UnknownCloneError
from .health import HealthEvent, HealthMonitor, check_and_repair
from .measurements import (TRI_BEHIND, TRI_OK, nullspace_project, project_jacobians, qr_compress,
                           triangulate)
from .params import CameraModel, FilterParams, Planet
from .propagation import cov_kernel, step_kernel
from .state import CLONE_DIM, IMU_DIM, Clone, State
from .state_helper import (add_consider, augment_clone, extend_consider, gain_rows, inject_correction,
                           joseph_update, kalman_gain, schmidt_gain, shrink_consider)
from .state_helper import marginalize as _marginalize_clone

__all__ = ["Ekf", "UpdateReport", "MlBatch", "OfTrack"]

_TIME_EPS = 1e-9  # s: two times closer than this are the same instant


@lru_cache(maxsize=512)
def _chi2_threshold(confidence: float, dof: int) -> float:
    from .consistency import chi2_ppf  # scipy.stats.chi2.ppf bit for bit, without importing scipy.stats

    return chi2_ppf(confidence, dof)


@dataclass
class MlBatch:
    """Mapped-landmark measurements of one image (eq. 14).

    clone_id : the clone of the image's own time (from :meth:`Ekf.augment`).
    uv : (K, 2) measured pixels (u = column, v = row).
    p_LinG : (K, 3) landmark positions in G as the map gives them, m.
    map_block : name of a consider block (:meth:`Ekf.add_map_consider`) holding error common to
        these landmarks (the map's registration), or a sequence of names (e.g. the registration
        and the error local to this image's footprint), or None: the landmarks are exact.
    map_jac : per block, (K, 3, d) ``∂p_L,true/∂b`` in G for the block's d parameters (e.g.
        shift, offset, rotation, scale: :func:`sim.mapping.registration_jacobian_ned`) or None
        for a 3-D shift in G (the identity); one array/None, or a sequence like ``map_block``.
    p_cov : (3, 3) or (K, 3, 3) covariance (m², in G) of each landmark's own map error (the part
        not common to the map: DEM noise, rectification), or None. It enters each measurement's
        noise as ``σ² I + J Σ_L Jᵀ`` (J the projection's Jacobian with respect to the landmark).
    """

    clone_id: int
    uv: np.ndarray
    p_LinG: np.ndarray
    map_block: str | None = None
    p_cov: np.ndarray | None = None
    map_jac: np.ndarray | None = None


@dataclass
class OfTrack:
    """An opportunistic feature: its observations ``[(clone_id, (u, v)), ...]`` (eq. 18)."""

    observations: list
    feature_id: Any = None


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


def _bump(d: dict, key: str, n: int = 1) -> None:
    if n:
        d[key] = d.get(key, 0) + n


@dataclass
class _MlBlock:
    """Accepted landmarks of one clone, kept so an iterated update can relinearize them."""

    clone_id: int
    uv: np.ndarray      # (K, 2)
    p_LinG: np.ndarray  # (K, 3)
    sigma: float
    maps: tuple = ()                   # ((consider block name, (K, 3, d) Jacobian or None), ...)
    p_cov: np.ndarray | None = None    # (K, 3, 3) or None
    pix: tuple = ()                    # ((camera consider block name, (K, 2, d) pixel Jacobian), ...)

    def consider_names(self) -> list:
        return [name for name, _ in self.maps] + [name for name, _ in self.pix]

    def blocks(self) -> list:
        return [self.clone_id] + self.consider_names()

    def subset(self, keep: np.ndarray) -> "_MlBlock":
        return _MlBlock(self.clone_id, self.uv[keep], self.p_LinG[keep], self.sigma,
                        tuple((n, None if J is None else J[keep]) for n, J in self.maps),
                        None if self.p_cov is None else self.p_cov[keep],
                        tuple((n, J[keep]) for n, J in self.pix))

    def corrected_uv(self, d_consider: dict) -> np.ndarray:
        """The measurements less what camera-block corrections ``{name: (d,)}`` explain."""
        uv = self.uv
        for n, J in self.pix:
            if n in d_consider:
                uv = uv - J @ d_consider[n]
        return uv

    def shifted(self, d_consider: dict) -> np.ndarray:
        """The landmarks moved by consider-block corrections ``{name: (d,)}``."""
        p = self.p_LinG
        for n, J in self.maps:
            db = d_consider[n]
            p = p + (db if J is None else J @ db)
        return p


@dataclass
class _OfBlock:
    """A projected OF residual (eq. 19), whitened: rows of ``H`` over ``clone_ids`` blocks."""

    clone_ids: list
    H: np.ndarray  # (2M−3, 6M)
    r: np.ndarray  # (2M−3,)
    consider: tuple = ()  # ((camera consider block name, (2M−3, d) rows), ...)


class Ekf:
    """EKF of Mourikis et al. 2007 with a window of up to N camera-pose clones.

    Parameters
    ----------
    params : FilterParams
    camera : CameraModel, or any object with ``fx, fy, cx, cy, q_BtoC, p_CinB``
        (:meth:`CameraModel.from_object`).
    planet : Planet, or any object with ``omega_G``, ``gravity(p)``, ``gravity_gradient(p)``.
    t0 : float
        Time of the initial estimate, s.
    q_GtoB : (4,) JPL quaternion, G to body.
    p_BinG, v_BinG : (3,) position (m) and velocity (m/s) of the body in G.
    b_g, b_a : (3,) initial gyro (rad/s) and accelerometer (m/s²) bias estimates (zero default).
    P0 : (15, 15) initial covariance of ``[δθ, b̃_g, ṽ, b̃_a, p̃]``; default
        ``params.initial_covariance()``.

    Attributes
    ----------
    state : State
        The passive container (estimate, clones, covariance).
    health : HealthMonitor
        Covariance findings (events and counters).
    counts : dict
        Cumulative counters: ``ml_updates``, ``of_updates``, ``ml_used``, ``of_used``,
        ``ml_rejected``, ``of_rejected`` and per reason ``ml_rejected_<reason>``,
        ``of_rejected_<reason>``; ``iterated_updates``, ``propagation_steps``,
        ``clones_marginalized``, ``updates_rejected_non_finite``.
    """

    def __init__(self, params: FilterParams, camera, planet, t0: float, q_GtoB, p_BinG, v_BinG,
                 b_g=None, b_a=None, P0=None):
        self.params = params
        self.camera = camera if isinstance(camera, CameraModel) else CameraModel.from_object(camera)
        self.planet = Planet.from_object(planet)
        x = np.zeros(16)
        q = np.asarray(q_GtoB, dtype=np.float64).reshape(-1)
        if q.shape != (4,) or not np.all(np.isfinite(q)) or np.linalg.norm(q) < 1e-9:
            raise EstimatorError(f"q_GtoB must be a finite non-zero 4-vector, got {q_GtoB}")
        x[0:4] = qnormalize_kernel(q)
        for sl, val, name in ((slice(4, 7), b_g, "b_g"), (slice(7, 10), v_BinG, "v_BinG"),
                              (slice(10, 13), b_a, "b_a"), (slice(13, 16), p_BinG, "p_BinG")):
            if val is not None:
                v = np.asarray(val, dtype=np.float64).reshape(-1)
                if v.shape != (3,) or not np.all(np.isfinite(v)):
                    raise EstimatorError(f"{name} must be a finite 3-vector, got {val}")
                x[sl] = v
        P = params.initial_covariance() if P0 is None else np.array(P0, dtype=np.float64)
        if P.shape != (IMU_DIM, IMU_DIM) or not np.all(np.isfinite(P)):
            raise EstimatorError(f"P0 must be a finite (15, 15) matrix, got shape {P.shape}")
        self.state = State(float(t0), x, 0.5 * (P + P.T))
        self.health = HealthMonitor()
        self.counts: dict = {k: 0 for k in (
            "ml_updates", "of_updates", "ml_used", "of_used", "ml_rejected", "of_rejected",
            "iterated_updates", "propagation_steps", "clones_marginalized",
            "updates_rejected_non_finite")}
        self._psd = params.imu_noise_psd()
        self._omega_G = np.array(self.planet.omega_G, dtype=np.float64)
        self._R_BtoC = self.camera.R_BtoC
        self._q_BtoC = np.array(self.camera.q_BtoC)
        self._p_CinB = np.array(self.camera.p_CinB)
        self._imu_last: tuple | None = None   # last real IMU sample (t, wm, am)
        self._seg: tuple | None = None        # IMU reading at the current filter time
        self._pending: list[tuple[float, int]] = []  # scheduled augmentations (t, id)
        self._next_id = 0
        self._t_last_ml: float | None = None
        self._steps_since_check = 0
        # work buffers of the propagation kernel (no allocation per IMU step)
        self._x_new = np.empty(16)
        self._Phi = np.empty((15, 15))
        self._Qd = np.empty((15, 15))
        self._fallback_diag = np.diag(params.initial_covariance())
        self._cache: dict | None = None      # clone rotations for the update in progress
        self._pixel_consider: list = []       # [(block name, uv (n, 2) -> (n, 2, d) Jacobian)]
        self._Gg: np.ndarray | None = None   # cached gravity gradient and its age in steps
        self._gg_age = 0

    # ------------------------------------------------------------------ accessors
    @property
    def t(self) -> float:
        """Filter time, s."""
        return self.state.t

    @property
    def q_GtoB(self) -> np.ndarray:
        return self.state.x[0:4].copy()

    @property
    def b_g(self) -> np.ndarray:
        return self.state.x[4:7].copy()

    @property
    def v_BinG(self) -> np.ndarray:
        return self.state.x[7:10].copy()

    @property
    def b_a(self) -> np.ndarray:
        return self.state.x[10:13].copy()

    @property
    def p_BinG(self) -> np.ndarray:
        return self.state.x[13:16].copy()

    @property
    def P(self) -> np.ndarray:
        """The full error-state covariance (15 + 6N square); a view, not a copy."""
        return self.state.P

    @property
    def clone_ids(self) -> list[int]:
        """Clone ids in the window, oldest first."""
        return self.state.clone_ids

    @property
    def oldest_clone_id(self) -> int | None:
        ids = self.state.clone_ids
        return ids[0] if ids else None

    @property
    def window_full(self) -> bool:
        return len(self.state.clones) >= self.params.window

    def clone_pose(self, clone_id: int) -> tuple[np.ndarray, np.ndarray, float]:
        """``(q_GtoC (4,), p_CinG (3,), t)`` of a clone."""
        c = self.state.clone(clone_id)
        return c.q_GtoC.copy(), c.p_CinG.copy(), c.t

    def covariance(self, block) -> np.ndarray:
        """Covariance of a block: ``"theta" | "bg" | "v" | "ba" | "p" | "imu"`` or a clone id."""
        sl = self.state.block_slice(block)
        return self.state.P[sl, sl].copy()

    # ------------------------------------------------------------------ propagation
    def _check_sample(self, t, wm, am):
        t = float(t)
        w = np.array(wm, dtype=np.float64).reshape(-1)   # a copy: the caller may reuse its buffer
        a = np.array(am, dtype=np.float64).reshape(-1)
        if w.shape != (3,) or a.shape != (3,):
            raise ImuValueError(f"IMU sample at t={t}: wm and am must be 3-vectors, "
                                f"got shapes {np.shape(wm)} and {np.shape(am)}")
        # one scalar sum is NaN/inf if any element is (and costs far less than isfinite().all())
        if not math.isfinite(t + w[0] + w[1] + w[2] + a[0] + a[1] + a[2]):
            raise ImuValueError(f"IMU sample at t={t} is not finite: wm={w}, am={a}")
        return t, w, a

    def propagate(self, t: float, wm, am) -> None:
        """Process one IMU sample: propagate estimate and covariance to ``t`` (eqs. 7–11).

        Parameters
        ----------
        t : sample time, s; strictly after the previous sample, at most
            ``params.imu_max_gap_s`` later.
        wm : (3,) gyro reading ω_m, rad/s (includes ``C ω_G`` and the bias, eq. 6).
        am : (3,) accelerometer reading a_m, m/s² (specific force plus bias).

        The readings are interpolated linearly between consecutive samples. The first sample
        only starts the interpolation if it is at ``t0``; if it is later (within the gap limit),
        the filter is first propagated from ``t0`` with that reading held constant.
        Augmentations scheduled by :meth:`augment` inside ``(t_prev, t]`` are carried out at
        their exact times.

        Raises
        ------
        ImuOrderError, ImuGapError, ImuValueError
        """
        t, w, a = self._check_sample(t, wm, am)
        p = self.params
        if self._imu_last is None:
            if t < self.state.t - _TIME_EPS:
                raise ImuOrderError(f"first IMU sample at t={t!r} is before the filter time {self.state.t!r}")
            if t - self.state.t > p.imu_max_gap_s:
                raise ImuGapError(f"first IMU sample at t={t!r} is {t - self.state.t:.6g} s after the "
                                  f"filter time {self.state.t!r} (max gap {p.imu_max_gap_s} s)")
            # the first reading is held constant back to the filter time
            self._seg = (self.state.t, w, a)
            self._imu_last = (self.state.t, w, a)
            if t <= self.state.t + _TIME_EPS:
                return
        t0, w0, a0 = self._imu_last
        if t <= t0:
            raise ImuOrderError(f"IMU sample at t={t!r} is not after the previous one at t={t0!r}")
        if t - t0 > p.imu_max_gap_s:
            raise ImuGapError(f"IMU gap of {t - t0:.6g} s between samples at t={t0!r} and t={t!r} "
                              f"(max {p.imu_max_gap_s} s)")
        # scheduled clones inside this interval: split the step at their times
        while self._pending and self._pending[0][0] <= t + _TIME_EPS:
            tp, cid = self._pending.pop(0)
            s = (tp - t0) / (t - t0)
            wp = w0 + s * (w - w0)
            ap = a0 + s * (a - a0)
            self._step_to(tp, wp, ap)
            self._make_clone(cid, tp)
        self._step_to(t, w, a)
        self._imu_last = (t, w, a)

    def _step_to(self, t1: float, w1: np.ndarray, a1: np.ndarray) -> None:
        ts, ws, as_ = self._seg
        dt = t1 - ts
        st = self.state
        if dt > _TIME_EPS:
            p_B = st.x[13:16].copy()
            g0 = np.asarray(self.planet.gravity(p_B), dtype=np.float64).reshape(3)
            if self._Gg is None or self._gg_age >= self.params.gravity_gradient_every:
                gg = self.planet.gravity_gradient
                self._Gg = (np.zeros((3, 3)) if gg is None
                            else np.ascontiguousarray(gg(p_B), dtype=np.float64).reshape(3, 3))
                self._gg_age = 0
            self._gg_age += 1
            Gg = self._Gg
            finite = step_kernel(st.x, ws, as_, w1, a1, dt, self._omega_G, g0, Gg, self._psd,
                                  self._x_new, self._Phi, self._Qd)
            if not finite:
                raise EstimatorError(
                    f"propagation to t={t1} produced a non-finite state (gravity callable returned "
                    f"{g0}); the estimate was {st.x}")
            st.x[:] = self._x_new
            ok = cov_kernel(st.P, self._Phi, self._Qd)
            st.t = t1
            self.counts["propagation_steps"] += 1
            self._steps_since_check += 1
            if not ok or self._steps_since_check >= self.params.health_check_every:
                self._check_health("propagate")
        self._seg = (t1, w1, a1)
        st.t = t1

    def propagate_many(self, t, wm, am) -> None:
        """Process IMU samples in order: ``t`` (K,), ``wm`` (K, 3), ``am`` (K, 3)."""
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        wm = np.asarray(wm, dtype=np.float64).reshape(-1, 3)
        am = np.asarray(am, dtype=np.float64).reshape(-1, 3)
        if not (t.shape[0] == wm.shape[0] == am.shape[0]):
            raise ImuValueError(f"propagate_many: {t.shape[0]} times, {wm.shape[0]} gyro and "
                                f"{am.shape[0]} accelerometer samples")
        for k in range(t.shape[0]):
            self.propagate(t[k], wm[k], am[k])

    def propagate_to(self, t: float, imu_t, imu_wm, imu_am) -> int:
        """Process the samples of a recorded IMU stream that fall in ``(last sample, t]``.

        Parameters
        ----------
        t : time to propagate up to, s (an image time, say).
        imu_t, imu_wm, imu_am : the whole stream, (K,), (K, 3), (K, 3), sorted by time.

        Returns
        -------
        Index of the first sample not consumed (all samples at or before it are processed).
        If ``t`` falls between samples, the filter stays at the last sample ≤ ``t``; an
        :meth:`augment` at ``t`` is then carried out exactly when the next sample arrives.
        """
        imu_t = np.asarray(imu_t, dtype=np.float64).reshape(-1)
        last = -math.inf if self._imu_last is None else self._imu_last[0]
        i0 = int(np.searchsorted(imu_t, last, side="right"))
        i1 = int(np.searchsorted(imu_t, float(t) + _TIME_EPS, side="right"))
        if i1 > i0:
            self.propagate_many(imu_t[i0:i1], np.asarray(imu_wm)[i0:i1], np.asarray(imu_am)[i0:i1])
        return max(i1, i0)

    # ------------------------------------------------------------------ augmentation
    def augment(self, t: float | None = None) -> int:
        """Clone the camera pose at image time ``t`` (eqs. 12–13) and return the clone id.

        ``q_GtoC = q_BtoC ⊗ q_GtoB``, ``p_CinG = p_BinG + C(q_GtoB)ᵀ p_CinB``; the covariance is
        augmented with ``J = [[C(q_BtoC), 0, 0, 0, 0], [−Cᵀ[p_CinB×], 0, 0, 0, I]]``.
        If the window already holds N clones, the oldest is marginalized first.

        ``t`` None or equal to the filter time: cloned now. ``t`` later than the filter time
        (between IMU samples): scheduled, and created when :meth:`propagate` crosses ``t``;
        the id is valid for updates from then on.
        """
        cid = self._next_id
        if t is None or abs(float(t) - self.state.t) <= _TIME_EPS:
            self._next_id += 1
            self._make_clone(cid, self.state.t)
            return cid
        t = float(t)
        if not math.isfinite(t):
            raise EstimatorError(f"augment: image time must be finite, got {t}")
        if t < self.state.t:
            raise EstimatorError(f"augment: image time {t} is before the filter time {self.state.t}; "
                                 "augment at the image time and update later with the clone id")
        self._next_id += 1
        self._pending.append((t, cid))
        self._pending.sort()
        return cid

    def _make_clone(self, cid: int, t: float) -> None:
        st = self.state
        q = st.x[0:4]
        C = quat_to_rot_kernel(q)
        q_GtoC = qnormalize_kernel(qmul_kernel(self._q_BtoC, q))          # eq. 12
        p_CinG = st.x[13:16] + C.T @ self._p_CinB             # eq. 13
        J = np.zeros((CLONE_DIM, IMU_DIM))
        J[0:3, 0:3] = self._R_BtoC
        J[3:6, 0:3] = -C.T @ skew_kernel(self._p_CinB)
        J[3:6, 12:15] = np.eye(3)
        while len(st.clones) >= self.params.window:
            self.marginalize(st.clone_ids[0])
        with single_threaded_blas():
            augment_clone(st, Clone(cid, float(t), q_GtoC, p_CinG), J, ["imu"])

    def marginalize(self, clone_id: int | None = None) -> int:
        """Remove a clone (default: the oldest) from the window; returns its id.

        A clone still scheduled (see :meth:`augment`) is unscheduled instead.
        """
        if clone_id is None:
            if not self.state.clones:
                raise UnknownCloneError("marginalize: the window is empty")
            clone_id = self.state.clone_ids[0]
        for i, (_, pid) in enumerate(self._pending):
            if pid == clone_id:
                self._pending.pop(i)
                return clone_id
        _marginalize_clone(self.state, clone_id)
        self.counts["clones_marginalized"] += 1
        return clone_id

    def add_map_consider(self, name: str, P_map, estimate: bool = False) -> None:
        """Carry a map's registration error as a Schmidt consider block ``name``.

        ``P_map`` (d, d) is the covariance of the error common to every landmark of that map, from
        the map's specification: a 3-D shift in G (m², d = 3), or any d parameters whose effect
        on each landmark the ML batches give as ``map_jac`` (the georeference shift, the DEM's
        offset, rotation and scale: :func:`sim.mapping.registration_covariance`, d = 5).
        ML batches that name it (:class:`MlBatch` ``map_block``) get its Jacobian; the filter
        never estimates it (a lander has nothing to tell a map's registration error from its own
        position error but the map itself), so the position covariance keeps the map's
        uncertainty instead of shrinking below it, and the filter stays consistent with a
        misregistered map. The alternative, estimating the block as a normal state, converges to
        whatever makes the landmarks agree with the IMU (weakly observable over a descent) and
        makes the filter overconfident about it; only the Schmidt form's covariance is that of
        the estimator actually run.
        """
        P_map = np.asarray(P_map, dtype=np.float64)
        if P_map.size == 0:
            P_map = np.zeros((0, 0))
        if P_map.ndim != 2 or P_map.shape[0] != P_map.shape[1] or not np.all(np.isfinite(P_map)):
            raise EstimatorError(f"add_map_consider: P_map must be a finite square matrix, got shape {P_map.shape}")
        if P_map.size:
            ev = np.linalg.eigvalsh(0.5 * (P_map + P_map.T))
            # a covariance assembled from parts (a split of the map's error) is PSD only to rounding
            if ev[0] < -1e-9 * max(float(ev[-1]), 1e-300):
                raise EstimatorError("add_map_consider: P_map is not positive semi-definite")
        try:
            add_consider(self.state, name, P_map, estimate=estimate)
        except ValueError as exc:
            raise EstimatorError(str(exc)) from None

    def add_camera_consider(self, name: str, P_cam, jacobian, estimate: bool = False) -> None:
        """Carry the camera calibration's error as a Schmidt consider block ``name``.

        ``P_cam`` (d, d) is the covariance of the calibration's error parameters (e.g. focal
        lengths, principal point, distortion: :func:`sim.camera.calibration_covariance`), from
        the calibration's stated accuracy; ``jacobian(uv)`` maps measured pixels (n, 2) to
        ``∂uv_measured/∂e`` (n, 2, d) (:func:`sim.camera.calibration_jacobian`). Every ML and
        OF measurement from then on gets these columns: one calibration error is shared by all
        of them, which independent pixel noise cannot describe (80 landmarks per image would
        average a 1-px principal-point error away and hold the attitude to a fraction of it).
        Two ways to carry it, ``estimate``:

        - False, a Schmidt consider block (never corrected, its covariance stays the prior):
          right for an error the flight cannot observe. Here it is observable: 80 mapped
          landmarks per image seen from poses the IMU ties together fix the intrinsics as a
          resection does, and a Schmidt filter, which must discount every fix by the whole prior
          and learn the cross-covariance that lets successive fixes difference it away, ends up
          with a velocity estimate far worse than an estimator's and a covariance that stops
          following it (measured in ``docs/estimator.md``).
        - True, an online-calibration state (OpenVINS ``calib_cam_intrinsics``; Li & Mourikis,
          IJRR 2014): the gain's rows are kept, the correction accumulates in
          ``state.estimated[name]``, and every measured pixel is corrected by it,
          ``uv − J(uv) ê``, before it is used (the pixel model is linear in the small error).
        """
        if not callable(jacobian):
            raise EstimatorError("add_camera_consider: jacobian must be callable uv (n, 2) -> (n, 2, d)")
        self.add_map_consider(name, P_cam, estimate=estimate)
        self._pixel_consider.append((name, jacobian))

    def calibration(self, name: str) -> np.ndarray:
        """The current estimate (d,) of an estimated camera block (zeros for a Schmidt block)."""
        sl = self.state.block_slice(name)
        return self.state.estimated.get(name, np.zeros(sl.stop - sl.start)).copy()

    def _calibrated(self, uv: np.ndarray) -> np.ndarray:
        """Measured pixels ``uv`` (n, 2) corrected by the estimated camera blocks: ``uv − J ê``."""
        for name, fn in self._pixel_consider:
            est = self.state.estimated.get(name)
            if est is not None and len(uv) and np.any(est):
                uv = uv - np.asarray(fn(uv), dtype=np.float64) @ est
        return uv

    def _pixel_jacobians(self, uv: np.ndarray) -> tuple:
        """((name, (n, 2, d)), ...) of the camera consider blocks at measured pixels ``uv`` (n, 2)."""
        out = []
        for name, fn in self._pixel_consider:
            sl = self.state.block_slice(name)
            J = np.asarray(fn(uv), dtype=np.float64)
            if J.shape != (uv.shape[0], 2, sl.stop - sl.start) or not np.all(np.isfinite(J)):
                raise EstimatorError(f"camera consider {name!r}: its jacobian gave shape {J.shape}, "
                                     f"expected a finite ({uv.shape[0]}, 2, {sl.stop - sl.start}) array")
            out.append((name, J))
        return tuple(out)

    def extend_consider(self, name: str, B, P_cond) -> None:
        """Append entries ``new = B old + w`` to consider block ``name``
        (:func:`estimator.state_helper.extend_consider`): new nodes of a map error field."""
        if name not in self.state.consider:
            raise EstimatorError(f"extend_consider: {name!r} is not a consider block")
        try:
            extend_consider(self.state, name, B, P_cond)
        except ValueError as exc:
            raise EstimatorError(str(exc)) from None

    def shrink_consider(self, name: str, keep) -> None:
        """Marginalize the entries of consider block ``name`` where ``keep`` is False."""
        if name not in self.state.consider:
            raise EstimatorError(f"shrink_consider: {name!r} is not a consider block")
        try:
            shrink_consider(self.state, name, keep)
        except ValueError as exc:
            raise EstimatorError(str(exc)) from None

    def decay_consider(self, name: str, correlation: float, P_stationary) -> None:
        """Let consider block ``name`` become partly new: a first-order Gauss–Markov step
        ``b ← c b + w``, ``cov(w) = (1 − c²) P_stationary``, with ``c = correlation`` in [0, 1].

        For a map error that is common to one image's landmarks but changes as the footprint
        moves over the map (the DEM's correlated error under the lander): ``c`` is the
        correlation between the old footprint's error and the new one's.
        """
        c = float(correlation)
        if not 0.0 <= c <= 1.0:
            raise EstimatorError(f"decay_consider: correlation must be within [0, 1], got {correlation!r}")
        sl = self.state.block_slice(name)
        if name not in self.state.consider:
            raise EstimatorError(f"decay_consider: {name!r} is not a consider block")
        Ps = np.asarray(P_stationary, dtype=np.float64)
        d = sl.stop - sl.start
        if Ps.shape != (d, d) or not np.all(np.isfinite(Ps)):
            raise EstimatorError(f"decay_consider: P_stationary must be a finite ({d}, {d}) matrix, got {Ps.shape}")
        P = self.state.P
        P[sl, :] *= c
        P[:, sl] *= c
        P[sl, sl] += (1.0 - c * c) * 0.5 * (Ps + Ps.T)
        if name in self.state.estimated:
            self.state.estimated[name] *= c          # the Gauss–Markov step's mean

    # ------------------------------------------------------------------ updates
    def update_ml(self, clone_id: int | None, uv, p_LinG, sigma_px: float | None = None,
                  iterate: bool | None = None) -> UpdateReport:
        """ML update (eqs. 14–17) with many landmarks seen from one clone; see :meth:`update`.

        ``clone_id`` None means the newest clone.
        """
        if clone_id is None:
            if not self.state.clones:
                raise UnknownCloneError("update_ml: no clone in the window; call augment() first")
            clone_id = self.state.clone_ids[-1]
        return self.update(ml=[MlBatch(clone_id, uv, p_LinG)], sigma_px=sigma_px, iterate=iterate)

    def update_of(self, tracks: Iterable, sigma_px: float | None = None) -> UpdateReport:
        """OF update (eqs. 18–19) with the given ended tracks; see :meth:`update`."""
        return self.update(of=tracks, sigma_px=sigma_px)

    def update(self, ml: Sequence = (), of: Iterable = (), sigma_px: float | None = None,
               iterate: bool | None = None, marginalize: bool = True) -> UpdateReport:
        """One EKF update with all ML and OF residuals of a time step stacked (section IV-F).

        Parameters
        ----------
        ml : sequence of :class:`MlBatch` or ``(clone_id, uv (K, 2) px, p_LinG (K, 3) m)``.
        of : iterable of :class:`OfTrack` or lists of ``(clone_id, (u, v))`` observations.
        sigma_px : image noise σ_im in pixels (default ``params.sigma_im_px``).
        iterate : iterated update of the ML part (IEKF); None = automatic, i.e. when no ML update
            was applied during the last ``params.iterate_after_gap_s`` seconds.
        marginalize : marginalize the oldest clone afterwards if the window is full (IV-F).

        Each ML and each OF track is gated on its own (χ² at ``params.gate_confidence``)
        against the prior; the accepted residuals are whitened by σ_im, stacked, QR-compressed
        when they outnumber the touched state columns, and applied with the Joseph form.
        Nothing in the measurements makes this raise: bad ones are rejected and counted in the
        returned report. Unknown clone ids in ``ml`` raise :class:`UnknownCloneError`.
        """
        with single_threaded_blas():
            return self._update(ml, of, sigma_px, iterate, marginalize)

    def _update(self, ml, of, sigma_px, iterate, marginalize) -> UpdateReport:
        t_start = time.perf_counter()
        prm = self.params
        st = self.state
        sigma = prm.sigma_im_px if sigma_px is None else float(sigma_px)
        if not (math.isfinite(sigma) and sigma > 0):
            raise EstimatorError(f"sigma_px must be finite and > 0, got {sigma_px}")
        rep = UpdateReport(t=st.t)
        self._cache = None
        ml_blocks: list[_MlBlock] = []
        for item in ml:
            b = self._prepare_ml(item, sigma, rep)
            if b is not None:
                ml_blocks.append(b)
        of_blocks: list[_OfBlock] = []
        for track in of:
            b = self._prepare_of(track, sigma, rep)
            if b is not None:
                of_blocks.append(b)

        if ml_blocks or of_blocks:
            if iterate is None:
                iterate = bool(ml_blocks) and prm.iterate_after_gap_s >= 0 and (
                    self._t_last_ml is None or st.t - self._t_last_ml > prm.iterate_after_gap_s)
            self._apply(ml_blocks, of_blocks, bool(iterate) and bool(ml_blocks), rep)

        # cumulative counters
        c = self.counts
        if rep.applied:
            if rep.ml_used:
                c["ml_updates"] += 1
                self._t_last_ml = st.t
            if rep.of_used:
                c["of_updates"] += 1
            if rep.iterations > 1:
                c["iterated_updates"] += 1
        else:
            rep.ml_used = 0
            rep.of_used = 0
        c["ml_used"] += rep.ml_used
        c["of_used"] += rep.of_used
        for k, v in rep.ml_rejected.items():
            c["ml_rejected"] += v
            _bump(c, f"ml_rejected_{k}", v)
        for k, v in rep.of_rejected.items():
            c["of_rejected"] += v
            _bump(c, f"of_rejected_{k}", v)
        if marginalize and prm.marginalize_after_update and self.window_full:
            rep.marginalized.append(self.marginalize(self.state.clone_ids[0]))
        rep.seconds = time.perf_counter() - t_start
        return rep

    # --- ML (eqs. 14–17)
    def _ml_rows(self, q_GtoC, p_CinG, uv, p_LinG, sigma, maps=(), p_cov=None, pix=()):
        """Whitened residuals (K, 2) and Jacobians (K, 2, 6) over [δθ_C, p̃_C] — (K, 2, 6 + Σd) with
        consider blocks ``maps`` ((name, J), ...), whose errors move the landmarks:
        ``∂h/∂b = ∂h/∂p_L ∂p_L/∂b`` with ``∂h/∂p_L = −∂h/∂p_C`` and ``∂p_L/∂b = J`` (identity
        when None), then camera blocks ``pix`` ((name, (K, 2, d)), ...), whose errors move the
        measured pixels directly —; depths (K,); predicted pixels (K, 2).

        Whitening: by σ, or with ``p_cov`` by the Cholesky factor of each landmark's
        ``σ² I + Hp Σ_L Hpᵀ`` (the landmark's own map error seen in the image).
        """
        cam = self.camera
        R = quat_to_rot_kernel(q_GtoC)
        uv_hat, Hth, Hp, pc = project_jacobians(R, p_CinG, p_LinG, cam.fx, cam.fy, cam.cx, cam.cy)
        parts = [Hth, Hp] + [-Hp if J is None else -Hp @ J for _, J in maps] + [J for _, J in pix]
        H = np.concatenate(parts, axis=2)
        r = uv - uv_hat
        if p_cov is None:
            return r / sigma, H / sigma, pc[:, 2], uv_hat
        C = Hp @ p_cov @ np.transpose(Hp, (0, 2, 1))
        C[:, 0, 0] += sigma * sigma
        C[:, 1, 1] += sigma * sigma
        # closed-form 2x2 Cholesky C = L Lᵀ and L⁻¹ applied to r and H
        l11 = np.sqrt(C[:, 0, 0])
        l21 = C[:, 1, 0] / l11
        l22 = np.sqrt(np.maximum(C[:, 1, 1] - l21 * l21, 1e-30))
        r0 = r[:, 0] / l11
        r1 = (r[:, 1] - l21 * r0) / l22
        H0 = H[:, 0, :] / l11[:, None]
        H1 = (H[:, 1, :] - l21[:, None] * H0) / l22[:, None]
        return np.stack([r0, r1], axis=1), np.stack([H0, H1], axis=1), pc[:, 2], uv_hat

    def _prepare_ml(self, item, sigma, rep: UpdateReport) -> _MlBlock | None:
        map_block, p_cov, map_jac = None, None, None
        if isinstance(item, MlBatch):
            cid, uv, pl = item.clone_id, item.uv, item.p_LinG
            map_block, p_cov, map_jac = item.map_block, item.p_cov, item.map_jac
        else:
            cid, uv, pl = item
        cid = int(cid)
        names = [] if map_block is None else [map_block] if isinstance(map_block, str) else list(map_block)
        jacs = [map_jac] * len(names) if map_jac is None or isinstance(map_jac, np.ndarray) else list(map_jac)
        if len(jacs) != len(names):
            raise EstimatorError(f"ML update: {len(names)} consider blocks but {len(jacs)} Jacobians")
        for name in names:
            if name not in self.state.consider:
                raise EstimatorError(f"ML update: no consider block {name!r} (add it with add_map_consider)")
        if any(pid == cid for _, pid in self._pending):
            raise UnknownCloneError(f"clone {cid} is scheduled for a time not yet reached "
                                    f"(filter time {self.state.t}); propagate past it first")
        clone = self.state.clone(cid)
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        pl = np.asarray(pl, dtype=np.float64).reshape(-1, 3)
        if uv.shape[0] != pl.shape[0]:
            raise EstimatorError(f"ML update: {uv.shape[0]} measurements but {pl.shape[0]} landmarks")
        if uv.shape[0] == 0:
            return None
        if p_cov is not None:
            p_cov = np.asarray(p_cov, dtype=np.float64)
            p_cov = np.broadcast_to(p_cov, (uv.shape[0], 3, 3)).copy() if p_cov.shape == (3, 3) else p_cov
            if p_cov.shape != (uv.shape[0], 3, 3) or not np.all(np.isfinite(p_cov)):
                raise EstimatorError(f"ML update: p_cov must be a finite (3, 3) or ({uv.shape[0]}, 3, 3) array, "
                                     f"got shape {p_cov.shape}")
        maps = []
        for name, J in zip(names, jacs):
            sl = self.state.block_slice(name)
            d = sl.stop - sl.start
            if J is None and d != 3:
                raise EstimatorError(f"ML update: block {name!r} has {d} parameters; give map_jac (K, 3, {d})")
            if J is not None:
                J = np.asarray(J, dtype=np.float64)
                if J.shape != (uv.shape[0], 3, d) or not np.all(np.isfinite(J)):
                    raise EstimatorError(f"ML update: map_jac of {name!r} must be a finite ({uv.shape[0]}, 3, {d}) "
                                         f"array, got shape {J.shape}")
            maps.append((name, J))
        prm = self.params
        cam = self.camera
        good = np.isfinite(uv).all(axis=1) & np.isfinite(pl).all(axis=1)
        _bump(rep.ml_rejected, "nan", int((~good).sum()))
        blk = _MlBlock(clone.id, uv, pl, sigma, tuple(maps), p_cov).subset(good)
        uv, pl = blk.uv, blk.p_LinG
        if uv.shape[0] == 0:
            return None
        if self.state.estimated:
            blk.uv = uv = self._calibrated(uv)
        blk.pix = self._pixel_jacobians(uv)
        r, H, Z, uv_hat = self._ml_rows(clone.q_GtoC, clone.p_CinG, uv, pl, sigma, blk.maps, blk.p_cov, blk.pix)
        front = Z > prm.min_depth_m
        _bump(rep.ml_rejected, "behind", int((~front).sum()))
        inside = np.ones(front.shape, dtype=bool)
        if cam.width is not None and cam.height is not None:
            m = prm.max_outside_px
            with np.errstate(invalid="ignore"):
                inside = ((uv_hat[:, 0] > -0.5 - m) & (uv_hat[:, 0] < cam.width - 0.5 + m)
                          & (uv_hat[:, 1] > -0.5 - m) & (uv_hat[:, 1] < cam.height - 0.5 + m))
        out = front & ~inside
        _bump(rep.ml_rejected, "outside", int(out.sum()))
        keep = front & inside
        if not keep.any():
            return None
        r, H, blk = r[keep], H[keep], blk.subset(keep)
        # χ² gate per landmark (2 dof) against the prior covariance of the blocks it touches
        if prm.gate_confidence > 0:
            ix = self.state.indices(blk.blocks())
            Pc = self.state.P[np.ix_(ix, ix)]
            # one (2K, k) x (k, k) product, then each landmark's 2 x 2 (a stacked matmul over K
            # landmarks is not one BLAS call)
            HP = (H.reshape(-1, H.shape[2]) @ Pc).reshape(H.shape)
            S = np.einsum("kij,klj->kil", HP, H) + np.eye(2)
            det = S[:, 0, 0] * S[:, 1, 1] - S[:, 0, 1] * S[:, 1, 0]
            g = (S[:, 1, 1] * r[:, 0] ** 2 - (S[:, 0, 1] + S[:, 1, 0]) * r[:, 0] * r[:, 1]
                 + S[:, 0, 0] * r[:, 1] ** 2) / det
            ok = np.isfinite(g) & (g <= _chi2_threshold(prm.gate_confidence, 2))
            _bump(rep.ml_rejected, "chi2", int((~ok).sum()))
            rep.ml_chi2.extend(g[ok].tolist())
            if not ok.any():
                return None
            blk = blk.subset(ok)
        rep.ml_used += blk.uv.shape[0]
        return blk

    # --- OF (eqs. 18–19)
    def _clone_cache(self) -> dict:
        """{clone id: (position in the window, C(q_GtoC), p_CinG)} for the current update."""
        if self._cache is None:
            self._cache = {cid: (i, quat_to_rot_kernel(c.q_GtoC), c.p_CinG)
                           for i, (cid, c) in enumerate(self.state.clones.items())}
        return self._cache

    def _prepare_of(self, track, sigma, rep: UpdateReport) -> _OfBlock | None:
        obs = track.observations if isinstance(track, OfTrack) else track
        prm = self.params
        cam = self.camera
        st = self.state
        cache = self._clone_cache()
        ids: list[int] = []
        uvs: list = []
        seen = set()
        for cid, uv in obs:
            cid = int(cid)
            try:
                u, v = float(uv[0]), float(uv[1])
                ok = len(uv) == 2 and math.isfinite(u + v)
            except (TypeError, IndexError, ValueError):
                ok = False
            if not ok:
                _bump(rep.of_obs_dropped, "nan")
            elif cid not in cache:
                _bump(rep.of_obs_dropped, "clone_gone")
            elif cid in seen:
                _bump(rep.of_obs_dropped, "duplicate")
            else:
                seen.add(cid)
                ids.append(cid)
                uvs.append((u, v))
        M = len(ids)
        if M < prm.of_min_observations:
            _bump(rep.of_rejected, "too_short")
            return None
        uv = np.array(uvs)
        if self.state.estimated:
            uv = self._calibrated(uv)
        R = np.array([cache[c][1] for c in ids])
        pC = np.array([cache[c][2] for c in ids])
        xy = np.empty((M, 2))
        xy[:, 0] = (uv[:, 0] - cam.cx) / cam.fx
        xy[:, 1] = (uv[:, 1] - cam.cy) / cam.fy
        pf, status, _ = triangulate(R, pC, xy, cam.fx, cam.fy, prm.tri_max_iterations,
                                    prm.tri_max_condition, prm.min_depth_m)
        if status != TRI_OK:
            _bump(rep.of_rejected, "behind" if status == TRI_BEHIND else "triangulation")
            return None
        uv_hat, Hth, Hp, pc = project_jacobians(R, pC, pf, cam.fx, cam.fy, cam.cx, cam.cy)
        r = ((uv - uv_hat) / sigma).reshape(-1)
        # eq. 18: observation i fills rows 2i..2i+1, columns of its clone block 6i..6i+5
        Hx4 = np.zeros((M, 2, M, CLONE_DIM))
        ar = np.arange(M)
        Hx4[ar, :, ar, 0:3] = Hth / sigma
        Hx4[ar, :, ar, 3:6] = Hp / sigma
        Hx = Hx4.reshape(2 * M, CLONE_DIM * M)
        Hf = (-Hp / sigma).reshape(-1, 3)
        pix = self._pixel_jacobians(uv)
        if pix:
            # the calibration's error moves every observation: its columns are projected with the rest
            Hx = np.concatenate([Hx] + [J.reshape(2 * M, -1) / sigma for _, J in pix], axis=1)
        Ho, ro = nullspace_project(Hf, Hx, r)          # eq. 19 by Givens rotations
        consider, at = [], CLONE_DIM * M
        for name, J in pix:
            consider.append((name, Ho[:, at:at + J.shape[2]]))
            at += J.shape[2]
        if prm.gate_confidence > 0:
            idx = st.indices(ids + [name for name, _ in pix])
            S = Ho @ st.P[np.ix_(idx, idx)] @ Ho.T
            S[np.diag_indices_from(S)] += 1.0
            try:
                g = float(ro @ np.linalg.solve(S, ro))
            except np.linalg.LinAlgError:
                g = math.inf
            if not (g <= _chi2_threshold(prm.gate_confidence, Ho.shape[0])):
                _bump(rep.of_rejected, "chi2")
                return None
            rep.of_chi2.append(g)
        rep.of_used += 1
        return _OfBlock(ids, Ho[:, :CLONE_DIM * M], ro, tuple(consider))

    # --- stacking, compression, (iterated) update
    def _apply(self, ml_blocks, of_blocks, iterate: bool, rep: UpdateReport) -> None:
        st = self.state
        prm = self.params
        touched: list[int] = []
        for b in ml_blocks:
            if b.clone_id not in touched:
                touched.append(b.clone_id)
        for b in of_blocks:
            for c in b.clone_ids:
                if c not in touched:
                    touched.append(c)
        order = {c: i for i, c in enumerate(st.clones)}
        touched.sort(key=order.__getitem__)           # window order: tidy columns
        col = {c: CLONE_DIM * i for i, c in enumerate(touched)}
        k = CLONE_DIM * len(touched)
        # consider blocks that the rows touch: their columns after the clones'
        consider = sorted({n for b in ml_blocks for n in b.consider_names()}
                          | {n for b in of_blocks for n, _ in b.consider})
        for name in consider:
            col[name] = k
            k += st.block_slice(name).stop - st.block_slice(name).start
        idx = st.indices(touched + consider)
        n_ml = sum(2 * b.uv.shape[0] for b in ml_blocks)
        n_of = sum(b.r.shape[0] for b in of_blocks)
        L = n_ml + n_of
        rep.rows = L
        P = st.P

        def solve(ml_blocks):
            """(Iterated) solution for the given ML blocks and all OF blocks: (Hc, K, delta)."""
            # the OF rows do not change between iterations (their linearization point is the prior)
            H_of = np.zeros((n_of, k))
            r_of = np.zeros(n_of)
            row = 0
            for b in of_blocks:
                m = b.r.shape[0]
                for j, c in enumerate(b.clone_ids):
                    H_of[row:row + m, col[c]:col[c] + 6] = b.H[:, 6 * j:6 * j + 6]
                for name, Hn in b.consider:
                    H_of[row:row + m, col[name]:col[name] + Hn.shape[1]] = Hn
                r_of[row:row + m] = b.r
                row += m

            def stack(delta_c: np.ndarray):
                """Stacked (H, r) with the ML rows linearized at the clones ⊞ delta_c (k,)."""
                H = np.zeros((L, k))
                r = np.zeros(L)
                row = 0
                ok = True
                for b in ml_blocks:
                    c = st.clones[b.clone_id]
                    j = col[b.clone_id]
                    q = qnormalize_kernel(qmul_kernel(small_angle_quat_kernel(delta_c[j:j + 3]), c.q_GtoC))
                    pC = c.p_CinG + delta_c[j + 3:j + 6]
                    # estimated camera blocks: the pixels as the iterate's calibration corrects them
                    uv = b.corrected_uv({n: delta_c[col[n]:col[n] + J.shape[2]] for n, J in b.pix
                                         if n in st.estimated}) if st.estimated else b.uv
                    rb, Hb, Z, _ = self._ml_rows(q, pC, uv, b.p_LinG, b.sigma, b.maps, b.p_cov, b.pix)
                    ok &= bool(np.all(Z > prm.min_depth_m))
                    K = rb.shape[0]
                    H[row:row + 2 * K, j:j + 6] = Hb[:, :, 0:6].reshape(2 * K, 6)
                    at = 6
                    for name in b.consider_names():
                        sl = st.block_slice(name)
                        d = sl.stop - sl.start
                        H[row:row + 2 * K, col[name]:col[name] + d] = Hb[:, :, at:at + d].reshape(2 * K, d)
                        at += d
                    r[row:row + 2 * K] = rb.reshape(-1)
                    row += 2 * K
                H[row:] = H_of
                r[row:] = r_of
                return H, r, ok

            sig = np.sqrt(np.abs(np.diag(P)[idx]))
            delta = np.zeros(st.n)
            n_iter = prm.iekf_max_iterations if iterate else 1
            result = None
            for it in range(n_iter):
                H, r, ok = stack(delta[idx])
                if not ok and result is not None:
                    break                                  # an iterate went behind the camera: keep the last good one
                # IEKF (Gauss–Newton on the MAP cost): δ_{i+1} = K_i (r_i + H_i δ_i); δ_0 = 0 is the EKF.
                # The OF rows stay linearized at the prior, where r_i = r_0 − H δ_i: their r_i + H δ_i
                # is r_0 itself, so only the relinearized ML rows take the H δ_i term.
                r_eff = r.copy()
                r_eff[:n_ml] += H[:n_ml] @ delta[idx]
                if prm.qr_compress:
                    Hc, rc = qr_compress(H, r_eff)
                else:
                    Hc, rc = H, r_eff
                K, _ = kalman_gain(P, idx, Hc)
                # what an estimator of the consider blocks would take them to be: never applied,
                # but the post-fit check below must not blame the landmarks for it
                d_consider = {name: K[st.block_slice(name)] @ rc for name in consider}
                schmidt_gain(st, K)                        # consider blocks: never corrected
                new_delta = K @ rc
                step = np.max(np.abs(new_delta[idx] - delta[idx]) / np.where(sig > 0, sig, 1.0)) if it else np.inf
                result = (Hc, K, new_delta, d_consider)
                delta = new_delta
                rep.iterations = it + 1
                if step < prm.iekf_tol_sigma:
                    break
            return result

        result = solve(ml_blocks)
        # An iterated update starts from a prior so wide that the χ² gate admits anything, so it
        # rejects outliers after the fact: a landmark whose post-fit residual is beyond the gate
        # (whitened, 2 dof) is dropped and the update redone from the prior without it.
        for _ in range(3 if iterate and ml_blocks and prm.gate_confidence > 0 else 0):
            delta_c = result[2][idx]
            thr = _chi2_threshold(prm.gate_confidence, 2)
            kept, dropped = [], 0
            for b in ml_blocks:
                c = st.clones[b.clone_id]
                j = col[b.clone_id]
                q = qnormalize_kernel(qmul_kernel(small_angle_quat_kernel(delta_c[j:j + 3]), c.q_GtoC))
                rb, _, _, _ = self._ml_rows(q, c.p_CinG + delta_c[j + 3:j + 6], b.corrected_uv(result[3]),
                                            b.shifted(result[3]), b.sigma, b.maps, b.p_cov, b.pix)
                ok = np.sum(rb ** 2, axis=1) <= thr
                dropped += int((~ok).sum())
                if ok.any():
                    kept.append(b.subset(ok))
            if not dropped:
                break
            _bump(rep.ml_rejected, "postfit", dropped)
            rep.ml_used -= dropped
            if not kept and not of_blocks:
                rep.note = "rejected: every landmark failed the post-fit check"
                return
            ml_blocks = kept
            n_ml = sum(2 * b.uv.shape[0] for b in ml_blocks)
            L = n_ml + n_of
            rep.rows = L
            result = solve(ml_blocks)
        Hc, K, delta, _ = result
        rep.rows_compressed = Hc.shape[0]
        Pn = joseph_update(P, idx, Hc, K, rows=gain_rows(st))
        if not (np.isfinite(delta).all() and np.isfinite(Pn).all()):
            self.counts["updates_rejected_non_finite"] += 1
            self.health.record(HealthEvent(st.t, "non_finite", "update", float((~np.isfinite(Pn)).sum()),
                                           False, "update rejected, state left as before"))
            rep.note = "rejected: non-finite correction"
            return
        st.P = Pn
        self._check_health("update")
        inject_correction(st, delta)
        rep.applied = True

    # ------------------------------------------------------------------ health
    def _check_health(self, where: str) -> None:
        """Check ``P`` (symmetry, positive definiteness, finiteness); record and repair."""
        self._steps_since_check = 0
        st = self.state
        with single_threaded_blas():
            P, findings = check_and_repair(st.P, self.params.sym_tol, self.params.eig_floor,
                                           self._fallback_diag, self.params.psd_tol)
        st.P = P
        for kind, value, detail in findings:
            self.health.record(HealthEvent(st.t, kind, where, value, True, detail))

    def check_health(self) -> list:
        """Run the covariance check now; returns the findings recorded by this call."""
        n0 = len(self.health.events)
        self._check_health("check")
        return self.health.events[n0:]
