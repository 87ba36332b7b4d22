"""The map is a product (sim.mapping): every error is there, has the drawn size, is seeded and
reproducible; scale 0 is the pristine map bit for bit; the lander's error model (from the
specification) describes the drawn errors; bad settings are refused naming the key."""

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest

import sim
from sim.config import MapProductConfig, scenario_config
from sim.errors import ConfigError
from sim.mapping import (CE90_PER_SIGMA, LE90_PER_SIGMA, MapProduct, field_correlation, registration_covariance,
                         split_footprint_covariance)
from sim.terrain import make_map

#: every error and effect off: the product is the band-limited truth at its posts
OFF = dict(scale=1.0, horizontal_ce90_m=0.0, rotation_sigma_mrad=0.0, scale_sigma_ppm=0.0, dem_abs_le90_m=0.0,
           dem_rel_le90_m=0.0, dem_horizontal_ce90_m=0.0, rect_dem_rmse_m=0.0, albedo_change_sigma=0.0,
           mtf_nyquist=1.0, jpeg_quality=0)


@pytest.fixture(scope="module")
def world():
    return sim.load_world("short", seed=0)


def _product(world, seed=7, **kw):
    cfg = MapProductConfig(**{**OFF, **kw})
    return MapProduct(cfg, world.surface, world.local, np.random.default_rng(seed))


def _map(world, product, size=300, m=1.0, center=None):
    c = world.fine_center_ne if center is None else center
    return make_map(world.surface, world.local, world.map_shading, m, c, size, product)


def test_scale_zero_is_the_pristine_map_bit_for_bit():
    from sim.config import ScenarioConfig

    a = sim.World(ScenarioConfig(), 3)               # the dataclass defaults: scale 0
    b = sim.World(scenario_config("pristine"), 3)
    assert a.map_product is None and b.map_product is None
    assert np.array_equal(a.fine_map.ortho, b.fine_map.ortho) and np.array_equal(a.fine_map.dem, b.fine_map.dem)
    # the map product's seed stream is a child of its own: the first four are unchanged
    c = sim.World(scenario_config("realistic"), 3)
    assert np.array_equal(a.image_times, c.image_times)
    assert np.array_equal(a.trajectory.state(a.image_times[5]).p_BinG, c.trajectory.state(a.image_times[5]).p_BinG)


def test_georeference_shift_is_the_drawn_value(world):
    mp = _product(world, horizontal_ce90_m=10.16)
    t = np.array(mp.errors.shift_ne)
    assert np.linalg.norm(t) > 0.5
    f = _map(world, mp)
    rows, cols = np.array([10.0, 150.0, 290.0]), np.array([20.0, 140.0, 280.0])
    d = f.true_ned(rows, cols) - f.pixel_to_ned(rows, cols)
    assert np.allclose(d[:, :2], t[None, :], atol=1e-9)
    # the orthoimage shows the ground the shift says: its content moved by -t against the pristine map
    import cv2

    g = _map(world, None)
    (dx, dy), _ = cv2.phaseCorrelate(g.ortho.astype(np.float64), f.ortho.astype(np.float64))
    # content of the product at pixel p is the truth at p + t: north is -row, east is +col
    assert dx == pytest.approx(-t[1] / f.m_per_px, abs=0.15) and dy == pytest.approx(t[0] / f.m_per_px, abs=0.15)


def test_rotation_and_scale_act_about_the_site_origin(world):
    mp = _product(world, seed=11, rotation_sigma_mrad=1.1, scale_sigma_ppm=1100.0)
    er = mp.errors
    n, e = np.array([1000.0, -500.0]), np.array([300.0, 2000.0])
    tn, te = mp.source_ne(n, e)
    c, s, k = math.cos(er.rotation_rad), math.sin(er.rotation_rad), 1 + er.scale
    assert np.allclose(tn, k * (c * n - s * e)) and np.allclose(te, k * (s * n + c * e))


