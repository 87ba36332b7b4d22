"""Every Jacobian of the filter against numerical differentiation, and the nullspace projection and
QR compression against the uncompressed update (paper IV-B to IV-F)."""

import numpy as np
import pytest
import scipy.linalg

from estimator import FilterParams, OfTrack, nullspace_project, project_jacobians
from estimator.propagation import propagate_step
from estimator.state import State
from estimator.state_helper import ekf_update
from sim.quaternion import product, quat_error_angle, small_angle, to_rotation
from tests.test_estimator_synth import DT_IMU, SynthWorld, boxminus, boxplus, make_filter, true_state

# Error-state perturbations for central differences, per block [δθ, b_g, v, b_a, p]: large enough
# that the position rows rise above round-off, small enough that the quadratic terms vanish.
EPS = np.repeat([1e-5, 1e-3, 1e-4, 1e-3, 1e-2], 3)
BLOCKS = ["theta", "bg", "v", "ba", "p"]


def _numerical_phi(x0, w0, a0, w1, a1, dt, world):
    x1 = propagate_step(x0, w0, a0, w1, a1, dt, world.omega_G, world.gravity, world.gravity_gradient,
                        np.zeros(4))[0]
    J = np.empty((15, 15))
    for j in range(15):
        d = np.zeros(15)
        d[j] = EPS[j]
        xp = propagate_step(boxplus(x0, d), w0, a0, w1, a1, dt, world.omega_G, world.gravity,
                            world.gravity_gradient, np.zeros(4))[0]
        xm = propagate_step(boxplus(x0, -d), w0, a0, w1, a1, dt, world.omega_G, world.gravity,
                            world.gravity_gradient, np.zeros(4))[0]
        J[:, j] = (boxminus(xp, x1) - boxminus(xm, x1)) / (2 * EPS[j])
    return J


@pytest.mark.parametrize("omega_planet", [7.292e-5, 0.05])
def test_propagation_phi_matches_numerical_differentiation(omega_planet):
    """Φ (RK4 of eq. 11 with F_E of eq. 8) against the derivative of the propagated estimate
    (eq. 7) with respect to the initial error state, over one 50 Hz interval with a 360 °/s roll.
    The exaggerated planet rate (0.05 rad/s) makes the Coriolis, centripetal and C(q)ω_G terms
    large enough that a wrong sign in any of them fails the test."""
    # a 2 km "asteroid" with Earth's surface gravity: |p| ~ 2.5 km keeps the position rows of the
    # numerical derivative out of round-off (at 6.4e6 m they would drown), and its gravity gradient
    # (~5e-3 1/s²) makes the G_g term of F_E visible too
    world = SynthWorld(omega_planet=omega_planet, radius=2000.0, GM=9.81 * 2000.0**2)
    t = 1.3
    x0 = true_state(world, t, b_g=[1e-3, -2e-3, 5e-4], b_a=[0.05, -0.02, 0.03])
    w0, a0 = world.imu_exact(t)
    w1, a1 = world.imu_exact(t + DT_IMU)
    x1, Phi, Qd = propagate_step(x0, w0, a0, w1, a1, DT_IMU, world.omega_G, world.gravity,
                                 world.gravity_gradient, np.ones(4))
    J = _numerical_phi(x0, w0, a0, w1, a1, DT_IMU, world)
    # compare block by block, relative to the block's size (blocks span 1e-6 .. 1)
    worst = 0.0
    for i in range(5):
        for j in range(5):
            A = Phi[3 * i:3 * i + 3, 3 * j:3 * j + 3]
            B = J[3 * i:3 * i + 3, 3 * j:3 * j + 3]
            scale = max(np.abs(B).max(), 1e-12)
            err = np.abs(A - B).max()
            if np.abs(B).max() < 1e-12:
                assert err < 1e-10, (BLOCKS[i], BLOCKS[j], err)
            else:
                worst = max(worst, err / scale)
                # Φ_θ is RK4 of eq. 11, the ṽ/p̃ rows the linearized RK4 of the estimate: they agree
                # with the derivative of the propagated estimate to ≤ 2e-5 of a block, except ṽ/p̃
                # (1e-4): on this 2 km planet the gravity gradient changes by |Δp|/r ≈ 1e-4 during
                # the step, which F_E (G_g at the step's start) leaves out; at Mars or Earth ~1e-7.
                tol = 3e-4 if (i, j) == (2, 4) else 5e-5
                assert err / scale < tol, (BLOCKS[i], BLOCKS[j], err / scale)
    if omega_planet > 0.01:
        # the Coriolis block is really there (and its sign): Φ_vv ≈ I − 2[ω_G×]dt (+ O(dt²) terms
        # of the gravity gradient, ~1e-6, against 2e-3 here)
        Om = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 0]]) * omega_planet
        np.testing.assert_allclose(Phi[6:9, 6:9], np.eye(3) - 2 * Om * DT_IMU, atol=1e-5)


