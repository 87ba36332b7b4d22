"""The batched lens round trip gives the one-point computation's values bit for bit.

``undistort`` and ``measured_pixels`` were rewritten for speed (no per-iteration stacking, and a
``per_point`` mode so the oracle projects all of an image's OF tracks in one call). The descents'
results must not move by a bit, so these compare with ``np.array_equal`` against the previous
implementation, kept here verbatim as the reference.
"""

import dataclasses
import math

import numpy as np
import pytest

from sim.camera import Camera, distort_jacobian, distort, measured_pixels, undistort
from sim.config import scenario_config


def _undistort_ref(xy_d, dist, iterations=20, tol=1e-13):
    # the implementation before the batching change, verbatim
    xy_d = np.asarray(xy_d, dtype=np.float64)
    shape = xy_d.shape
    xd = xy_d.reshape(-1, 2)
    p = xd.copy()
    for _ in range(iterations):
        f = distort(p, dist) - xd
        j11, j12, j21, j22 = distort_jacobian(p[:, 0], p[:, 1], dist)
        det = j11 * j22 - j12 * j21
        dx = (j22 * f[:, 0] - j12 * f[:, 1]) / det
        dy = (-j21 * f[:, 0] + j11 * f[:, 1]) / det
        p[:, 0] -= dx
        p[:, 1] -= dy
        if np.max(np.abs(f)) < tol:
            break
    return p.reshape(shape)


def _measured_ref(true_cam, cal, p_inC):
    # measured_pixels before the change, on the reference undistortion; a ray is imaged in front
    # of the camera, within the lens' reach, on the sensor
    p = np.atleast_2d(np.asarray(p_inC, dtype=np.float64))
    out = np.full((len(p), 2), np.nan)
    ok = p[:, 2] > 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        ok &= np.hypot(p[:, 0] / p[:, 2], p[:, 1] / p[:, 2]) < true_cam.max_ray_radius
        raw_all = true_cam.normalized_to_pixel(p[:, :2] / p[:, 2:3])
        ok &= ((raw_all[:, 0] >= -0.5) & (raw_all[:, 0] <= true_cam.width - 0.5)
               & (raw_all[:, 1] >= -0.5) & (raw_all[:, 1] <= true_cam.height - 0.5))
    if not ok.any():
        return out  # (the old code raised on an empty batch; the new one returns NaN rows)
    raw = true_cam.normalized_to_pixel(p[ok, :2] / p[ok, 2:3])
    xy = np.stack([(raw[:, 0] - cal.cx) / cal.fx, (raw[:, 1] - cal.cy) / cal.fy], axis=-1)
    if cal.distorted:
        xy = _undistort_ref(xy, cal.dist)
    out[ok, 0] = cal.fx * xy[:, 0] + cal.cx
    out[ok, 1] = cal.fy * xy[:, 1] + cal.cy
    return out


LENSES = [(-0.061, 0.0, 0.0, 0.0, 0.0), (-0.05, 0.012, 3e-4, -2e-4, 0.001), (0.03, -0.01, 0.0, 1e-4, 0.0)]


def _points(rng, n):
    xy = rng.uniform(-0.45, 0.45, (n, 2))
    z = rng.uniform(5.0, 4000.0, n)
    return np.c_[xy * z[:, None], z]


@pytest.mark.parametrize("dist", LENSES)
def test_undistort_batch_and_per_point_equal_reference(dist):
    rng = np.random.default_rng(7)
    xd = rng.uniform(-0.45, 0.45, (3000, 2))
    assert np.array_equal(undistort(xd, dist), _undistort_ref(xd, dist))
    one = np.array([_undistort_ref(q[None], dist)[0] for q in xd[:600]])
    got = undistort(xd[:600], dist, per_point=True)
    assert np.array_equal(got, one)
    # the batch and the per-point results do differ somewhere (else per_point would test nothing)
    assert not np.array_equal(undistort(xd[:600], dist), one)


def test_measured_pixels_equals_reference_paper_and_calibrated_camera():
    cfg = scenario_config("realistic")
    cam = Camera.from_config(cfg.camera)
    cal = cam.calibrated(np.random.default_rng(3), cfg.camera.calib_focal_sigma,
                         cfg.camera.calib_principal_point_sigma_px, cfg.camera.calib_distortion_sigma)
    assert cam.distorted and cal is not cam
    rng = np.random.default_rng(11)
    p = _points(rng, 2000)
    p[::97, 2] = -1.0  # behind the camera: NaN rows
    assert 0.2 * len(p) < np.isnan(_measured_ref(cam, cal, p)[:, 0]).sum() < 0.8 * len(p)   # many off the sensor
    for c in (cam, cal):   # cal is cam: the paper scenario's case (round trip of the true lens)
        ref = _measured_ref(cam, c, p)
        assert np.array_equal(measured_pixels(cam, c, p), ref, equal_nan=True)
        one = np.array([_measured_ref(cam, c, q[None])[0] for q in p[:500]])
        assert np.array_equal(measured_pixels(cam, c, p[:500], per_point=True), one, equal_nan=True)


