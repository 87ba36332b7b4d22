"""Planet models: geodesy, J2 gravity against WGS-84 normal gravity, the gravity gradient."""

import numpy as np
import pytest

from sim.planet import EARTH, MARS, R_GtoN, get_planet
from sim.errors import UnknownNameError


def test_geodetic_roundtrip_both_planets():
    for pl in (EARTH, MARS):
        lat = np.radians(np.array([-80.0, -30.0, 0.0, 18.44, 32.38, 75.0]))
        lon = np.radians(np.array([-170.0, -106.48, 0.0, 77.45, 100.0, 179.0]))
        h = np.array([-3000.0, 0.0, 1200.0, 5000.0, 30000.0, 100.0])
        la, lo, hh = pl.G_to_geodetic(pl.geodetic_to_G(lat, lon, h))
        assert np.allclose(la, lat, atol=1e-12) and np.allclose(lo, lon, atol=1e-12)
        assert np.allclose(hh, h, atol=1e-6)


def test_j2_gravity_plus_centrifugal_is_wgs84_normal_gravity():
    for lat_deg in (0.0, 20.0, 32.38, 45.0, 60.0):
        lat = np.radians(lat_deg)
        p = EARTH.geodetic_to_G(lat, 0.7, 0.0)
        g = EARTH.gravity(p) + EARTH.centrifugal(p)
        # magnitude within the J4.. terms the model leaves out, direction along the ellipsoid normal
        assert abs(np.linalg.norm(g) - EARTH.normal_gravity(lat)) < 6e-5
        down = R_GtoN(lat, 0.7)[2]
        # angle by atan2(|a x b|, a.b): arccos of a rounded cosine can exceed 1 by an ulp (NaN) and
        # has no resolution near 0, where this angle is
        ang = np.arctan2(np.linalg.norm(np.cross(g, down)), g @ down)
        assert np.degrees(ang) < 5e-4  # < 2 arcsec


def test_gravity_gradient_matches_finite_differences():
    for pl in (EARTH, MARS):
        p = pl.geodetic_to_G(np.radians(32.0), np.radians(-100.0), 3000.0)
        G = pl.gravity_gradient(p)
        h = 1.0
        fd = np.stack([(pl.gravity(p + h * e) - pl.gravity(p - h * e)) / (2 * h) for e in np.eye(3)], axis=1)
        assert np.abs(G - fd).max() < 1e-9 * np.abs(G).max() + 1e-15
        assert np.allclose(G, G.T, atol=1e-20)
        # trace ~ 0 outside the mass (Laplace), up to the J2 truncation's own exactness (it is harmonic)
        assert abs(np.trace(G)) < 1e-12 * np.abs(G).max() * 1e3


def test_mars_surface_gravity_and_unknown_planet():
    p = MARS.geodetic_to_G(np.radians(18.44), np.radians(77.45), -2600.0)
    assert 3.69 < np.linalg.norm(MARS.gravity(p) + MARS.centrifugal(p)) < 3.73
    assert MARS.omega_G[2] == pytest.approx(7.088218e-5)
    with pytest.raises(UnknownNameError):
        get_planet("venus")


def test_gravity_of_one_point_is_the_array_formula_bit_for_bit():
    # the filter calls gravity on one point per IMU step: its float path must be the array's
    rng = np.random.default_rng(1)
    for P in (EARTH, MARS):
        u = rng.standard_normal((5000, 3))
        pts = u / np.linalg.norm(u, axis=1)[:, None] * (P.a + rng.uniform(-9000.0, 50000.0, (5000, 1)))
        one = np.array([P.gravity(q) for q in pts])
        assert np.array_equal(one, np.array([P.gravity(q[None])[0] for q in pts]))
        assert np.array_equal(one, P.gravity(pts))
