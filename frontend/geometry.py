"""Plane-induced homographies between map pixels and descent-image pixels, and their uncertainty.

The image pipeline predicts where the map is seen by treating the terrain under the camera as a
horizontal plane of the site's NED frame (height ``h``, the local mean of the DEM): a map pixel
(col c, row r) is the NED point ``[north0 - r m, east0 + c m, -h]`` (:class:`sim.Map`'s
georeference), hence in G ``p_origin + R_GtoN^T N`` and in the image ``K R_GtoC (p - p_CinG)``.
Everything is linear in ``(c, r, 1)`` up to the projective divide, so map -> image is one 3 x 3
homography. Image pixels are (x = col, y = row), map pixels (col, row) in homogeneous form too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fixedpoint.errors import WorkbenchError
from sim import quaternion as Q


class GeometryError(WorkbenchError):
    """A pose or plane the homography cannot describe (camera at or below the plane, looking up)."""


@dataclass(frozen=True)
class Plane:
    """A horizontal plane of a map's NED frame, with the map's pixel grid on it.

    Attributes
    ----------
    R_GtoN : (3, 3), p_origin_inG : (3,)
        The site frame (``map.local``).
    north0, east0, m_per_px : float
        Georeference of the pixel grid (``map.north0``, ``map.east0``, ``map.m_per_px``).
    height : float
        Height of the plane (m, up = -D).
    """

    R_GtoN: np.ndarray
    p_origin_inG: np.ndarray
    north0: float
    east0: float
    m_per_px: float
    height: float

    @classmethod
    def of_map(cls, m, height: float) -> "Plane":
        return cls(np.asarray(m.local.R_GtoN, float), np.asarray(m.local.p_origin_inG, float), float(m.north0),
                   float(m.east0), float(m.m_per_px), float(height))

    def grid(self) -> np.ndarray:
        """(3, 3): homogeneous map pixel (c, r, 1) -> NED point on the plane (affine)."""
        m = self.m_per_px
        return np.array([[0.0, -m, self.north0], [m, 0.0, self.east0], [0.0, 0.0, -self.height]])


def map_to_image(plane: Plane, K: np.ndarray, R_GtoC: np.ndarray, p_CinG: np.ndarray) -> np.ndarray:
    """Homography map pixel (c, r, 1) -> image pixel (x, y, w) for a camera pose.

    Parameters
    ----------
    plane : Plane
    K : (3, 3) intrinsics
    R_GtoC : (3, 3), p_CinG : (3,)
        Camera pose (the estimate or the truth).

    Returns
    -------
    (3, 3) float64, scaled so that its determinant is positive.
    """
    R_NtoC = np.asarray(R_GtoC, float) @ plane.R_GtoN.T
    # p_C = R_GtoC (p_origin + R_GtoN^T N - p_CinG) = R_NtoC N + R_GtoC (p_origin - p_CinG)
    A = R_NtoC @ plane.grid()
    A[:, 2] += np.asarray(R_GtoC, float) @ (plane.p_origin_inG - np.asarray(p_CinG, float))
    H = np.asarray(K, float) @ A
    if not np.isfinite(H).all() or abs(np.linalg.det(H)) < 1e-300:
        raise GeometryError("degenerate map-to-image homography (the camera lies in the terrain plane)")
    return H


def apply(H: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Points (n, 2) through homography H (3, 3) -> (n, 2); NaN where w <= 0 (behind)."""
    xy = np.atleast_2d(np.asarray(xy, float))
    p = xy @ H[:, :2].T + H[:, 2]
    w = p[:, 2]
    out = np.full((len(xy), 2), np.nan)
    ok = w > 1e-12
    out[ok] = p[ok, :2] / w[ok, None]
    return out


def translation(dx: float, dy: float) -> np.ndarray:
    """(3, 3) homography x -> x + dx, y -> y + dy."""
    return np.array([[1.0, 0.0, dx], [0.0, 1.0, dy], [0.0, 0.0, 1.0]])


def scaling(s: float) -> np.ndarray:
    """(3, 3) homography (x, y) -> (s x, s y) (pyramid levels: full = 2**L level)."""
    return np.diag([s, s, 1.0])


def camera_depth_to_plane(plane: Plane, p_CinG: np.ndarray) -> float:
    """Height of the camera above the plane (m); > 0 above it."""
    ned = plane.R_GtoN @ (np.asarray(p_CinG, float) - plane.p_origin_inG)
    return float(-ned[2] - plane.height)


def ray_to_plane(plane: Plane, K: np.ndarray, R_GtoC: np.ndarray, p_CinG: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Map pixels (n, 2) (col, row) where the rays of image pixels ``xy`` (n, 2) meet the plane."""
    return apply(np.linalg.inv(map_to_image(plane, K, R_GtoC, p_CinG)), xy)


def _small_rot(dtheta: np.ndarray) -> np.ndarray:
    """C(δq) for a small JPL error angle: I - [δθ x] (q_true = δq ⊗ q̂ => R_true = (I - [δθ x]) R̂)."""
    return np.eye(3) - Q.skew(dtheta)


def map_point_jacobian(plane: Plane, K, R_GtoC, p_CinG, xy: np.ndarray, eps_rad: float = 1e-5,
                       eps_m: float = 0.05) -> np.ndarray:
    """Jacobians (n, 2, 6) of the map pixels seen at image pixels ``xy`` w.r.t. the pose error
    [δθ_C, p̃_C] of the filter's clone (JPL small angle, metres), by central differences.

    The estimator's convention: ``R_true = (I - [δθ x]) R̂``, ``p_true = p̂ + p̃``.
    """
    xy = np.atleast_2d(np.asarray(xy, float))
    J = np.empty((len(xy), 2, 6))
    R = np.asarray(R_GtoC, float)
    p = np.asarray(p_CinG, float)
    for k in range(6):
        d = np.zeros(6)
        d[k] = eps_rad if k < 3 else eps_m
        plus = ray_to_plane(plane, K, _small_rot(d[:3]) @ R, p + d[3:], xy)
        minus = ray_to_plane(plane, K, _small_rot(-d[:3]) @ R, p - d[3:], xy)
        J[:, :, k] = (plus - minus) / (2 * d[k])
    return J


def map_point_sigma3(plane: Plane, K, R_GtoC, p_CinG, P6: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """3σ radius (map pixels, largest axis of the 2-D error ellipse) of the map point seen at each
    image pixel ``xy`` (n, 2), from the clone's 6 x 6 covariance ``P6``."""
    J = map_point_jacobian(plane, K, R_GtoC, p_CinG, xy)
    S = J @ np.asarray(P6, float) @ np.transpose(J, (0, 2, 1))
    tr = S[:, 0, 0] + S[:, 1, 1]
    det = S[:, 0, 0] * S[:, 1, 1] - S[:, 0, 1] * S[:, 1, 0]
    lam = 0.5 * tr + np.sqrt(np.maximum(0.25 * tr * tr - det, 0.0))
    return 3.0 * np.sqrt(np.maximum(lam, 0.0))
