"""The paper's EKF (Algorithm 1, section IV) as its parts, the OpenVINS ``ov_msckf`` split.

:class:`Ekf` owns a :class:`~estimator.state.State` and is the facade of:

- :class:`~estimator.propagator.Propagator` — IMU buffering, propagation (eqs. 7–11), clone
  scheduling, augmentation and marginalization (eqs. 12–13);
- :class:`~estimator.update_ml.UpdaterML` — mapped-landmark rows (eqs. 14–17);
- :class:`~estimator.update_of.UpdaterOF` — opportunistic-feature rows (eqs. 18–19);
- the joint (iterated) update here (:meth:`Ekf.update`, section IV-F): stacking, QR
  compression, Schmidt gain, post-fit rejection, Joseph form.

Every covariance change, theirs and the facade's, goes through :mod:`estimator.state_helper`.
Typical use by a front end (one image)::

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
from typing import Iterable, Sequence

import numpy as np

from sim.quaternion import qmul_kernel, qnormalize_kernel, small_angle_quat_kernel

from .blas import single_threaded_blas
from .errors import EstimatorError, UnknownCloneError
from .health import HealthEvent, HealthMonitor
from .measurements import qr_compress
from .params import CameraModel, FilterParams, Planet
from .propagator import Propagator
from .state import CLONE_DIM, IMU_DIM, State
from .state_helper import (add_consider, commit_update, decay_consider, gain_rows, joseph_update, kalman_gain,
                           repair_covariance, resize_consider, schmidt_slices)
from .update_ml import MlBatch, UpdaterML
from .update_of import OfTrack, UpdaterOF
from .updater_helper import PixelConsider, UpdateReport, bump, chi2_threshold

__all__ = ["Ekf", "UpdateReport", "MlBatch", "OfTrack"]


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
        self._fallback_diag = np.diag(params.initial_covariance())
        self._t_last_ml: float | None = None
        self._pixels = PixelConsider()        # camera consider blocks, shared by both updaters
        self._prop = Propagator(params, self.camera, self.planet, self.state, self.counts,
                                self._check_health)
        self._ml = UpdaterML(params, self.camera, self._pixels)
        self._of = UpdaterOF(params, self.camera, self._pixels)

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
        self._prop.propagate(t, wm, am)

    def propagate_many(self, t, wm, am) -> None:
        """Process IMU samples in order: ``t`` (K,), ``wm`` (K, 3), ``am`` (K, 3)."""
        self._prop.propagate_many(t, wm, am)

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
        return self._prop.propagate_to(t, imu_t, imu_wm, imu_am)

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
        return self._prop.augment(t)

    def marginalize(self, clone_id: int | None = None) -> int:
        """Remove a clone (default: the oldest) from the window; returns its id.

        A clone still scheduled (see :meth:`augment`) is unscheduled instead.
        """
        if clone_id is None:
            if not self.state.clones:
                raise UnknownCloneError("marginalize: the window is empty")
            clone_id = self.state.clone_ids[0]
        return self._prop.marginalize(clone_id)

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
        self._pixels.add(name, jacobian)

    def calibration(self, name: str) -> np.ndarray:
        """The current estimate (d,) of an estimated camera block (zeros for a Schmidt block)."""
        sl = self.state.block_slice(name)
        return self.state.estimated.get(name, np.zeros(sl.stop - sl.start)).copy()


    def resize_consider(self, changes) -> None:
        """Shrink and extend consider blocks in one re-layout of ``P``: ``changes`` is
        ``[(name, keep or None, B or None, P_cond or None), ...]``
        (:func:`estimator.state_helper.resize_consider`): a map error field's nodes leaving and
        joining as the footprint moves, several fields at a time."""
        for name, *_ in changes:
            if name not in self.state.consider:
                raise EstimatorError(f"resize_consider: {name!r} is not a consider block")
        try:
            resize_consider(self.state, changes)
        except ValueError as exc:
            raise EstimatorError(str(exc)) from None

    def extend_consider(self, name: str, B, P_cond) -> None:
        """Append entries ``new = B old + w`` to consider block ``name``: :meth:`resize_consider`
        of that block alone."""
        self.resize_consider([(name, None, B, P_cond)])

    def shrink_consider(self, name: str, keep) -> None:
        """Marginalize the entries of consider block ``name`` where ``keep`` is False:
        :meth:`resize_consider` of that block alone."""
        self.resize_consider([(name, keep, None, None)])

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
        decay_consider(self.state, name, c, Ps)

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
        self._of.begin()
        ml_blocks: list = []
        for item in ml:
            b = self._ml.prepare(st, item, sigma, rep, self._prop.pending)
            if b is not None:
                ml_blocks.append(b)
        of_blocks: list = []
        for track in of:
            b = self._of.prepare(st, track, sigma, rep)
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
            bump(c, f"ml_rejected_{k}", v)
        for k, v in rep.of_rejected.items():
            c["of_rejected"] += v
            bump(c, f"of_rejected_{k}", v)
        if marginalize and prm.marginalize_after_update and self.window_full:
            rep.marginalized.append(self.marginalize(self.state.clone_ids[0]))
        rep.seconds = time.perf_counter() - t_start
        return rep

    # --- ML (eqs. 14–17)
    # --- stacking, compression, (iterated) update
    def _apply(self, ml_blocks, of_blocks, iterate: bool, rep: UpdateReport) -> None:
        """The joint update of section IV-F with the updaters' blocks; every covariance change
        through :mod:`estimator.state_helper`.

        1. the columns: the touched clones in window order, then the consider blocks the rows touch;
        2. solve: stack the rows, QR-compress, Kalman gain, Schmidt rows zeroed, ``δx = K r``
           (iterated on the ML rows when ``iterate``, IEKF);
        3. post-fit rejection of landmarks (iterated updates) and the solve redone without them;
        4. Joseph form (:func:`~estimator.state_helper.joseph_update`), rejected if not finite;
        5. commit ``P⁺`` and ``x ← δx ⊞ x`` (:func:`~estimator.state_helper.commit_update`), check ``P``.
        """
        st = self.state
        prm = self.params
        # 1. the columns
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
        g_rows = gain_rows(st)  # the gain's non-zero rows (None: all)
        schmidt_blocks = schmidt_slices(st, consider)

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
                    rb, Hb, Z, _ = self._ml.rows(q, pC, uv, b.p_LinG, b.sigma, b.maps, b.p_cov, b.pix)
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
                # K on the estimated rows only (the consider blocks are never corrected: a Schmidt
                # gain); d_read, what an estimator of the touched consider blocks would take them
                # to be, is never applied, but the post-fit check below must not blame the
                # landmarks for it
                K, _, d_read = kalman_gain(P, idx, Hc, rows=g_rows, r=rc, blocks=schmidt_blocks)
                d_consider = {name: d_read[st.block_slice(name)] for name in consider}
                new_delta = K @ rc
                step = np.max(np.abs(new_delta[idx] - delta[idx]) / np.where(sig > 0, sig, 1.0)) if it else np.inf
                result = (Hc, K, new_delta, d_consider)
                delta = new_delta
                rep.iterations = it + 1
                if step < prm.iekf_tol_sigma:
                    break
            return result

        result = solve(ml_blocks)                      # 2.
        # 3. An iterated update starts from a prior so wide that the χ² gate admits anything, so it
        # rejects outliers after the fact: a landmark whose post-fit residual is beyond the gate
        # (whitened, 2 dof) is dropped and the update redone from the prior without it.
        for _ in range(3 if iterate and ml_blocks and prm.gate_confidence > 0 else 0):
            delta_c = result[2][idx]
            thr = chi2_threshold(prm.gate_confidence, 2)
            kept, dropped = [], 0
            for b in ml_blocks:
                c = st.clones[b.clone_id]
                j = col[b.clone_id]
                q = qnormalize_kernel(qmul_kernel(small_angle_quat_kernel(delta_c[j:j + 3]), c.q_GtoC))
                rb, _, _, _ = self._ml.rows(q, c.p_CinG + delta_c[j + 3:j + 6], b.corrected_uv(result[3]),
                                            b.shifted(result[3]), b.sigma, b.maps, b.p_cov, b.pix)
                ok = np.sum(rb ** 2, axis=1) <= thr
                dropped += int((~ok).sum())
                if ok.any():
                    kept.append(b.subset(ok))
            if not dropped:
                break
            bump(rep.ml_rejected, "postfit", dropped)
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
        # 4. Joseph form
        Pn = joseph_update(P, idx, Hc, K, rows=g_rows)
        if not (np.isfinite(delta).all() and np.isfinite(Pn).all()):
            self.counts["updates_rejected_non_finite"] += 1
            self.health.record(HealthEvent(st.t, "non_finite", "update", float((~np.isfinite(Pn)).sum()),
                                           False, "update rejected, state left as before"))
            rep.note = "rejected: non-finite correction"
            return
        commit_update(st, Pn, delta)                   # 5. P ← P⁺, x ← δx ⊞ x
        self._check_health("update")
        rep.applied = True

    # ------------------------------------------------------------------ health
    def _check_health(self, where: str) -> None:
        """Check ``P`` (symmetry, positive definiteness, finiteness); record and repair."""
        self._prop.steps_since_check = 0
        st = self.state
        with single_threaded_blas():
            findings = repair_covariance(st, self.params.sym_tol, self.params.eig_floor,
                                         self._fallback_diag, self.params.psd_tol)
        for kind, value, detail in findings:
            self.health.record(HealthEvent(st.t, kind, where, value, True, detail))

    def check_health(self) -> list:
        """Run the covariance check now; returns the findings recorded by this call."""
        n0 = len(self.health.events)
        self._check_health("check")
        return self.health.events[n0:]