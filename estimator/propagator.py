"""The propagator (OpenVINS ``Propagator`` style): IMU buffering, propagation and cloning.

:class:`Propagator` owns what lies between two updates: the IMU samples (checked, interpolated
linearly between consecutive ones), the steps of the estimate and covariance (eqs. 7–11), the
augmentations scheduled at image times between samples (footnote 1) and the clones' entry to and
exit from the window (eqs. 12–13). Every covariance change goes through
:mod:`estimator.state_helper`. :class:`estimator.ekf.Ekf` drives it.
"""

from __future__ import annotations

import math

import numpy as np

from sim.quaternion import qmul_kernel, qnormalize_kernel, quat_to_rot_kernel, skew_kernel

from .blas import single_threaded_blas
from .errors import EstimatorError, ImuGapError, ImuOrderError, ImuValueError
from .propagation import run_kernel, step_kernel
from .state import CLONE_DIM, IMU_DIM, Clone
from .state_helper import augment_clone, marginalize, propagate_covariance

__all__ = ["Propagator", "TIME_EPS"]

TIME_EPS = 1e-9  # s: two times closer than this are the same instant


class Propagator:
    """IMU propagation and cloning of one :class:`~estimator.state.State`.

    Parameters
    ----------
    params : FilterParams
    camera : CameraModel (its ``R_BtoC``, ``q_BtoC``, ``p_CinB``: the clones' poses).
    planet : Planet
    state : State, modified in place.
    counts : dict, the filter's counters (``propagation_steps``, ``clones_marginalized``).
    check_health : callable ``(where)``, the filter's covariance check; run when a step reports a
        broken covariance and every ``params.health_check_every`` steps (it resets
        ``steps_since_check``).
    """

    def __init__(self, params, camera, planet, state, counts: dict, check_health):
        self.params = params
        self.planet = planet
        self.state = state
        self.counts = counts
        self.check_health = check_health
        self._psd = params.imu_noise_psd()
        self._omega_G = np.array(planet.omega_G, dtype=np.float64)
        self._R_BtoC = camera.R_BtoC
        self._q_BtoC = np.array(camera.q_BtoC)
        self._p_CinB = np.array(camera.p_CinB)
        self.imu_last: tuple | None = None   # last real IMU sample (t, wm, am)
        self._seg: tuple | None = None        # IMU reading at the current filter time
        self.pending: list[tuple[float, int]] = []  # scheduled augmentations (t, id)
        self._next_id = 0
        self.steps_since_check = 0
        # work buffers of the propagation kernel (no allocation per IMU step)
        self._x_new = np.empty(16)
        self._Phi = np.empty((15, 15))
        self._Qd = np.empty((15, 15))
        self._Gg: np.ndarray | None = None   # cached gravity gradient and its age in steps
        self._gg_age = 0

    # ------------------------------------------------------------------ IMU samples
    @staticmethod
    def check_sample(t, wm, am):
        """``(t, wm, am)`` as a float and two 3-vector copies; raises :class:`ImuValueError`."""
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
        """One IMU sample (:meth:`estimator.ekf.Ekf.propagate`, eqs. 7–11).

        1. check the sample (finite, after the previous one, within the gap limit);
        2. the first sample starts the interpolation, held constant back to the filter time;
        3. step to each scheduled clone time inside the interval and clone there (eqs. 12–13);
        4. step to the sample's time.
        """
        # 1.
        t, w, a = self.check_sample(t, wm, am)
        p = self.params
        st = self.state
        # 2.
        if self.imu_last is None:
            if t < st.t - TIME_EPS:
                raise ImuOrderError(f"first IMU sample at t={t!r} is before the filter time {st.t!r}")
            if t - st.t > p.imu_max_gap_s:
                raise ImuGapError(f"first IMU sample at t={t!r} is {t - st.t:.6g} s after the "
                                  f"filter time {st.t!r} (max gap {p.imu_max_gap_s} s)")
            # the first reading is held constant back to the filter time
            self._seg = (st.t, w, a)
            self.imu_last = (st.t, w, a)
            if t <= st.t + TIME_EPS:
                return
        t0, w0, a0 = self.imu_last
        if t <= t0:
            raise ImuOrderError(f"IMU sample at t={t!r} is not after the previous one at t={t0!r}")
        if t - t0 > p.imu_max_gap_s:
            raise ImuGapError(f"IMU gap of {t - t0:.6g} s between samples at t={t0!r} and t={t!r} "
                              f"(max {p.imu_max_gap_s} s)")
        # 3. scheduled clones inside this interval: split the step at their times
        while self.pending and self.pending[0][0] <= t + TIME_EPS:
            tp, cid = self.pending.pop(0)
            s = (tp - t0) / (t - t0)
            wp = w0 + s * (w - w0)
            ap = a0 + s * (a - a0)
            self._step_to(tp, wp, ap)
            self._make_clone(cid, tp)
        # 4.
        self._step_to(t, w, a)
        self.imu_last = (t, w, a)

    def _step_to(self, t1: float, w1: np.ndarray, a1: np.ndarray) -> None:
        ts, ws, as_ = self._seg
        dt = t1 - ts
        st = self.state
        if dt > TIME_EPS:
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
            ok = propagate_covariance(st, self._Phi, self._Qd)    # eq. 9
            st.t = t1
            self.counts["propagation_steps"] += 1
            self.steps_since_check += 1
            if not ok or self.steps_since_check >= self.params.health_check_every:
                self.check_health("propagate")
        self._seg = (t1, w1, a1)
        st.t = t1

    def propagate_many(self, t, wm, am) -> None:
        """IMU samples in order: ``t`` (K,), ``wm`` (K, 3), ``am`` (K, 3).

        What :meth:`propagate` does sample by sample, bit for bit; with a planet whose gravity is
        the point-mass + J2 field (``Planet.gravity_j2``), the runs of samples between the
        Python-side events (a scheduled clone, a health check, a gravity-gradient refresh, a
        sample that fails its checks, which then raises here as there) go through one compiled loop
        (:func:`estimator.propagation.run_kernel`): the 45 µs a step took in Python are ~25.
        """
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        wm = np.asarray(wm, dtype=np.float64).reshape(-1, 3)
        am = np.asarray(am, dtype=np.float64).reshape(-1, 3)
        if not (t.shape[0] == wm.shape[0] == am.shape[0]):
            raise ImuValueError(f"propagate_many: {t.shape[0]} times, {wm.shape[0]} gyro and "
                                f"{am.shape[0]} accelerometer samples")
        K = t.shape[0]
        k = 0
        j2 = self.planet.gravity_j2
        if j2 is not None:
            wm, am = np.ascontiguousarray(wm), np.ascontiguousarray(am)
        while k < K:
            n = self._run_length(t, k, K) if j2 is not None else 0
            done = self._run(t[k:k + n], wm[k:k + n], am[k:k + n], j2) if n > 0 else 0
            if done == 0:                       # the checked path: it raises for a bad sample
                self.propagate(t[k], wm[k], am[k])
                done = 1
            k += done

    def _run_length(self, t, k, K) -> int:
        """How many samples from ``k`` one compiled run may take (0: the next goes through
        :meth:`propagate`)."""
        if self.imu_last is None or self._Gg is None or self._gg_age >= self.params.gravity_gradient_every:
            return 0                            # the first sample, or a gravity gradient due: Python
        end = K
        if self.pending:                        # a clone inside a sample's interval: propagate splits it
            end = min(end, int(np.searchsorted(t, self.pending[0][0] - TIME_EPS, side="left")))
        return min(end - k, self.params.gravity_gradient_every - self._gg_age)

    def _run(self, t, wm, am, j2) -> int:
        """One compiled run over the samples ``t`` (n,); the samples consumed."""
        st = self.state
        ts, ws, as_ = self._seg
        GM, J2, a = j2
        g0 = np.empty(3)
        left = max(self.params.health_check_every - self.steps_since_check, 1)
        done, steps, status = run_kernel(st.x, st.P, float(ts), ws, as_, float(self.imu_last[0]), t, wm, am,
                                         t.shape[0], TIME_EPS, float(self.params.imu_max_gap_s), self._omega_G,
                                         float(GM), 1.5 * J2 * GM * a**2, self._Gg, self._psd, left,
                                         self._x_new, self._Phi, self._Qd, g0)
        self.counts["propagation_steps"] += steps
        self.steps_since_check += steps
        self._gg_age += steps
        if done:
            last = done - 1
            self._seg = (float(t[last]), wm[last].copy(), am[last].copy())
            self.imu_last = self._seg
            st.t = float(t[last])
        if status == 2:
            raise EstimatorError(
                f"propagation to t={float(t[done])} produced a non-finite state (gravity callable returned "
                f"{g0}); the estimate was {st.x}")
        if status == 1:
            self.check_health("propagate")
        return done

    def propagate_to(self, t: float, imu_t, imu_wm, imu_am) -> int:
        """The samples of a recorded stream in ``(last sample, t]``
        (:meth:`estimator.ekf.Ekf.propagate_to`); the index of the first not consumed."""
        imu_t = np.asarray(imu_t, dtype=np.float64).reshape(-1)
        last = -math.inf if self.imu_last is None else self.imu_last[0]
        i0 = int(np.searchsorted(imu_t, last, side="right"))
        i1 = int(np.searchsorted(imu_t, float(t) + TIME_EPS, side="right"))
        if i1 > i0:
            self.propagate_many(imu_t[i0:i1], np.asarray(imu_wm)[i0:i1], np.asarray(imu_am)[i0:i1])
        return max(i1, i0)

    # ------------------------------------------------------------------ cloning
    def augment(self, t: float | None = None) -> int:
        """Clone now, or schedule a clone at ``t`` (:meth:`estimator.ekf.Ekf.augment`); its id."""
        cid = self._next_id
        if t is None or abs(float(t) - self.state.t) <= TIME_EPS:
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
        self.pending.append((t, cid))
        self.pending.sort()
        return cid

    def _make_clone(self, cid: int, t: float) -> None:
        """1. the camera pose (eqs. 12–13) and its Jacobian; 2. make room in a full window;
        3. augment the covariance (:func:`estimator.state_helper.augment_clone`)."""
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

    def marginalize(self, clone_id: int) -> int:
        """Remove clone ``clone_id`` (:func:`estimator.state_helper.marginalize`), or unschedule
        it if it is still scheduled; returns its id."""
        for i, (_, pid) in enumerate(self.pending):
            if pid == clone_id:
                self.pending.pop(i)
                return clone_id
        marginalize(self.state, clone_id)
        self.counts["clones_marginalized"] += 1
        return clone_id
