"""Update mechanics: delayed updates (footnote 1), augmentation between IMU samples, window and
marginalization, χ² gating and the counted rejection of bad measurements."""

import math

import numpy as np
import pytest

from estimator import EstimatorError, FilterParams, OfTrack, UnknownCloneError
from fixedpoint.errors import WorkbenchError
from tests.test_estimator_synth import DT_IMU, SynthWorld, make_filter

P0 = np.diag(np.repeat([math.radians(0.05), 1e-6, 0.05, 1e-4, 1.0], 3) ** 2)


def _fly(ekf, world, t0, n, imu=None):
    """Feed n noise-free IMU samples after t0; returns the last time."""
    t = t0
    for _ in range(n):
        t = round(t + DT_IMU, 10)
        w, a = world.imu_exact(t)
        ekf.propagate(t, w, a)
    return t


def _start(world, params=None, P=P0):
    ekf = make_filter(world, params or FilterParams(marginalize_after_update=False), P0=P)
    w, a = world.imu_exact(0.0)
    ekf.propagate(0.0, w, a)
    return ekf


def _ml(world, t, rng, n=30, sigma=1.0):
    L = world.landmarks(rng, 200, t_span=(max(t - 0.5, 0), t + 0.5), spread=60)
    uv, vis = world.project(t, L, rng, sigma)
    return uv[vis][:n], L[vis][:n]


def _normalized_diff(P1, P2):
    d = np.sqrt(np.outer(np.diag(P1), np.diag(P1)))
    return np.max(np.abs(P1 - P2) / d)


def test_delayed_update_uses_the_clone_of_the_image_time():
    """Footnote 1: image at step k, measurements available at k + d. Updating the clone later gives
    the posterior of updating at k and then propagating (up to the relinearization of Φ at the
    corrected estimate), and differs from wrongly using the current pose."""
    world = SynthWorld()
    rng = np.random.default_rng(21)
    d = 8
    # filter A: immediate update, then d steps
    a = _start(world)
    t = _fly(a, world, 0.0, 10)
    cid_a = a.augment()
    uv, L = _ml(world, t, rng)
    a.update_ml(cid_a, uv, L)
    _fly(a, world, t, d)
    # filter B: augment at the image time, d steps, then the update with that clone
    b = _start(world)
    _fly(b, world, 0.0, 10)
    cid_b = b.augment()
    _fly(b, world, t, d)
    rep = b.update_ml(cid_b, uv, L)
    assert rep.ml_used == uv.shape[0]
    sl = slice(0, 15)
    assert _normalized_diff(a.P[sl, sl], b.P[sl, sl]) < 1e-4
    np.testing.assert_allclose(b.p_BinG, a.p_BinG, atol=1e-4)
    np.testing.assert_allclose(b.v_BinG, a.v_BinG, atol=1e-5)
    # filter C: the same measurements applied to a clone of the *current* pose — wrong by the motion
    c = _start(world)
    _fly(c, world, 0.0, 10)
    _fly(c, world, t, d)
    cid_c = c.augment()
    c.update_ml(cid_c, uv, L)
    assert np.linalg.norm(c.p_BinG - a.p_BinG) > 100 * np.linalg.norm(b.p_BinG - a.p_BinG)


def test_augmentation_between_imu_samples_happens_at_the_image_time():
    world = SynthWorld()
    ekf = _start(world, P=P0 * 1e-6)
    t = _fly(ekf, world, 0.0, 5)
    t_img = t + 0.37 * DT_IMU
    cid = ekf.augment(t_img)
    assert cid not in ekf.clone_ids
    with pytest.raises(UnknownCloneError):
        ekf.update_ml(cid, np.zeros((1, 2)), np.zeros((1, 3)))
    _fly(ekf, world, t, 1)
    q_C, p_C, tc = ekf.clone_pose(cid)
    assert tc == pytest.approx(t_img)
    q_true, p_true = world.camera_pose(t_img)
    assert np.linalg.norm(p_C - p_true) < 2e-3            # m; the body moves ~0.1 m per sample
    from sim.quaternion import quat_error_angle
    assert np.linalg.norm(quat_error_angle(q_true, q_C)) < 1e-5
    with pytest.raises(EstimatorError):
        ekf.augment(t_img - 0.1)                          # not in the past


