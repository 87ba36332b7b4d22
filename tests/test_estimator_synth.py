"""A small closed-form world for the estimator tests, and tests of the world itself.

The trajectory is analytic: position a polynomial plus sinusoids in a local East-North-Up frame at
a site on a point-mass planet that rotates at ω_G; attitude a nadir-pointing base rotation times
``Rz(ψ(t)) Ry(θ(t)) Rx(φ(t))`` with analytic angle rates, so the body rate is exact:
``ω_B = φ' e_x + θ' Rx(φ)ᵀ e_y + ψ' (Ry(θ) Rx(φ))ᵀ e_z``. The IMU readings follow the paper's
model (section IV-B):

    ω_m = ω_B + C(q_GtoB) ω_G + b_g + n_g
    a_m = C(q_GtoB) (a − g + 2[ω_G×] v + [ω_G×]² p) + b_a + n_a

This module is imported by the other tests/test_estimator_*.py files; the tests here check that the
world is what it claims (finite differences of the closed forms).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sim.quaternion import from_rotation, product, skew, to_rotation


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


@dataclass
class SynthWorld:
    """Closed-form descent over a point-mass planet (units SI).

    Attributes mirror what the sim world provides: ``omega_G``, ``gravity``,
    ``gravity_gradient``, ``fx, fy, cx, cy, q_BtoC, p_CinB, width, height``.
    """

    omega_planet: float = 7.292e-5          # rad/s about G's z axis
    GM: float = 3.986004418e14
    radius: float = 6.371e6
    lat: float = 0.55                       # site latitude and longitude, rad
    lon: float = -1.86
    h0: float = 500.0                       # m, start altitude
    vz: float = -8.0                        # m/s
    v_e: float = 3.0                        # m/s
    v_n: float = -2.0
    sway: float = 4.0                       # m amplitude of a horizontal sway
    sway_f: float = 0.21                    # Hz
    roll_rate: float = 2 * math.pi          # rad/s spin about the optical axis (360 °/s)
    tilt: float = math.radians(8.0)         # rad, off-nadir amplitude
    tilt_f: float = 0.37                    # Hz
    fx: float = 1115.0
    fy: float = 1138.0
    cx: float = 383.5
    cy: float = 241.5
    width: int = 768
    height: int = 484
    q_BtoC: np.ndarray = field(default_factory=lambda: from_rotation(_rz(0.03) @ _rx(0.02)))
    p_CinB: np.ndarray = field(default_factory=lambda: np.array([0.10, -0.05, 0.20]))

    def __post_init__(self):
        self.omega_G = np.array([0.0, 0.0, self.omega_planet])
        up = np.array([math.cos(self.lat) * math.cos(self.lon),
                       math.cos(self.lat) * math.sin(self.lon), math.sin(self.lat)])
        east = np.array([-math.sin(self.lon), math.cos(self.lon), 0.0])
        north = np.cross(up, east)
        self.E = np.stack([east, north, up], axis=1)      # local ENU -> G
        self.site = self.radius * up
        # nadir base attitude: body x = east, body z = down (the camera looks down)
        self.R0_BtoG = np.stack([east, -north, -up], axis=1)

    # --- planet
    def gravity(self, p):
        p = np.asarray(p, dtype=float)
        r = np.linalg.norm(p)
        return -self.GM * p / r**3

    def gravity_gradient(self, p):
        p = np.asarray(p, dtype=float)
        r = np.linalg.norm(p)
        u = p / r
        return self.GM / r**3 * (3.0 * np.outer(u, u) - np.eye(3))

    # --- trajectory (local ENU position and its derivatives, in closed form)
    def _local(self, t):
        w = 2 * math.pi * self.sway_f
        A = self.sway
        x = np.array([self.v_e * t + A * math.sin(w * t), self.v_n * t + A * (1 - math.cos(w * t)),
                      self.h0 + self.vz * t])
        v = np.array([self.v_e + A * w * math.cos(w * t), self.v_n + A * w * math.sin(w * t), self.vz])
        a = np.array([-A * w * w * math.sin(w * t), A * w * w * math.cos(w * t), 0.0])
        return x, v, a

    def _angles(self, t):
        w = 2 * math.pi * self.tilt_f
        psi, dpsi = self.roll_rate * t, self.roll_rate
        th, dth = self.tilt * math.sin(w * t), self.tilt * w * math.cos(w * t)
        ph, dph = 0.6 * self.tilt * math.sin(0.7 * w * t + 0.4), 0.6 * self.tilt * 0.7 * w * math.cos(0.7 * w * t + 0.4)
        return (psi, th, ph), (dpsi, dth, dph)

    def truth(self, t):
        """``(q_GtoB, p_BinG, v_BinG, a_BinG, omega_B)`` at time t."""
        x, v, a = self._local(t)
        p = self.site + self.E @ x
        vG = self.E @ v
        aG = self.E @ a
        (psi, th, ph), (dpsi, dth, dph) = self._angles(t)
        Rx, Ry, Rz = _rx(ph), _ry(th), _rz(psi)
        R_BtoG = self.R0_BtoG @ Rz @ Ry @ Rx
        wB = dph * np.array([1.0, 0, 0]) + dth * (Rx.T @ np.array([0, 1.0, 0])) \
            + dpsi * ((Ry @ Rx).T @ np.array([0, 0, 1.0]))
        return from_rotation(R_BtoG.T), p, vG, aG, wB

    def imu_exact(self, t):
        """Noise- and bias-free ``(ω_m, a_m)`` at time t (paper IV-B model)."""
        q, p, v, a, wB = self.truth(t)
        C = to_rotation(q)
        Om = skew(self.omega_G)
        wm = wB + C @ self.omega_G
        am = C @ (a - self.gravity(p) + 2 * Om @ v + Om @ Om @ p)
        return wm, am

    def imu(self, t, rng=None, sigma_g=0.0, sigma_wg=0.0, sigma_a=0.0, sigma_wa=0.0,
            b_g0=None, b_a0=None):
        """IMU samples at times t (K,): ``wm, am`` (K, 3), and the true biases (K, 3) each.

        White noise densities σ (per √Hz) become per-sample std σ/√Δt; biases random-walk with
        std σ_w √Δt per sample.
        """
        t = np.asarray(t, dtype=float)
        K = t.shape[0]
        wm = np.empty((K, 3))
        am = np.empty((K, 3))
        for k in range(K):
            wm[k], am[k] = self.imu_exact(t[k])
        bg = np.zeros((K, 3)) + (0 if b_g0 is None else np.asarray(b_g0))
        ba = np.zeros((K, 3)) + (0 if b_a0 is None else np.asarray(b_a0))
        if rng is not None:
            dt = float(np.median(np.diff(t))) if K > 1 else 1.0
            if sigma_wg > 0:
                bg = bg + np.cumsum(np.vstack([np.zeros(3), rng.normal(0, sigma_wg * math.sqrt(dt), (K - 1, 3))]), 0)
            if sigma_wa > 0:
                ba = ba + np.cumsum(np.vstack([np.zeros(3), rng.normal(0, sigma_wa * math.sqrt(dt), (K - 1, 3))]), 0)
            wm = wm + rng.normal(0, sigma_g / math.sqrt(dt), (K, 3))
            am = am + rng.normal(0, sigma_a / math.sqrt(dt), (K, 3))
        return wm + bg, am + ba, bg, ba

    def camera_pose(self, t):
        """True ``(q_GtoC, p_CinG)``."""
        q, p, *_ = self.truth(t)
        return product(self.q_BtoC, q), p + to_rotation(q).T @ self.p_CinB

    def landmarks(self, rng, n, t_span=(0.0, 20.0), spread=90.0, relief=15.0):
        """``n`` landmarks (n, 3) in G on the ground (with relief) under the flight path."""
        ts = rng.uniform(*t_span, n)
        pts = []
        for ti in ts:
            x, _, _ = self._local(ti)
            e, nn = x[0] + rng.uniform(-spread, spread), x[1] + rng.uniform(-spread, spread)
            pts.append(self.site + self.E @ np.array([e, nn, rng.uniform(-relief, relief)]))
        return np.array(pts)

    def project(self, t, p_LinG, rng=None, sigma_px=0.0):
        """Pixels (K, 2) of landmarks seen at time t and a visibility mask (K,)."""
        q_C, p_C = self.camera_pose(t)
        pc = (np.asarray(p_LinG) - p_C) @ to_rotation(q_C).T
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = np.stack([self.fx * pc[:, 0] / pc[:, 2] + self.cx, self.fy * pc[:, 1] / pc[:, 2] + self.cy], 1)
        vis = (pc[:, 2] > 1.0) & (uv[:, 0] > 0) & (uv[:, 0] < self.width - 1) & (uv[:, 1] > 0) & (uv[:, 1] < self.height - 1)
        if rng is not None and sigma_px > 0:
            uv = uv + rng.normal(0, sigma_px, uv.shape)
        return uv, vis


# --------------------------------------------------------------------------- tests of the world


def test_body_rate_matches_finite_difference_of_attitude():
    w = SynthWorld()
    for t in (0.3, 4.1, 11.7):
        h = 1e-5
        qa, *_ = w.truth(t - h)
        qb, *_ = w.truth(t + h)
        _, _, _, _, wB = w.truth(t)
        # R_GtoB(t+h) ≈ (I − [ω_B×] 2h) R_GtoB(t−h)  ⇒  [ω_B×] ≈ −(Rb Raᵀ − I)/(2h)
        D = -(to_rotation(qb) @ to_rotation(qa).T - np.eye(3)) / (2 * h)
        D = 0.5 * (D - D.T)  # the O(h) symmetric part h[ω×]² is not the rate
        w_fd = np.array([D[2, 1], D[0, 2], D[1, 0]])
        np.testing.assert_allclose(w_fd, wB, rtol=0, atol=1e-6 * np.linalg.norm(wB))


def test_velocity_and_acceleration_match_finite_differences():
    w = SynthWorld()
    for t in (0.0, 5.5, 13.0):
        h = 1e-3
        _, pa, va, *_ = w.truth(t - h)
        _, pb, vb, *_ = w.truth(t + h)
        _, _, v, a, _ = w.truth(t)
        np.testing.assert_allclose((pb - pa) / (2 * h), v, atol=1e-4)
        np.testing.assert_allclose((vb - va) / (2 * h), a, atol=1e-4)


def test_gravity_gradient_matches_finite_difference():
    w = SynthWorld()
    p = w.site + 300.0
    G_fd = np.stack([(w.gravity(p + e) - w.gravity(p - e)) / 2 for e in np.eye(3)], axis=1)
    np.testing.assert_allclose(G_fd, w.gravity_gradient(p), rtol=1e-6, atol=1e-14)


def test_camera_looks_down_and_sees_the_landmarks():
    w = SynthWorld()
    rng = np.random.default_rng(3)
    L = w.landmarks(rng, 40, t_span=(0, 1))
    uv, vis = w.project(0.5, L)
    assert vis.sum() >= 20


# --------------------------------------------------------------------------- helpers for other tests

DT_IMU = 0.02


def boxplus(x, dx):
    """Evolving state (16,) ⊞ error (15,) in the filter's convention (q = δq ⊗ q̂)."""
    from sim.quaternion import small_angle
    y = np.array(x, dtype=float)
    y[0:4] = product(small_angle(dx[0:3]), x[0:4])
    y[4:16] += dx[3:15]
    return y