def test_dem_offset_and_correlated_field_have_the_specified_size(world):
    mp = _product(world, seed=5, dem_abs_le90_m=16.0, dem_rel_le90_m=10.0)
    er = mp.errors
    s_rel = 10.0 / LE90_PER_SIGMA
    assert er.dem_field_sigma_m == pytest.approx(s_rel)
    rng = np.random.default_rng(0)
    n, e = rng.uniform(-3000, 3000, 20000), rng.uniform(-3500, 3500, 20000)
    f0 = mp.dem_error_field(n, e)
    assert np.std(f0) == pytest.approx(s_rel, rel=0.1)
    # the measured correlation is the one the lander's model assumes (field_correlation)
    L = mp.cfg.dem_correlation_m
    for d in (0.5 * L, L):
        a = rng.uniform(0, 2 * np.pi, n.size)
        f1 = mp.dem_error_field(n + d * np.cos(a), e + d * np.sin(a))
        assert np.corrcoef(f0, f1)[0, 1] == pytest.approx(float(field_correlation(d, L)), abs=0.1)
    # the product's DEM = truth at the posts + offset + field: its mean error is the offset
    f = _map(world, mp, size=600)
    pristine = _map(world, _product(world), size=600)
    diff = f.dem - pristine.dem
    N, E = np.meshgrid(f.north0 - np.arange(600.0), f.east0 + np.arange(600.0), indexing="ij")
    assert np.allclose(diff, er.dem_offset_m + mp.dem_error_field(N, E), atol=1.5)  # bilinear between posts


def test_dem_is_its_posts_interpolated(world):
    # no errors: the DEM lacks the relief finer than two posts (SRTM's 30.9 m) that the truth has
    mp = _product(world)
    f = _map(world, mp, size=400)
    truth = world.surface.height(*np.meshgrid(f.north0 - np.arange(400.0), f.east0 + np.arange(400.0),
                                              indexing="ij"))
    err = f.dem - truth
    assert 0.2 < np.std(err) < 3.0          # the truth's 4-32 m detail octaves are missing
    assert abs(np.mean(err)) < 0.3


def test_rectification_moves_the_content_radially_from_the_photo_nadir(world):
    mp = _product(world, seed=2, rect_dem_rmse_m=7.0)
    n, e = np.array([800.0, -1500.0, 200.0]), np.array([-900.0, 400.0, 1800.0])
    tn, te = mp.source_ne(n, e)
    dz = mp._field("rect", n, e)  # noqa: SLF001 - the drawn rectification-DEM error there
    nad = np.array(mp.errors.photo_nadir_ne)
    H = mp.cfg.photo_height_m
    assert np.allclose(tn - n, dz * (n - nad[0]) / H) and np.allclose(te - e, dz * (e - nad[1]) / H)
    assert np.std(mp._field("rect", *np.random.default_rng(1).uniform(-3000, 3000, (2, 5000)))) == \
        pytest.approx(7.0, rel=0.15)


def test_map_camera_blur_jpeg_and_albedo_change_are_there(world):
    base = _map(world, _product(world)).ortho.astype(float)
    blurred = _map(world, _product(world, mtf_nyquist=0.3)).ortho.astype(float)
    hf = lambda a: np.mean(np.abs(np.diff(a, axis=1)))  # noqa: E731
    assert hf(blurred) < 0.9 * hf(base)
    jpg = _map(world, _product(world, jpeg_quality=75)).ortho.astype(float)
    assert 0.2 < np.mean(np.abs(jpg - base)) < 4.0
    alb = _map(world, _product(world, albedo_change_sigma=0.1))
    la0 = _map(world, _product(world)).log_albedo
    assert np.std(alb.log_albedo - la0) == pytest.approx(0.1, rel=0.35)


def test_product_is_seeded_and_reproducible(world):
    kw = dict(horizontal_ce90_m=10.16, dem_abs_le90_m=16.0, dem_rel_le90_m=10.0, rect_dem_rmse_m=7.0,
              albedo_change_sigma=0.1, mtf_nyquist=0.3, jpeg_quality=75)
    a, b, c = (_map(world, _product(world, seed=s, **kw), size=200) for s in (4, 4, 5))
    assert np.array_equal(a.ortho, b.ortho) and np.array_equal(a.dem, b.dem)
    assert not np.array_equal(a.ortho, c.ortho)
    w1, w2 = sim.World(scenario_config("realistic"), 9), sim.World(scenario_config("realistic"), 9)
    assert w1.map_product.describe() == w2.map_product.describe()


