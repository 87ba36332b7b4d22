"""JPL quaternion algebra (Trawny & Roumeliotis 2005) of sim.quaternion: the array API the
simulator uses and the scalar kernels the estimator uses."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from sim import quaternion as Q


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def _kernel_rotation(q):
    return Q.quat_to_rot_kernel(np.asarray(q, dtype=np.float64))


#: the two roundings of C(q) (Trawny eq. 78): the simulator's and the estimator's
ROTATIONS = pytest.mark.parametrize("to_rot", [Q.to_rotation, _kernel_rotation], ids=["array", "kernel"])


def _rand_q(rng):
    return Q.normalize(rng.normal(size=4), positive=True)


def _axis_angle(n, th):
    """``[sin(th/2) n; cos(th/2)]`` for the axis ``n`` (normalized here): the frame rotated by +th
    about ``n`` (a vector fixed in space is seen rotated by -th)."""
    n = np.asarray(n, dtype=np.float64)
    return Q.exp_rotvec(th * n / np.linalg.norm(n))


def test_product_composes_like_the_rotation_matrices(rng):
    q = Q.normalize(rng.normal(size=(50, 4)))
    p = Q.normalize(rng.normal(size=(50, 4)))
    assert np.allclose(Q.to_rotation(Q.product(q, p)), Q.to_rotation(q) @ Q.to_rotation(p), atol=1e-14)
    # JPL: C(q) = (2qw^2-1)I - 2qw[qv x] + 2 qv qv^T, checked element-wise on one case
    qq = q[0]
    C = (2 * qq[3] ** 2 - 1) * np.eye(3) - 2 * qq[3] * Q.skew(qq[:3]) + 2 * np.outer(qq[:3], qq[:3])
    assert np.allclose(Q.to_rotation(qq), C, atol=1e-15)


def test_from_rotation_inverts_to_rotation_on_all_branches(rng):
    q = Q.normalize(rng.normal(size=(200, 4)), positive=True)
    # include rotations near 180 deg about each axis (the branches that avoid small divisors)
    q[:3] = np.array([[1, 1e-9, 0, 1e-9], [0, 1, 1e-9, 0], [1e-9, 0, 1, 0]])
    q = Q.normalize(q, positive=True)
    back = Q.from_rotation(Q.to_rotation(q))
    assert np.allclose(Q.to_rotation(back), Q.to_rotation(q), atol=1e-14)
    assert np.all(back[:, 3] >= 0)


def test_kinematics_omega_and_exp_rotvec_agree(rng):
    q = Q.normalize(rng.normal(size=4))
    w = np.array([0.3, -0.2, 6.0])
    dt = 0.02
    exact = expm(0.5 * Q.omega(w) * dt) @ q
    assert np.allclose(Q.product(Q.exp_rotvec(w * dt), q), exact, atol=1e-15)
    # dC/dt = -[w x] C for C = C(q_GtoB) and w the body rate
    h = 1e-7
    C0 = Q.to_rotation(q)
    C1 = Q.to_rotation(Q.product(Q.exp_rotvec(w * h), q))
    assert np.allclose((C1 - C0) / h, -Q.skew(w) @ C0, atol=1e-5)


def test_rotvec_small_angle_and_angle_between(rng):
    th = rng.normal(size=(20, 3)) * 0.5
    assert np.allclose(Q.to_rotvec(Q.exp_rotvec(th)), th, atol=1e-13)
    d = np.array([1e-4, -2e-4, 3e-4])
    q = Q.normalize(rng.normal(size=4))
    qe = Q.product(Q.small_angle(d), q)
    assert Q.angle_between(qe, q) == pytest.approx(np.linalg.norm(d), rel=1e-6)
    # C(dq (x) q) ~ (I - [d x]) C(q)
    assert np.allclose(Q.to_rotation(qe), (np.eye(3) - Q.skew(d)) @ Q.to_rotation(q), atol=1e-7)


def test_integrators_exact_for_constant_rate(rng):
    q = Q.normalize(rng.normal(size=4), positive=True)
    w = np.array([0.5, 1.0, 6.2])
    dt = 0.02
    exact = Q.normalize(expm(0.5 * Q.omega(w) * dt) @ q, positive=True)
    assert Q.angle_between(Q.integrate_coning(q, w, w, dt), exact) < 1e-14
    tn = np.array([-0.04, -0.02, 0.0, 0.02])
    got = Q.integrate_interpolated(q, tn, np.tile(w, (4, 1)), 0.0, dt, substeps=4)
    assert Q.angle_between(got, exact) < 1e-9  # RK4 truncation only


@ROTATIONS
def test_product_composes_rotations_in_jpl_order(to_rot):
    rng = np.random.default_rng(0)
    for _ in range(20):
        q, p = _rand_q(rng), _rand_q(rng)
        np.testing.assert_allclose(to_rot(Q.product(q, p)), to_rot(q) @ to_rot(p), atol=1e-14)


@ROTATIONS
def test_rotation_matrix_is_trawny_eq78_and_rodrigues_transposed(to_rot):
    rng = np.random.default_rng(1)
    for _ in range(10):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        th = rng.uniform(-3, 3)
        q = _axis_angle(n, th)
        C78 = (2 * q[3] ** 2 - 1) * np.eye(3) - 2 * q[3] * Q.skew(q[:3]) + 2 * np.outer(q[:3], q[:3])
        rod = math.cos(th) * np.eye(3) - math.sin(th) * Q.skew(n) + (1 - math.cos(th)) * np.outer(n, n)
        np.testing.assert_allclose(to_rot(q), C78, atol=1e-14)
        np.testing.assert_allclose(to_rot(q), rod, atol=1e-14)


@ROTATIONS
@pytest.mark.parametrize("axis", [0, 1, 2, None])
def test_from_rotation_round_trip_on_every_pivot(axis, to_rot):
    rng = np.random.default_rng(2)
    for _ in range(10):
        if axis is None:
            q = _rand_q(rng)
        else:  # near 180° about one axis: the scalar part is small, another pivot is used
            n = np.eye(3)[axis] + 0.1 * rng.normal(size=3)
            q = _axis_angle(n, math.pi - 0.05)
        q2 = Q.from_rotation(to_rot(q))
        assert min(np.abs(q2 - q).max(), np.abs(q2 + q).max()) < 1e-13


def test_omega_is_left_product_with_pure_quaternion():
    rng = np.random.default_rng(3)
    q, w = _rand_q(rng), rng.normal(size=3)
    np.testing.assert_allclose(Q.omega(w) @ q, Q.product(np.r_[w, 0.0], q), atol=1e-15)


@ROTATIONS
def test_small_angle_error_convention_and_nees_angle(to_rot):
    rng = np.random.default_rng(4)
    q_hat = _rand_q(rng)
    dth = 1e-4 * rng.normal(size=3)
    q_true = Q.product(Q.small_angle(dth), q_hat)
    # C(q) ≈ (I − [δθ×]) C(q̂)
    np.testing.assert_allclose(to_rot(q_true), (np.eye(3) - Q.skew(dth)) @ to_rot(q_hat), atol=1e-7)
    np.testing.assert_allclose(Q.quat_error_angle(q_true, q_hat), dth, atol=1e-11)
    # sign alignment: −q is the same rotation, same error
    np.testing.assert_allclose(Q.quat_error_angle(-q_true, q_hat), dth, atol=1e-11)
    np.testing.assert_allclose(Q.product(q_hat, Q.conjugate(q_hat)), [0, 0, 0, 1], atol=1e-15)


def _reference(q0, w0, w1, dt):
    f = lambda t, q: 0.5 * Q.omega(w0 + (t / dt) * (w1 - w0)) @ q  # noqa: E731
    sol = solve_ivp(f, (0, dt), q0, method="DOP853", rtol=1e-13, atol=1e-15)
    return Q.normalize(sol.y[:, -1], positive=True)


def test_trawny_integrator_against_fine_integration_with_coning():
    """360 °/s roll plus a fast changing cross-axis rate at 50 Hz (coning): the closed form with the
    commutator term is ~1e-6 rad accurate per step, and the commutator term matters (its sign too)."""
    rng = np.random.default_rng(5)
    dt = 0.02
    errs, errs_nocomm = [], []
    for _ in range(10):
        q0 = _rand_q(rng)
        w0 = np.array([0.3, -0.2, 2 * math.pi]) + rng.normal(0, 0.5, 3)
        w1 = w0 + rng.normal(0, 1.5, 3)
        ref = _reference(q0, w0, w1, dt)
        q1 = Q.integrate_coning(q0, w0, w1, dt)
        errs.append(np.linalg.norm(Q.quat_error_angle(ref, q1)))
        # the same without the commutator: the exponential of the mean rate only
        wb = 0.5 * (w0 + w1)
        half = np.linalg.norm(wb) * dt / 2
        e = np.r_[math.sin(half) * wb / np.linalg.norm(wb), math.cos(half)]
        nq = Q.normalize(Q.product(e, q0), positive=True)
        errs_nocomm.append(np.linalg.norm(Q.quat_error_angle(ref, nq)))
    assert max(errs) < 1e-5  # third-order Magnus terms of a 2.6 rad/s rate change in 20 ms
    assert max(errs) < 0.05 * min(errs_nocomm)


def test_array_api_is_the_kernels_row_by_row(rng):
    """One piece of code per operation: the array functions that have a kernel are that kernel
    over the leading axes, bit for bit (the estimator calls the kernels, the simulator the array
    API); the two roundings of C(q) agree to a few ulps."""
    q = rng.normal(size=(64, 4))
    p = rng.normal(size=(64, 4))
    d = rng.normal(size=(64, 3)) * 1e-3
    w1 = rng.normal(size=(64, 3))
    dt = rng.uniform(0.001, 0.05, 64)

    def rows(kernel, *args):
        return np.array([kernel(*a) for a in zip(*args)])

    def bits(a):
        return np.ascontiguousarray(a).view(np.int64)

    np.testing.assert_array_equal(bits(Q.product(q, p)), bits(rows(Q.qmul_kernel, q, p)))
    np.testing.assert_array_equal(bits(Q.normalize(q, positive=True)), bits(rows(Q.qnormalize_kernel, q)))
    np.testing.assert_array_equal(bits(Q.normalize(q)), bits(rows(Q.unit_kernel, q)))
    np.testing.assert_array_equal(bits(Q.small_angle(d)), bits(rows(Q.small_angle_quat_kernel, d)))
    np.testing.assert_array_equal(bits(Q.skew(d)), bits(rows(Q.skew_kernel, d)))
    qu = Q.normalize(q, positive=True)
    np.testing.assert_array_equal(bits(Q.integrate_coning(qu, d, w1, dt)),
                                  bits(rows(Q.trawny_step_kernel, qu, d, w1, dt)))
    np.testing.assert_allclose(Q.to_rotation(qu), rows(Q.quat_to_rot_kernel, qu), rtol=0, atol=1e-15)
    # the shapes the kernels read are checked before they run
    for bad in (lambda: Q.product(q[:, :3], p), lambda: Q.small_angle(q), lambda: Q.skew(q),
                lambda: Q.integrate_coning(qu, q, w1, dt), lambda: Q.normalize(d)):
        with pytest.raises(ValueError):
            bad()
