"""The descent camera's effects (sim.sensor, sim.camera, CameraConfig): each one present when
switched on, seeded and reproducible, off by default (the default image is the old one bit for
bit), and bad settings refused at configuration time naming the key."""

import math

import numpy as np
import pytest

import sim
from sim import sensor as SN
from sim.camera import Camera, distort, measured_pixels, rectify_maps, rot_x, undistort
from sim.config import REALISTIC_CAMERA, CameraConfig

# every effect explicitly off, with non-default values in the fields an off effect ignores
ALL_OFF = {"shadows": False, "motion_blur": False, "motion_blur_max_samples": 7, "psf_sigma_px": 0.0,
           "sensor_model": "dn", "full_well_e": 1234.0, "read_noise_e": 3.0, "prnu": 0.0, "auto_exposure": False,
           "auto_exposure_target_dn": 50.0, "exposure_time": 0.004, "exposure_time_min": 1e-4,
           "exposure_time_max": 0.01, "distortion": (0.0, 0.0, 0.0, 0.0, 0.0), "calib_focal_sigma": 0.0,
           "calib_principal_point_sigma_px": 0.0, "calib_distortion_sigma": (0.0, 0.0, 0.0, 0.0, 0.0)}


@pytest.fixture(scope="module")
def world():
    return sim.load_world("short", seed=0)


def _world(**camera):
    return sim.load_world("short", seed=0, camera=camera)


def test_defaults_reproduce_the_old_render_bit_for_bit(world):
    off = _world(**ALL_OFF)
    assert off.calibrated_camera is off.camera and not off.camera.distorted
    for t in world.image_times[[2, 40]]:
        for noise in (True, False):
            a, ia = world.render(t, noise=noise)
            b, ib = off.render(t, noise=noise)
            assert a.tobytes() == b.tobytes()
            assert ia.shadowed_pixels == ib.shadowed_pixels == 0 and ia.blur_samples == ib.blur_samples == 1


def test_cast_shadows_at_low_sun_none_at_zenith():
    w = _world(shadows=True)
    t = w.trajectory.time_at_altitude(800.0)
    low, info = w.render(t, noise=False, sun_elevation_deg=15.0, sun_azimuth_deg=270.0)
    assert info.shadowed_pixels > 0.005 * low.size, info
    again, info2 = w.render(t, noise=False, sun_elevation_deg=15.0, sun_azimuth_deg=270.0)
    assert again.tobytes() == low.tobytes() and info2.shadowed_pixels == info.shadowed_pixels
    # the same frame without the effect: the shadowed pixels are the darker ones, the lit equal
    plain, pinfo = _world().render(t, noise=False, sun_elevation_deg=15.0, sun_azimuth_deg=270.0)
    assert pinfo.shadowed_pixels == 0
    darker = low.astype(int) < plain.astype(int)
    assert np.all(low <= plain) and darker.sum() >= 0.5 * info.shadowed_pixels
    _, top = w.render(t, noise=False, sun_elevation_deg=90.0)
    assert top.shadowed_pixels == 0