def test_coarse_and_fine_maps_are_one_product():
    w = sim.load_world("realistic", seed=1)
    f, c = w.fine_map, w.terrain
    assert f.product is c.product is w.map_product
    ne = np.array([[w.fine_center_ne[0] + 100.0, w.fine_center_ne[1] - 200.0]])
    rc_f = f.ned_to_pixel(ne[:, 0], ne[:, 1])
    rc_c = c.ned_to_pixel(ne[:, 0], ne[:, 1])
    assert np.allclose(f.true_ned(rc_f[:, 0], rc_f[:, 1]), c.true_ned(rc_c[:, 0], rc_c[:, 1]))


def test_specification_model_describes_the_drawn_errors():
    """The lander's model (registration block + per-landmark covariance, from the spec) against
    what the product drew: the residual after the registration's Jacobian is inside the told σ."""
    w = sim.load_world("realistic", seed=0)
    er = w.map_product.errors
    b = np.array([*er.shift_ne, er.dem_offset_m, er.rotation_rad, er.scale, *er.dem_shift_ne])
    assert registration_covariance(w.config.map_product).shape == (7, 7)
    R = w.local.R_GtoN
    for m in (w.fine_map, w.terrain):
        H, W = m.shape
        rng = np.random.default_rng(0)
        p = m.pixel_to_G(rng.uniform(50, H - 50, 400), rng.uniform(50, W - 50, 400))
        J, cov = m.landmark_errors_G(p)
        res = (m.true_G_of(p) - p - J @ b) @ R.T
        told = np.sqrt(np.mean(np.einsum("ij,kjl,ml->kim", R, cov, R)[:, [0, 1, 2], [0, 1, 2]], axis=0))
        got = np.sqrt(np.mean(res ** 2, axis=0))
        assert np.all(got < 1.5 * told + 0.5), (got, told)
    # a pristine map has no error model
    assert sim.load_world("short", seed=0).fine_map.landmark_errors_G(p) == (None, None)


def test_footprint_split_keeps_the_total():
    rng = np.random.default_rng(3)
    cov = np.einsum("kij,klj->kil", *(2 * [rng.normal(size=(20, 3, 3))]))
    ne = rng.uniform(0, 300, (20, 2))
    shared, own, rho, center = split_footprint_covariance(cov, ne, 500.0)
    assert 0.5 < rho < 1.0 and np.allclose(center, ne.mean(0))
    assert np.allclose(shared + own.mean(0), cov.mean(0))
    _, _, rho_far, _ = split_footprint_covariance(cov, rng.uniform(0, 50_000, (20, 2)), 500.0)
    assert rho_far < 0.05


@pytest.mark.parametrize("key,value,match", [
    ("horizontal_ce90_m", -1.0, "map_product.horizontal_ce90_m"),
    ("dem_rel_le90_m", float("nan"), "map_product.dem_rel_le90_m"),
    ("dem_correlation_m", 0.0, "map_product.dem_correlation_m"),
    ("mtf_nyquist", 0.0, "map_product.mtf_nyquist"),
    ("jpeg_quality", 101, "map_product.jpeg_quality"),
    ("dem_rel_le90_m", 30.0, "exceeds dem_abs_le90_m"),
])
def test_bad_map_product_settings_are_refused_naming_the_key(key, value, match):
    with pytest.raises(ConfigError, match=match):
        MapProductConfig(**{key: value})


def test_a_map_error_scale_that_moves_the_map_off_the_world_is_refused():
    with pytest.raises(ConfigError, match="map_product.scale"):
        dataclasses.replace(scenario_config("realistic"), map_product=MapProductConfig(scale=20.0))
    assert CE90_PER_SIGMA == pytest.approx(math.sqrt(-2 * math.log(0.1)), abs=1e-4)


