"""IMU propagation of the evolving state and its covariance (paper section IV-B, eqs. 6–11).

One IMU interval ``[t_k, t_k + T]`` with readings ``(ω_m, a_m)`` at both ends, linearly
interpolated in between:

- **Estimate (eq. 7).** The quaternion ``q_GtoB`` by Trawny's closed-form integrator with the
  commutator term, driven by ``ω̂ = ω_m − b̂_g − C(q̂) ω_G``; velocity and position by classical
  RK4 of ``v̇ = Cᵀ â − 2[ω_G×] v − [ω_G×]² p + g(p)``, ``ṗ = v`` with ``â = a_m − b̂_a``, the
  rotation at the RK4 stage times taken from the same closed-form integrator (half and full
  step). The specific force ``f = Cᵀ â`` is interpolated linearly *in G* between the two
  samples (a body-frame interpolation under a 360 °/s roll cuts the chord of a 7.2° arc every
  step and biases the velocity by mm/s per second). Gravity is evaluated once per step by the caller's callables, and inside the step as
  ``g(p) ≈ g(p_k) + G_g (p − p_k)``: the neglected second-order term is ~3g/r²·|Δp|² ≈ 1e-11 m/s²
  for a 2 m step near a planet, far below any IMU noise.
- **Transition matrix (eq. 11)** ``Φ̇ = F_E Φ``, ``Φ(t_k) = I`` by RK4 with ``F_E`` (eq. 8,
  docs/estimator.md) evaluated along the propagated estimate at the stage times; the ṽ and p̃
  rows by the same RK4 as the estimate, linearized, with the specific-force error interpolated
  in G like the specific force (so Φ is the derivative of the propagated estimate to ~1e-6).
- **Covariance (eq. 10).** ``P_EE ← Φ P_EE Φᵀ + Q_d``, where ``Q_d`` is RK4 of the Lyapunov
  equation ``Q̇ = F_E Q + Q F_Eᵀ + G_E Q_IMU G_Eᵀ`` from ``Q(t_k) = 0``: for the linear eq. 10 this
  is the same solution as integrating from ``P_EE`` (superposition) and it keeps ``P_EE`` a sum
  of positive semidefinite terms. ``G_E Q_IMU G_Eᵀ = diag(σ_g² I, σ_wg² I, σ_a² I, σ_wa² I, 0)``
  exactly, because ``Ĉᵀ σ_a² I Ĉ = σ_a² I``.
- **Cross terms (eq. 9)** ``P_EC ← Φ P_EC``, ``P_CC`` unchanged.

Everything is one ``numba.njit(cache=True)`` call per IMU interval; ``F_E`` products use its
block sparsity (a third of the dense work).

Evolving-state vector layout ``x`` (16,): ``[q_GtoB (4), b_g (3), v_BinG (3), b_a (3), p_BinG (3)]``;
error state (15,): ``[δθ, b̃_g, ṽ, b̃_a, p̃]``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sim.quaternion import quat_to_rot_kernel, skew_kernel, trawny_step_kernel

__all__ = ["propagate_step", "propagate_state"]

# slices of the evolving-state vector (16,) and of the error state (15,)
IQ, IBG, IV, IBA, IP = slice(0, 4), slice(4, 7), slice(7, 10), slice(10, 13), slice(13, 16)
ETH, EBG, EV, EBA, EP = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 15)


@njit(cache=True)
def _lc1(a, x, b, y):
    """a·x + b·y for 1-D arrays (explicit loops compile faster than numba array expressions)."""
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        out[i] = a * x[i] + b * y[i]
    return out


@njit(cache=True)
def _lc2(a, X, b, Y):
    """a·X + b·Y for 2-D arrays."""
    out = np.empty(X.shape)
    for i in range(X.shape[0]):
        for j in range(X.shape[1]):
            out[i, j] = a * X[i, j] + b * Y[i, j]
    return out


@njit(cache=True)
def _mm(A, B, sign):
    """sign · A B for small 2-D arrays (no BLAS call)."""
    out = np.zeros((A.shape[0], B.shape[1]))
    for i in range(A.shape[0]):
        for l in range(A.shape[1]):
            f = sign * A[i, l]
            for j in range(B.shape[1]):
                out[i, j] += f * B[l, j]
    return out


@njit(cache=True)
def _tr(A):
    out = np.empty((A.shape[1], A.shape[0]))
    for i in range(A.shape[0]):
        for j in range(A.shape[1]):
            out[j, i] = A[i, j]
    return out


@njit(cache=True)
def _rk4c(y0, h, k1, k2, k3, k4):
    """y0 + h/6 (k1 + 2 k2 + 2 k3 + k4) for 1-D arrays."""
    out = np.empty(y0.shape[0])
    for i in range(y0.shape[0]):
        out[i] = y0[i] + (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return out


@njit(cache=True)
def _mv(A, x):
    out = np.empty(3)
    for i in range(3):
        out[i] = A[i, 0] * x[0] + A[i, 1] * x[1] + A[i, 2] * x[2]
    return out


@njit(cache=True)
def _vdot(f, v, p, Om, Om2, g0, Gg, p0):
    """v̇ of eq. 7: f − 2[ω_G×]v − [ω_G×]²p + g(p), f = Cᵀâ the specific force in G, with g
    linearized around p0."""
    out = np.empty(3)
    for i in range(3):
        s = 0.0
        for j in range(3):
            s += -2.0 * Om[i, j] * v[j] - Om2[i, j] * p[j] + Gg[i, j] * (p[j] - p0[j])
        out[i] = s + f[i] + g0[i]
    return out


@njit(cache=True)
def _fmul(W, Avth, Ct, Om, Avp, M, out):
    """out = F_E M for M (15, k), using the block structure of F_E (eq. 8):

    F_E = [ W     −I   0       0     0
            0      0   0       0     0
            Avth   0  −2[ω_G×] −Cᵀ   Avp
            0      0   0       0     0
            0      0   I       0     0 ]

    with W = −[(ω_m − b̂_g)×], Avth = −Cᵀ[â×], Avp = G_g − [ω_G×]².
    """
    k = M.shape[1]
    for j in range(k):
        for i in range(3):
            s = -M[3 + i, j]
            for l in range(3):
                s += W[i, l] * M[l, j]
            out[i, j] = s
            out[3 + i, j] = 0.0
            s2 = 0.0
            for l in range(3):
                s2 += (Avth[i, l] * M[l, j] - 2.0 * Om[i, l] * M[6 + l, j]
                       - Ct[i, l] * M[9 + l, j] + Avp[i, l] * M[12 + l, j])
            out[6 + i, j] = s2
            out[9 + i, j] = 0.0
            out[12 + i, j] = M[6 + i, j]


@njit(cache=True)
def _theta_rate(W, Y):
    """d/dt of Y = [Φ_θθ, Φ_θbg] (3, 6): W Y + [0, −I]."""
    out = np.empty((3, 6))
    for i in range(3):
        for j in range(6):
            out[i, j] = W[i, 0] * Y[0, j] + W[i, 1] * Y[1, j] + W[i, 2] * Y[2, j]
        out[i, 3 + i] -= 1.0
    return out


@njit(cache=True)
def _vp_rate(Y, D, Om, Avp):
    """d/dt of the (ṽ, p̃) rows Y (6, 15): ṽ̇ = δf − 2[ω_G×]ṽ + (G_g − [ω_G×]²)p̃, p̃̇ = ṽ."""
    out = np.empty((6, 15))
    for j in range(15):
        for i in range(3):
            s = D[i, j]
            for l in range(3):
                s += -2.0 * Om[i, l] * Y[l, j] + Avp[i, l] * Y[3 + l, j]
            out[i, j] = s
            out[3 + i, j] = Y[i, j]
    return out


@njit(cache=True)
def _lyap(W, Avth, Ct, Om, Avp, Q, qdiag, tmp, out):
    """out = F Q + (F Q)ᵀ + diag(qdiag) (right side of the Lyapunov equation, eq. 10)."""
    _fmul(W, Avth, Ct, Om, Avp, Q, tmp)
    for i in range(15):
        for j in range(15):
            out[i, j] = tmp[i, j] + tmp[j, i]
        out[i, i] += qdiag[i]


@njit(cache=True)
def step_kernel(x, w0, a0, w1, a1, dt, omega_G, g0, Gg, psd, x_out, Phi, Qd):
    """Propagate the estimate x (16,) over dt and compute Φ (15, 15) and Q_d (15, 15).

    Returns False if the propagated estimate is not finite."""
    q0 = x[0:4].copy()
    bg = x[4:7]
    v0 = x[7:10].copy()
    ba = x[10:13]
    p0 = x[13:16].copy()
    Om = skew_kernel(omega_G)
    Om2 = _mm(Om, Om, 1.0)

    # --- quaternion: ω̂ = ω_m − b̂_g − C(q̂) ω_G at both ends. C at the end is not known before the
    # step, so a first pass predicts q_{k+1} with C(q_k) and a second pass uses C(q_{k+1}).
    C0 = quat_to_rot_kernel(q0)
    cw0 = _mv(C0, omega_G)
    wb0 = _lc1(1.0, w0, -1.0, bg)
    wb1 = _lc1(1.0, w1, -1.0, bg)
    wh0 = _lc1(1.0, wb0, -1.0, cw0)
    wh1 = _lc1(1.0, wb1, -1.0, cw0)
    q1 = trawny_step_kernel(q0, wh0, wh1, dt)
    C1 = quat_to_rot_kernel(q1)
    wh1 = _lc1(1.0, wb1, -1.0, _mv(C1, omega_G))
    q1 = trawny_step_kernel(q0, wh0, wh1, dt)
    C1 = quat_to_rot_kernel(q1)
    whm = _lc1(0.5, wh0, 0.5, wh1)
    qm = trawny_step_kernel(q0, wh0, whm, 0.5 * dt)
    Cm = quat_to_rot_kernel(qm)

    # --- velocity and position: RK4 of eq. 7. The specific force is interpolated in G, not in B:
    # f_G = Cᵀâ is smooth (translational dynamics), while â in B spins with the body; at 360 °/s
    # and 50 Hz a linear interpolation in B cuts the chord of a 7.2° arc and loses ~(ωT)²/12 of
    # the rotating component every step (4e-3 m/s² of bias in the reference scenario).
    ah0 = _lc1(1.0, a0, -1.0, ba)
    ah1 = _lc1(1.0, a1, -1.0, ba)
    C0t = _tr(C0)
    Cmt = _tr(Cm)
    C1t = _tr(C1)
    f0 = _mv(C0t, ah0)
    f1 = _mv(C1t, ah1)
    fm = _lc1(0.5, f0, 0.5, f1)
    h = dt
    k1v = _vdot(f0, v0, p0, Om, Om2, g0, Gg, p0)
    k1p = v0
    v_ = _lc1(1.0, v0, 0.5 * h, k1v)
    p_ = _lc1(1.0, p0, 0.5 * h, k1p)
    k2v = _vdot(fm, v_, p_, Om, Om2, g0, Gg, p0)
    k2p = v_
    v_ = _lc1(1.0, v0, 0.5 * h, k2v)
    p_ = _lc1(1.0, p0, 0.5 * h, k2p)
    k3v = _vdot(fm, v_, p_, Om, Om2, g0, Gg, p0)
    k3p = v_
    v_ = _lc1(1.0, v0, h, k3v)
    p_ = _lc1(1.0, p0, h, k3p)
    k4v = _vdot(f1, v_, p_, Om, Om2, g0, Gg, p0)
    k4p = v_
    v1 = _rk4c(v0, h, k1v, k2v, k3v, k4v)
    p1 = _rk4c(p0, h, k1p, k2p, k3p, k4p)

    for i in range(3):
        x_out[i] = q1[i]
        x_out[4 + i] = bg[i]
        x_out[7 + i] = v1[i]
        x_out[10 + i] = ba[i]
        x_out[13 + i] = p1[i]
    x_out[3] = q1[3]

    # --- F_E at the three stage times (eq. 8); ω_m − b̂_g linearly interpolated like the readings
    wbm = _lc1(0.5, wb0, 0.5, wb1)
    W0 = skew_kernel(_lc1(-1.0, wb0, 0.0, wb0))
    Wm = skew_kernel(_lc1(-1.0, wbm, 0.0, wbm))
    W1 = skew_kernel(_lc1(-1.0, wb1, 0.0, wb1))
    # ∂f/∂δθ = −Cᵀ[â×] = −[f×]Cᵀ; at mid-step with the G-frame interpolation of f, and
    # ∂f/∂b̃_a = −(C0ᵀ + C1ᵀ)/2 there (the linearization of the discrete model used above)
    A0 = _mm(skew_kernel(f0), C0t, -1.0)
    Am = _mm(skew_kernel(fm), Cmt, -1.0)
    A1 = _mm(skew_kernel(f1), C1t, -1.0)
    Cbt = _lc2(0.5, C0t, 0.5, C1t)
    Avp = _lc2(1.0, Gg, -1.0, Om2)

    # Φ by RK4 of eq. 11. The attitude rows only involve [δθ, b̃_g] (δθ̇ = W δθ − b̃_g), the bias
    # rows are the identity, so RK4 runs on the 3×6 block Y = [Φ_θθ, Φ_θbg] here; the ṽ and p̃
    # rows follow below.
    Y0 = np.zeros((3, 6))
    for i in range(3):
        Y0[i, i] = 1.0
    K1 = _theta_rate(W0, Y0)
    K2 = _theta_rate(Wm, _lc2(1.0, Y0, 0.5 * h, K1))
    K3 = _theta_rate(Wm, _lc2(1.0, Y0, 0.5 * h, K2))
    K4 = _theta_rate(W1, _lc2(1.0, Y0, h, K3))
    for i in range(15):
        for j in range(15):
            Phi[i, j] = 0.0
    for i in range(3):
        for j in range(6):
            Phi[i, j] = Y0[i, j] + (h / 6.0) * (K1[i, j] + 2.0 * K2[i, j] + 2.0 * K3[i, j] + K4[i, j])
    for i in range(3, 6):
        Phi[i, i] = 1.0
    for i in range(9, 12):
        Phi[i, i] = 1.0
    k1 = np.empty((15, 15))
    k2 = np.empty((15, 15))
    k3 = np.empty((15, 15))
    k4 = np.empty((15, 15))

    # Velocity and position rows: the same RK4 as the estimate, linearized, with the specific
    # force error interpolated in G like the specific force itself: δf(t_k) = D0 δx,
    # δf(t_k+T) = D1 δx, δf(mid) = (D0 + D1)/2, where δθ(t_k+T) = Φ_θ δx from the rows above.
    # (RK4 of eq. 11 with F at mid-step would instead use δθ at mid-step, which differs from the
    # interpolated one at first order in ωT for the gyro-bias column: 3 % of Φ_v,bg at 360 °/s.)
    D0 = np.zeros((3, 15))
    D1 = np.zeros((3, 15))
    S0 = A0                       # −[f0×] C0ᵀ
    S1 = A1                       # −[f1×] C1ᵀ
    for i in range(3):
        for j in range(3):
            D0[i, j] = S0[i, j]
            D0[i, 9 + j] = -C0t[i, j]
            D1[i, 9 + j] = -C1t[i, j]
        for j in range(15):
            acc = 0.0
            for l in range(3):
                acc += S1[i, l] * Phi[l, j]
            D1[i, j] += acc
    Z0 = np.zeros((6, 15))
    for i in range(3):
        Z0[i, 6 + i] = 1.0
        Z0[3 + i, 12 + i] = 1.0
    Dm = _lc2(0.5, D0, 0.5, D1)
    L1 = _vp_rate(Z0, D0, Om, Avp)
    L2 = _vp_rate(_lc2(1.0, Z0, 0.5 * h, L1), Dm, Om, Avp)
    L3 = _vp_rate(_lc2(1.0, Z0, 0.5 * h, L2), Dm, Om, Avp)
    L4 = _vp_rate(_lc2(1.0, Z0, h, L3), D1, Om, Avp)
    for i in range(3):
        for j in range(15):
            Phi[6 + i, j] = Z0[i, j] + (h / 6.0) * (L1[i, j] + 2.0 * L2[i, j] + 2.0 * L3[i, j] + L4[i, j])
            Phi[12 + i, j] = Z0[3 + i, j] + (h / 6.0) * (L1[3 + i, j] + 2.0 * L2[3 + i, j] + 2.0 * L3[3 + i, j] + L4[3 + i, j])

    # Q_d by RK4 of the Lyapunov equation (eq. 10) from zero
    qdiag = np.zeros(15)
    for i in range(3):
        qdiag[i] = psd[0]
        qdiag[3 + i] = psd[1]
        qdiag[6 + i] = psd[2]
        qdiag[9 + i] = psd[3]
    tmp = np.empty((15, 15))
    for i in range(15):
        for j in range(15):
            k1[i, j] = 0.0
        k1[i, i] = qdiag[i]
    Y = _lc2(0.5 * h, k1, 0.0, k1)
    _lyap(Wm, Am, Cbt, Om, Avp, Y, qdiag, tmp, k2)
    Y = _lc2(0.5 * h, k2, 0.0, k2)
    _lyap(Wm, Am, Cbt, Om, Avp, Y, qdiag, tmp, k3)
    Y = _lc2(h, k3, 0.0, k3)
    _lyap(W1, A1, C1t, Om, Avp, Y, qdiag, tmp, k4)
    for i in range(15):
        for j in range(15):
            Qd[i, j] = (h / 6.0) * (k1[i, j] + 2.0 * k2[i, j] + 2.0 * k3[i, j] + k4[i, j])
    # exact symmetry (RK4 of a symmetric equation is symmetric up to round-off)
    for i in range(15):
        for j in range(i + 1, 15):
            s = 0.5 * (Qd[i, j] + Qd[j, i])
            Qd[i, j] = s
            Qd[j, i] = s
    for i in range(16):
        if not math.isfinite(x_out[i]):
            return False
    return True


@njit(cache=True)
def cov_kernel(P, Phi, Qd):
    """Eq. 9: P_EE ← Φ P_EE Φᵀ + Q_d, P_EC ← Φ P_EC, P_CE = P_ECᵀ, P_CC unchanged (in place).

    Returns False if the new P_EE has a non-finite or non-positive diagonal element.
    """
    n = P.shape[0]
    # Φ has identity rows for b_g and b_a and zero blocks elsewhere; dense loops are still cheap
    # (15·15·n multiply-adds) and keep this kernel independent of F's structure.
    # Φ's structure (see step_kernel): θ rows only have [δθ, b̃_g] columns, the bias rows are
    # the identity, the ṽ and p̃ rows are full. Loop order i, l, j keeps the inner loop contiguous.
    T = np.zeros((15, n))
    for i in range(15):
        if (3 <= i < 6) or (9 <= i < 12):
            for j in range(n):
                T[i, j] = P[i, j]
            continue
        l1 = 6 if i < 3 else 15
        for l in range(l1):
            f = Phi[i, l]
            if f != 0.0:
                for j in range(n):
                    T[i, j] += f * P[l, j]
    # P_EE = (Φ P_EE) Φᵀ + Q_d, symmetrized
    for i in range(15):
        for j in range(i, 15):
            s = 0.0
            for l in range(15):
                s += T[i, l] * Phi[j, l]
            s2 = 0.0
            for l in range(15):
                s2 += T[j, l] * Phi[i, l]
            v = 0.5 * (s + s2) + Qd[i, j]
            P[i, j] = v
            P[j, i] = v
    for i in range(15):
        for j in range(15, n):
            P[i, j] = T[i, j]
            P[j, i] = T[i, j]
    ok = True
    for i in range(15):
        d = P[i, i]
        if not (d > 0.0) or not math.isfinite(d):
            ok = False
    return ok


def propagate_state(x, w0, a0, w1, a1, dt: float, omega_G, gravity, gravity_gradient=None):
    """Propagate the evolving-state estimate over one IMU interval (eq. 7), without covariance.

    Parameters
    ----------
    x : (16,) ``[q_GtoB, b_g, v_BinG, b_a, p_BinG]`` at ``t_k``.
    w0, a0, w1, a1 : (3,) gyro (rad/s) and accelerometer (m/s²) readings at ``t_k`` and
        ``t_k + dt``.
    dt : interval, s.
    omega_G : (3,) planet rate in G, rad/s.
    gravity, gravity_gradient : callables ``p_inG -> (3,)`` and ``p_inG -> (3, 3)`` (or None).

    Returns
    -------
    (16,) state at ``t_k + dt``.
    """
    return propagate_step(x, w0, a0, w1, a1, dt, omega_G, gravity, gravity_gradient, np.zeros(4))[0]


def propagate_step(x, w0, a0, w1, a1, dt: float, omega_G, gravity, gravity_gradient, psd):
    """One IMU interval: the new estimate, Φ(t_k + T, t_k) (eq. 11) and Q_d (eq. 10).

    Parameters as :func:`propagate_state`, plus ``psd`` (4,) ``[σ_g², σ_wg², σ_a², σ_wa²]``
    (continuous-time noise densities squared).

    Returns
    -------
    x1 : (16,) propagated state.
    Phi : (15, 15) transition matrix of the error state.
    Qd : (15, 15) discrete process-noise covariance.
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    p0 = x[13:16]
    g0 = np.asarray(gravity(p0.copy()), dtype=np.float64).reshape(3)
    Gg = (np.zeros((3, 3)) if gravity_gradient is None
          else np.ascontiguousarray(gravity_gradient(p0.copy()), dtype=np.float64).reshape(3, 3))
    x1 = np.empty(16)
    Phi = np.empty((15, 15))
    Qd = np.empty((15, 15))
    step_kernel(x, np.asarray(w0, float), np.asarray(a0, float), np.asarray(w1, float),
                 np.asarray(a1, float), float(dt), np.asarray(omega_G, float), g0, Gg,
                 np.asarray(psd, float), x1, Phi, Qd)
    return x1, Phi, Qd


