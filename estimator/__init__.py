"""The float EKF of the paper (section IV): state, propagation, augmentation, ML and OF updates.

Knows nothing of images or hardware: it consumes IMU samples and feature measurements (pixels).
Mourikis, Trawny, Roumeliotis, Johnson, Matthies, "Vision-Aided Inertial Navigation for Precise
Planetary Landing: Analysis and Experiments", RSS 2007; equation numbers below are the paper's.
Quaternions are JPL (Trawny & Roumeliotis 2005): ``q = [qx, qy, qz, qw]``, ``q_GtoB`` maps G to B,
error ``q = δq ⊗ q̂``, ``δq ≈ [½δθ; 1]``; its algebra is :mod:`sim.quaternion` (the kernels).

Public API
----------
``FilterParams``  (frozen dataclass; ``FilterParams.from_toml(path, table=None)``)
    window N (20), IMU densities ``sigma_g`` rad/s/√Hz, ``sigma_wg`` rad/s²/√Hz, ``sigma_a``
    m/s²/√Hz, ``sigma_wa`` m/s³/√Hz, ``sigma_im_px``, ``gate_confidence`` (0.99), limits and
    health settings — see its docstring.
``CameraModel(fx, fy, cx, cy, q_BtoC, p_CinB, width=None, height=None)``; ``.from_object(obj)``
``Planet(omega_G, gravity, gravity_gradient=None)``; ``.from_object(obj)`` (e.g. the sim world)

``Ekf(params, camera, planet, t0, q_GtoB, p_BinG, v_BinG, b_g=None, b_a=None, P0=None)``
    ``propagate(t, wm, am)``                 one IMU sample (eqs. 7–11)
    ``propagate_many(t, wm, am)``            arrays (K,), (K, 3), (K, 3)
    ``propagate_to(t, imu_t, imu_wm, imu_am) -> int``  consume a recorded stream up to t
    ``augment(t=None) -> clone_id``          clone the camera pose at image time t (eqs. 12–13)
    ``update_ml(clone_id, uv, p_LinG, sigma_px=None, iterate=None) -> UpdateReport``  (eqs. 14–17)
    ``update_of(tracks, sigma_px=None) -> UpdateReport``                             (eqs. 18–19)
    ``update(ml=(), of=(), sigma_px=None, iterate=None, marginalize=True) -> UpdateReport``
        all residuals of one time step stacked, gated, QR-compressed, Joseph form (IV-F)
    ``marginalize(clone_id=None) -> clone_id``  default: the oldest
    ``check_health() -> list[HealthEvent]``
    properties ``t, q_GtoB, b_g, v_BinG, b_a, p_BinG, P, clone_ids, oldest_clone_id,
    window_full``; ``clone_pose(id)``, ``covariance(block)``; attributes ``state``, ``health``,
    ``counts``.
    An ML batch is ``MlBatch(clone_id, uv (K, 2), p_LinG (K, 3))`` or that tuple; an OF track is
    ``OfTrack([(clone_id, (u, v)), ...])`` or that list.

Delayed updates (footnote 1): ``augment`` at the image time, keep propagating, then update with
the clone id. An image time between two IMU samples is scheduled and cloned exactly when the next
sample arrives (the step is split there). Measurements are pixels (u = column, v = row) for the
pinhole ``CameraModel``; residuals are pixels, ``R = σ_im² I`` with σ_im in pixels.

Numerics worth knowing: the specific force is interpolated in G between IMU samples (not in the
spinning body frame: at 360 °/s that would cost 20× more drift); Φ's attitude rows are RK4 of
eq. 11 and its velocity/position rows the linearized RK4 of the estimate, so Φ is the derivative
of the propagated estimate; the gravity gradient is re-evaluated every
``params.gravity_gradient_every`` steps; the filter's small LAPACK calls run single-threaded on
the calling thread (``estimator.blas``), because threaded OpenBLAS on a loaded machine made them
20–40× slower. Not implemented: first-estimates Jacobians (FEJ).

The parts (OpenVINS ``ov_msckf`` split): ``Ekf`` (:mod:`estimator.ekf`) is the facade and the
joint update; :class:`~estimator.propagator.Propagator` owns IMU buffering and cloning;
:class:`~estimator.update_ml.UpdaterML` and :class:`~estimator.update_of.UpdaterOF` turn ML
batches and OF tracks into gated rows (:mod:`estimator.updater_helper`: what they share).

Lower level (OpenVINS ``StateHelper`` style): ``State``/``Clone`` (passive container) and
``propagate_covariance, augment_clone, kalman_gain, joseph_update, ekf_update,
inject_correction, marginalize`` in :mod:`estimator.state_helper`; ``propagate_step``,
``propagate_state`` (:mod:`estimator.propagation`); ``project_jacobians, triangulate,
nullspace_project, qr_compress`` (:mod:`estimator.measurements`).

Consistency: ``nees(err, P)``, ``imu_errors(ekf, q, v, p)``, ``imu_nees(ekf, q, v, p)`` ->
``{"position", "velocity", "attitude"}``, ``nees_band(dof, runs, confidence=0.95)``.

Errors (all ``WorkbenchError``): ``EstimatorError``, ``ImuOrderError``, ``ImuGapError``,
``ImuValueError``, ``UnknownCloneError``.
"""

from fixedpoint.jitcache import track_kernel_sources as _track_kernel_sources

_track_kernel_sources()  # (before this package's kernels are defined: see fixedpoint.jitcache)

from .consistency import attitude_error, imu_errors, imu_nees, nees, nees_band
from .ekf import Ekf, MlBatch, OfTrack, UpdateReport
from .errors import EstimatorError, ImuGapError, ImuOrderError, ImuValueError, UnknownCloneError
from .health import HealthEvent, HealthMonitor, check_and_repair
from .measurements import nullspace_project, project_jacobians, qr_compress, triangulate
from .params import CameraModel, FilterParams, Planet
from .propagation import propagate_state, propagate_step
from .state import Clone, State
from .state_helper import (augment_clone, ekf_update, inject_correction, joseph_update,
                           kalman_gain, marginalize, propagate_covariance)

__all__ = [
    "Ekf", "MlBatch", "OfTrack", "UpdateReport",
    "FilterParams", "CameraModel", "Planet",
    "State", "Clone",
    "propagate_covariance", "augment_clone", "kalman_gain", "joseph_update", "ekf_update",
    "inject_correction", "marginalize",
    "propagate_state", "propagate_step",
    "project_jacobians", "triangulate", "nullspace_project", "qr_compress",
    "nees", "imu_errors", "imu_nees", "nees_band", "attitude_error",
    "HealthEvent", "HealthMonitor", "check_and_repair",
    "EstimatorError", "ImuOrderError", "ImuGapError", "ImuValueError", "UnknownCloneError",
]
