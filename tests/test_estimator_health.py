"""Health of the covariance (detected, reported, repaired, filter keeps running), IMU input errors,
parameters from TOML, and the NEES helpers."""

import math

import numpy as np
import pytest

from estimator import (FilterParams, ImuGapError, ImuOrderError, ImuValueError, check_and_repair,
                       imu_nees, nees, nees_band)
from fixedpoint.errors import ConfigError, WorkbenchError
from tests.test_estimator_synth import DT_IMU, SynthWorld, make_filter

P0 = np.diag(np.repeat([math.radians(0.1), 1e-5, 0.5, 1e-3, 10.0], 3) ** 2)


def _running_filter(params=None, n=20, clones=True):
    world = SynthWorld()
    ekf = make_filter(world, params or FilterParams(), P0=P0)
    t = 0.0
    w, a = world.imu_exact(t)
    ekf.propagate(t, w, a)
    for k in range(n):
        t = round(t + DT_IMU, 10)
        w, a = world.imu_exact(t)
        ekf.propagate(t, w, a)
        if clones and k % 5 == 4:
            ekf.augment()
    return world, ekf, t


def _keep_running(world, ekf, t, n=10):
    rng = np.random.default_rng(0)
    for _ in range(n):
        t = round(t + DT_IMU, 10)
        w, a = world.imu_exact(t)
        ekf.propagate(t, w, a)
    cid = ekf.augment()
    L = world.landmarks(rng, 100, t_span=(t - 0.5, t + 0.5), spread=60)
    uv, vis = world.project(t, L, rng, 1.0)
    rep = ekf.update_ml(cid, uv[vis][:20], L[vis][:20])
    assert rep.applied
    assert np.all(np.isfinite(ekf.P)) and np.all(np.isfinite(ekf.state.x))
    np.linalg.cholesky(ekf.P + 1e-9 * np.diag(np.diag(ekf.P)))
    return t


def test_healthy_run_reports_nothing():
    world, ekf, t = _running_filter()
    _keep_running(world, ekf, t)
    assert ekf.health.ok and ekf.health.events == []


def test_asymmetric_covariance_is_detected_repaired_and_reported():
    # without clones: with them P is nearly singular and any perturbation also breaks its PSD-ness
    world, ekf, t = _running_filter(clones=False)
    ekf.state.P[0, 12] += 1e-3 * math.sqrt(ekf.P[0, 0] * ekf.P[12, 12])
    events = ekf.check_health()
    assert [e.kind for e in events] == ["asymmetric"]
    assert events[0].value == pytest.approx(1e-3, rel=1e-3) and events[0].repaired
    assert ekf.health.counts == {"asymmetric": 1}
    np.testing.assert_array_equal(ekf.P, ekf.P.T)
    _keep_running(world, ekf, t)


def test_indefinite_covariance_is_floored_and_filter_keeps_running():
    world, ekf, t = _running_filter()
    i, j = 12, 13     # a correlation of 3 between two position axes: impossible
    c = 3.0 * math.sqrt(ekf.P[i, i] * ekf.P[j, j])
    ekf.state.P[i, j] = ekf.state.P[j, i] = c
    events = ekf.check_health()
    assert [e.kind for e in events] == ["not_positive_definite"] and events[0].value < -1.0
    P = ekf.P
    d = np.sqrt(np.diag(P))
    assert np.linalg.eigvalsh(P / np.outer(d, d)).min() > 0
    np.linalg.cholesky(P)
    _keep_running(world, ekf, t)
    assert ekf.health.counts["not_positive_definite"] == 1


def test_corruption_during_propagation_is_found_by_the_periodic_check():
    world, ekf, t = _running_filter(FilterParams(health_check_every=10))
    ekf.state.P[20, 3] = np.nan
    ekf.state.P[3, 20] = np.nan
    t = _keep_running(world, ekf, t, n=12)
    kinds = [(e.kind, e.where) for e in ekf.health.events]
    assert ("non_finite", "propagate") in kinds


def test_check_and_repair_leaves_a_valid_singular_covariance_alone():
    """Right after augmentation P is exactly singular (the clone is a function of the IMU state):
    round-off negatives are not a finding."""
    world, ekf, t = _running_filter()
    ekf.augment()
    assert np.linalg.eigvalsh(ekf.P).min() < 1e-12 * np.abs(ekf.P).max()
    P, findings = check_and_repair(ekf.P, 1e-9, 1e-12)
    assert findings == []


