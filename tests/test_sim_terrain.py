"""The map: georeference, real relief, band-limited resolutions, the shading model, errors."""

import numpy as np
import pytest

import sim
from sim.errors import OffMapError, SimError
from sim.shading import shade_grid


@pytest.fixture(scope="module")
def world():
    return sim.load_world("short", seed=0)


def test_paper_map_sizes_and_georeference_roundtrip(world):
    m = world.terrain
    assert m.m_per_px == 7.0 and m.shape == (1001, 1143)  # 7 x 8 km at 7 m/px
    f = world.fine_map
    assert f.m_per_px == 1.0 and f.shape == (2000, 2000)  # 2 x 2 km at 1 m/px
    rng = np.random.default_rng(1)
    rows, cols = rng.uniform(0, 1000, 50), rng.uniform(0, 1142, 50)
    p = m.pixel_to_G(rows, cols)
    back = m.G_to_pixel(p)
    assert np.allclose(back[:, 0], rows, atol=1e-6) and np.allclose(back[:, 1], cols, atol=1e-6)
    # the 3-D point lies on the DEM: zero height above this map, and its geodetic height ~ the DEM
    assert np.allclose(m.height_above_map(p), 0.0, atol=1e-6)
    lat, lon, h = world.planet.G_to_geodetic(p)
    assert np.allclose(h, m.height_at(rows, cols), atol=3.0)  # tangent plane vs ellipsoid: <= 2.5 m
    lat0, lon0, _ = world.planet.G_to_geodetic(m.pixel_to_G([500.0], [571.0]))
    assert np.degrees(lat0[0]) == pytest.approx(32.38, abs=0.001)
    assert np.degrees(lon0[0]) == pytest.approx(-106.48, abs=0.001)


