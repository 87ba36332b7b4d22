"""Pinhole descent camera with a known camera-to-body transform.

Camera frame C: z along the optical axis (toward the ground), x toward increasing columns, y toward
increasing rows. Pixel centres are at integer coordinates, so the principal point of a W x H image
is ``((W-1)/2, (H-1)/2)``; a point ``p_inC = [X, Y, Z]`` projects to ``x = fx X/Z + cx`` (column),
``y = fy Y/Z + cy`` (row); the paper's normalized measurement is ``[X/Z, Y/Z]``.
``fx = (W/2) / tan(hfov/2)``, ``fy = (H/2) / tan(vfov/2)``: 768 x 484 over 38 x 24 deg gives
fx = 1115.2, fy = 1138.5 (the pixels of the paper's analog camera are not square).

Lens distortion (Brown-Conrady radial-tangential, OpenCV's convention and order
``dist = (k1, k2, p1, p2, k3)``): an ideal normalized point ``(x, y) = (X/Z, Y/Z)`` appears at

    r2 = x^2 + y^2,  a = 1 + k1 r2 + k2 r2^2 + k3 r2^3
    x_d = a x + 2 p1 x y + p2 (r2 + 2 x^2),   y_d = a y + p1 (r2 + 2 y^2) + 2 p2 x y

and the pixel is ``(fx x_d + cx, fy y_d + cy)`` (:func:`distort`; :func:`undistort` inverts it by
Newton's method). A camera whose ``dist`` is all zero is the pinhole above, bit for bit (the
distortion code is skipped, not evaluated with zeros).

Calibration: the renderer draws with the *true* camera (``World.camera``); the filter and the
front end read a *calibrated* one (``World.calibrated_camera``, :meth:`Camera.calibrated`) whose
focal lengths, principal point and distortion differ by seeded errors, as a camera calibrated on a
checkerboard does. The front end rectifies each image with the calibrated model
(:func:`rectify_maps`): what it measures are pixels of the calibrated pinhole camera.

Mounting: ``R_CtoB = Rz(yaw) Ry(pitch) Rx(roll)`` (active rotations, camera axes in body),
``q_BtoC`` its JPL quaternion (``C(q_BtoC) = R_BtoC``), ``p_CinB`` the camera origin in B.
Camera pose (the paper's eqs. 12-13): ``R_GtoC = R_BtoC C(q_GtoB)``,
``p_CinG = p_BinG + C(q_GtoB)^T p_CinB``.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from . import quaternion as Q
from .errors import SimError

__all__ = ["Camera", "rot_x", "rot_y", "rot_z", "distort", "undistort", "distortion_problem", "rectify_maps",
           "measured_pixels", "ray_limit", "sensor_box", "raw_to_measured", "calibration_errors",
           "calibration_jacobian", "ZERO_DISTORTION", "CALIBRATION_PARAMETERS"]

#: The calibration error parameters, in the order :meth:`Camera.calibrated` draws them:
#: relative focal-length errors, principal-point errors (px), distortion-coefficient errors.
CALIBRATION_PARAMETERS = ("fx_rel", "fy_rel", "cx", "cy", "k1", "k2", "p1", "p2", "k3")

ZERO_DISTORTION = (0.0, 0.0, 0.0, 0.0, 0.0)


def distort(xy, dist) -> np.ndarray:
    """Ideal normalized coordinates (n, 2) -> distorted normalized coordinates (n, 2).

    ``dist = (k1, k2, p1, p2, k3)`` (see the module docstring); dimensionless.
    """
    xy = np.asarray(xy, dtype=np.float64)
    return np.stack(_distort_xy(xy[..., 0], xy[..., 1], dist), axis=-1)


def _distort_xy(x, y, dist):
    """:func:`distort` of coordinates given apart: ``(x_d, y_d)``."""
    k1, k2, p1, p2, k3 = (float(v) for v in dist)
    r2 = x * x + y * y
    a = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = a * x + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = a * y + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return xd, yd


def distort_jacobian(x, y, dist):
    # d(x_d, y_d) / d(x, y), each (n,)
    k1, k2, p1, p2, k3 = (float(v) for v in dist)
    r2 = x * x + y * y
    a = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    da = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d a / d r2
    j11 = a + 2.0 * x * x * da + 2.0 * p1 * y + 6.0 * p2 * x
    j12 = 2.0 * x * y * da + 2.0 * p1 * x + 2.0 * p2 * y
    j21 = 2.0 * x * y * da + 2.0 * p1 * x + 2.0 * p2 * y
    j22 = a + 2.0 * y * y * da + 6.0 * p1 * y + 2.0 * p2 * x
    return j11, j12, j21, j22


def undistort(xy_d, dist, iterations: int = 20, tol: float = 1e-13, per_point: bool = False) -> np.ndarray:
    """Distorted normalized coordinates (n, 2) -> ideal normalized coordinates (n, 2).

    Newton's method on :func:`distort` from ``x = x_d`` (quadratic convergence: a few steps reach
    1e-13 in normalized units, ~1e-10 px, for any lens the config accepts, whose distortion map
    is monotonic over the image, see :func:`distortion_problem`). The iteration stops when the
    largest residual of the batch is below ``tol``; ``per_point=True`` stops each point on its
    own residual instead, so every point gets, bit for bit, what a call with that point alone
    gives (callers batch what were one-point calls without changing a bit).
    """
    from .kernels import undistort_newton  # (compiled: the numpy loop cost ~2 s of a landing)

    xy_d = np.asarray(xy_d, dtype=np.float64)
    shape = xy_d.shape
    xd = xy_d.reshape(-1, 2)
    x0, y0 = np.ascontiguousarray(xd[:, 0]), np.ascontiguousarray(xd[:, 1])
    x, y = x0.copy(), y0.copy()
    if len(x):
        k1, k2, p1, p2, k3 = (float(v) for v in dist)
        undistort_newton(x, y, x0, y0, k1, k2, p1, p2, k3, int(iterations), float(tol), bool(per_point))
    return np.stack([x, y], axis=-1).reshape(shape)


@functools.lru_cache(maxsize=64)
def ray_limit(dist) -> float:
    """The ideal normalized radius where the radial profile ``r_d = r (1 + k1 r² + k2 r⁴ + k3 r⁶)``
    of ``dist`` stops increasing (its first turning point; ``inf`` when it never turns).

    Why: the polynomial is a fit of the lens over its image and no lens beyond it. Past its turning
    point it folds back — with the default k1 = −0.061, a ray at r = 4 (76° off the axis, 2,000 px
    outside the frame) lands at r_d = 0.1, near the image centre — so a ray beyond this radius is
    not imaged at all (:func:`measured_pixels` gives NaN), as a real lens does not image rays
    outside its field of view. The frame's corners lie well inside it for any lens the
    configuration accepts (:func:`distortion_problem`): r = 0.41 against 2.34 for the default.
    """
    k1, k2, _, _, k3 = (float(v) for v in dist)
    # d r_d / d r = 1 + 3 k1 s + 5 k2 s² + 7 k3 s³ with s = r²: its smallest positive root
    roots = np.roots([7.0 * k3, 5.0 * k2, 3.0 * k1, 1.0]) if (k1 or k2 or k3) else np.zeros(0)
    s = [float(z.real) for z in np.atleast_1d(roots) if abs(z.imag) <= 1e-12 * max(1.0, abs(z)) and z.real > 0]
    return math.sqrt(min(s)) if s else math.inf


def distortion_problem(fx: float, fy: float, cx: float, cy: float, width: int, height: int, dist) -> str | None:
    """Why ``dist`` cannot be a lens of this image (it folds the image inside the frame), or None.

    The distortion map must be one-to-one over the frame: (1) the radial profile
    ``r_d = r (1 + k1 r^2 + k2 r^4 + k3 r^6)`` must increase from the centre until it reaches the
    frame's corner (a profile that turns back inside the frame maps two rings of the scene onto
    one), and (2) the Jacobian of the full map must have a positive determinant, and
    :func:`undistort` must converge, on a 33 x 33 grid of pixels over the frame.
    """
    d = tuple(float(v) for v in dist)
    if not all(math.isfinite(v) for v in d):
        return "is not finite"
    if not any(d):
        return None
    return _distortion_problem(float(fx), float(fy), float(cx), float(cy), int(width), int(height), d)


@functools.lru_cache(maxsize=64)
def _distortion_problem(fx: float, fy: float, cx: float, cy: float, width: int, height: int, d: tuple) -> str | None:
    # :func:`distortion_problem` of a finite, non-zero lens, once per camera: a world's config is
    # checked twice on load (its dataclass is built twice) and the calibrated camera once more.
    # (Most of the ~0.4 s the first call took in a landing is numba's start-up at its first
    # compiled call, undistort's, which the next compiled call would pay otherwise.)
    k1, k2, _, _, k3 = d
    corners = np.array([[(0.0 - cx) / fx, (0.0 - cy) / fy], [(width - 1.0 - cx) / fx, (0.0 - cy) / fy],
                        [(0.0 - cx) / fx, (height - 1.0 - cy) / fy],
                        [(width - 1.0 - cx) / fx, (height - 1.0 - cy) / fy]])
    r_corner = float(np.max(np.hypot(corners[:, 0], corners[:, 1])))
    r = np.linspace(0.0, 3.0 * r_corner, 3001)
    r2 = r * r
    rd = r * (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3)))
    drd = 1.0 + r2 * (3.0 * k1 + r2 * (5.0 * k2 + 7.0 * k3 * r2))
    reach = np.nonzero(rd >= r_corner)[0]
    end = int(reach[0]) if len(reach) else len(r)
    if np.any(drd[:end + 1 if end < len(r) else end] <= 0.0):
        return f"folds the image: the radial distortion turns back before the frame's corner (r = {r_corner:.3f})"
    if not len(reach):
        return "folds the image: the distorted radius never reaches the frame's corner"
    gx, gy = np.meshgrid(np.linspace(0.0, width - 1.0, 33), np.linspace(0.0, height - 1.0, 33))
    xd = np.stack([(gx.ravel() - cx) / fx, (gy.ravel() - cy) / fy], axis=1)
    xu = undistort(xd, d)
    back = distort(xu, d)
    if not np.all(np.isfinite(xu)) or np.max(np.abs(back - xd) * max(fx, fy)) > 1e-6:
        return "folds the image: it cannot be inverted over the frame"
    j11, j12, j21, j22 = distort_jacobian(xu[:, 0], xu[:, 1], d)
    if np.any(j11 * j22 - j12 * j21 <= 0.0):
        return "folds the image: its Jacobian changes sign inside the frame"
    return None


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclasses.dataclass(frozen=True, eq=False)
class Camera:
    """Intrinsics and extrinsics (see the module docstring).

    width, height : pixels; fx, fy, cx, cy : pixels; K : (3, 3);
    q_BtoC : (4,) JPL; R_BtoC : (3, 3); p_CinB : (3,) m;
    dist : (5,) Brown-Conrady ``(k1, k2, p1, p2, k3)`` (all zero: a pinhole).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    q_BtoC: np.ndarray
    p_CinB: np.ndarray
    dist: tuple = ZERO_DISTORTION

    @property
    def distorted(self) -> bool:
        """True when the lens has distortion (some coefficient non-zero)."""
        return any(v != 0.0 for v in self.dist)

    @property
    def max_ray_radius(self) -> float:
        """The largest ideal normalized radius ``r = |(X/Z, Y/Z)|`` the lens images (:func:`ray_limit`)."""
        return ray_limit(tuple(float(v) for v in self.dist))

    @classmethod
    def from_config(cls, cfg) -> "Camera":
        """From a :class:`sim.config.CameraConfig`."""
        fx = 0.5 * cfg.width / math.tan(math.radians(cfg.hfov_deg) / 2.0)
        fy = 0.5 * cfg.height / math.tan(math.radians(cfg.vfov_deg) / 2.0)
        R_CtoB = rot_z(math.radians(cfg.mount_yaw_deg)) @ rot_y(math.radians(cfg.mount_pitch_deg)) @ rot_x(
            math.radians(cfg.mount_roll_deg))
        q = Q.from_rotation(R_CtoB.T)
        p = np.asarray(cfg.p_CinB, dtype=np.float64)
        q.setflags(write=False)
        p.setflags(write=False)
        return cls(width=int(cfg.width), height=int(cfg.height), fx=fx, fy=fy, cx=0.5 * (cfg.width - 1),
                   cy=0.5 * (cfg.height - 1), q_BtoC=q, p_CinB=p,
                   dist=tuple(float(v) for v in getattr(cfg, "distortion", ZERO_DISTORTION)))

    def calibrated(self, rng: np.random.Generator, focal_sigma: float, principal_point_sigma_px: float,
                   distortion_sigma) -> "Camera":
        """The camera as a calibration estimated it: seeded errors on the intrinsics.

        Draws, in this order from ``rng``: relative focal-length errors ``dfx, dfy ~ N(0,
        focal_sigma^2)`` (``fx' = fx (1 + dfx)``; two draws: a calibration fits fx and fy apart),
        principal-point errors ``dcx, dcy ~ N(0, principal_point_sigma_px^2)`` (px), and one error
        per distortion coefficient ``N(0, distortion_sigma[i]^2)``. All sigmas zero: returns
        ``self`` (the truth, the same object). The extrinsics are the truth's.
        """
        ds = tuple(float(v) for v in distortion_sigma)
        if focal_sigma == 0.0 and principal_point_sigma_px == 0.0 and not any(ds):
            return self
        e_f = float(focal_sigma) * rng.standard_normal(2)
        e_c = float(principal_point_sigma_px) * rng.standard_normal(2)
        e_d = np.asarray(ds) * rng.standard_normal(5)
        dist = tuple(float(a + b) for a, b in zip(self.dist, e_d))
        cal = dataclasses.replace(self, fx=self.fx * (1.0 + e_f[0]), fy=self.fy * (1.0 + e_f[1]),
                                  cx=self.cx + e_c[0], cy=self.cy + e_c[1], dist=dist)
        why = distortion_problem(cal.fx, cal.fy, cal.cx, cal.cy, cal.width, cal.height, cal.dist)
        if why:
            raise SimError(f"the drawn calibration error of camera.distortion {why} (lower camera.calib_distortion_sigma)")
        return cal

    def pixel_to_normalized(self, x, y, per_point: bool = False) -> np.ndarray:
        """Image pixels (x = column, y = row) -> ideal normalized coordinates (n, 2), undistorted
        (``per_point``: see :func:`undistort`)."""
        x = np.atleast_1d(np.asarray(x, dtype=np.float64))
        y = np.atleast_1d(np.asarray(y, dtype=np.float64))
        xy = np.stack([(x - self.cx) / self.fx, (y - self.cy) / self.fy], axis=-1)
        return undistort(xy, self.dist, per_point=per_point) if self.distorted else xy

    def normalized_to_pixel(self, xy) -> np.ndarray:
        """Ideal normalized coordinates (n, 2) -> image pixels (n, 2) (x = column, y = row), distorted."""
        xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        if self.distorted:
            xy = distort(xy, self.dist)
        return np.stack([self.fx * xy[:, 0] + self.cx, self.fy * xy[:, 1] + self.cy], axis=-1)

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def R_BtoC(self) -> np.ndarray:
        return Q.to_rotation(self.q_BtoC)

    def project(self, p_inC) -> np.ndarray:
        """Points in C (n, 3) -> pixel coordinates (n, 2) as (x = column, y = row), through the
        lens distortion when the camera has one.

        Points with ``Z <= 0`` (behind the camera) raise :class:`SimError`.
        """
        p = np.atleast_2d(np.asarray(p_inC, dtype=np.float64))
        if np.any(p[:, 2] <= 0.0):
            raise SimError("cannot project a point at or behind the camera (Z <= 0)")
        if self.distorted:
            return self.normalized_to_pixel(p[:, :2] / p[:, 2:3])
        return np.stack([self.fx * p[:, 0] / p[:, 2] + self.cx, self.fy * p[:, 1] / p[:, 2] + self.cy], axis=-1)

    def normalized(self, p_inC) -> np.ndarray:
        """The paper's measurement ``[X/Z, Y/Z]`` (n, 2) of points in C (n, 3)."""
        p = np.atleast_2d(np.asarray(p_inC, dtype=np.float64))
        return p[:, :2] / p[:, 2:3]

    def pixel_to_ray(self, x, y) -> np.ndarray:
        """Pixels (x = column, y = row) -> ray directions in C with Z = 1 (n, 3), undistorted."""
        x = np.atleast_1d(np.asarray(x, dtype=np.float64))
        y = np.atleast_1d(np.asarray(y, dtype=np.float64))
        if self.distorted:
            xy = self.pixel_to_normalized(x, y)
            return np.stack([xy[:, 0], xy[:, 1], np.ones_like(xy[:, 0])], axis=-1)
        return np.stack([(x - self.cx) / self.fx, (y - self.cy) / self.fy, np.ones_like(x)], axis=-1)

    def ray_table(self) -> np.ndarray:
        """Undistorted normalized coordinates of every pixel centre, (height, width, 2) float64
        (the renderer's rays; computed once per camera)."""
        gx, gy = np.meshgrid(np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64))
        return np.ascontiguousarray(self.pixel_to_normalized(gx.ravel(), gy.ravel()).reshape(self.height, self.width, 2))

    def pose(self, q_GtoB, p_BinG) -> tuple[np.ndarray, np.ndarray]:
        """Camera pose from the body pose: ``(R_GtoC (3,3), p_CinG (3,))`` (eqs. 12-13)."""
        C = Q.to_rotation(np.asarray(q_GtoB, dtype=np.float64))
        return self.R_BtoC @ C, np.asarray(p_BinG, dtype=np.float64) + C.T @ self.p_CinB

    def q_GtoC(self, q_GtoB) -> np.ndarray:
        """``q_BtoC (x) q_GtoB`` (4,)."""
        return Q.product(self.q_BtoC, q_GtoB)

    def world_to_pixel(self, R_GtoC, p_CinG, p_inG) -> np.ndarray:
        """Global points (n, 3) -> pixels (n, 2) for the camera pose ``(R_GtoC, p_CinG)``."""
        p = (np.atleast_2d(np.asarray(p_inG, dtype=np.float64)) - p_CinG) @ np.asarray(R_GtoC).T
        return self.project(p)

    def as_dict(self) -> dict:
        """Intrinsics and extrinsics as plain values (for ``scenario.json``)."""
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "K": self.K.tolist(),
            "q_BtoC": self.q_BtoC.tolist(),
            "R_BtoC": self.R_BtoC.tolist(),
            "p_CinB": self.p_CinB.tolist(),
            "model": ("pinhole, no distortion; x = fx X/Z + cx (column), y = fy Y/Z + cy (row); pixel centres at integers"
                      if not self.distorted else
                      "pinhole + Brown-Conrady (k1, k2, p1, p2, k3) on X/Z, Y/Z, then x = fx x_d + cx (column), "
                      "y = fy y_d + cy (row); pixel centres at integers"),
            **({"dist": list(self.dist)} if self.distorted else {}),
        }


