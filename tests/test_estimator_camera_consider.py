"""The filter knows its camera calibration has errors: the calibration Jacobian of the pixels the
front end measures (sim.camera.calibration_jacobian) and a Schmidt consider block over the
intrinsics in every ML and OF row (estimator.Ekf.add_camera_consider)."""

import dataclasses
import math

import numpy as np
import pytest

from estimator import EstimatorError, FilterParams, MlBatch, OfTrack
from sim.camera import CALIBRATION_PARAMETERS, Camera, calibration_errors, calibration_jacobian, measured_pixels
from tests.test_estimator_synth import DT_IMU, SynthWorld, fly_of_window, make_filter, true_state

P0 = np.diag(np.repeat([math.radians(0.05), 1e-6, 0.05, 1e-4, 30.0], 3) ** 2)
SIG = np.array([0.002, 0.002, 1.0, 1.0])   # focal 0.2 %, principal point 1 px (REALISTIC_CAMERA's)


def _camera(dist=(-0.061, 0.004, 3e-4, -2e-4, 0.0)):
    return Camera(768, 484, 1115.2, 1138.5, 383.5, 241.5, np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), dist)


def _points(n=200, depth=3500.0, seed=0):
    rng = np.random.default_rng(seed)
    return np.c_[rng.uniform(-0.32, 0.32, n), rng.uniform(-0.2, 0.2, n), np.ones(n)] * depth


def _true_from(cal: Camera, e: np.ndarray) -> Camera:
    """The true camera of a calibration ``cal`` whose error is ``e`` (CALIBRATION_PARAMETERS order)."""
    return dataclasses.replace(cal, fx=cal.fx / (1 + e[0]), fy=cal.fy / (1 + e[1]), cx=cal.cx - e[2],
                               cy=cal.cy - e[3], dist=tuple(d - x for d, x in zip(cal.dist, e[4:])))


def test_calibration_jacobian_matches_finite_differences_of_the_measured_pixels():
    cal = _camera()
    p = _points()
    uv = measured_pixels(cal, cal, p)
    J = calibration_jacobian(cal, uv)
    assert J.shape == (len(p), 2, len(CALIBRATION_PARAMETERS))
    steps = np.array([1e-6, 1e-6, 1e-3, 1e-3, 1e-6, 1e-6, 1e-7, 1e-7, 1e-6])
    for i, h in enumerate(steps):
        e = np.zeros(9)
        e[i] = h
        fd = (measured_pixels(_true_from(cal, e), cal, p) - uv) / h
        np.testing.assert_allclose(J[:, :, i], fd, rtol=0, atol=2e-5 * max(1.0, np.abs(fd).max()))


def test_a_drawn_calibration_error_moves_the_pixels_as_the_jacobian_says():
    cal = _camera()
    e = np.array([-0.0026, 0.0022, 0.4, 1.36, 0.0026, -0.01, 1.4e-4, -1.4e-4, 0.0])
    p = _points(seed=1)
    uv_meas = measured_pixels(_true_from(cal, e), cal, p)
    uv_pinhole = np.c_[cal.fx * p[:, 0] / p[:, 2] + cal.cx, cal.fy * p[:, 1] / p[:, 2] + cal.cy]
    resid = uv_meas - uv_pinhole
    assert np.abs(resid).max() > 1.0                       # the error is there (px)
    lin = np.einsum("kij,j->ki", calibration_jacobian(cal, uv_meas), e)
    assert np.abs(resid - lin).max() < 0.01 * np.abs(resid).max()   # and linear to 1 %


def test_calibration_errors_keep_only_the_stated_parameters():
    idx, sig = calibration_errors(0.002, 1.0, (0.0026, 0.0104, 0.00014, 0.00014, 0.0))
    assert [CALIBRATION_PARAMETERS[i] for i in idx] == ["fx_rel", "fy_rel", "cx", "cy", "k1", "k2", "p1", "p2"]
    np.testing.assert_array_equal(sig, [0.002, 0.002, 1.0, 1.0, 0.0026, 0.0104, 0.00014, 0.00014])
    idx, sig = calibration_errors(0.0, 0.5, (0.0,) * 5)
    assert idx.tolist() == [2, 3] and sig.tolist() == [0.5, 0.5]


def _synth_jacobian(world):
    """Focal (relative) and principal-point errors of the synthetic pinhole camera, (n, 2, 4)."""
    def J(uv):
        uv = np.atleast_2d(uv)
        out = np.zeros((len(uv), 2, 4))
        out[:, 0, 0] = -(uv[:, 0] - world.cx)
        out[:, 1, 1] = -(uv[:, 1] - world.cy)
        out[:, 0, 2] = -1.0
        out[:, 1, 3] = -1.0
        return out
    return J


