"""JPL quaternion algebra (Trawny & Roumeliotis, "Indirect Kalman Filter for 3D Attitude
Estimation", University of Minnesota tech. report 2005-002, 2005) as used by the paper.

Conventions (docs/design.md, docs/estimator.md):

- ``q = [qx, qy, qz, qw]`` (vector part first, scalar last), unit norm.
- Product (Trawny eq. 8): ``q ⊗ p = [qw·p_v + pw·q_v − q_v × p_v ; qw·pw − q_v·p_v]``,
  so that ``C(q ⊗ p) = C(q) C(p)``.
- ``q_AtoB`` rotates frame A into frame B: ``C(q_AtoB) = R_AtoB`` maps A-vectors into B,
  ``C(q) = (2qw² − 1) I − 2 qw [q_v×] + 2 q_v q_vᵀ`` (Trawny eq. 78).
- Kinematics ``q̇ = ½ Ω(ω) q`` with ``Ω(ω) = [[−[ω×], ω], [−ωᵀ, 0]]``; note that
  ``Ω(ω) q = [ω; 0] ⊗ q``, so every integrator built from Ω is a left quaternion product.
- Small-angle error ``q = δq ⊗ q̂``, ``δq ≈ [½δθ; 1]``, ``C(q) ≈ (I − [δθ×]) C(q̂)``.

The scalar kernels (``qmul_kernel``, ``quat_to_rot_kernel``, ...) are ``numba.njit(cache=True)`` functions on
float64 1-D arrays, usable inside other kernels; the public functions accept array-likes.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "skew",
    "quat_multiply",
    "quat_inverse",
    "quat_normalize",
    "quat_to_rot",
    "rot_to_quat",
    "small_angle_quat",
    "quat_error_angle",
    "omega_matrix",
    "integrate_trawny",
    "axis_angle_quat",
]


# ----------------------------------------------------------------------------- numba kernels


@njit(cache=True)
def skew_kernel(w):
    S = np.zeros((3, 3))
    S[0, 1] = -w[2]
    S[0, 2] = w[1]
    S[1, 0] = w[2]
    S[1, 2] = -w[0]
    S[2, 0] = -w[1]
    S[2, 1] = w[0]
    return S


@njit(cache=True)
def qmul_kernel(q, p):
    """JPL product q ⊗ p (Trawny eq. 8)."""
    out = np.empty(4)
    qx, qy, qz, qw = q[0], q[1], q[2], q[3]
    px, py, pz, pw = p[0], p[1], p[2], p[3]
    # q_v × p_v
    cx = qy * pz - qz * py
    cy = qz * px - qx * pz
    cz = qx * py - qy * px
    out[0] = qw * px + pw * qx - cx
    out[1] = qw * py + pw * qy - cy
    out[2] = qw * pz + pw * qz - cz
    out[3] = qw * pw - (qx * px + qy * py + qz * pz)
    return out


@njit(cache=True)
def qnormalize_kernel(q):
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    out = q / n
    # a unique sign keeps logs and comparisons tidy; q and -q are the same rotation
    if out[3] < 0.0:
        out = -out
    return out


@njit(cache=True)
def quat_to_rot_kernel(q):
    """C(q) of Trawny eq. 78: the matrix that maps A-vectors to B-vectors for q = q_AtoB."""
    x, y, z, w = q[0], q[1], q[2], q[3]
    C = np.empty((3, 3))
    C[0, 0] = w * w + x * x - y * y - z * z
    C[0, 1] = 2.0 * (x * y + z * w)
    C[0, 2] = 2.0 * (x * z - y * w)
    C[1, 0] = 2.0 * (x * y - z * w)
    C[1, 1] = w * w - x * x + y * y - z * z
    C[1, 2] = 2.0 * (y * z + x * w)
    C[2, 0] = 2.0 * (x * z + y * w)
    C[2, 1] = 2.0 * (y * z - x * w)
    C[2, 2] = w * w - x * x - y * y + z * z
    return C


@njit(cache=True)
def small_angle_quat_kernel(dtheta):
    """δq = [½δθ; 1] normalized (the update's quaternion correction, Trawny eq. 155)."""
    q = np.empty(4)
    q[0] = 0.5 * dtheta[0]
    q[1] = 0.5 * dtheta[1]
    q[2] = 0.5 * dtheta[2]
    q[3] = 1.0
    return q / math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + 1.0)


