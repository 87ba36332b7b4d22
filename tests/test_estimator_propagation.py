"""IMU propagation of the estimate (eq. 7) on the closed-form world: what the integrator loses on
a noise-free IMU with a 360 °/s roll, the planet-rate terms, and the batch entry points."""

import numpy as np
import pytest

from estimator import Ekf, FilterParams, Planet, imu_errors
from tests.test_estimator_synth import DT_IMU, SynthWorld, make_filter


def _fly_imu_only(world, T=10.0, planet=None):
    t = np.arange(0.0, T + 1e-9, DT_IMU)
    wm, am, _, _ = world.imu(t)
    q0, p0, v0, _, _ = world.truth(0.0)
    ekf = Ekf(FilterParams(), world, world if planet is None else planet, 0.0, q0, p0, v0,
              P0=np.eye(15) * 1e-6)
    ekf.propagate_many(t, wm, am)
    q, p, v, _, _ = world.truth(T)
    e = imu_errors(ekf, q, v, p)
    return {k: float(np.linalg.norm(x)) for k, x in e.items()}, ekf


def test_noise_free_imu_integration_loses_little_at_360_deg_per_s():
    """10 s, 50 Hz, roll 360 °/s with 8° of coning: measured 1.3e-4 rad, 3e-4 m/s, 4 mm. The
    attitude error is the linear interpolation of ω between samples (it falls as Δt²); the
    specific force is interpolated in G (in B it would cost 6e-3 m/s and 0.1 m)."""
    err, ekf = _fly_imu_only(SynthWorld())
    assert err["attitude"] < 3e-4 and err["velocity"] < 2e-3 and err["position"] < 2e-2, err
    assert ekf.counts["propagation_steps"] == 500


def test_planet_rate_terms_have_the_right_signs():
    """An exaggerated planet rate (0.01 rad/s: Coriolis 0.2 m/s², centripetal 640 m/s² at Earth's
    radius) is followed; the same filter told the opposite rate is far off."""
    world = SynthWorld(omega_planet=0.01)
    err, _ = _fly_imu_only(world)
    assert err["velocity"] < 0.5 and err["position"] < 3.0, err
    wrong = Planet(tuple(-world.omega_G), world.gravity, world.gravity_gradient)
    err_wrong, _ = _fly_imu_only(world, planet=wrong)
    assert err_wrong["velocity"] > 20 * err["velocity"], (err, err_wrong)


def test_propagate_to_consumes_a_stream_up_to_a_time():
    world = SynthWorld()
    t = np.arange(0.0, 2.0 + 1e-9, DT_IMU)
    wm, am, _, _ = world.imu(t)
    a = make_filter(world, P0=np.eye(15) * 1e-4)
    b = make_filter(world, P0=np.eye(15) * 1e-4)
    for k in range(t.shape[0]):
        a.propagate(t[k], wm[k], am[k])
    i = b.propagate_to(1.01, t, wm, am)
    assert i == 51 and b.t == pytest.approx(1.0)
    assert b.propagate_to(1.01, t, wm, am) == 51          # nothing new to consume
    b.propagate_to(2.0, t, wm, am)
    np.testing.assert_array_equal(a.state.x, b.state.x)
    np.testing.assert_array_equal(a.P, b.P)