@njit(cache=True)
def j2_gravity_kernel(p, GM, k, out):
    """Point-mass + J2 gravity at ``p`` (3,) into ``out`` (3,), m/s²: :meth:`sim.planet.Planet.gravity`
    term for term (its one-point form), so bit for bit the same value; ``k = 1.5 J2 GM a²``."""
    x, y, z = p[0], p[1], p[2]
    r2 = x * x + y * y + z * z
    r = math.sqrt(r2)
    c = 1.0 - 5.0 * (z * z) / r2
    d = (r2 * r2) * r
    zz = 2.0 * z
    out[0] = -GM * x / (r2 * r) - k * (c * x + zz * 0.0) / d
    out[1] = -GM * y / (r2 * r) - k * (c * y + zz * 0.0) / d
    out[2] = -GM * z / (r2 * r) - k * (c * z + zz * 1.0) / d


@njit(cache=True)
def run_kernel(x, P, seg_t, seg_w, seg_a, last_t, ts, ws, as_, n, time_eps, max_gap, omega_G, GM, k, Gg,
               psd, checks_left, x_new, Phi, Qd, g0):
    """Up to ``n`` IMU samples ``(ts, ws, as_)`` (the samples after the segment start ``seg_*``;
    ``last_t`` the last sample's time) in one compiled loop: per sample what
    :meth:`estimator.propagator.Propagator._step_to` does (gravity :func:`j2_gravity_kernel`,
    :func:`step_kernel`, :func:`cov_kernel`), bit for bit.

    Returns ``(done, steps, status)``: samples consumed, steps taken (intervals above
    ``time_eps``); status 0 = all ``n``; 1 = the last step's covariance needs the health check
    (a bad diagonal, or the ``checks_left``-th step); 2 = sample ``done`` gave a non-finite
    estimate (not applied; ``g0`` holds its gravity); 3 = sample ``done`` is not finite, not after
    the previous one or beyond ``max_gap`` (not consumed: the caller's checked path reports it).
    """
    t0 = seg_t
    tp = last_t
    steps = 0
    for i in range(n):
        t1 = ts[i]
        # one sum is NaN/inf if any term is
        if not (math.isfinite(t1 + ws[i, 0] + ws[i, 1] + ws[i, 2] + as_[i, 0] + as_[i, 1] + as_[i, 2])
                and t1 > tp and t1 - tp <= max_gap):
            return i, steps, 3
        tp = t1
        dt = t1 - t0
        if dt > time_eps:
            j2_gravity_kernel(x[13:16], GM, k, g0)
            w0 = seg_w if i == 0 else ws[i - 1]
            a0 = seg_a if i == 0 else as_[i - 1]
            if not step_kernel(x, w0, a0, ws[i], as_[i], dt, omega_G, g0, Gg, psd, x_new, Phi, Qd):
                return i, steps, 2
            x[:] = x_new
            ok = cov_kernel(P, Phi, Qd)
            steps += 1
            if not ok or steps >= checks_left:
                return i + 1, steps, 1
        t0 = t1
    return n, steps, 0
