"""Parameters of the filter, the camera model it uses and the planet model it is given.

:class:`FilterParams` is a frozen dataclass read from TOML with :mod:`fixedpoint.settings`
(``FilterParams.from_toml(path)``; unknown keys and wrong types raise ``ConfigError`` naming the
field). :class:`CameraModel` holds the pinhole intrinsics and the body-to-camera extrinsics;
:class:`Planet` is the caller's planet model (rate, gravity, gravity gradient). The estimator has
no planet physics of its own: the caller (the sim world, a study) supplies it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from fixedpoint.errors import ConfigError
from fixedpoint.settings import from_dict, load_toml, to_dict
from sim.quaternion import normalize, quat_to_rot_kernel

__all__ = ["FilterParams", "CameraModel", "Planet"]


@dataclass(frozen=True)
class FilterParams:
    """Tuning and limits of the EKF (every field has a documented default).

    IMU noise (continuous-time densities, ``Q_IMU = diag(σ_g² I, σ_wg² I, σ_a² I, σ_wa² I)`` of
    eq. 8; defaults are those of a navigation-grade IMU of the LN-200 class, like the paper's
    GLN-MAC):

    sigma_g : float
        Gyro white noise, rad/s/√Hz (0.07 °/√h → 2.0e-5).
    sigma_wg : float
        Gyro bias random walk, rad/s²/√Hz.
    sigma_a : float
        Accelerometer white noise, m/s²/√Hz (≈ 50 µg/√Hz).
    sigma_wa : float
        Accelerometer bias random walk, m/s³/√Hz.

    Camera and window:

    window : int
        N, the maximum number of camera-pose clones (paper: 20).
    sigma_im_px : float
        Image-measurement noise σ_im, pixels (per coordinate). Measurements are pixels; the
        residuals are pixels too (eq. 14 scaled by diag(fx, fy)), so ``R = σ_im² I`` holds.
    gate_confidence : float
        χ² gate confidence for each ML (2 dof) and each OF track (2M−3 dof); 0 disables gating.
        0.99 rather than 0.95: gating against the prior drops the valid measurements that
        disagree most with it, which biases the posterior toward the prior; at 0.95 that made the
        average NEES ~30 % too high in the Monte Carlo of tests/test_estimator_sim.py (at 0.99
        it is indistinguishable from no gating).
    min_depth_m : float
        Landmarks whose predicted depth along the optical axis is below this are rejected
        ("behind").
    max_outside_px : float
        A landmark predicted more than this many pixels outside the image border is rejected
        ("outside") before linearizing. Generous by default: after a long open-loop phase the
        predictions are hundreds of pixels off and must still be used.

    Opportunistic features:

    of_min_observations : int
        Tracks with fewer valid observations are rejected ("too_short").
    tri_max_iterations : int
        Gauss–Newton iterations of the inverse-depth triangulation.
    tri_max_condition : float
        Triangulations whose normal matrix is worse conditioned than this are rejected
        ("triangulation"): too little parallax.

    Update:

    qr_compress : bool
        QR-compress the stacked Jacobian when it has more rows than touched columns (IV-F).
    iterate_after_gap_s : float
        An update containing MLs is iterated (IEKF, Gauss–Newton on the MAP cost) when no ML
        update was applied during the preceding ``iterate_after_gap_s`` seconds (and on the very
        first one); a negative value never iterates automatically.
    iekf_max_iterations : int
        Iteration limit of the iterated update.
    iekf_tol_sigma : float
        The iterated update stops when no touched state moves by more than this many of its
        prior standard deviations between iterations.
    marginalize_after_update : bool
        Marginalize the oldest clone at the end of an update when the window is full (IV-F).

    Health and input checks:

    imu_max_gap_s : float
        Largest allowed interval between IMU samples (s); larger raises ``ImuGapError``.
    gravity_gradient_every : int
        Evaluate the caller's ``gravity_gradient`` every this many propagation steps (gravity
        itself is evaluated every step). The gradient only linearizes g inside a step and enters
        Φ; over 1 s of descent it changes by ~3|Δp|/r ≈ 1e-5 of itself, far below anything it
        multiplies, and the caller's callable may cost more than the whole step.
    health_check_every : int
        Full covariance check (symmetry, positive definiteness) every this many propagation
        steps; updates are always checked.
    sym_tol : float
        Largest tolerated asymmetry ``|P_ij − P_ji| / sqrt(P_ii P_jj)``.
    eig_floor : float
        Eigenvalue floor of the correlation matrix used when repairing a covariance that is not
        positive semidefinite (scale-free, so it treats rad² and m² alike).
    psd_tol : float
        Correlation eigenvalues down to ``−psd_tol`` count as round-off of a singular but valid
        covariance (a fresh clone is an exact function of the IMU state) and are not repaired.

    Initial standard deviations used when no ``P0`` is given to the filter:

    init_sigma_theta_deg, init_sigma_bg, init_sigma_v, init_sigma_ba, init_sigma_p :
        deg, rad/s, m/s, m/s², m.
    """

    window: int = 20
    sigma_g: float = 2.0e-5
    sigma_wg: float = 5.0e-7
    sigma_a: float = 5.0e-4
    sigma_wa: float = 1.0e-5
    sigma_im_px: float = 1.0
    gate_confidence: float = 0.99
    min_depth_m: float = 0.1
    max_outside_px: float = 2000.0
    of_min_observations: int = 3
    tri_max_iterations: int = 10
    tri_max_condition: float = 1.0e8
    qr_compress: bool = True
    iterate_after_gap_s: float = 10.0
    iekf_max_iterations: int = 10
    iekf_tol_sigma: float = 1.0e-4
    marginalize_after_update: bool = True
    imu_max_gap_s: float = 0.1
    gravity_gradient_every: int = 50
    health_check_every: int = 50
    sym_tol: float = 1.0e-9
    eig_floor: float = 1.0e-12
    psd_tol: float = 1.0e-9
    init_sigma_theta_deg: float = 1.0
    init_sigma_bg: float = 1.0e-5
    init_sigma_v: float = 10.0
    init_sigma_ba: float = 1.0e-3
    init_sigma_p: float = 1000.0

    def __post_init__(self) -> None:
        if self.window < 1:
            raise ConfigError(f"window: must be at least 1, got {self.window}")
        for name in ("sigma_g", "sigma_wg", "sigma_a", "sigma_wa", "init_sigma_bg", "init_sigma_ba",
                     "init_sigma_theta_deg", "init_sigma_v", "init_sigma_p"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"{name}: must be finite and >= 0, got {v}")
        for name in ("sigma_im_px", "imu_max_gap_s", "min_depth_m", "max_outside_px",
                     "tri_max_condition", "iekf_tol_sigma", "sym_tol", "eig_floor", "psd_tol"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"{name}: must be finite and > 0, got {v}")
        if not (0.0 <= self.gate_confidence < 1.0):
            raise ConfigError(f"gate_confidence: must be in [0, 1), got {self.gate_confidence}")
        if self.of_min_observations < 2:
            raise ConfigError(f"of_min_observations: must be at least 2, got {self.of_min_observations}")
        for name in ("tri_max_iterations", "iekf_max_iterations", "health_check_every",
                     "gravity_gradient_every"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name}: must be at least 1, got {getattr(self, name)}")

    @classmethod
    def from_dict(cls, data: dict | None, where: str = "") -> "FilterParams":
        """Build from a plain dict (as read from TOML); unknown keys raise ``ConfigError``."""
        return from_dict(cls, data, where)

    @classmethod
    def from_toml(cls, path: str | Path, table: str | None = None) -> "FilterParams":
        """Read from a TOML file, optionally from one of its tables (e.g. ``"estimator"``)."""
        data = load_toml(path)
        if table is not None:
            data = data.get(table, {})
        return from_dict(cls, data, table or "")

    def to_dict(self) -> dict:
        """Plain dict of the parameters exactly as used (for manifests and reports)."""
        return to_dict(self)

    def imu_noise_psd(self) -> np.ndarray:
        """``[σ_g², σ_wg², σ_a², σ_wa²]`` (4,): the diagonal blocks of ``Q_IMU`` (eq. 8)."""
        return np.array([self.sigma_g**2, self.sigma_wg**2, self.sigma_a**2, self.sigma_wa**2])

    def initial_covariance(self) -> np.ndarray:
        """(15, 15) diagonal ``P_EE`` from the ``init_sigma_*`` fields, in the error-state order
        ``[δθ, b̃_g, ṽ, b̃_a, p̃]``."""
        s = np.repeat([math.radians(self.init_sigma_theta_deg), self.init_sigma_bg,
                       self.init_sigma_v, self.init_sigma_ba, self.init_sigma_p], 3)
        return np.diag(s**2)


@dataclass(frozen=True)
class CameraModel:
    """Pinhole camera without distortion and its rigid mount on the body (IMU) frame.

    A landmark at ``p_LinC = [X, Y, Z]`` projects to pixel ``u = fx X/Z + cx``,
    ``v = fy Y/Z + cy`` (u = column, v = row, pixel centres at integer coordinates).
    Feed normalized image coordinates instead by setting ``fx = fy = 1, cx = cy = 0`` and
    ``sigma_im_px`` in normalized units.

    Attributes
    ----------
    fx, fy, cx, cy : float
        Intrinsics in pixels.
    q_BtoC : (4,) tuple
        JPL quaternion of the body-to-camera rotation (eq. 12).
    p_CinB : (3,) tuple
        Camera origin in the body frame, m (eq. 13).
    width, height : int or None
        Image size in pixels; when given, landmarks predicted far outside the image are rejected.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    q_BtoC: tuple = (0.0, 0.0, 0.0, 1.0)
    p_CinB: tuple = (0.0, 0.0, 0.0)
    width: int | None = None
    height: int | None = None

    def __post_init__(self) -> None:
        for name in ("fx", "fy", "cx", "cy"):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise ConfigError(f"camera.{name}: must be finite, got {v}")
        if self.fx <= 0 or self.fy <= 0:
            raise ConfigError(f"camera: fx and fy must be > 0, got {self.fx}, {self.fy}")
        q = np.asarray(self.q_BtoC, dtype=float).reshape(-1)
        if q.shape != (4,) or not np.all(np.isfinite(q)) or np.linalg.norm(q) < 1e-9:
            raise ConfigError(f"camera.q_BtoC: must be a non-zero 4-vector, got {self.q_BtoC}")
        p = np.asarray(self.p_CinB, dtype=float).reshape(-1)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ConfigError(f"camera.p_CinB: must be a finite 3-vector, got {self.p_CinB}")
        object.__setattr__(self, "q_BtoC", tuple(float(v) for v in normalize(q, positive=True)))
        object.__setattr__(self, "p_CinB", tuple(float(v) for v in p))

    @property
    def R_BtoC(self) -> np.ndarray:
        """``C(q_BtoC)`` (3, 3)."""
        return quat_to_rot_kernel(np.asarray(self.q_BtoC, dtype=np.float64))

    @classmethod
    def from_object(cls, obj: Any) -> "CameraModel":
        """Read ``fx, fy, cx, cy, q_BtoC, p_CinB`` (and ``width, height`` if present) from any
        object with those attributes, e.g. the sim world or its camera."""
        kw = {k: getattr(obj, k) for k in ("fx", "fy", "cx", "cy")}
        kw["q_BtoC"] = tuple(np.asarray(getattr(obj, "q_BtoC"), dtype=float).reshape(4))
        kw["p_CinB"] = tuple(np.asarray(getattr(obj, "p_CinB"), dtype=float).reshape(3))
        for k in ("width", "height"):
            v = getattr(obj, k, None)
            kw[k] = None if v is None else int(v)
        return cls(**{k: (float(v) if k in ("fx", "fy", "cx", "cy") else v) for k, v in kw.items()})