def test_covariance_step_is_eq9_with_clones():
    """P_EE ← Φ P_EE Φᵀ + Q_d, P_EC ← Φ P_EC, P_CC unchanged: the same as the dense
    ``diag(Φ, I) P diag(Φ, I)ᵀ + diag(Q_d, 0)`` (the kernel exploits Φ's zero blocks)."""
    from estimator.propagation import propagate_step
    from estimator.state import State
    from estimator.state_helper import propagate_covariance
    world = SynthWorld(omega_planet=0.05)
    rng = np.random.default_rng(8)
    x0 = np.r_[world.truth(0.4)[0], 1e-3, 0, 0, world.truth(0.4)[2], 0.01, 0, 0, world.truth(0.4)[1]]
    w0, a0 = world.imu_exact(0.4)
    w1, a1 = world.imu_exact(0.42)
    _, Phi, Qd = propagate_step(x0, w0, a0, w1, a1, 0.02, world.omega_G, world.gravity,
                                world.gravity_gradient, FilterParams().imu_noise_psd())
    n = 15 + 6 * 20
    A = rng.normal(size=(n, n))
    P = A @ A.T
    st = State(0.0, x0.copy(), P.copy())
    assert propagate_covariance(st, Phi, Qd)
    T = np.eye(n)
    T[:15, :15] = Phi
    ref = T @ P @ T.T
    ref[:15, :15] += Qd
    np.testing.assert_allclose(st.P, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    np.testing.assert_array_equal(st.P[15:, 15:], P[15:, 15:])


def test_the_compiled_gravity_is_the_planets_bit_for_bit():
    from estimator.propagation import j2_gravity_kernel
    from sim.planet import EARTH, MARS

    rng = np.random.default_rng(5)
    out = np.empty(3)
    for planet in (EARTH, MARS):
        GM, J2, a = planet.gravity_j2
        dirs = rng.standard_normal((500, 3))
        p = dirs / np.linalg.norm(dirs, axis=1)[:, None] * rng.uniform(0.99 * a, 1.1 * a, (500, 1))
        for q in p:
            j2_gravity_kernel(q, GM, 1.5 * J2 * GM * a**2, out)
            assert np.array_equal(out, planet.gravity(q))


def test_propagate_many_compiled_runs_equal_sample_by_sample_steps(monkeypatch):
    # with the planet's J2 field the filter runs stretches of samples in one compiled loop; its
    # state, covariance, clones and counters must be those of propagate() one sample at a time,
    # bit for bit, across scheduled clones, health checks, gradient refreshes, a bad sample
    import dataclasses

    from sim.planet import EARTH

    world = SynthWorld()
    rng = np.random.default_rng(3)
    T = 4.0
    t = np.arange(0.0, T + 1e-9, DT_IMU)
    wm, am, _, _ = world.imu(t)
    wm = wm + 1e-3 * rng.standard_normal(wm.shape)
    am = am + 1e-2 * rng.standard_normal(am.shape)
    q0, p0, v0, _, _ = world.truth(0.0)
    p0 = p0 / np.linalg.norm(p0) * (EARTH.a + 1500.0)      # over the real planet
    params = dataclasses.replace(FilterParams(), health_check_every=7, gravity_gradient_every=5)
    fast = Planet.from_object(EARTH)
    slow = Planet(fast.omega_G, EARTH.gravity, EARTH.gravity_gradient)     # no gravity_j2: Python per step
    assert fast.gravity_j2 == (EARTH.GM, EARTH.J2, EARTH.a) and slow.gravity_j2 is None
    filters = [Ekf(params, world, pl, 0.0, q0, p0, v0, P0=np.eye(15) * 1e-4) for pl in (fast, slow)]
    import estimator.propagator as PR
    runs = []
    kernel = PR.run_kernel
    monkeypatch.setattr(PR, "run_kernel", lambda *a: runs.append(kernel(*a)) or runs[-1])
    bad = t.size - 9
    am[bad, 1] = np.nan
    errors = []
    for i, ekf in enumerate(filters):
        ekf.augment(0.333)                     # a clone between samples: the run splits there
        k = 0
        for stop in (40, 41, 97, 150):
            (ekf.propagate_many if i == 0 else lambda a, b, c: [ekf.propagate(*s) for s in zip(a, b, c)])(
                t[k:stop], wm[k:stop], am[k:stop])
            k = stop
            ekf.augment(float(t[k - 1]) + 0.5 * DT_IMU)
        with pytest.raises(Exception) as err:
            (ekf.propagate_many if i == 0 else lambda a, b, c: [ekf.propagate(*s) for s in zip(a, b, c)])(
                t[k:], wm[k:], am[k:])
        errors.append((type(err.value), str(err.value)))
    a, b = (f.state for f in filters)
    assert errors[0] == errors[1] and "not finite" in errors[0][1]
    assert a.t == b.t == t[bad - 1]
    assert np.array_equal(a.x, b.x) and np.array_equal(a.P, b.P)
    assert list(a.clones) == list(b.clones) and len(a.clones) == 5
    for c in a.clones:
        assert np.array_equal(a.clones[c].q_GtoC, b.clones[c].q_GtoC)
        assert np.array_equal(a.clones[c].p_CinG, b.clones[c].p_CinG)
    assert filters[0].counts == filters[1].counts
    # the compiled runs took most steps and ended for every reason
    assert sum(r[1] for r in runs) > 0.6 * filters[0].counts["propagation_steps"]
    assert {r[2] for r in runs} == {0, 1, 3}