@njit(cache=True)
def trawny_step_kernel(q, w0, w1, dt):
    """One step of Trawny's first-order integrator with the commutator (coning) term.

    ``q_{k+1} = (exp(½Ω(ω̄)Δt) + Δt²/48 (Ω(ω₁)Ω(ω₀) − Ω(ω₀)Ω(ω₁))) q_k``, ``ω̄ = (ω₀+ω₁)/2``
    (Trawny & Roumeliotis 2005, eq. 130; exact to third order for a linearly varying rate, by
    the Magnus expansion). Both terms are left products: ``exp(½Ω(ω̄)Δt) q = e ⊗ q`` with
    ``e = [sin(|ω̄|Δt/2) ω̄/|ω̄|; cos(|ω̄|Δt/2)]``, and the commutator equals
    ``[2 ω₀ × ω₁; 0] ⊗ q`` in JPL algebra, so it adds ``Δt²/24 [ω₀ × ω₁; 0]`` to ``e``.
    """
    wb0 = 0.5 * (w0[0] + w1[0])
    wb1 = 0.5 * (w0[1] + w1[1])
    wb2 = 0.5 * (w0[2] + w1[2])
    nw = math.sqrt(wb0 * wb0 + wb1 * wb1 + wb2 * wb2)
    half = 0.5 * nw * dt
    e = np.empty(4)
    if nw > 1e-12:
        s = math.sin(half) / nw
    else:
        # sin(x)/|w| -> dt/2 · (1 - x²/6) for tiny rotations; avoids 0/0
        s = 0.5 * dt * (1.0 - half * half / 6.0)
    e[0] = s * wb0
    e[1] = s * wb1
    e[2] = s * wb2
    e[3] = math.cos(half)
    k = dt * dt / 24.0
    e[0] += k * (w0[1] * w1[2] - w0[2] * w1[1])
    e[1] += k * (w0[2] * w1[0] - w0[0] * w1[2])
    e[2] += k * (w0[0] * w1[1] - w0[1] * w1[0])
    return qnormalize_kernel(qmul_kernel(e, q))


# ----------------------------------------------------------------------------- public API


def _vec(a, n: int, name: str) -> np.ndarray:
    v = np.asarray(a, dtype=np.float64).reshape(-1)
    if v.shape != (n,):
        raise ValueError(f"{name} must have {n} elements, got shape {np.shape(a)}")
    return v


def skew(w) -> np.ndarray:
    """Skew-symmetric matrix ``[w×]`` (3, 3) with ``[w×] b = w × b``."""
    return skew_kernel(_vec(w, 3, "w"))


def quat_multiply(q, p) -> np.ndarray:
    """JPL product ``q ⊗ p`` (4,) (Trawny eq. 8); ``C(q ⊗ p) = C(q) C(p)``. Not normalized."""
    return qmul_kernel(_vec(q, 4, "q"), _vec(p, 4, "p"))


def quat_inverse(q) -> np.ndarray:
    """Inverse of a unit quaternion, ``[−q_v; qw]`` (4,)."""
    q = _vec(q, 4, "q")
    return np.array([-q[0], -q[1], -q[2], q[3]])


def quat_normalize(q) -> np.ndarray:
    """Unit quaternion with a non-negative scalar part (q and −q are the same rotation)."""
    return qnormalize_kernel(_vec(q, 4, "q"))


def quat_to_rot(q) -> np.ndarray:
    """Rotation matrix ``C(q)`` (3, 3) of Trawny eq. 78; for ``q_AtoB`` it maps A-vectors to B."""
    return quat_to_rot_kernel(_vec(q, 4, "q"))


