"""The filter knows maps have errors: a Schmidt consider block for a map's registration error and
each landmark's own map covariance in its measurement noise (estimator.ekf.Ekf.add_map_consider,
MlBatch.map_block / p_cov)."""

import math

import numpy as np
import pytest

from estimator import EstimatorError, FilterParams, MlBatch
from tests.test_estimator_synth import DT_IMU, SynthWorld, make_filter

P0 = np.diag(np.repeat([math.radians(0.05), 1e-6, 0.05, 1e-4, 30.0], 3) ** 2)
P_MAP = np.diag([5.0, 5.0, 8.0]) ** 2   # ~ DOQ shift sigma (4.7 m) and SRTM offset (7.6 m), in G


def _one_update(seed, consider: bool, p_cov=None, bias_scale=1.0, tell_cov=True):
    """Start at the truth with P0, one ML image whose landmarks share a map bias drawn from
    P_MAP: returns (position error (3,), its covariance (3, 3), the filter)."""
    world = SynthWorld()
    rng = np.random.default_rng(seed)
    ekf = make_filter(world, FilterParams(marginalize_after_update=False), P0=P0)
    x_err = rng.multivariate_normal(np.zeros(3), P0[12:15, 12:15])
    # the filter starts off the truth by a draw from its own prior
    ekf.state.x[13:16] += x_err
    if consider:
        ekf.add_map_consider("map", P_MAP)
    t = 0.0
    w, a = world.imu_exact(t)
    ekf.propagate(t, w, a)
    t = round(t + DT_IMU, 10)
    w, a = world.imu_exact(t)
    ekf.propagate(t, w, a)
    cid = ekf.augment()
    L = world.landmarks(rng, 300, t_span=(t, t), spread=60)
    uv, vis = world.project(t, L, rng, 0.5)
    uv, L = uv[vis][:60], L[vis][:60]
    bias = bias_scale * rng.multivariate_normal(np.zeros(3), P_MAP)
    L_map = L - bias                      # the map puts every landmark off by the same vector
    if p_cov is not None:
        L_map = L_map + rng.multivariate_normal(np.zeros(3), p_cov, size=len(L_map))
    ekf.update(ml=[MlBatch(cid, uv, L_map, "map" if consider else None, p_cov if tell_cov else None)],
               sigma_px=0.5)
    from tests.test_estimator_synth import true_state
    e = ekf.p_BinG - true_state(world, t)[13:16]
    return e, ekf.covariance("p"), ekf


RUNS = 150


def _band(runs=RUNS, dof=3, conf=0.99):
    """The two-sided band of the mean NEES of ``runs`` consistent runs (chi2 of runs * dof / runs)."""
    from scipy.stats import chi2

    a = (1.0 - conf) / 2
    return chi2.ppf(a, runs * dof) / runs, chi2.ppf(1 - a, runs * dof) / runs


def _nees(consider, p_cov=None, runs=RUNS, tell_cov=True):
    return np.mean([float(e @ np.linalg.solve(P, e)) for e, P, _ in
                    (_one_update(s, consider, p_cov, tell_cov=tell_cov) for s in range(runs))])


def test_without_the_consider_block_a_map_bias_makes_the_filter_overconfident():
    assert _nees(consider=False) > 30.0     # 60 landmarks of 0.5 px: P shrinks far below the bias


def test_with_the_consider_block_the_position_nees_is_consistent():
    lo, hi = _band()                        # 150 runs of a 3-dof NEES, 99 % band
    assert lo < _nees(consider=True) < hi


def test_consider_block_keeps_its_prior_and_is_never_corrected():
    _, P, ekf = _one_update(3, consider=True)
    sl = ekf.state.block_slice("map")
    assert np.array_equal(ekf.state.P[sl, sl], 0.5 * (P_MAP + P_MAP.T))
    # the posterior position covariance cannot fall below the map's own uncertainty
    assert np.all(np.linalg.eigvalsh(P - 0.9 * P_MAP) > 0)
    # cross-covariance with the position is what the update built
    assert np.abs(ekf.state.P[12:15, sl]).max() > 1.0


def test_landmark_covariance_enters_the_measurement_noise():
    p_cov = np.diag([2.0, 2.0, 4.0]) ** 2   # each landmark's own map error (DEM noise, rectification)

    lo, hi = _band()
    told, untold = _nees(True, p_cov), _nees(True, p_cov, tell_cov=False)
    assert lo < told < hi
    assert untold > hi