def test_window_keeps_at_most_n_clones_and_marginalizes_by_id():
    world = SynthWorld()
    ekf = _start(world, FilterParams(window=4, marginalize_after_update=False))
    ids = []
    t = 0.0
    for _ in range(6):
        t = _fly(ekf, world, t, 3)
        ids.append(ekf.augment())
    assert ekf.clone_ids == ids[-4:]
    assert ekf.counts["clones_marginalized"] == 2 and ekf.P.shape == (15 + 24, 15 + 24)
    # marginalizing a middle clone removes exactly its rows and columns
    P_before = ekf.P.copy()
    i = ekf.state.clone_index(ids[3])
    ekf.marginalize(ids[3])
    keep = np.r_[0:i, i + 6:P_before.shape[0]]
    np.testing.assert_array_equal(ekf.P, P_before[np.ix_(keep, keep)])
    assert ekf.clone_ids == [ids[2], ids[4], ids[5]]
    assert ekf.marginalize() == ids[2]                    # default: the oldest
    with pytest.raises(UnknownCloneError):
        ekf.marginalize(ids[0])
    # the paper's "marginalize the oldest at the end of the update" when the window is full
    e2 = _start(world, FilterParams(window=3))
    t = 0.0
    for _ in range(3):
        t = _fly(e2, world, t, 3)
        cid = e2.augment()
    uv, L = _ml(world, t, np.random.default_rng(5))
    rep = e2.update_ml(cid, uv, L)
    assert len(rep.marginalized) == 1 and len(e2.clone_ids) == 2


def test_chi2_gate_rejects_outliers_and_counts_them():
    world = SynthWorld()
    rng = np.random.default_rng(22)
    ekf = _start(world)
    t = _fly(ekf, world, 0.0, 10)
    cid = ekf.augment()
    uv, L = _ml(world, t, rng, n=40)
    bad = [3, 11, 17, 25, 33]
    uv[bad] += np.array([40.0, -30.0])
    rep = ekf.update_ml(cid, uv, L)
    assert rep.ml_rejected.get("chi2", 0) >= len(bad) and rep.ml_rejected["chi2"] <= len(bad) + 2
    assert rep.ml_used == 40 - rep.ml_rejected["chi2"]
    assert ekf.counts["ml_rejected"] == rep.ml_rejected_total
    assert ekf.counts["ml_rejected_chi2"] == rep.ml_rejected["chi2"]
    # the gate used the right statistic: the accepted ones are below the 2-dof threshold
    import scipy.stats
    assert max(rep.ml_chi2) <= scipy.stats.chi2.ppf(ekf.params.gate_confidence, 2)