def rot_to_quat(R) -> np.ndarray:
    """JPL quaternion ``q`` (4,) with ``C(q) = R`` (Shepperd's method, largest pivot).

    Parameters
    ----------
    R : (3, 3) array_like
        Proper rotation matrix, e.g. ``R_GtoB``; returns ``q_GtoB``.
    """
    C = np.asarray(R, dtype=np.float64).reshape(3, 3)
    tr = C[0, 0] + C[1, 1] + C[2, 2]
    # From C(q): tr = 4qw² − 1, C − Cᵀ = −4 qw [q_v×], C + Cᵀ = 2(2qw²−1)I + 4 q_v q_vᵀ.
    cands = np.array([1 + 2 * C[0, 0] - tr, 1 + 2 * C[1, 1] - tr, 1 + 2 * C[2, 2] - tr, 1 + tr])
    i = int(np.argmax(cands))
    q = np.empty(4)
    s = 2.0 * math.sqrt(max(cands[i], 0.0))  # = 4|q_i|
    if i == 3:
        q[3] = s / 4
        q[0] = (C[1, 2] - C[2, 1]) / s
        q[1] = (C[2, 0] - C[0, 2]) / s
        q[2] = (C[0, 1] - C[1, 0]) / s
    elif i == 0:
        q[0] = s / 4
        q[3] = (C[1, 2] - C[2, 1]) / s
        q[1] = (C[0, 1] + C[1, 0]) / s
        q[2] = (C[0, 2] + C[2, 0]) / s
    elif i == 1:
        q[1] = s / 4
        q[3] = (C[2, 0] - C[0, 2]) / s
        q[0] = (C[0, 1] + C[1, 0]) / s
        q[2] = (C[1, 2] + C[2, 1]) / s
    else:
        q[2] = s / 4
        q[3] = (C[0, 1] - C[1, 0]) / s
        q[0] = (C[0, 2] + C[2, 0]) / s
        q[1] = (C[1, 2] + C[2, 1]) / s
    return qnormalize_kernel(q)


def axis_angle_quat(axis, angle: float) -> np.ndarray:
    """``[sin(θ/2) n; cos(θ/2)]``: ``C`` of it is ``cosθ I − sinθ [n×] + (1−cosθ) n nᵀ``, i.e. the
    frame rotated by +θ about ``n`` (a vector fixed in space is seen rotated by −θ)."""
    n = _vec(axis, 3, "axis")
    n = n / np.linalg.norm(n)
    return quat_normalize(np.concatenate([math.sin(angle / 2) * n, [math.cos(angle / 2)]]))


def small_angle_quat(dtheta) -> np.ndarray:
    """Error quaternion ``δq = [½δθ; 1]`` normalized (paper eq. 3), (4,)."""
    return small_angle_quat_kernel(_vec(dtheta, 3, "dtheta"))


def quat_error_angle(q_true, q_est) -> np.ndarray:
    """Attitude error ``δθ = 2·vec(q_true ⊗ q̂⁻¹)`` (3,) in rad, sign-aligned (scalar part ≥ 0).

    With ``q_true = δq ⊗ q̂`` this is the filter's error-state convention (paper eq. 3), so it is
    the attitude block of the true error used for NEES.
    """
    dq = qmul_kernel(_vec(q_true, 4, "q_true"), quat_inverse(q_est))
    if dq[3] < 0:
        dq = -dq
    return 2.0 * dq[:3]


def omega_matrix(w) -> np.ndarray:
    """``Ω(ω)`` (4, 4) of the paper's eq. 6 with the sign fixed: ``[[−[ω×], ω], [−ωᵀ, 0]]``."""
    w = _vec(w, 3, "w")
    O = np.zeros((4, 4))
    O[:3, :3] = -skew_kernel(w)
    O[:3, 3] = w
    O[3, :3] = -w
    return O


def integrate_trawny(q, w0, w1, dt: float) -> np.ndarray:
    """Propagate a JPL quaternion over ``dt`` with rates ``w0`` → ``w1`` (linear in between).

    Trawny & Roumeliotis 2005 eq. 130 (first-order integrator with the commutator term).

    Parameters
    ----------
    q : (4,) quaternion ``q_GtoB`` at the start.
    w0, w1 : (3,) rate of B with respect to G, in B (rad/s), at the start and at the end.
    dt : step (s).

    Returns
    -------
    (4,) unit quaternion at the end of the step.
    """
    return trawny_step_kernel(_vec(q, 4, "q"), _vec(w0, 3, "w0"), _vec(w1, 3, "w1"), float(dt))