def calibration_errors(focal_sigma: float, principal_point_sigma_px: float, distortion_sigma):
    """The calibration errors a filter is told of: ``(indices, sigmas)`` of the parameters of
    :data:`CALIBRATION_PARAMETERS` with a non-zero 1-sigma (the others are exact), as the
    calibration states them (the same sigmas :meth:`Camera.calibrated` draws with)."""
    s = np.array([focal_sigma, focal_sigma, principal_point_sigma_px, principal_point_sigma_px,
                  *(float(v) for v in distortion_sigma)], dtype=np.float64)
    idx = np.flatnonzero(s > 0.0)
    return idx, s[idx]


def calibration_jacobian(cal: Camera, uv, which=None) -> np.ndarray:
    """``∂uv_measured / ∂e`` (n, 2, d): how a calibration error ``e = c_calibrated − c_true`` of
    the parameters :data:`CALIBRATION_PARAMETERS` (``which``: their indices, default all nine)
    moves the pixels the front end measures in ``cal``'s rectified pinhole image (:func:`measured_pixels`).

    At ``uv`` (n, 2) of that image, x = ``((u − cx)/fx, (v − cy)/fy)`` is the ray. The raw pixel
    is ``K_t d_t(x)``; the front end undistorts it with ``cal``, so to first order
    ``δuv = −K D⁻¹ K⁻¹ ∂(K_t d_t(x))/∂c_t · e`` with ``D = ∂d/∂x`` of ``cal``'s lens and the
    true camera's parameters taken at ``cal``'s (the error is small). Per parameter,
    ``∂raw/∂c_t``: ``fx_rel`` → (fx x_d, 0), ``fy_rel`` → (0, fy y_d), ``cx`` → (1, 0), ``cy`` → (0, 1),
    a distortion coefficient → ``(fx ∂x_d/∂k, fy ∂y_d/∂k)`` (module docstring's d).
    """
    uv = np.atleast_2d(np.asarray(uv, dtype=np.float64))
    x = (uv[:, 0] - cal.cx) / cal.fx
    y = (uv[:, 1] - cal.cy) / cal.fy
    r2 = x * x + y * y
    cols = np.arange(len(CALIBRATION_PARAMETERS)) if which is None else np.asarray(which, dtype=np.int64).reshape(-1)
    # ∂raw/∂c_t of each parameter asked for, written into its column (the Jacobian is computed for
    # every ML and OF update: built from 20 small stacked arrays it cost ~0.2 CPU-s a landing);
    # each entry is the same expression as in the docstring's list, so the same bits
    xd, yd = _distort_xy(x, y, cal.dist) if cal.distorted and (0 in cols or 1 in cols) else (x, y)
    # in the memory layout of the stacked form's (with ``which``, its fancy-indexed copy: parameter
    # axis outermost): the products downstream take their BLAS path, and so their bits, from it
    draw = (np.zeros((len(x), 2, len(cols))) if which is None
            else np.zeros((len(cols), len(x), 2)).transpose(1, 2, 0))
    for c, i in enumerate(cols.tolist()):
        if i == 0:
            draw[:, 0, c] = cal.fx * xd
        elif i == 1:
            draw[:, 1, c] = cal.fy * yd
        elif i in (2, 3):
            draw[:, i - 2, c] = 1.0
        else:   # d(x_d, y_d)/d(k1, k2, p1, p2, k3)
            dxd, dyd = _ddistort_dk(x, y, r2, i - 4)
            draw[:, 0, c] = cal.fx * dxd
            draw[:, 1, c] = cal.fy * dyd
    return raw_to_measured(cal, x, y, draw)


