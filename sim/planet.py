"""Planet models: reference ellipsoid, rotation and J2 gravitation, in the rotating frame G.

``G`` is planet-centred, planet-fixed and rotates with the planet at ``omega_G = [0, 0, omega]``
(the z axis is the spin axis, x through the prime meridian). Positions are metres in G.

Gravity model. :meth:`Planet.gravity` is the *gravitational* acceleration (mass attraction only)
of the degree-2 zonal field (point mass + J2). It is the ``g`` of the paper's eq. (7),
``dv/dt = C^T a_m - 2[w x]v - [w x]^2 p + g``, where the centrifugal term ``-[w x]^2 p`` appears
separately; ``gravity(p) - [w x]^2 p`` is the apparent ("normal") gravity, which for Earth agrees
with WGS-84 Somigliana normal gravity to 5e-5 m/s^2 at mid-latitudes and 1.2e-4 m/s^2 at the poles
on the ellipsoid (the J4.. terms that the model leaves out; tested). :meth:`Planet.gravity_gradient` is its exact Jacobian.

Constants
---------
Earth, WGS-84 (NIMA TR8350.2): a = 6378137 m, f = 1/298.257223563, GM = 3.986004418e14 m^3/s^2,
J2 = 1.08262998905e-3 (= -sqrt(5) C20, C20 = -4.84166774985e-4), omega = 7.292115e-5 rad/s.
Mars, IAU 2000 ellipsoid (3396.19 km / 3376.20 km) with GM = 4.282837e13 m^3/s^2 and
J2 = 1.96045e-3 (GMM-2B, reference radius 3396 km) and omega = 7.088218e-5 rad/s.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .errors import UnknownNameError

__all__ = ["Planet", "EARTH", "MARS", "PLANETS", "get_planet", "R_GtoN"]


@dataclasses.dataclass(frozen=True)
class Planet:
    """A rotating ellipsoidal planet with a J2 gravitational field.

    Attributes
    ----------
    name : str
    a : float  equatorial radius of the reference ellipsoid (m)
    f : float  flattening
    GM : float gravitational parameter (m^3/s^2)
    J2 : float second zonal harmonic (unnormalized), referred to radius ``a``
    omega : float rotation rate (rad/s)
    """

    name: str
    a: float
    f: float
    GM: float
    J2: float
    omega: float

    @property
    def omega_G(self) -> np.ndarray:
        """Planet angular velocity in G, ``[0, 0, omega]`` (rad/s), shape (3,)."""
        return np.array([0.0, 0.0, self.omega])

    @property
    def e2(self) -> float:
        """First eccentricity squared of the ellipsoid."""
        return self.f * (2.0 - self.f)

    # -- geodesy ------------------------------------------------------------------------------
    def geodetic_to_G(self, lat, lon, h) -> np.ndarray:
        """Geodetic latitude/longitude (rad) and ellipsoidal height (m) -> position in G (..., 3)."""
        lat, lon, h = np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in (lat, lon, h)))
        s, c = np.sin(lat), np.cos(lat)
        N = self.a / np.sqrt(1.0 - self.e2 * s**2)
        return np.stack(
            [(N + h) * c * np.cos(lon), (N + h) * c * np.sin(lon), (N * (1.0 - self.e2) + h) * s], axis=-1
        )

    def G_to_geodetic(self, p) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position in G (..., 3) -> (lat, lon, h): rad, rad, m (Bowring's start + 3 fixed-point steps;
        sub-micrometre for heights from -10 km to 1000 km)."""
        p = np.asarray(p, dtype=np.float64)
        x, y, z = p[..., 0], p[..., 1], p[..., 2]
        lon = np.arctan2(y, x)
        r = np.hypot(x, y)
        e2 = self.e2
        b = self.a * (1.0 - self.f)
        ep2 = (self.a**2 - b**2) / b**2
        th = np.arctan2(z * self.a, r * b)
        lat = np.arctan2(z + ep2 * b * np.sin(th) ** 3, r - e2 * self.a * np.cos(th) ** 3)
        for _ in range(3):
            s = np.sin(lat)
            N = self.a / np.sqrt(1.0 - e2 * s**2)
            h = np.where(np.abs(np.cos(lat)) > 1e-9, r / np.cos(lat) - N, np.abs(z) - b)
            lat = np.arctan2(z, r * (1.0 - e2 * N / (N + h)))
        s = np.sin(lat)
        N = self.a / np.sqrt(1.0 - e2 * s**2)
        h = np.where(np.abs(np.cos(lat)) > 1e-9, r / np.cos(lat) - N, np.abs(z) - b)
        return lat, lon, h

    # -- gravitation ----------------------------------------------------------------------------
    def gravity(self, p_inG) -> np.ndarray:
        """Gravitational acceleration (point mass + J2) at ``p_inG`` (..., 3) -> (..., 3), m/s^2.

        ``g = -GM p / r^3 - k [ (1 - 5 z^2/r^2) p + 2 z e_z ] / r^5``, ``k = 3/2 J2 GM a^2``.
        """
        p = np.asarray(p_inG, dtype=np.float64)
        if p.shape == (3,):
            return self._gravity_one(p)
        r2 = np.sum(p * p, axis=-1, keepdims=True)
        r = np.sqrt(r2)
        z = p[..., 2:3]
        k = 1.5 * self.J2 * self.GM * self.a**2
        ez = np.zeros_like(p)
        ez[..., 2] = 1.0
        return -self.GM * p / (r2 * r) - k * ((1.0 - 5.0 * z**2 / r2) * p + 2.0 * z * ez) / (r2**2 * r)

    @property
    def gravity_j2(self) -> tuple | None:
        """``(GM, J2, a)`` when :meth:`gravity` is this class's (a subclass that redefines it
        gets None): the filter's compiled propagation evaluates the same field bit for bit
        (:class:`estimator.params.Planet`)."""
        return (self.GM, self.J2, self.a) if type(self).gravity is Planet.gravity else None

    def _gravity_one(self, p: np.ndarray) -> np.ndarray:
        # one point (the filter's every IMU step): the array formula above in Python floats, term
        # for term (sum of squares left to right as numpy's 3-element sum, x**2 as x*x as numpy's
        # square), so bit for bit the same value at a tenth of the numpy call overhead
        x, y, z = float(p[0]), float(p[1]), float(p[2])
        r2 = x * x + y * y + z * z
        r = math.sqrt(r2)
        k = 1.5 * self.J2 * self.GM * self.a**2
        c = 1.0 - 5.0 * (z * z) / r2
        d = (r2 * r2) * r
        zz = 2.0 * z
        return np.array([-self.GM * x / (r2 * r) - k * (c * x + zz * 0.0) / d,
                         -self.GM * y / (r2 * r) - k * (c * y + zz * 0.0) / d,
                         -self.GM * z / (r2 * r) - k * (c * z + zz * 1.0) / d])

    def gravity_gradient(self, p_inG) -> np.ndarray:
        """Jacobian ``dg/dp`` of :meth:`gravity` (..., 3) -> (..., 3, 3), 1/s^2 (symmetric).

        Term by term: ``d(p/r^3) = I/r^3 - 3 p p^T/r^5``; for the J2 part
        ``g_J2 = -k [p/r^5 - 5 z^2 p/r^7 + 2 z e_z/r^5]`` with
        ``d(p/r^5) = I/r^5 - 5 p p^T/r^7``,
        ``d(z^2 p/r^7) = z^2 I/r^7 + 2 z p e_z^T/r^7 - 7 z^2 p p^T/r^9``,
        ``d(z e_z/r^5) = e_z e_z^T/r^5 - 5 z e_z p^T/r^7``.
        """
        p = np.asarray(p_inG, dtype=np.float64)
        r2 = np.sum(p * p, axis=-1)[..., None, None]
        r = np.sqrt(r2)
        z = p[..., 2][..., None, None]
        I = np.broadcast_to(np.eye(3), p.shape[:-1] + (3, 3))
        ez = np.zeros_like(p)
        ez[..., 2] = 1.0
        ppT = p[..., :, None] * p[..., None, :]
        pez = p[..., :, None] * ez[..., None, :]
        ezp = ez[..., :, None] * p[..., None, :]
        ezez = ez[..., :, None] * ez[..., None, :]
        k = 1.5 * self.J2 * self.GM * self.a**2
        G0 = -self.GM * (I / (r2 * r) - 3.0 * ppT / (r2**2 * r))
        d1 = I / (r2**2 * r) - 5.0 * ppT / (r2**3 * r)
        d2 = z**2 * I / (r2**3 * r) + 2.0 * z * pez / (r2**3 * r) - 7.0 * z**2 * ppT / (r2**4 * r)
        d3 = ezez / (r2**2 * r) - 5.0 * z * ezp / (r2**3 * r)
        return G0 - k * (d1 - 5.0 * d2 + 2.0 * d3)

    def centrifugal(self, p_inG) -> np.ndarray:
        """``-[w x]^2 p`` (..., 3) -> (..., 3), m/s^2: the centrifugal acceleration in G."""
        w = self.omega_G
        p = np.asarray(p_inG, dtype=np.float64)
        return -np.cross(w, np.cross(w, p))

    def normal_gravity(self, lat) -> np.ndarray:
        """Somigliana normal gravity magnitude on the ellipsoid (m/s^2); Earth (WGS-84) only.

        A reference for the tests, not used by the simulation: ``gamma_e (1 + k sin^2 lat) /
        sqrt(1 - e^2 sin^2 lat)`` with WGS-84's gamma_e = 9.7803253359, k = 0.00193185265241.
        """
        if self.name != "earth":
            raise UnknownNameError("normal_gravity is defined for the WGS-84 Earth only")
        s2 = np.sin(np.asarray(lat, dtype=np.float64)) ** 2
        return 9.7803253359 * (1.0 + 0.00193185265241 * s2) / np.sqrt(1.0 - self.e2 * s2)


def R_GtoN(lat: float, lon: float) -> np.ndarray:
    """Rotation G -> local North-East-Down at geodetic (lat, lon) (rad); rows are N, E, D in G."""
    sl, cl = math.sin(lat), math.cos(lat)
    so, co = math.sin(lon), math.cos(lon)
    return np.array(
        [
            [-sl * co, -sl * so, cl],
            [-so, co, 0.0],
            [-cl * co, -cl * so, -sl],
        ]
    )


EARTH = Planet(name="earth", a=6378137.0, f=1.0 / 298.257223563, GM=3.986004418e14, J2=1.08262998905e-3,
               omega=7.292115e-5)
MARS = Planet(name="mars", a=3396190.0, f=(3396.19 - 3376.20) / 3396.19, GM=4.282837e13, J2=1.96045e-3,
              omega=7.088218e-5)
PLANETS = {"earth": EARTH, "mars": MARS}


def get_planet(name: str) -> Planet:
    """The planet preset called ``name`` ("earth" or "mars")."""
    try:
        return PLANETS[name]
    except KeyError:
        raise UnknownNameError(f"unknown planet {name!r} (known: {', '.join(sorted(PLANETS))})") from None