def test_shadow_sweep_against_a_ridge():
    # a 10 m ridge along the columns; sun from the west at 30 deg: the shadow reaches 10/tan(30) m east
    H, W, res = 40, 200, 1.0
    dem = np.zeros((H, W), np.float32)
    dem[:, 50] = 10.0
    depth = SN.shadow_depth(dem, [0.0, 0.0, res], sim.shading.sun_vector(30.0, 270.0))
    lit = SN.shadow_lit(depth, res)
    shadowed = np.nonzero(lit[H // 2] == 0.0)[0]
    assert shadowed.min() == 51 and shadowed.max() == 50 + int(10.0 / math.tan(math.radians(30.0)))
    assert np.all(lit[:, :50] == 255)
    assert not SN.shadow_lit(SN.shadow_depth(dem, [0.0, 0.0, res], sim.shading.sun_vector(90.0, 0.0)), res).min() < 255


def test_motion_blur_length_is_image_speed_times_exposure():
    cam = Camera.from_config(CameraConfig())
    R0 = np.eye(3)
    p0 = np.zeros(3)
    omega, T = 2.0, 4e-3  # rad/s about the camera x axis: the image moves along y at fy omega px/s
    L = cam.fy * omega * T  # 9.1 px
    K = SN.blur_sample_count(L, 64)
    taus = T * ((np.arange(K) + 0.5) / K - 0.5)
    Rk = np.stack([rot_x(omega * tau).T for tau in taus])  # R_GtoC_k
    pk = np.zeros((K, 3))
    src = np.zeros((cam.height, cam.width))
    y0 = 240
    src[y0, :] = 1.0  # a bright line across the motion
    out = SN.motion_blur(src, cam, R0, p0, Rk, pk, np.array([0.0, 0.0, 1.0]), 1000.0)
    prof = out[:, 380:388].mean(axis=1)
    assert prof.sum() == pytest.approx(1.0, rel=1e-3)  # the light is kept
    y = np.arange(cam.height)
    m = (prof * y).sum() / prof.sum()
    var = (prof * (y - m) ** 2).sum() / prof.sum()
    # K bilinear taps over the box: variance s^2 (K^2 - 1)/12 of the taps (s = L / K) + 1/6 of a tent
    L_meas = math.sqrt(12.0 * (var - 1.0 / 6.0)) * K / math.sqrt(K * K - 1.0)
    assert L_meas == pytest.approx(L, rel=0.03)
    assert abs(m - y0) < 0.05  # centred on the mid-exposure pose


def test_motion_blur_in_a_rolling_descent_frame():
    w = _world(motion_blur=True, exposure_time=1.0 / 60.0)
    t = w.image_times[10]
    img, info = w.render(t, noise=False)
    # the largest image motion over the exposure, from the trajectory's exact poses at t -+ T/2
    T = 1.0 / 60.0
    cam = w.camera
    corners = np.array([[0.0, 0.0], [767.0, 0.0], [0.0, 483.0], [767.0, 483.0], [383.5, 0.0], [0.0, 241.5],
                        [767.0, 241.5], [383.5, 483.0]])
    st0, sa, sb = w.state(t), w.state(t - T / 2), w.state(t + T / 2)
    R0, p0 = cam.pose(st0.q_GtoB, st0.p_BinG)
    uv = []
    for s in (sa, sb):
        R, p = cam.pose(s.q_GtoB, s.p_BinG)
        # the ground point each corner pixel sees at that pose (on the plane at the terrain below)
        d = cam.pixel_to_ray(corners[:, 0], corners[:, 1]) @ R
        o = w.local.to_ned(p)
        dN = w.local.vec_to_ned(d)
        h = float(w.surface.height(o[0], o[1]))
        P = w.local.from_ned(o + ((-o[2] - h) / dN[:, 2])[:, None] * dN)
        uv.append(cam.world_to_pixel(R0, p0, P))
    expect = np.max(np.linalg.norm(uv[1] - uv[0], axis=1))
    assert info.blur_px == pytest.approx(expect, rel=0.05, abs=0.05)
    assert info.blur_samples == SN.blur_sample_count(info.blur_px, 32) and info.blur_samples >= 2
    sharp, _ = _world().render(t, noise=False)
    assert not np.array_equal(img, sharp)
    again, _ = w.render(t, noise=False)
    assert again.tobytes() == img.tobytes()


def test_psf_spreads_a_point_by_sigma():
    src = np.zeros((61, 61))
    src[30, 30] = 1.0
    out = SN.gaussian_psf(src, 1.5)
    assert out.sum() == pytest.approx(1.0)
    y = np.arange(61)
    prof = out.sum(axis=1)
    assert math.sqrt((prof * (y - 30) ** 2).sum()) == pytest.approx(1.5, rel=0.01)


def test_prnu_fixed_between_frames_and_shot_noise_variance():
    cfg = CameraConfig(sensor_model="electrons", full_well_e=2550.0, read_noise_e=0.0, prnu=0.02)
    gain = cfg.full_well_e / 255.0  # 10 e-/DN
    dn = np.full((484, 768), 100.0)
    off = np.zeros(dn.shape, np.uint8)
    clean1 = SN.sensor(dn, off, cfg, np.uint64(1), False, np.uint64(77))
    clean2 = SN.sensor(dn, off, cfg, np.uint64(2), False, np.uint64(77))
    assert clean1.tobytes() == clean2.tobytes()  # the fixed pattern: the same in every frame
    assert np.std(clean1.astype(float)) == pytest.approx(math.hypot(2.0, math.sqrt(1 / 12)), rel=0.05)
    other = SN.sensor(dn, off, cfg, np.uint64(1), False, np.uint64(78))
    assert not np.array_equal(clean1, other)  # another camera, another pattern
    a = SN.sensor(dn, off, cfg, np.uint64(1), True, np.uint64(77)).astype(float)
    b = SN.sensor(dn, off, cfg, np.uint64(2), True, np.uint64(77)).astype(float)
    assert SN.sensor(dn, off, cfg, np.uint64(1), True, np.uint64(77)).tobytes() == a.astype(np.uint8).tobytes()
    # the frame difference cancels the pattern; each frame's temporal variance: signal / gain (DN^2)
    # + 1/12 of the rounding
    var = np.var(a - b) / 2.0
    assert var == pytest.approx(100.0 / gain + 1.0 / 12.0, rel=0.05)
    # read noise adds read^2 / gain^2
    cfg_r = CameraConfig(sensor_model="electrons", full_well_e=2550.0, read_noise_e=20.0)
    a = SN.sensor(dn, off, cfg_r, np.uint64(1), True, np.uint64(77)).astype(float)
    b = SN.sensor(dn, off, cfg_r, np.uint64(2), True, np.uint64(77)).astype(float)
    assert np.var(a - b) / 2.0 == pytest.approx(100.0 / gain + (20.0 / gain) ** 2 + 1.0 / 12.0, rel=0.05)
    # low signal takes the Poisson path: mean = variance
    low = SN.sensor(np.full((484, 768), 1.0), off, CameraConfig(sensor_model="electrons", full_well_e=255.0,
                                                                    read_noise_e=0.0), np.uint64(3), True,
                    np.uint64(0)).astype(float)
    assert low.mean() == pytest.approx(1.0, rel=0.02) and low.var() == pytest.approx(1.0, rel=0.05)


def test_world_prnu_is_seeded_once_per_camera():
    w = _world(prnu=0.01, sensor_model="electrons")
    assert w.caster.prnu_seed == sim.World(w.config, 0).caster.prnu_seed
    assert w.caster.prnu_seed != sim.World(w.config, 1).caster.prnu_seed


@pytest.mark.parametrize("target", [70.0, 150.0])
def test_auto_exposure_reaches_its_target(target):
    w = _world(auto_exposure=True, auto_exposure_target_dn=target)
    t = w.image_times[5]
    img, info = w.render(t, noise=False)
    assert float(img.mean()) == pytest.approx(target, abs=1.0)
    base, binfo = _world().render(t, noise=False)
    assert info.exposure_time == pytest.approx(1e-3 * target / base.mean(), rel=0.01)
    # outside the shutter's range: clipped to it
    w2 = _world(auto_exposure=True, auto_exposure_target_dn=target, exposure_time_max=1.1e-3, exposure_time_min=1e-3)
    _, i2 = w2.render(t, noise=False)
    assert i2.exposure_time == pytest.approx(1.1e-3 if target > base.mean() else 1e-3)


@pytest.mark.parametrize("dist", [REALISTIC_CAMERA["distortion"], (-0.2, 0.08, 1e-3, -5e-4, 0.01),
                                  (0.15, 0.0, 0.0, 0.0, 0.0)])
def test_distortion_round_trip(dist):
    cam = Camera.from_config(CameraConfig(distortion=dist))
    rng = np.random.default_rng(0)
    px = rng.uniform([0, 0], [cam.width - 1, cam.height - 1], (5000, 2))
    xy = np.stack([(px[:, 0] - cam.cx) / cam.fx, (px[:, 1] - cam.cy) / cam.fy], 1)
    back = distort(undistort(xy, dist), dist)
    err_px = np.abs(back - xy) * np.array([cam.fx, cam.fy])
    assert err_px.max() < 1e-6
    # the camera's pixel <-> ray and projection are inverse to each other through the lens
    rays = cam.pixel_to_ray(px[:, 0], px[:, 1])
    assert np.abs(cam.project(rays * 7.0) - px).max() < 1e-6
    # and the lens moves the frame's corner as the model says
    corner = cam.project(np.array([[(0 - cam.cx) / cam.fx, (0 - cam.cy) / cam.fy, 1.0]]))[0]
    r2 = ((0 - cam.cx) / cam.fx) ** 2 + ((0 - cam.cy) / cam.fy) ** 2
    if dist[1:] == (0.0, 0.0, 0.0, 0.0):
        assert corner[0] - cam.cx == pytest.approx(-cam.cx * (1 + dist[0] * r2))


def test_rendered_distortion_is_the_lens_model(world):
    # rectifying the distorted render with the true lens gives back the pinhole render
    dist = (-0.061, 0.0, 0.0, 0.0, 0.0)
    wd = _world(distortion=dist)
    t = world.image_times[8]
    pin, _ = world.render(t, noise=False)
    raw, _ = wd.render(t, noise=False)
    import cv2

    mx, my = rectify_maps(wd.camera)
    rect = cv2.remap(raw, mx, my, cv2.INTER_LINEAR)
    inner = (slice(40, -40), slice(40, -40))
    d_rect = np.abs(rect[inner].astype(float) - pin[inner]).mean()
    d_raw = np.abs(raw[inner].astype(float) - pin[inner]).mean()
    assert d_rect < 0.4 * d_raw, (d_rect, d_raw)


def test_calibrated_camera_differs_by_the_drawn_amounts():
    w0 = _world()
    assert w0.calibrated_camera is w0.camera
    sig = dict(calib_focal_sigma=0.002, calib_principal_point_sigma_px=1.0,
               calib_distortion_sigma=(0.0026, 0.0104, 0.00014, 0.00014, 0.0))
    w = _world(distortion=(-0.061, 0.0, 0.0, 0.0, 0.0), **sig)
    tru, cal = w.camera, w.calibrated_camera
    # the draws, in the documented order, from the world's sixth seed stream (the camera's)
    rng = np.random.default_rng(np.random.SeedSequence(0).spawn(6)[5])
    rng.integers(0, 2**63 - 1, dtype=np.int64)  # the PRNU seed comes first
    e_f = 0.002 * rng.standard_normal(2)
    e_c = 1.0 * rng.standard_normal(2)
    e_d = np.array(sig["calib_distortion_sigma"]) * rng.standard_normal(5)
    assert cal.fx / tru.fx - 1 == pytest.approx(e_f[0], rel=1e-9) and cal.fy / tru.fy - 1 == pytest.approx(e_f[1])
    assert (cal.cx - tru.cx, cal.cy - tru.cy) == pytest.approx(tuple(e_c))
    assert np.array(cal.dist) - np.array(tru.dist) == pytest.approx(e_d)
    assert np.array_equal(cal.q_BtoC, tru.q_BtoC) and np.array_equal(cal.p_CinB, tru.p_CinB)
    # seeded: the same world seed, the same calibration; another seed, another one
    assert sim.World(w.config, 0).calibrated_camera.fx == cal.fx
    assert sim.World(w.config, 1).calibrated_camera.fx != cal.fx
    # the truth still renders: the images do not depend on the calibration error
    t = w.image_times[3]
    a, _ = w.render(t, noise=False)
    b, _ = _world(distortion=(-0.061, 0.0, 0.0, 0.0, 0.0)).render(t, noise=False)
    assert a.tobytes() == b.tobytes()


def test_front_end_oracle_and_filter_read_the_calibrated_camera():
    from frontend.oracle import OracleFrontend
    from frontend.pipeline import ImageFrontend, TruthView, make_frontend

    w = _world(distortion=(-0.061, 0.0, 0.0, 0.0, 0.0), calib_focal_sigma=0.002, calib_principal_point_sigma_px=1.0)
    cal = w.calibrated_camera
    fe = make_frontend("float")
    assert isinstance(fe, ImageFrontend)
    fe.start(w, 0)
    assert np.array_equal(fe.K, cal.K) and fe._rectify is not None  # noqa: SLF001
    ev = w.image_schedule[3]
    pyr, _ = fe._image(ev)  # noqa: SLF001 - the rectified image
    assert pyr is not None
    orc = OracleFrontend(w)
    st = w.state(ev.t)
    R, p = w.camera.pose(st.q_GtoB, st.p_BinG)
    pts = w.fine_map.pixel_to_G(np.array([900.0, 1000.0]), np.array([1000.0, 1100.0]))
    uv, _ = orc._project(R, p, pts)  # noqa: SLF001
    assert np.allclose(uv, measured_pixels(w.camera, cal, (pts - p) @ R.T))
    # a perfect lens model (no calibration error): back-projection and projection are inverse
    w2 = _world(distortion=(-0.061, 0.0, 0.0, 0.0, 0.0))
    tv = TruthView(w2, ev.t)
    xy = np.array([[10.0, 20.0], [700.0, 450.0], [383.5, 241.5]])
    assert np.abs(tv.project(tv.backproject(xy)) - xy).max() < 1e-3
    # the oracle's measurement of a perfectly calibrated distorted lens is the pinhole pixel
    orc2 = OracleFrontend(w2)
    uv2, _ = orc2._project(R, p, pts)  # noqa: SLF001
    pc = (pts - p) @ R.T
    assert np.allclose(uv2, np.stack([w2.camera.fx * pc[:, 0] / pc[:, 2] + w2.camera.cx,
                                      w2.camera.fy * pc[:, 1] / pc[:, 2] + w2.camera.cy], 1), atol=1e-6)


@pytest.mark.parametrize("key, value", [
    ("exposure_time", 0.0), ("exposure_time", -1e-3), ("exposure", 0.0), ("psf_sigma_px", float("nan")),
    ("psf_sigma_px", -0.5), ("psf_sigma_px", 200.0), ("read_noise_e", float("nan")), ("prnu", -0.01),
    ("full_well_e", 0.0), ("calib_focal_sigma", float("nan")), ("calib_principal_point_sigma_px", -1.0),
    ("calib_distortion_sigma", (0.0, -1.0, 0.0, 0.0, 0.0)), ("distortion", (-2.0, 0.0, 0.0, 0.0, 0.0)),
    ("distortion", (0.0, -6.0, 0.0, 0.0, 0.0)), ("distortion", (0.0, 0.0, 0.8, 0.0, 0.0)), ("distortion", (0.0, 0.0, 0.0, 0.0, -60.0)),
    ("distortion", (0.0, 0.0, 0.0, 0.0, float("nan"))), ("sensor_model", "film"),
    ("motion_blur_max_samples", 1)])
def test_bad_camera_settings_are_refused_naming_the_key(key, value):
    with pytest.raises(sim.ConfigError, match=f"camera.{key}"):
        sim.load_world("short", seed=0, camera={key: value})


def test_realistic_camera_is_accepted_and_every_effect_on():
    c = CameraConfig(**REALISTIC_CAMERA)
    assert c.shadows and c.motion_blur and c.auto_exposure and c.psf_sigma_px > 0 and c.prnu > 0
    assert c.sensor_model == "electrons" and any(c.distortion) and c.calib_focal_sigma > 0
    w = sim.load_world("short", seed=0, camera=REALISTIC_CAMERA)
    img, info = w.render(w.image_times[4])
    assert img.shape == (484, 768) and info.blur_samples >= 2
    assert abs(float(img.mean()) - REALISTIC_CAMERA["auto_exposure_target_dn"]) < 3.0