def test_undistort_of_no_points():
    assert undistort(np.zeros((0, 2)), LENSES[0]).shape == (0, 2)
    assert undistort(np.zeros((0, 2)), LENSES[0], per_point=True).shape == (0, 2)


def test_normal_draws_batch_as_single_rows():
    # the oracle's OF noise: one (n, 2) draw must be the n (1, 2) draws of the per-track loop
    a, b = np.random.default_rng(5), np.random.default_rng(5)
    rows = np.concatenate([a.standard_normal((1, 2)) for _ in range(37)])
    a.standard_normal((0, 2))
    assert np.array_equal(rows, b.standard_normal((37, 2)))
    assert a.random() == b.random()


def test_rays_beyond_the_lens_reach_are_not_imaged():
    # the default lens' polynomial turns back at r = sqrt(1 / (3 * 0.061)); a ray far outside the
    # field of view would fold back near the image centre, which no lens does: NaN instead
    from sim.camera import ray_limit

    cfg = scenario_config("paper")
    cam = Camera.from_config(cfg.camera)
    r_max = ray_limit(cam.dist)
    assert r_max == cam.max_ray_radius
    assert abs(r_max - math.sqrt(1.0 / (3.0 * 0.061))) < 1e-12
    assert ray_limit((0.03, 0.0, 0.0, 0.0, 0.0)) == math.inf      # a profile that never turns
    far = np.array([[4.0, 0.0, 1.0], [0.0, 0.9 * r_max, 1.0], [0.0, 1.1 * r_max, 1.0], [0.1, 0.2, 1.0]])
    folded = cam.normalized_to_pixel(far[:1, :2])[0]                # what the polynomial alone gives
    assert 0 <= folded[0] < cam.width and 0 <= folded[1] < cam.height
    uv = measured_pixels(cam, cam, far)
    assert np.isnan(uv[:3]).all()             # beyond the reach, or within it but off the sensor
    assert np.isfinite(uv[3]).all()


def test_measured_pixels_are_near_the_pinhole_pixel_of_every_ray_they_give():
    # a ray is measured only where the lens images it on the sensor: then the round trip (true
    # lens, calibrated undistortion) is a few pixels from the plain pinhole pixel. Before that rule
    # a ray at r = 2.1-2.3, imaged far off the sensor, came back from one calibration's
    # undistortion (k2 < 0) inside the frame, thousands of pixels from where it points
    cfg = scenario_config("paper")
    cam = Camera.from_config(cfg.camera)
    rng = np.random.default_rng(100)
    xy = rng.uniform(-3.0, 3.0, (200000, 2))
    pin = np.c_[cam.fx * xy[:, 0] + cam.cx, cam.fy * xy[:, 1] + cam.cy]
    for seed in range(4):
        cal = cam.calibrated(np.random.default_rng(seed), cfg.camera.calib_focal_sigma,
                             cfg.camera.calib_principal_point_sigma_px, cfg.camera.calib_distortion_sigma)
        uv = measured_pixels(cam, cal, np.c_[xy, np.ones(len(xy))])
        got = np.isfinite(uv[:, 0])
        assert np.array_equal(got, np.isfinite(uv[:, 1])) and 1000 < got.sum() < 0.2 * len(xy)
        assert np.max(np.abs(uv[got] - pin[got])) < 20.0
        # and every ray whose pinhole pixel is well inside the frame is measured
        inner = (pin[:, 0] > 30) & (pin[:, 0] < cam.width - 31) & (pin[:, 1] > 30) & (pin[:, 1] < cam.height - 31)
        assert got[inner].all()


def test_the_sensor_box_holds_every_ray_the_lens_images_on_the_sensor():
    # the oracle projects through the lens only the points whose pinhole pixel lies in the box
    from sim.camera import sensor_box

    cfg = scenario_config("paper")
    cam = Camera.from_config(cfg.camera)
    u_lo, u_hi, v_lo, v_hi = sensor_box(cam)
    assert -20 < u_lo < -0.5 and cam.width - 0.5 < u_hi < cam.width + 20     # barrel: a few px beyond
    assert -20 < v_lo < -0.5 and cam.height - 0.5 < v_hi < cam.height + 20
    rng = np.random.default_rng(8)
    xy = np.r_[rng.uniform(-3.0, 3.0, (100000, 2)), rng.uniform(-0.45, 0.45, (100000, 2))]
    u, v = cam.fx * xy[:, 0] + cam.cx, cam.fy * xy[:, 1] + cam.cy
    inside = (u >= u_lo) & (u <= u_hi) & (v >= v_lo) & (v <= v_hi)
    for seed in range(3):
        cal = cam.calibrated(np.random.default_rng(seed), cfg.camera.calib_focal_sigma,
                             cfg.camera.calib_principal_point_sigma_px, cfg.camera.calib_distortion_sigma)
        seen = np.isfinite(measured_pixels(cam, cal, np.c_[xy, np.ones(len(xy))])[:, 0])
        assert seen.sum() > 30000 and not np.any(seen & ~inside)
    pin = dataclasses.replace(cam, dist=(0.0, 0.0, 0.0, 0.0, 0.0))
    assert sensor_box(pin) == (-0.5, cam.width - 0.5, -0.5, cam.height - 0.5)