def test_qd_and_phi_match_van_loan_for_constant_dynamics():
    """With the body fixed in G (ω_B = 0, so F_E is constant over the step), Φ = expm(F T) and
    Q_d = ∫ expm(F s) G Q Gᵀ expm(F s)ᵀ ds (Van Loan) — checks the Lyapunov integration and the use
    of the continuous-time densities."""
    world = SynthWorld(omega_planet=0.05)
    q, p, v, _, _ = world.truth(0.0)
    x0 = np.r_[q, np.zeros(3), v, np.zeros(3), p]
    C = to_rotation(q)
    wm = C @ world.omega_G
    am = np.array([0.3, -0.2, 9.0])
    psd = np.array([1e-4, 1e-6, 1e-3, 1e-5]) ** 2
    dt = 0.02
    x1, Phi, Qd = propagate_step(x0, wm, am, wm, am, dt, world.omega_G, world.gravity, None, psd)
    from sim.quaternion import skew
    F = np.zeros((15, 15))
    F[0:3, 0:3] = -skew(wm)
    F[0:3, 3:6] = -np.eye(3)
    F[6:9, 0:3] = -C.T @ skew(am)
    F[6:9, 6:9] = -2 * skew(world.omega_G)
    F[6:9, 9:12] = -C.T
    F[6:9, 12:15] = -skew(world.omega_G) @ skew(world.omega_G)
    F[12:15, 6:9] = np.eye(3)
    Qc = np.diag(np.repeat(np.r_[psd, 0.0], 3))
    M = np.zeros((30, 30))
    M[:15, :15] = -F
    M[:15, 15:] = Qc
    M[15:, 15:] = F.T
    E = scipy.linalg.expm(M * dt)
    Phi_ref = E[15:, 15:].T
    Qd_ref = Phi_ref @ E[:15, 15:]
    # The ṽ, p̃ rows are the exact derivative of the discrete RK4 (the specific-force error is
    # interpolated between the step's ends), which differs from the continuous Φ by O(ω_G T) in
    # the gyro-bias column: 1e-3 of those ~1e-5-sized entries. Everything else agrees to 1e-9.
    np.testing.assert_allclose(Phi, Phi_ref, atol=3e-7)
    np.testing.assert_allclose(np.delete(Phi, [3, 4, 5], axis=1), np.delete(Phi_ref, [3, 4, 5], axis=1), atol=1e-8)
    d = np.sqrt(np.outer(np.diag(Qd_ref), np.diag(Qd_ref)))
    # RK4 misses the O(h⁵) terms (e.g. gyro noise reaching position, a²σ_g²h⁵/20): 5e-5 of Q_pp
    assert np.max(np.abs(Qd - Qd_ref) / np.where(d > 0, d, 1)) < 1e-4


def test_augmentation_jacobian_matches_numerical_differentiation():
    """With P0 = I the new cross-covariance block is J itself (eqs. 12–13)."""
    world = SynthWorld(radius=2000.0, GM=9.81 * 2000.0**2)  # small |p|: no round-off in p rows
    x0 = true_state(world, 0.7)
    ekf = make_filter(world, t0=0.7, P0=np.eye(15), x0=x0)
    cid = ekf.augment()
    q_C, p_C, _ = ekf.clone_pose(cid)
    R_BtoC = to_rotation(world.q_BtoC)

    def clone_of(x):
        return product(world.q_BtoC, x[0:4]), x[13:16] + to_rotation(x[0:4]).T @ world.p_CinB

    qc0, pc0 = clone_of(x0)
    np.testing.assert_allclose(q_C, qc0 * np.sign(qc0[3]), atol=1e-14)
    np.testing.assert_allclose(p_C, pc0, atol=1e-8)
    J_num = np.empty((6, 15))
    e = 1e-4
    for j in range(15):
        d = np.zeros(15)
        d[j] = e
        qp, pp = clone_of(boxplus(x0, d))
        qm, pm = clone_of(boxplus(x0, -d))
        J_num[:, j] = np.r_[(quat_error_angle(qp, qc0) - quat_error_angle(qm, qc0)) / (2 * e), (pp - pm) / (2 * e)]
    J = ekf.P[15:21, 0:15]
    np.testing.assert_allclose(J, J_num, atol=1e-7)
    np.testing.assert_allclose(J[0:3, 0:3], R_BtoC, atol=1e-12)
    np.testing.assert_allclose(ekf.P[15:21, 15:21], J @ J.T, atol=1e-12)