def boxminus(x1, x0):
    """Error (15,) with x1 = error ⊞ x0."""
    from sim.quaternion import quat_error_angle
    return np.r_[quat_error_angle(x1[0:4], x0[0:4]), x1[4:16] - x0[4:16]]


def true_state(world, t, b_g=(0, 0, 0), b_a=(0, 0, 0)):
    q, p, v, _, _ = world.truth(t)
    return np.r_[q, b_g, v, b_a, p]


def make_filter(world, params=None, t0=0.0, P0=None, x0=None):
    """An Ekf started at x0 (default: the truth at t0), camera and planet from the world."""
    from estimator import Ekf, FilterParams
    params = params or FilterParams()
    x0 = true_state(world, t0) if x0 is None else x0
    return Ekf(params, world, world, t0, x0[0:4], x0[13:16], x0[7:10], x0[4:7], x0[10:13], P0)


def fly_of_window(world, ekf, rng, L, steps=31, every=10, per_image=30, sigma_px=0.3):
    """Propagate ``ekf`` over ``steps`` IMU samples of ``world``, cloning every ``every``-th and
    observing up to ``per_image`` visible landmarks ``L`` there. Returns (tracks seen in every
    clone as ``OfTrack``, the last clone id, the time after the last sample)."""
    from estimator import OfTrack

    obs = {i: [] for i in range(len(L))}
    t, cid = 0.0, None
    for k in range(steps):
        w, a = world.imu_exact(t)
        ekf.propagate(t, w, a)
        if k % every == 0 and k:
            cid = ekf.augment()
            uv, vis = world.project(t, L, rng, sigma_px)
            for i in np.flatnonzero(vis)[:per_image]:
                obs[i].append((cid, tuple(uv[i])))
        t = round(t + DT_IMU, 10)
    n = (steps - 1) // every
    return [OfTrack(o) for o in obs.values() if len(o) == n], cid, t