def test_consider_blocks_shift_the_clones_and_survive_marginalization():
    _, _, ekf = _one_update(1, consider=True)
    st = ekf.state
    cid = st.clone_ids[0]
    assert st.clone_index(cid) == 15 + 3
    assert st.n == 15 + 3 + 6 * len(st.clones)
    ekf.marginalize(cid)
    assert st.n == 15 + 3 and st.block_slice("map") == slice(15, 18)


def test_bad_consider_input_is_refused():
    world = SynthWorld()
    ekf = make_filter(world, P0=P0)
    with pytest.raises(EstimatorError, match="P_map"):
        ekf.add_map_consider("map", np.full((3, 3), np.nan))
    with pytest.raises(EstimatorError, match="semi-definite"):
        ekf.add_map_consider("map", -np.eye(3))
    ekf.add_map_consider("map", P_MAP)
    with pytest.raises(EstimatorError, match="exists"):
        ekf.add_map_consider("map", P_MAP)
    w, a = world.imu_exact(0.0)
    ekf.propagate(0.0, w, a)
    cid = ekf.augment()
    with pytest.raises(EstimatorError, match="no consider block"):
        ekf.update(ml=[MlBatch(cid, np.zeros((1, 2)), np.zeros((1, 3)), "other")])
    with pytest.raises(EstimatorError, match="p_cov"):
        ekf.update(ml=[MlBatch(cid, np.zeros((2, 2)), np.zeros((2, 3)), "map", np.zeros((3, 3, 3)))])


def test_joseph_update_on_the_gain_rows_equals_the_full_form():
    # a Schmidt gain is zero in the consider rows; the restricted Joseph form must give the
    # full form's covariance (to rounding), consider-consider block untouched
    from estimator.state_helper import joseph_update

    rng = np.random.default_rng(3)
    n, m = 40, 7
    X = rng.standard_normal((n, 2 * n))
    P = X @ X.T / n
    idx = np.sort(rng.choice(n, 12, replace=False))
    Hc = rng.standard_normal((m, idx.size))
    K = rng.standard_normal((n, m))
    rows = np.r_[0:15, 30:34]
    K[np.setdiff1d(np.arange(n), rows)] = 0.0
    R = np.diag(rng.uniform(0.5, 2.0, m))
    for RR in (None, R):
        full = joseph_update(P, idx, Hc, K, RR)
        part = joseph_update(P, idx, Hc, K, RR, rows=rows)
        assert np.allclose(part, full, rtol=1e-12, atol=1e-12 * np.abs(full).max())
        assert np.array_equal(part, part.T)  # exactly symmetric, P being so
        other = np.setdiff1d(np.arange(n), rows)
        assert np.array_equal(part[np.ix_(other, other)], P[np.ix_(other, other)])


def _state_with_blocks(rng):
    """A State with two consider blocks and two clones, and a random SPD covariance."""
    from estimator.state import Clone, State

    st = State(t=0.0, x=np.r_[0.0, 0.0, 0.0, 1.0, np.zeros(12)], P=np.zeros((15, 15)))
    st.consider.update(a=5, b=7)
    for cid in (3, 4):
        st.clones[cid] = Clone(cid, 0.0, np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3))
    A = rng.standard_normal((st.n, st.n))
    st.P = A @ A.T
    return st