def test_cli_refuses_a_bad_map_product_in_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('base = "paper"\n[map_product]\nscale = 1.0\nrect_dem_rmse_m = -7.0\n')
    r = subprocess.run([sys.executable, "-m", "studies.cli", "simulate", "--scenario", str(bad), "--frames", "0",
                        "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert r.returncode == 2
    assert "map_product.rect_dem_rmse_m" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_serial_field_kernel_equals_the_parallel_one_bit_for_bit(world):
    # the product's error fields at one image's few landmarks use the one-thread kernel
    from sim.kernels import fourier_field, fourier_field_serial

    p = _product(world, rect_dem_rmse_m=2.0)
    f = p._rect_field
    rng = np.random.default_rng(4)
    n, e = rng.uniform(-3000, 3000, 5000), rng.uniform(-3000, 3000, 5000)
    a = fourier_field(n, e, f.wave_ne, f.phase)
    assert np.array_equal(a, fourier_field_serial(n, e, f.wave_ne, f.phase))
    assert np.array_equal(p._field("rect", n[:50], e[:50]), p._field("rect", n, e)[:50])


def test_error_fields_have_the_assumed_correlation_at_short_lags_too(world):
    # what a small footprint sees of a field is its tilt: the structure function at short lags,
    # 2 sigma² (1 - rho(d)). The filter is told rho = field_correlation; the octave generator of
    # earlier versions was 1.7-2.1x rougher there, and the filter read that tilt as attitude.
    from sim.mapping import gaussian_field

    L = 500.0
    rng = np.random.default_rng(11)
    n, e = rng.uniform(-3000, 3000, 4000), rng.uniform(-3000, 3000, 4000)
    ratios = {d: [] for d in (20.0, 100.0, 300.0, 1000.0)}
    var = []
    for k in range(40):  # one realization's variance over 6 km spreads by 15 %: an ensemble
        f = gaussian_field(np.random.default_rng(k), L)
        v = f(n, e)
        var.append(np.mean(v ** 2))
        for d in ratios:
            a = rng.uniform(0, 2 * np.pi, n.size)
            dv = f(n + d * np.cos(a), e + d * np.sin(a)) - v
            ratios[d].append(np.mean(dv ** 2) / (2.0 * (1.0 - float(field_correlation(d, L)))))
    assert np.mean(var) == pytest.approx(1.0, rel=0.1)
    for d, r in ratios.items():
        assert np.mean(r) == pytest.approx(1.0, rel=0.12), (d, np.mean(r))
    # and the product draws its DEM and rectification fields so
    mp = _product(world, seed=5, rect_dem_rmse_m=7.0)
    s = mp.errors.rect_sigma_m
    n, e = rng.uniform(-3000, 3000, 20000), rng.uniform(-3000, 3000, 20000)
    v = mp._field("rect", n, e)
    dv = mp._field("rect", n + 50.0, e) - v
    assert np.mean(dv ** 2) / (2 * s ** 2 * (1 - float(field_correlation(50.0, mp.cfg.rect_correlation_m)))) \
        == pytest.approx(1.0, rel=0.35)

def test_the_fields_memo_gives_the_kernels_values_bit_for_bit(world):
    # one image's landmarks are mostly those of the images before: the serial path keeps each
    # point's value; repeated, overlapping, fresh, signed-zero and NaN points and a full memo
    from sim.kernels import fourier_field_serial

    f = _product(world, rect_dem_rmse_m=2.0)._rect_field
    rng = np.random.default_rng(5)
    n, e = rng.uniform(-3000, 3000, 600), rng.uniform(-3000, 3000, 600)
    n[:3], e[:3] = [0.0, -0.0, np.nan], [-0.0, 0.0, 1.0]
    for sl in (slice(0, 200), slice(100, 300), slice(0, 300), slice(250, 600), slice(5, 6), slice(0, 0)):
        np.testing.assert_array_equal(f(n[sl], e[sl]), fourier_field_serial(n[sl], e[sl], f.wave_ne, f.phase))
    small = dataclasses.replace(f)
    object.__setattr__(small, "MEMO_POINTS", 50)   # (frozen)
    np.testing.assert_array_equal(small(n[:40], e[:40]), f(n[:40], e[:40]))
    np.testing.assert_array_equal(small(n[20:90], e[20:90]), f(n[20:90], e[20:90]))
    assert len(small._memo) <= 70