def _ddistort_dk(x, y, r2, k: int):
    """``(∂x_d/∂c, ∂y_d/∂c)`` of distortion coefficient ``k`` (0..4: k1, k2, p1, p2, k3)."""
    if k == 0:
        return x * r2, y * r2
    if k == 1:
        return x * r2 * r2, y * r2 * r2
    if k == 2:
        return 2.0 * x * y, r2 + 2.0 * y * y
    if k == 3:
        return r2 + 2.0 * x * x, 2.0 * x * y
    return x * r2 ** 3, y * r2 ** 3


def raw_to_measured(cal: Camera, x, y, draw) -> np.ndarray:
    """``−K D⁻¹ K⁻¹ draw`` at the rays ``(x, y)`` (n,): :func:`calibration_jacobian` from the raw
    pixels' derivatives ``draw`` (n, 2, d)."""
    # K⁻¹, then D⁻¹ (the calibrated lens' undistortion), then K
    a = draw / np.array([cal.fx, cal.fy])[None, :, None]
    if cal.distorted:
        j11, j12, j21, j22 = distort_jacobian(x, y, cal.dist)
        det = j11 * j22 - j12 * j21
        a0 = (j22[:, None] * a[:, 0] - j12[:, None] * a[:, 1]) / det[:, None]
        a1 = (-j21[:, None] * a[:, 0] + j11[:, None] * a[:, 1]) / det[:, None]
        a = np.stack([a0, a1], axis=1)
    return -a * np.array([cal.fx, cal.fy])[None, :, None]