def test_covariance_resizing_is_the_index_formula_bit_for_bit():
    """shrink_consider / marginalize copy blocks of index runs and extend_consider / add_consider
    open a gap by blocks (the speed of state_helper); each must equal the np.ix_ formula exactly."""
    from estimator import state_helper as sh

    rng = np.random.default_rng(7)
    # shrink: scattered drops inside block "b" (several runs)
    st = _state_with_blocks(rng)
    P0, sl = st.P.copy(), st.block_slice("b")
    keep = np.array([True, False, True, True, False, False, True])
    rest = np.setdiff1d(np.arange(st.n), np.arange(sl.start, sl.stop)[~keep])
    sh.shrink_consider(st, "b", keep)
    assert np.array_equal(st.P, P0[np.ix_(rest, rest)])
    # marginalize the older clone (its rows lie between the consider blocks and the newer clone)
    P0, sl = st.P.copy(), st.block_slice(3)
    sh.marginalize(st, 3)
    rest = np.r_[0:sl.start, sl.stop:P0.shape[0]]
    assert np.array_equal(st.P, P0[np.ix_(rest, rest)])
    # extend block "a" by 2 entries related to it
    P0, sl = st.P.copy(), st.block_slice("a")
    n, at = P0.shape[0], sl.stop
    B, Pc = rng.standard_normal((2, 5)), np.diag([0.3, 0.4])
    sh.extend_consider(st, "a", B, Pc)
    old = np.r_[0:at, at + 2:n + 2]
    ref = np.empty((n + 2, n + 2))
    ref[np.ix_(old, old)] = P0
    cross = P0[:, sl] @ B.T
    ref[old, at:at + 2] = cross
    ref[at:at + 2, old] = cross.T
    nn = B @ cross[sl] + Pc
    ref[at:at + 2, at:at + 2] = 0.5 * (nn + nn.T)
    assert np.array_equal(st.P, ref)
    # add a new block of 3 after the consider blocks: zero cross-covariance
    P0 = st.P.copy()
    n, at = P0.shape[0], 15 + st.consider_dim
    Pb = np.diag([1.0, 2.0, 3.0])
    sh.add_consider(st, "c", Pb)
    old = np.r_[0:at, at + 3:n + 3]
    ref = np.zeros((n + 3, n + 3))
    ref[np.ix_(old, old)] = P0
    ref[at:at + 3, at:at + 3] = Pb
    assert np.array_equal(st.P, ref)


def test_the_gain_on_its_read_rows_equals_the_full_gain_there():
    # kalman_gain(rows=...) computes only the rows a Schmidt update keeps (the estimated ones),
    # and with r the correction K r on those and the touched columns idx; there they must equal
    # the full gain's (to rounding), zero elsewhere
    from estimator.state_helper import kalman_gain

    rng = np.random.default_rng(4)
    n, m = 50, 9
    X = rng.standard_normal((n, 2 * n))
    P = X @ X.T / n
    idx = np.sort(rng.choice(np.arange(20, n), 14, replace=False))
    Hc = rng.standard_normal((m, idx.size))
    rows = np.r_[0:15, 40:43]
    R = np.diag(rng.uniform(0.5, 2.0, m))
    r = rng.standard_normal(m)
    for RR in (None, R):
        full, S_full = kalman_gain(P, idx, Hc, RR)
        part, S_part = kalman_gain(P, idx, Hc, RR, rows=rows)
        read = np.union1d(rows, idx)
        assert np.allclose(part[rows], full[rows], rtol=1e-12, atol=1e-12 * np.abs(full).max())
        assert np.array_equal(part[np.setdiff1d(np.arange(n), rows)], np.zeros((n - rows.size, m)))
        assert np.allclose(S_part, S_full, rtol=1e-13, atol=0)
        K2, S2, dx = kalman_gain(P, idx, Hc, RR, rows=rows, r=r)
        assert np.array_equal(K2, part) and np.array_equal(S2, S_part)
        ref = full @ r
        assert np.allclose(dx[read], ref[read], rtol=1e-11, atol=1e-12 * np.abs(ref).max())
        assert np.array_equal(dx[np.setdiff1d(np.arange(n), read)], np.zeros(n - read.size))
        K3, _, dx3 = kalman_gain(P, idx, Hc, RR, r=r)           # every row: dx is K r
        assert np.array_equal(K3, full) and np.array_equal(dx3, full @ r)