def _one_update(seed, consider: bool):
    """One ML image whose pixels carry a calibration error drawn from diag(SIG²): the position
    error (3,), its covariance and the filter."""
    world = SynthWorld()
    rng = np.random.default_rng(seed)
    ekf = make_filter(world, FilterParams(marginalize_after_update=False), P0=P0)
    ekf.state.x[13:16] += rng.multivariate_normal(np.zeros(3), P0[12:15, 12:15])
    J = _synth_jacobian(world)
    if consider:
        ekf.add_camera_consider("camera", np.diag(SIG ** 2), J)
    for t in (0.0, DT_IMU):
        w, a = world.imu_exact(t)
        ekf.propagate(t, w, a)
    cid = ekf.augment()
    L = world.landmarks(rng, 300, t_span=(DT_IMU, DT_IMU), spread=60)
    uv, vis = world.project(DT_IMU, L, rng, 0.3)
    uv, L = uv[vis][:60], L[vis][:60]
    e = SIG * rng.standard_normal(4)
    uv = uv + np.einsum("kij,j->ki", J(uv), e)
    ekf.update(ml=[MlBatch(cid, uv, L)], sigma_px=0.3)
    err = ekf.p_BinG - true_state(world, DT_IMU)[13:16]
    return err, ekf.covariance("p"), ekf


def _mean_nees(consider, runs=120):
    return np.mean([float(e @ np.linalg.solve(P, e)) for e, P, _ in (_one_update(s, consider) for s in range(runs))])


def test_a_calibration_error_makes_the_filter_overconfident_unless_it_is_considered():
    from scipy.stats import chi2

    lo, hi = chi2.ppf(0.005, 360) / 120, chi2.ppf(0.995, 360) / 120   # 120 runs of a 3-dof NEES
    assert _mean_nees(False) > 3 * hi
    assert lo < _mean_nees(True) < hi


def test_the_camera_block_is_never_corrected_and_enters_of_rows():
    world = SynthWorld()
    rng = np.random.default_rng(4)
    ekf = make_filter(world, FilterParams(marginalize_after_update=False), P0=P0)
    ekf.add_camera_consider("camera", np.diag(SIG ** 2), _synth_jacobian(world))
    sl = ekf.state.block_slice("camera")
    L = world.landmarks(rng, 400, t_span=(0.0, 0.6), spread=40)
    tracks, _, _ = fly_of_window(world, ekf, rng, L)
    assert len(tracks) >= 10
    rep = ekf.update(of=tracks, sigma_px=0.3)
    assert rep.applied and rep.of_used > 0
    np.testing.assert_array_equal(ekf.state.P[sl, sl], np.diag(SIG ** 2))   # Schmidt: prior kept
    assert np.abs(ekf.state.P[0:15, sl]).max() > 0                           # OF rows saw the block


def test_bad_camera_consider_input_is_refused():
    world = SynthWorld()
    ekf = make_filter(world, P0=P0)
    with pytest.raises(EstimatorError, match="callable"):
        ekf.add_camera_consider("camera", np.eye(2), None)
    ekf.add_camera_consider("camera", np.eye(2), lambda uv: np.zeros((len(uv), 2, 3)))
    w, a = world.imu_exact(0.0)
    ekf.propagate(0.0, w, a)
    cid = ekf.augment()
    L = world.landmarks(np.random.default_rng(0), 50, t_span=(0.0, 0.0), spread=30)
    uv, vis = world.project(0.0, L)
    with pytest.raises(EstimatorError, match="expected a finite"):
        ekf.update(ml=[MlBatch(cid, uv[vis][:5], L[vis][:5])])


def _descent(seed, mode, draw=True, seconds=8.0):
    """A short synthetic descent (ML images at 1 Hz, OF tracks at 5 Hz) whose pixels carry a
    calibration error (drawn from diag(SIG²), or zero); mode "none" | "consider" | "estimate".
    Returns (NEES p, v, attitude), the drawn error and the filter."""
    from estimator import attitude_error
    world = SynthWorld()
    rng = np.random.default_rng(seed)
    ekf = make_filter(world, FilterParams(), P0=P0)
    ekf.state.x[13:16] += rng.multivariate_normal(np.zeros(3), P0[12:15, 12:15])
    J = _synth_jacobian(world)
    if mode != "none":
        ekf.add_camera_consider("camera", np.diag(SIG ** 2), J, estimate=mode == "estimate")
    e = SIG * rng.standard_normal(4) if draw else np.zeros(4)
    L = world.landmarks(rng, 2000, t_span=(0.0, seconds), spread=80)
    tracks, t, k = {}, 0.0, 0
    while t <= seconds + 1e-9:
        w, a = world.imu_exact(t)
        ekf.propagate(t, w, a)
        if k % 10 == 0 and k:
            cid = ekf.augment()
            uv, vis = world.project(t, L, rng, 0.3)
            uv = uv + np.einsum("kij,j->ki", J(uv), e)
            idx = np.flatnonzero(vis)
            ml = [MlBatch(cid, uv[idx[:40]], L[idx[:40]])] if k % 50 == 0 else []
            of_ids, ended = set(idx[40:100].tolist()), []
            for i in of_ids:
                tracks.setdefault(i, []).append((cid, tuple(uv[i])))
            for i in list(tracks):
                if i not in of_ids or len(tracks[i]) >= 5:
                    if len(tracks[i]) >= 3:
                        ended.append(OfTrack(tracks[i]))
                    del tracks[i]
            ekf.update(ml=ml, of=ended, sigma_px=0.3)
        t, k = round(t + DT_IMU, 10), k + 1
    xt = true_state(world, ekf.t)
    errs = (ekf.p_BinG - xt[13:16], ekf.v_BinG - xt[7:10], attitude_error(ekf.q_GtoB, xt[0:4]))
    return [float(x @ np.linalg.solve(ekf.covariance(b), x)) for x, b in zip(errs, ("p", "v", "theta"))], e, ekf