def test_decimated_map_is_the_block_mean_at_the_block_centre(world):
    f = world.fine_map
    d = f.decimated(2)
    assert d.m_per_px == 2.0 and d.shape == (1000, 1000) and d.ortho.dtype == np.uint8
    blk = f.ortho[:4, :6].astype(np.int64).reshape(2, 2, 3, 2).sum(axis=(1, 3))
    assert np.array_equal(d.ortho[:2, :3], (blk + 2) // 4)  # rounded half up
    assert d.dem[3, 5] == pytest.approx(f.dem[6:8, 10:12].mean())
    # a decimated pixel centre is the centre of its block, in the same site frame
    assert np.allclose(d.pixel_to_ned([3.0], [5.0])[0, :2], f.pixel_to_ned([6.5], [10.5])[0, :2])
    assert world.terrain.decimated(4).shape == (250, 285)
    with pytest.raises(SimError, match="decimation factor must be a positive integer"):
        f.decimated(1.5)
    with pytest.raises(SimError, match="has no pixels left"):
        f.decimated(2000)


def test_relief_is_the_real_jacksboro_dem(world):
    from matplotlib import cbook
    from scipy.ndimage import zoom

    with cbook.get_sample_data("jacksboro_fault_dem.npz") as d:
        z = np.asarray(d["elevation"], dtype=float)
    m = world.terrain
    zz = zoom(z, (m.shape[0] / z.shape[0], m.shape[1] / z.shape[1]), order=1)
    a = m.dem - m.dem.mean()
    b = zz - zz.mean()
    assert np.corrcoef(a.ravel(), b.ravel())[0, 1] > 0.98
    c = world.config.terrain
    assert abs(m.dem.mean() - world.config.site.elevation) < 20.0
    assert 0.9 * c.relief < np.ptp(m.dem) < 1.2 * c.relief


def test_maps_are_band_limited_samples_of_one_surface(world):
    f = world.fine_map
    rows = np.arange(0, 2000, 97.0)
    cols = np.arange(0, 2000, 89.0)
    R, C = np.meshgrid(rows, cols, indexing="ij")
    ned = f.pixel_to_ned(R.ravel(), C.ravel())
    # the 1 m/px map holds every height octave: it is the truth at its pixel centres
    truth = world.surface.height(ned[:, 0], ned[:, 1])
    assert np.abs(-ned[:, 2] - truth).max() < 1e-9
    # the 7 m/px map lacks the octaves finer than 14 m: metre-level differences, not more
    m = world.terrain
    rc = m.ned_to_pixel(ned[:, 0], ned[:, 1])
    diff = m.height_at(rc[:, 0], rc[:, 1]) - truth
    assert 0.05 < np.std(diff) < 2.0
    # a map at another resolution from map_at_resolution shares the grid and the model
    sub = m.map_at_resolution(7.0, m.pixel_to_G([400.0], [600.0])[0], 64)
    r0 = int(round((m.north0 - sub.north0) / 7.0))
    c0 = int(round((sub.east0 - m.east0) / 7.0))
    assert np.array_equal(sub.dem, m.dem[r0:r0 + 64, c0:c0 + 64])
    # shading: identical except the border, where a map's gradient is one-sided
    assert np.array_equal(sub.ortho[1:-1, 1:-1], m.ortho[r0 + 1:r0 + 63, c0 + 1:c0 + 63])


def test_orthoimage_is_the_shading_model(world):
    m = world.terrain
    sh = m.shading
    again = shade_grid(m.dem, m.log_albedo, m.m_per_px, sh.sun, sh.ambient, sh.exposure)
    assert np.array_equal(again, m.ortho)
    assert 60 < m.ortho.mean() < 160 and m.ortho.std() > 12
    # relief shading is in it: the image correlates with the slope toward the sun
    gn, ge = np.gradient(m.dem, m.m_per_px)
    toward_sun = (gn * sh.sun[0] - ge * sh.sun[1])  # -dh/dn = d_row / m ... sign folded in
    assert abs(np.corrcoef(toward_sun.ravel(), m.ortho.ravel().astype(float))[0, 1]) > 0.2


def test_same_seed_same_map_other_seed_other_detail():
    a = sim.World(sim.scenario_config("short"), 0).terrain
    b = sim.load_world("short", seed=0).terrain
    c = sim.load_world("short", seed=1).terrain
    assert a.ortho.tobytes() == b.ortho.tobytes() and a.dem.tobytes() == b.dem.tobytes()
    assert not np.array_equal(a.ortho, c.ortho)
    assert np.corrcoef(a.dem.ravel(), c.dem.ravel())[0, 1] > 0.99  # same real relief


def test_off_map_requests_are_errors(world):
    m = world.terrain
    with pytest.raises(OffMapError):
        m.pixel_to_G([-1.0], [10.0])
    with pytest.raises(OffMapError):
        m.pixel_to_G([10.0], [1143.5])
    far = world.local.from_ned(np.array([6000.0, 0.0, -1200.0]))
    with pytest.raises(OffMapError):
        m.height_above_terrain(far[None])
    with pytest.raises(OffMapError):
        m.map_at_resolution(1.0, far, 100)
    with pytest.raises(SimError):
        m.map_at_resolution(-1.0, m.pixel_to_G([500.0], [500.0])[0], 100)


def test_bilinear_compiled_is_the_numpy_form_bit_for_bit():
    from sim.terrain import bilinear_numpy, bilinear

    rng = np.random.default_rng(3)
    g = rng.standard_normal((37, 53)) * 100.0
    rows = np.r_[rng.uniform(-2, 39, 2000), np.arange(37.0), 35.9999999, 36.0, -0.0, -1e-300, np.nan, np.inf,
                 -np.inf, 1e300, -1e300, 3.0, 5.5]
    cols = np.r_[rng.uniform(-2, 55, 2000), np.arange(37.0) * 1.4, 51.9999999, 52.0, 0.0, 0.5, 1.0, 2.0, 3.0, 4.0,
                 5.0, np.nan, -np.inf]
    with np.errstate(invalid="ignore"):
        ref = bilinear_numpy(g, rows, cols)
    got = bilinear(g, rows, cols)
    np.testing.assert_array_equal(got, ref)
    np.testing.assert_array_equal(bilinear(g[::2, 1::3], rows[:50] / 2, cols[:50] / 3),
                                  bilinear_numpy(g[::2, 1::3], rows[:50] / 2, cols[:50] / 3))
    assert bilinear(g, rows[:0], cols[:0]).shape == (0,)