def test_one_resize_of_several_blocks_is_their_shrinks_and_extensions_in_turn():
    # resize_consider re-lays P out once for a landing's four node fields; it must equal each
    # block's shrink then extension one after the other (the later block's new entries seeing the
    # earlier block's): the moved entries exactly, the new ones to the rounding of their products
    from estimator import state_helper as sh

    rng = np.random.default_rng(11)
    st = _state_with_blocks(rng)
    st.consider["c"] = 0                             # an empty block that only grows
    keep_a = np.array([True, False, True, True, False])
    keep_b = np.array([False, True, True, False, True, True, True])
    B_a, Pc_a = rng.standard_normal((2, 3)), np.diag([0.3, 0.4])
    B_b, Pc_b = rng.standard_normal((3, 5)), np.diag([0.5, 0.6, 0.7])
    B_c, Pc_c = np.zeros((2, 0)), np.diag([1.5, 2.5])
    seq = st.copy()
    sh.shrink_consider(seq, "a", keep_a)
    sh.extend_consider(seq, "a", B_a, Pc_a)
    sh.shrink_consider(seq, "b", keep_b)
    sh.extend_consider(seq, "b", B_b, Pc_b)
    sh.extend_consider(seq, "c", B_c, Pc_c)
    one = st.copy()
    sh.resize_consider(one, [("a", keep_a, B_a, Pc_a), ("b", keep_b, B_b, Pc_b), ("c", None, B_c, Pc_c)])
    assert one.consider == seq.consider == {"a": 5, "b": 8, "c": 2}
    assert one.P.shape == seq.P.shape
    np.testing.assert_allclose(one.P, seq.P, rtol=1e-13, atol=1e-13 * np.abs(seq.P).max())
    assert np.array_equal(one.P, one.P.T)
    # the entries that only moved (no new block's row or column) are the old ones exactly
    moved = np.ones(one.n, dtype=bool)
    for name, dk in (("a", 3), ("b", 5), ("c", 0)):
        sl = one.block_slice(name)
        moved[sl.start + dk:sl.stop] = False
    old = np.ones(st.n, dtype=bool)
    old[st.block_slice("a")] = keep_a
    old[st.block_slice("b")] = keep_b
    assert np.array_equal(one.P[np.ix_(moved, moved)], st.P[np.ix_(old, old)])
    # nothing to do leaves P as it is; bad changes are refused before anything moves
    P0 = one.P.copy()
    sh.resize_consider(one, [("a", None, None, None)])
    assert np.array_equal(one.P, P0)
    for bad, match in (([("a", None, None, None), ("a", None, None, None)], "twice"),
                       ([("b", np.ones(3, bool), None, None)], "keep must have 8"),
                       ([("a", None, np.zeros((2, 4)), np.eye(2))], r"B must be finite \(2, 5\)"),
                       ([("a", None, np.full((1, 5), np.nan), np.eye(1))], "B must be finite")):
        with pytest.raises(ValueError, match=match):
            sh.resize_consider(one, [("c", np.ones(2, bool), None, None)] + bad)
        assert np.array_equal(one.P, P0) and one.consider == {"a": 5, "b": 8, "c": 2}


def test_covariance_product_uses_uncorrelated_consider_blocks_and_only_them(monkeypatch):
    from estimator import state_helper as sh
    from estimator.state_helper import covariance_product

    rng = np.random.default_rng(21)
    n, m = 330, 200
    X = rng.standard_normal((n, n + 10))
    P = X @ X.T / n
    a, b, c = slice(20, 100), slice(100, 180), slice(180, 262)
    for s1, s2 in ((a, b), (a, c), (b, c)):            # three mutually uncorrelated blocks
        P[s1, s2] = 0.0
        P[s2, s1] = 0.0
    idx = np.r_[300:306, 20:262]
    rows = np.r_[0:15, 300:330, 20:262]
    Xt = rng.standard_normal((idx.size, m))
    dense = P[np.ix_(rows, idx)] @ Xt
    seen = []
    check = sh.uncorrelated
    monkeypatch.setattr(sh, "uncorrelated", lambda *args: seen.append(check(*args)) or seen[-1])
    got = covariance_product(P, rows, idx, Xt, [a, b, c])
    assert seen == [True]                                  # the block path ran
    np.testing.assert_allclose(got, dense, rtol=1e-12, atol=1e-12 * np.abs(dense).max())
    # rows of a block in another order than its slice: the same
    perm = np.r_[0:15, 300:330, 261:19:-1]
    np.testing.assert_allclose(covariance_product(P, perm, idx, Xt, [a, b, c]),
                               P[np.ix_(perm, idx)] @ Xt, rtol=1e-12, atol=1e-12 * np.abs(dense).max())
    # a correlated pair: the dense product, exactly
    P2 = P.copy()
    P2[25, 135] = P2[135, 25] = 1e-3
    assert np.array_equal(covariance_product(P2, rows, idx, Xt, [a, b, c]), P2[np.ix_(rows, idx)] @ Xt)
    assert seen[-1] is False
    # one block, none, or a product too small to gain: the dense product
    assert np.array_equal(covariance_product(P, rows, idx, Xt, [a]), dense)
    assert np.array_equal(covariance_product(P, rows, idx, Xt), dense)
    small = covariance_product(P, rows[:50], idx, Xt[:, :3], [a, b, c])
    assert np.array_equal(small, P[np.ix_(rows[:50], idx)] @ Xt[:, :3]) and len(seen) == 3   # not checked