def _random_pose(rng):
    q = small_angle(rng.normal(0, 0.3, 3))
    return q, rng.normal(0, 5, 3)


def test_ml_jacobian_matches_numerical_differentiation():
    """H_θ = J[p^C×], H_p = −J C (eqs. 16–17), in pixels."""
    rng = np.random.default_rng(11)
    fx, fy, cx, cy = 1115.0, 1138.0, 383.5, 241.5
    q, p = _random_pose(rng)
    R = to_rotation(q)
    pl = p + (R.T @ np.c_[rng.uniform(-50, 50, (10, 2)), rng.uniform(200, 400, 10)].T).T
    uv, Hth, Hp, pc = project_jacobians(R, p, pl, fx, fy, cx, cy)
    assert np.all(pc[:, 2] > 0)
    e = 1e-6
    for j in range(3):
        d = np.zeros(3)
        d[j] = e
        up = project_jacobians(to_rotation(product(small_angle(d), q)), p, pl, fx, fy, cx, cy)[0]
        um = project_jacobians(to_rotation(product(small_angle(-d), q)), p, pl, fx, fy, cx, cy)[0]
        np.testing.assert_allclose((up - um) / (2 * e), Hth[:, :, j], rtol=1e-6, atol=1e-4)
        up = project_jacobians(R, p + d, pl, fx, fy, cx, cy)[0]
        um = project_jacobians(R, p - d, pl, fx, fy, cx, cy)[0]
        np.testing.assert_allclose((up - um) / (2 * e), Hp[:, :, j], rtol=1e-6, atol=1e-6)
    # the prediction itself is the pinhole model
    np.testing.assert_allclose(uv[:, 0], fx * pc[:, 0] / pc[:, 2] + cx)


def _of_setup(rng, M=6):
    fx, fy, cx, cy = 1115.0, 1138.0, 383.5, 241.5
    pf = np.array([20.0, -10.0, 0.0])
    qs, ps = [], []
    for i in range(M):
        q = small_angle(rng.normal(0, 0.05, 3))
        ps.append(np.array([3.0 * i, 1.0 * i, 300.0 - 4 * i]))
        # camera looks down (−z of G) : rotate 180° about x
        qs.append(product(q, np.array([1.0, 0, 0, 0])))
    return fx, fy, cx, cy, pf, qs, ps


def test_of_jacobians_match_numerical_differentiation():
    """Stacked OF residual (eq. 18): H_X per clone and H_f = −H_p."""
    rng = np.random.default_rng(12)
    fx, fy, cx, cy, pf, qs, ps = _of_setup(rng)
    M = len(qs)

    def predict(qs_, ps_, pf_):
        R = np.array([to_rotation(q) for q in qs_])
        return project_jacobians(R, np.array(ps_), pf_, fx, fy, cx, cy)

    uv, Hth, Hp, pc = predict(qs, ps, pf)
    assert np.all(pc[:, 2] > 0)
    e = 1e-6
    for i in range(M):
        for j in range(3):
            d = np.zeros(3)
            d[j] = e
            qp = list(qs)
            qm = list(qs)
            qp[i] = product(small_angle(d), qs[i])
            qm[i] = product(small_angle(-d), qs[i])
            diff = (predict(qp, ps, pf)[0] - predict(qm, ps, pf)[0]) / (2 * e)
            np.testing.assert_allclose(diff[i], Hth[i, :, j], rtol=1e-6, atol=1e-4)
            assert np.abs(np.delete(diff, i, axis=0)).max() < 1e-6   # only its own clone block
            pp = [p.copy() for p in ps]
            pm = [p.copy() for p in ps]
            pp[i][j] += e
            pm[i][j] -= e
            diff = (predict(qs, pp, pf)[0] - predict(qs, pm, pf)[0]) / (2 * e)
            np.testing.assert_allclose(diff[i], Hp[i, :, j], rtol=1e-6, atol=1e-6)
    for j in range(3):
        d = np.zeros(3)
        d[j] = e
        diff = (predict(qs, ps, pf + d)[0] - predict(qs, ps, pf - d)[0]) / (2 * e)
        np.testing.assert_allclose(diff, -Hp[:, :, j], rtol=1e-6, atol=1e-6)   # H_f = −H_p