def test_imu_out_of_order_gap_and_nan_are_clear_errors():
    world, ekf, t = _running_filter()
    w, a = world.imu_exact(t)
    with pytest.raises(ImuOrderError, match="not after"):
        ekf.propagate(t, w, a)
    with pytest.raises(ImuOrderError):
        ekf.propagate(t - DT_IMU, w, a)
    with pytest.raises(ImuGapError, match="gap"):
        ekf.propagate(t + 0.5, w, a)
    with pytest.raises(ImuValueError):
        ekf.propagate(t + DT_IMU, [np.nan, 0, 0], a)
    with pytest.raises(ImuValueError):
        ekf.propagate(t + DT_IMU, [0, 0], a)
    for exc in (ImuOrderError, ImuGapError, ImuValueError):
        assert issubclass(exc, WorkbenchError)
    # the filter is untouched by the refused samples and goes on
    assert ekf.t == t
    ekf.propagate(t + DT_IMU, *world.imu_exact(t + DT_IMU))


def test_first_sample_rules():
    world = SynthWorld()
    ekf = make_filter(world, P0=P0, t0=1.0)
    with pytest.raises(ImuOrderError):
        ekf.propagate(0.99, *world.imu_exact(0.99))
    with pytest.raises(ImuGapError):
        ekf.propagate(1.5, *world.imu_exact(1.5))
    ekf.propagate(1.0, *world.imu_exact(1.0))
    assert ekf.counts["propagation_steps"] == 0
    ekf.propagate(1.02, *world.imu_exact(1.02))
    assert ekf.counts["propagation_steps"] == 1


def test_filter_params_from_toml_and_validation(tmp_path):
    f = tmp_path / "est.toml"
    f.write_text("[estimator]\nwindow = 12\nsigma_im_px = 0.4\ngate_confidence = 0.95\n")
    p = FilterParams.from_toml(f, table="estimator")
    assert p.window == 12 and p.sigma_im_px == 0.4 and p.gate_confidence == 0.95
    assert FilterParams.from_dict(p.to_dict()) == p
    f.write_text("[estimator]\nwindoww = 12\n")
    with pytest.raises(ConfigError, match="windoww"):
        FilterParams.from_toml(f, table="estimator")
    with pytest.raises(ConfigError, match="window"):
        FilterParams.from_dict({"window": 0})
    with pytest.raises(ConfigError, match="gate_confidence"):
        FilterParams(gate_confidence=1.5)
    with pytest.raises(ConfigError, match="sigma_g"):
        FilterParams.from_dict({"sigma_g": "loud"})


def test_nees_helpers():
    lo, hi = nees_band(3, 20)
    assert lo == pytest.approx(2.02, abs=0.01) and hi == pytest.approx(4.17, abs=0.01)
    P = np.diag([4.0, 1.0, 0.25])
    assert nees([2.0, 1.0, 0.5], P) == pytest.approx(3.0)
    world, ekf, t = _running_filter()
    q, p, v, _, _ = world.truth(t)
    ne = imu_nees(ekf, q, v, p)
    assert set(ne) == {"position", "velocity", "attitude"} and all(np.isfinite(list(ne.values())))
    # sign alignment: −q is the same attitude, the same NEES
    assert imu_nees(ekf, -q, v, p)["attitude"] == pytest.approx(ne["attitude"])


def _covariances():
    """Covariances healthy and not: PD, a clone (exactly singular), asymmetric, indefinite, a zero
    variance, non-finite entries, tiny and huge scales, empty."""
    rng = np.random.default_rng(7)
    A = rng.standard_normal((40, 60))
    P = A @ A.T * np.outer(np.logspace(-8, 6, 40), np.logspace(-8, 6, 40)) ** 0.5
    J = rng.standard_normal((6, 40))
    clone = np.block([[P, P @ J.T], [J @ P, J @ P @ J.T]])
    asym = P.copy()
    asym[3, 17] *= 1 + 1e-6
    indef = P.copy()
    indef[5, 9] = indef[9, 5] = 2 * math.sqrt(P[5, 5] * P[9, 9])
    zero = P.copy()
    zero[4, 4] = 0.0
    nan = asym.copy()
    nan[2, 8] = np.nan
    inf = P.copy()
    inf[11, 11] = np.inf
    return [P, clone, asym, indef, zero, nan, inf, 1e-300 * P, 1e300 * P, np.zeros((0, 0)), np.eye(1)]


@pytest.mark.parametrize("k", range(11))
def test_the_one_pass_check_gives_the_numpy_checks_matrix_and_findings_bit_for_bit(k):
    from estimator.health import check_and_repair_numpy

    P = _covariances()[k]
    before = P.copy()
    got, f = check_and_repair(P, 1e-9, 1e-12, np.ones(15), 1e-9)
    ref, f_ref = check_and_repair_numpy(P, 1e-9, 1e-12, np.ones(15), 1e-9)
    np.testing.assert_array_equal(got, ref)
    assert [x[0] for x in f] == [x[0] for x in f_ref] and [x[2] for x in f] == [x[2] for x in f_ref]
    np.testing.assert_array_equal([x[1] for x in f], [x[1] for x in f_ref])
    np.testing.assert_array_equal(P, before)                  # the input is not modified
    assert got is not P