def test_bad_measurements_are_rejected_with_reasons_never_a_crash():
    world = SynthWorld()
    rng = np.random.default_rng(23)
    ekf = _start(world)
    t = _fly(ekf, world, 0.0, 10)
    cid = ekf.augment()
    uv, L = _ml(world, t, rng, n=10)
    q_C, p_C, _ = ekf.clone_pose(cid)
    above = p_C + 200.0 * (p_C / np.linalg.norm(p_C))     # 200 m above a nadir camera: behind it
    uv2 = np.vstack([uv, [np.nan, 100.0], [300.0, 200.0]])
    L2 = np.vstack([L, L[0], above])
    rep = ekf.update_ml(cid, uv2, L2)
    assert rep.ml_rejected.get("nan") == 1 and rep.ml_rejected.get("behind") == 1
    assert rep.applied and rep.ml_used >= 8
    assert np.all(np.isfinite(ekf.P)) and np.all(np.isfinite(ekf.state.x))
    # OF tracks: a NaN observation is dropped, a too-short track rejected, an unknown clone dropped
    cids = [cid]
    for _ in range(4):
        t = _fly(ekf, world, t, 5)
        cids.append(ekf.augment())
    f = world.landmarks(rng, 1, t_span=(t - 0.3, t))[0]
    obs = []
    for c in cids:
        _, _, tc = ekf.clone_pose(c)
        u, vis = world.project(tc, f[None], rng, 1.0)
        obs.append((c, u[0]))
    obs_nan = obs + [(cids[-1], (np.nan, 1.0))]
    short = obs[:2]
    gone = obs[:2] + [(9999, (100.0, 100.0))]
    rep = ekf.update_of([OfTrack(obs_nan), short, gone])
    assert rep.of_obs_dropped.get("nan") == 1 and rep.of_obs_dropped.get("clone_gone") == 1
    assert rep.of_rejected.get("too_short") == 2
    assert rep.of_used == 1 and rep.applied
    # a track whose observations contradict each other (far outlier) fails the gate or triangulation
    wild = [(c, u + (k * 60.0, -k * 45.0)) for k, (c, u) in enumerate(obs)]
    rep = ekf.update_of([wild])
    assert rep.of_used == 0 and rep.of_rejected_total == 1
    assert not rep.applied
    # an empty update changes nothing
    P = ekf.P.copy()
    rep = ekf.update()
    assert not rep.applied and np.array_equal(P, ekf.P)


def test_unknown_clone_in_ml_is_an_error_and_a_workbench_error():
    world = SynthWorld()
    ekf = _start(world)
    with pytest.raises(UnknownCloneError) as ei:
        ekf.update_ml(42, np.zeros((1, 2)), np.zeros((1, 3)))
    assert isinstance(ei.value, WorkbenchError) and "42" in str(ei.value)


def test_an_iterated_update_with_of_rows_converges_to_the_ekf_solution_in_the_linear_regime():
    """OF rows stay linearized at the prior, so an iteration must not add their ``H δ`` again:
    with a prior small enough for the models to be linear, IEKF and EKF agree."""
    import copy

    from estimator import FilterParams, MlBatch
    from tests.test_estimator_synth import DT_IMU, SynthWorld, fly_of_window, make_filter

    world = SynthWorld()
    rng = np.random.default_rng(7)
    P0 = np.diag(np.repeat([np.radians(0.01), 1e-6, 0.01, 1e-4, 0.5], 3) ** 2)
    ekf = make_filter(world, FilterParams(marginalize_after_update=False), P0=P0)
    ekf.state.x[13:16] += rng.multivariate_normal(np.zeros(3), P0[12:15, 12:15])
    L = world.landmarks(rng, 400, t_span=(0.0, 0.6), spread=40)
    tracks, cid, t = fly_of_window(world, ekf, rng, L)
    uv, vis = world.project(round(t - DT_IMU, 10), L, rng, 0.3)
    ml = MlBatch(cid, uv[vis][100:140], L[vis][100:140])
    assert len(tracks) >= 10
    a, b = ekf, copy.deepcopy(ekf)
    x0 = ekf.state.x.copy()
    ra = a.update(ml=[ml], of=tracks, sigma_px=0.3, iterate=False)
    rb = b.update(ml=[ml], of=tracks, sigma_px=0.3, iterate=True)
    assert ra.applied and rb.applied and rb.iterations > 1 and rb.of_used == ra.of_used > 0
    for sl in (slice(13, 16), slice(7, 10)):                     # position, and velocity (the OF rows' part)
        step = np.linalg.norm(a.state.x[sl] - x0[sl])
        assert step > 0
        # 1.6e-4 of the step measured; adding the OF rows' H δ again gave 4.6e-2 (velocity)
        assert np.linalg.norm(b.state.x[sl] - a.state.x[sl]) < 1e-2 * step