def test_triangulation_recovers_the_feature():
    from estimator import triangulate
    rng = np.random.default_rng(13)
    fx, fy, cx, cy, pf, qs, ps = _of_setup(rng, M=8)
    R = np.array([to_rotation(q) for q in qs])
    P = np.array(ps)
    pc = np.einsum("kij,kj->ki", R, pf - P)
    xy = pc[:, :2] / pc[:, 2:3]
    p_est, status, cost = triangulate(R, P, xy, fx, fy)
    assert status == 0
    np.testing.assert_allclose(p_est, pf, atol=1e-6)
    # with 1 px noise: error within a few σ of the geometry's depth uncertainty
    xy_n = xy + rng.normal(0, 1.0, xy.shape) / np.array([fx, fy])
    p_est, status, cost = triangulate(R, P, xy_n, fx, fy)
    assert status == 0 and np.linalg.norm(p_est - pf) < 15.0
    # no baseline (all views from one point): no depth, refused as ill-conditioned
    P0 = np.repeat(P[:1], len(P), axis=0)
    pc0 = np.einsum("kij,kj->ki", R, pf - P0)
    _, status, _ = triangulate(R, P0, pc0[:, :2] / pc0[:, 2:3], fx, fy)
    assert status != 0


def _posterior(state, Hc, r, blocks):
    s = state.copy()
    dx = ekf_update(s, Hc, r, blocks)
    return s.P, dx


def _state_change(after, before):
    """Full error-state change (IMU + clones) between two states with the same clones."""
    parts = [boxminus(after.x, before.x)]
    for cid, c in after.clones.items():
        b = before.clones[cid]
        parts += [quat_error_angle(c.q_GtoC, b.q_GtoC), c.p_CinG - b.p_CinG]
    return np.concatenate(parts)


def _close(P1, P2, dx1, dx2, P_prior, tol=1e-9):
    """Posterior agreement, scale-free: covariance entries over sqrt(P_ii P_jj) of the posterior,
    corrections over the prior σ (their own scale; the corrections are prior-sized)."""
    d = np.sqrt(np.outer(np.diag(P1), np.diag(P1)))
    rel_P = np.max(np.abs(P1 - P2) / d)
    sig = np.sqrt(np.diag(P_prior))
    rel_dx = np.max(np.abs(dx1 - dx2) / sig[:dx1.shape[0]])
    assert rel_P < tol and rel_dx < tol, (rel_P, rel_dx)
    return rel_P, rel_dx


def test_givens_nullspace_projection_equals_explicit_left_nullspace():
    """Eq. 19: Givens-projected (H_o, r_o) gives the same posterior as Uᵀ with U from an SVD."""
    rng = np.random.default_rng(14)
    M = 7
    Hf = rng.normal(size=(2 * M, 3))
    Hx = rng.normal(size=(2 * M, 6 * M))
    r = rng.normal(size=2 * M)
    Ho, ro = nullspace_project(Hf, Hx, r)
    assert Ho.shape == (2 * M - 3, 6 * M)
    U = scipy.linalg.null_space(Hf.T)
    # the projection annihilates H_f and keeps the noise white: Ho Hoᵀ has the spectrum of Uᵀ Hx Hxᵀ U
    np.testing.assert_allclose(np.linalg.eigvalsh(Ho @ Ho.T), np.linalg.eigvalsh((U.T @ Hx) @ (U.T @ Hx).T), rtol=1e-10)
    n = 15 + 6 * M
    A = rng.normal(size=(n, n))
    P = A @ A.T / n + np.eye(n) * 0.1
    st = State(0.0, np.r_[0, 0, 0, 1.0, np.zeros(12)], P,
               {i: _clone(i) for i in range(M)})
    P1, dx1 = _posterior(st, Ho, ro, list(range(M)))
    P2, dx2 = _posterior(st, U.T @ Hx, U.T @ r, list(range(M)))
    _close(P1, P2, dx1, dx2, st.P)


def _clone(i):
    from estimator.state import Clone
    return Clone(i, float(i), np.array([0, 0, 0, 1.0]), np.zeros(3))


def _filter_with_clones(nclones=6, seed=0, params=None):
    world = SynthWorld()
    rng = np.random.default_rng(seed)
    P0 = np.diag(np.repeat([1e-4, 1e-8, 0.5, 1e-4, 50.0], 3) ** 2)
    ekf = make_filter(world, params=params, P0=P0)
    t = 0.0
    ids = []
    for k in range(5 * nclones):
        if k % 5 == 0:
            ids.append(ekf.augment())
        t += DT_IMU
        w, a = world.imu_exact(t)
        ekf.propagate(t, w, a)
    return world, ekf, ids, rng