@dataclass(frozen=True)
class Planet:
    """The caller's planet model, in the rotating planet-fixed frame G.

    Attributes
    ----------
    omega_G : (3,) tuple
        Planet rotation rate in G, rad/s.
    gravity : callable
        ``gravity(p_inG) -> (3,)`` gravitational acceleration (m/s², without the centripetal term,
        which the filter adds from ``omega_G``; eq. 7).
    gravity_gradient : callable or None
        ``gravity_gradient(p_inG) -> (3, 3)`` ``∂g/∂p`` (1/s²); None means zero (it is
        ~GM/r³ ≈ 1e-6 1/s² near a planet surface: small but free to include).
    gravity_j2 : (GM, J2, a) or None
        The promise that ``gravity`` is the point-mass + J2 field of these constants (m³/s², –,
        m), computed as :meth:`sim.planet.Planet.gravity` does: the filter then evaluates it in
        its compiled propagation loop (:meth:`estimator.propagator.Propagator.propagate_many`),
        bit for bit the callable's value. None: the callable, one Python call per IMU step.
    """

    omega_G: tuple
    gravity: Callable[[np.ndarray], np.ndarray]
    gravity_gradient: Callable[[np.ndarray], np.ndarray] | None = None
    gravity_j2: tuple | None = None

    def __post_init__(self) -> None:
        w = np.asarray(self.omega_G, dtype=float).reshape(-1)
        if w.shape != (3,) or not np.all(np.isfinite(w)):
            raise ConfigError(f"planet.omega_G: must be a finite 3-vector, got {self.omega_G}")
        object.__setattr__(self, "omega_G", tuple(float(v) for v in w))
        if not callable(self.gravity):
            raise ConfigError("planet.gravity: must be callable p_inG -> (3,)")
        if self.gravity_gradient is not None and not callable(self.gravity_gradient):
            raise ConfigError("planet.gravity_gradient: must be callable p_inG -> (3, 3) or None")
        if self.gravity_j2 is not None:
            c = tuple(float(v) for v in np.asarray(self.gravity_j2, dtype=float).reshape(-1))
            if len(c) != 3 or not all(np.isfinite(c)) or c[0] <= 0.0 or c[2] <= 0.0:
                raise ConfigError(f"planet.gravity_j2: must be (GM > 0, J2, a > 0), got {self.gravity_j2}")
            object.__setattr__(self, "gravity_j2", c)

    @classmethod
    def from_object(cls, obj: Any) -> "Planet":
        """Take ``omega_G``, ``gravity``, ``gravity_gradient`` and ``gravity_j2`` from any object
        (the sim world)."""
        if isinstance(obj, Planet):
            return obj
        return cls(omega_G=tuple(np.asarray(obj.omega_G, dtype=float).reshape(3)),
                   gravity=obj.gravity, gravity_gradient=getattr(obj, "gravity_gradient", None),
                   gravity_j2=getattr(obj, "gravity_j2", None))