@pytest.mark.parametrize("draw", [True, False])
def test_an_estimated_calibration_keeps_the_filter_consistent_over_a_descent(draw):
    from scipy.stats import chi2

    runs = 10
    n = np.array([_descent(s, "estimate", draw, seconds=6.0)[0] for s in range(runs)])
    hi = chi2.ppf(0.995, 3 * runs) / runs          # 99 % upper band of a 3-dof mean NEES
    assert np.all(n.mean(axis=0) < hi), n.mean(axis=0)


def test_the_estimated_calibration_moves_toward_the_drawn_error_and_its_covariance_shrinks():
    nees, e, ekf = _descent(3, "estimate")
    est = ekf.calibration("camera")
    sl = ekf.state.block_slice("camera")
    sd = np.sqrt(np.diag(ekf.state.P[sl, sl]))
    assert np.all(sd < SIG)                                      # it learnt something of every parameter
    assert np.all(np.abs(est - e) < 3 * sd)                      # and what it learnt is right, to its 3σ
    assert np.linalg.norm((est - e) / SIG) < np.linalg.norm(e / SIG)   # closer than the calibration's zero


def test_estimate_and_consider_differ_only_in_the_gain_rows_of_the_block():
    _, _, ekf_c = _descent(1, "consider", seconds=2.0)
    sl = ekf_c.state.block_slice("camera")
    np.testing.assert_array_equal(ekf_c.state.P[sl, sl], np.diag(SIG ** 2))   # Schmidt: prior kept
    np.testing.assert_array_equal(ekf_c.calibration("camera"), np.zeros(4))
    _, _, ekf_e = _descent(1, "estimate", seconds=2.0)
    assert np.trace(ekf_e.state.P[sl, sl]) < np.trace(np.diag(SIG ** 2))


def _calibration_jacobian_stacked(cal, uv, which=None):
    """The Jacobian as it was first written (all nine columns stacked, then selected): the
    reference :func:`calibration_jacobian` is held to bit for bit."""
    from sim.camera import raw_to_measured, distort

    uv = np.atleast_2d(np.asarray(uv, dtype=np.float64))
    x = (uv[:, 0] - cal.cx) / cal.fx
    y = (uv[:, 1] - cal.cy) / cal.fy
    r2 = x * x + y * y
    xd, yd = (distort(np.stack([x, y], axis=-1), cal.dist).T if cal.distorted else (x, y))
    one, zero = np.ones_like(x), np.zeros_like(x)
    dxd = [x * r2, x * r2 * r2, 2.0 * x * y, r2 + 2.0 * x * x, x * r2 ** 3]
    dyd = [y * r2, y * r2 * r2, r2 + 2.0 * y * y, 2.0 * x * y, y * r2 ** 3]
    draw = np.stack([np.stack([cal.fx * xd, zero], -1), np.stack([zero, cal.fy * yd], -1),
                     np.stack([one, zero], -1), np.stack([zero, one], -1),
                     *(np.stack([cal.fx * a, cal.fy * b], -1) for a, b in zip(dxd, dyd))], axis=-1)
    if which is not None:
        draw = draw[:, :, np.asarray(which, dtype=np.int64)]
    return raw_to_measured(cal, x, y, draw)


@pytest.mark.parametrize("dist", [(-0.061, 0.004, 3e-4, -2e-4, 1e-3), (0.0,) * 5])
@pytest.mark.parametrize("which", [None, [0, 1, 2, 3, 4, 5, 6, 7], [2, 3], [8, 0, 5]])
def test_calibration_jacobian_is_bit_for_bit_the_stacked_form(dist, which):
    cal = _camera(dist)
    uv = measured_pixels(cal, cal, _points(seed=2))
    got, ref = calibration_jacobian(cal, uv, which), _calibration_jacobian_stacked(cal, uv, which)
    np.testing.assert_array_equal(got, ref)
    assert got.strides == ref.strides       # the layout too: a product's BLAS path (and bits) follow it
    one = calibration_jacobian(cal, uv[:1], which)
    assert one.shape == (1, 2, 9 if which is None else len(which))