def _measurements(world, ekf, ids, rng, n_ml=80, n_of=15):
    L = world.landmarks(rng, 400, t_span=(0, 0.6), spread=60)
    ml = []
    for cid in ids[-2:]:
        tc = ekf.state.clones[cid].t
        uv, vis = world.project(tc, L, rng, 1.0)
        sel = np.nonzero(vis)[0][:n_ml]
        ml.append((cid, uv[sel], L[sel]))
    F = world.landmarks(rng, n_of, t_span=(0, 0.6), spread=40)
    of = []
    for f in F:
        obs = []
        for cid in ids:
            uv, vis = world.project(ekf.state.clones[cid].t, f[None], rng, 1.0)
            if vis[0]:
                obs.append((cid, uv[0]))
        of.append(OfTrack(obs))
    return ml, of


def test_qr_compression_gives_the_uncompressed_posterior():
    """Section IV-F: the QR-compressed stacked update (80 MLs on two clones + OF tracks) equals
    the update with the full stacked Jacobian, to 1e-9 (normalized)."""
    res = []
    for compress in (True, False):
        params = FilterParams(qr_compress=compress, gate_confidence=0.0, iterate_after_gap_s=-1.0,
                              marginalize_after_update=False)
        world, ekf, ids, rng = _filter_with_clones(params=params)
        ml, of = _measurements(world, ekf, ids, rng)
        before = ekf.state.copy()
        rep = ekf.update(ml=ml, of=of)
        assert rep.applied and rep.ml_used >= 150 and rep.of_used >= 10
        res.append((ekf.P.copy(), _state_change(ekf.state, before), rep))
    (P1, dx1, r1), (P2, dx2, r2) = res
    assert r1.rows_compressed < r1.rows and r2.rows_compressed == r2.rows
    _close(P1, P2, dx1, dx2, before.P)


def test_ml_update_matches_dense_update_with_numerical_jacobian():
    """End to end: the filter's ML update (compact H placed in the clone block, whitened, QR)
    equals a dense textbook EKF update whose H is obtained by numerical differentiation of the
    predicted pixels with respect to the whole error state."""
    params = FilterParams(gate_confidence=0.0, iterate_after_gap_s=-1.0, marginalize_after_update=False)
    world, ekf, ids, rng = _filter_with_clones(params=params)
    cid = ids[2]
    L = world.landmarks(rng, 300, t_span=(0, 0.6), spread=60)
    uv, vis = world.project(ekf.state.clones[cid].t, L, rng, 1.0)
    uv, L = uv[vis][:30], L[vis][:30]
    st0 = ekf.state.copy()
    c = st0.clones[cid]
    sigma = 1.0

    def predict(qC, pC):
        return project_jacobians(to_rotation(qC), pC, L, world.fx, world.fy, world.cx, world.cy)[0].reshape(-1)

    n = st0.n
    H = np.zeros((2 * L.shape[0], n))
    i0 = st0.clone_index(cid)
    for j in range(6):
        # 1e-3 m on a 6.4e6 m position stays clear of round-off; the curvature is ~fx/Z² px/m²
        e = 1e-6 if j < 3 else 1e-3
        d = np.zeros(6)
        d[j] = e
        up = predict(product(small_angle(d[:3]), c.q_GtoC), c.p_CinG + d[3:])
        um = predict(product(small_angle(-d[:3]), c.q_GtoC), c.p_CinG - d[3:])
        H[:, i0 + j] = (up - um) / (2 * e)
    r = uv.reshape(-1) - predict(c.q_GtoC, c.p_CinG)
    P = st0.P
    S = H @ P @ H.T + sigma**2 * np.eye(H.shape[0])
    K = P @ H.T @ np.linalg.inv(S)
    dx_ref = K @ r
    IKH = np.eye(n) - K @ H
    P_ref = IKH @ P @ IKH.T + sigma**2 * K @ K.T
    rep = ekf.update_ml(cid, uv, L, sigma_px=sigma)
    assert rep.ml_used == L.shape[0]
    dx = _state_change(ekf.state, st0)
    # the numerical H carries ~1e-9 relative error, amplified by the variance reduction
    _close(ekf.P, P_ref, dx, dx_ref, P, tol=1e-5)