def rectify_maps(cal: Camera) -> tuple[np.ndarray, np.ndarray]:
    """``cv2.remap`` maps (height, width) float32 that resample an image of the distorted camera
    ``cal`` into the pinhole camera of the same intrinsics: pixel (x, y) of the output reads the
    input at ``cal``'s distorted pixel of the ray ``((x - cx)/fx, (y - cy)/fy, 1)``."""
    gx, gy = np.meshgrid(np.arange(cal.width, dtype=np.float64), np.arange(cal.height, dtype=np.float64))
    xy = np.stack([(gx.ravel() - cal.cx) / cal.fx, (gy.ravel() - cal.cy) / cal.fy], axis=-1)
    uv = cal.normalized_to_pixel(xy)
    return (np.ascontiguousarray(uv[:, 0].reshape(cal.height, cal.width), dtype=np.float32),
            np.ascontiguousarray(uv[:, 1].reshape(cal.height, cal.width), dtype=np.float32))


def measured_pixels(true_cam: Camera, cal: Camera, p_inC, per_point: bool = False) -> np.ndarray:
    """Where the front end, working in ``cal``'s rectified pinhole image, sees points ``p_inC``
    (n, 3) of the true camera frame: the true lens maps the ray to a pixel of the raw image, the
    calibrated model undistorts it, the calibrated intrinsics make it a pinhole pixel (n, 2).
    ``cal is true_cam`` without distortion: the plain pinhole projection. Points with Z <= 0 give
    NaN, and with a lens so do rays beyond its :attr:`Camera.max_ray_radius` and rays it images
    off the sensor (outside ``[-0.5, W - 0.5] x [-0.5, H - 0.5]`` raw pixels).
    ``per_point=True``: each row is, bit for bit, what a call with that row alone gives (the
    undistortion's Newton stops per point, :func:`undistort`), so one-point calls can be batched.

    With a distorted lens and ``cal is true_cam`` the round trip is kept although its exact
    value is the pinhole pixel: Newton's result differs from it by up to ~2e-13 px in a third of
    the coordinates, and the descents' results are kept bit for bit."""
    p = np.atleast_2d(np.asarray(p_inC, dtype=np.float64))
    out = np.full((len(p), 2), np.nan)
    ok = p[:, 2] > 0.0
    if cal is true_cam and not true_cam.distorted:
        out[ok, 0] = true_cam.fx * p[ok, 0] / p[ok, 2] + true_cam.cx
        out[ok, 1] = true_cam.fy * p[ok, 1] / p[ok, 2] + true_cam.cy
        return out
    if true_cam.distorted:
        # rays beyond the lens' reach are not imaged (:func:`ray_limit`)
        with np.errstate(divide="ignore", invalid="ignore"):
            ok &= np.hypot(p[:, 0] / p[:, 2], p[:, 1] / p[:, 2]) < true_cam.max_ray_radius
    raw = true_cam.normalized_to_pixel(p[ok, :2] / p[ok, 2:3])
    # ... nor those the lens images off the sensor: the calibrated model has no meaning there
    # (its undistortion may even converge back into the frame), and no image shows them
    on = ((raw[:, 0] >= -0.5) & (raw[:, 0] <= true_cam.width - 0.5)
          & (raw[:, 1] >= -0.5) & (raw[:, 1] <= true_cam.height - 0.5))
    ok[ok] = on
    raw = raw[on]
    xy = cal.pixel_to_normalized(raw[:, 0], raw[:, 1], per_point=per_point)
    out[ok, 0] = cal.fx * xy[:, 0] + cal.cx
    out[ok, 1] = cal.fy * xy[:, 1] + cal.cy
    return out


@functools.lru_cache(maxsize=64)
def _sensor_box(fx: float, fy: float, cx: float, cy: float, width: int, height: int, dist: tuple) -> tuple:
    # :func:`sensor_box` of one camera, once
    if not any(dist):
        return (-0.5, width - 0.5, -0.5, height - 0.5)
    s = np.linspace(0.0, 1.0, 1024)
    lo_u, hi_u, lo_v, hi_v = -0.5, width - 0.5, -0.5, height - 0.5
    u = np.r_[lo_u + s * (hi_u - lo_u), np.full(s.size, hi_u), lo_u + s * (hi_u - lo_u), np.full(s.size, lo_u)]
    v = np.r_[np.full(s.size, lo_v), lo_v + s * (hi_v - lo_v), np.full(s.size, hi_v), lo_v + s * (hi_v - lo_v)]
    xy = undistort(np.stack([(u - cx) / fx, (v - cy) / fy], axis=1), dist)
    pu, pv = fx * xy[:, 0] + cx, fy * xy[:, 1] + cy
    if not (np.all(np.isfinite(pu)) and np.all(np.isfinite(pv))):
        return (-math.inf, math.inf, -math.inf, math.inf)
    return (float(pu.min()) - 1.0, float(pu.max()) + 1.0, float(pv.min()) - 1.0, float(pv.max()) + 1.0)


def sensor_box(cam: Camera) -> tuple:
    """``(u_lo, u_hi, v_lo, v_hi)``: the plain pinhole pixels (``cam``'s intrinsics, no lens) of
    every ray the lens images on the sensor lie in this box — a cheap test that spares the lens
    round trip of :func:`measured_pixels` for candidates that cannot be seen (an oracle landing
    projects ~2 million map points, 7 % of them in view).

    Why it holds: within its reach (:func:`ray_limit`) the lens maps rays one-to-one onto its
    image, so the rays it images on the sensor are those inside the pre-image of the sensor's
    boundary; that pre-image (the boundary's undistortion, 1,024 points a side, 1 px added for
    the curve between them) bounds them. Without distortion: the sensor itself.
    """
    return _sensor_box(float(cam.fx), float(cam.fy), float(cam.cx), float(cam.cy), int(cam.width), int(cam.height),
                       tuple(float(v) for v in cam.dist))
