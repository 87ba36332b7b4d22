"""JPL quaternion algebra (Trawny & Roumeliotis, "Indirect Kalman Filter for 3D Attitude
Estimation", University of Minnesota tech. report 2005-002, 2005; the paper's convention).

``q = [qx, qy, qz, qw]`` (vector part first, scalar last). ``q_AtoB`` rotates frame A to frame B:
the vector ``v`` expressed in A is ``C(q_AtoB) @ v`` in B, with (Trawny eq. 78)

    C(q) = (2 qw^2 - 1) I - 2 qw [q_v x] + 2 q_v q_v^T.

Products (Trawny eq. 8) ``q (x) p = [qw p_v + pw q_v - q_v x p_v ; qw pw - q_v . p_v]`` compose
like the matrices: ``C(q (x) p) = C(q) C(p)``, so ``q_AtoC = q_BtoC (x) q_AtoB``.
Kinematics: ``dq/dt = 1/2 Omega(w) q``, ``Omega(w) = [[-[w x], w], [-w^T, 0]]``, with ``w`` the
angular velocity of B relative to A, expressed in B; ``Omega(w) q = [w; 0] (x) q``, so every
integrator built from Omega is a left product. Small-angle error ``q = dq (x) q_hat``,
``dq ~ [dtheta/2, 1]``, ``C(q) ~ (I - [dtheta x]) C(q_hat)``.

This module is plain math; it is the one place that defines the convention for the whole
workbench (the estimator imports it from ``sim``: sim and estimator are siblings). Two layers:

- **Scalar kernels** (``*_kernel``): ``numba.njit(cache=True)`` functions on float64 1-D arrays,
  usable inside other kernels (the estimator's propagation, update and injection).
- **The array API**: every function takes arrays with any leading shape (``(..., 4)``
  quaternions, ``(..., 3)`` vectors, ``(..., 3, 3)`` matrices) and returns float64 arrays. Where
  a kernel computes the operation, the function is that kernel run over the leading axes
  (broadcast like numpy's): :func:`skew`, :func:`product`, :func:`normalize`,
  :func:`small_angle`, :func:`integrate_coning`. Scalar parts are kept >= 0 where a function
  *chooses* a sign (:func:`from_rotation`, ``normalize(..., positive=True)``,
  :func:`integrate_coning`, :func:`quat_error_angle`).

``C(q)`` has two roundings of the one formula: :func:`to_rotation` (the array form of eq. 78,
the simulator's) and :func:`quat_to_rot_kernel` (eq. 78 with ``qw^2 + |q_v|^2 = 1`` expanded
on the diagonal, the estimator's). They agree to ~1e-16; both are kept because the recorded
truth (IMU, camera poses) and the filter's trajectories are reproducible to the bit.

Numba's on-disk cache of a kernel compiled elsewhere (``estimator/propagation.py`` calls the
kernels here) is not invalidated when a kernel here changes: after editing one, touch the
calling modules or clear their ``__pycache__``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "skew",
    "vee",
    "product",
    "conjugate",
    "normalize",
    "to_rotation",
    "from_rotation",
    "omega",
    "small_angle",
    "exp_rotvec",
    "to_rotvec",
    "angle_between",
    "quat_error_angle",
    "integrate_coning",
    "integrate_interpolated",
    "identity",
    "skew_kernel",
    "qmul_kernel",
    "unit_kernel",
    "qnormalize_kernel",
    "quat_to_rot_kernel",
    "small_angle_quat_kernel",
    "trawny_step_kernel",
]


# ----------------------------------------------------------------------------- scalar kernels


@njit(cache=True)
def skew_kernel(w):
    """Cross-product matrix ``[w x]`` (3, 3) of ``w`` (3,), with ``[w x] b = w x b``."""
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
    """JPL product q ⊗ p (Trawny eq. 8), (4,); not normalized."""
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
def unit_kernel(q):
    """``q / |q|`` (4,), the sign kept."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return q / n


@njit(cache=True)
def qnormalize_kernel(q):
    """Unit quaternion along ``q`` (4,) with ``qw >= 0`` (q and −q are the same rotation)."""
    out = unit_kernel(q)
    # a unique sign keeps logs and comparisons tidy
    if out[3] < 0.0:
        out = -out
    return out


@njit(cache=True)
def quat_to_rot_kernel(q):
    """C(q) of Trawny eq. 78 (3, 3), diagonal expanded: the matrix that maps A-vectors to
    B-vectors for q = q_AtoB (unit). The estimator's rounding of :func:`to_rotation`."""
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
    """δq = [½δθ; 1] normalized (4,) (the update's quaternion correction, Trawny eq. 155)."""
    q = np.empty(4)
    q[0] = 0.5 * dtheta[0]
    q[1] = 0.5 * dtheta[1]
    q[2] = 0.5 * dtheta[2]
    q[3] = 1.0
    return unit_kernel(q)


@njit(cache=True)
def trawny_step_kernel(q, w0, w1, dt):
    """One step of Trawny's first-order integrator with the commutator (coning) term, (4,).

    ``q_{k+1} = (exp(½Ω(ω̄)Δt) + Δt²/48 (Ω(ω₁)Ω(ω₀) − Ω(ω₀)Ω(ω₁))) q_k``, ``ω̄ = (ω₀+ω₁)/2``
    (Trawny & Roumeliotis 2005, eq. 130; exact to third order for a linearly varying rate, by
    the Magnus expansion). Both terms are left products: ``exp(½Ω(ω̄)Δt) q = e ⊗ q`` with
    ``e = [sin(|ω̄|Δt/2) ω̄/|ω̄|; cos(|ω̄|Δt/2)]``, and the commutator equals
    ``[2 ω₀ × ω₁; 0] ⊗ q`` in JPL algebra, so it adds ``Δt²/24 [ω₀ × ω₁; 0]`` to ``e``.
    Renormalized, ``qw >= 0``.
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


# the kernels over the rows of (K, n) arrays (``_rows`` flattens and broadcasts the leading axes)


@njit(cache=True)
def _skew_rows(w, out):
    for k in range(out.shape[0]):
        out[k] = skew_kernel(w[k])


@njit(cache=True)
def _product_rows(q, p, out):
    for k in range(out.shape[0]):
        out[k] = qmul_kernel(q[k], p[k])


@njit(cache=True)
def _normalize_rows(q, positive, out):
    for k in range(out.shape[0]):
        out[k] = qnormalize_kernel(q[k]) if positive else unit_kernel(q[k])


@njit(cache=True)
def _small_angle_rows(dtheta, out):
    for k in range(out.shape[0]):
        out[k] = small_angle_quat_kernel(dtheta[k])


@njit(cache=True)
def _coning_rows(q, w0, w1, dt, out):
    for k in range(out.shape[0]):
        out[k] = trawny_step_kernel(q[k], w0[k], w1[k], dt[k, 0])


def _rows(loop, tail: tuple, *args, flag=None) -> np.ndarray:
    """``loop(*rows, [flag,] out)`` over the broadcast leading axes of ``args`` (each an array whose
    last axis is what the kernel reads); returns ``out`` (..., *tail)."""
    lead = args[0].shape[:-1]
    if any(a.shape[:-1] != lead for a in args):
        lead = np.broadcast_shapes(*(a.shape[:-1] for a in args))
        args = [np.broadcast_to(a, lead + a.shape[-1:]) for a in args]
    rows = [np.ascontiguousarray(a).reshape(-1, a.shape[-1]) for a in args]
    out = np.empty((math.prod(lead),) + tail)
    loop(*rows, *(() if flag is None else (flag,)), out)
    return out.reshape(lead + tail)


# ----------------------------------------------------------------------------- array API


def _as(a, n: int | None = None, name: str = "array") -> np.ndarray:
    """float64 array; with ``n``, its last axis must have ``n`` elements (the kernels read them)."""
    a = np.asarray(a, dtype=np.float64)
    if n is not None and (a.ndim == 0 or a.shape[-1] != n):
        raise ValueError(f"{name} must have shape (..., {n}), got {a.shape}")
    return a


def identity(shape: tuple = ()) -> np.ndarray:
    """The unit quaternion ``[0, 0, 0, 1]`` broadcast to ``shape + (4,)``."""
    q = np.zeros(tuple(shape) + (4,))
    q[..., 3] = 1.0
    return q


def skew(v) -> np.ndarray:
    """Cross-product matrix ``[v x]`` (..., 3) -> (..., 3, 3), with ``[v x] b = v x b``."""
    return _rows(_skew_rows, (3, 3), _as(v, 3, "v"))


def vee(m) -> np.ndarray:
    """Inverse of :func:`skew` for the antisymmetric part of ``m`` (..., 3, 3) -> (..., 3)."""
    m = _as(m)
    return 0.5 * np.stack(
        [m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], axis=-1
    )


def product(q, p) -> np.ndarray:
    """JPL product ``q (x) p = [qw p_v + pw q_v - q_v x p_v ; qw pw - q_v . p_v]`` (Trawny eq. 8).

    Parameters
    ----------
    q, p : array_like (..., 4)

    Returns
    -------
    ndarray (..., 4), not normalized, with ``to_rotation(product(q, p)) == to_rotation(q) @
    to_rotation(p)``.
    """
    return _rows(_product_rows, (4,), _as(q, 4, "q"), _as(p, 4, "p"))


def conjugate(q) -> np.ndarray:
    """Inverse of a unit quaternion, ``[-q_v, qw]``: ``q_BtoA = conjugate(q_AtoB)``."""
    q = _as(q, 4, "q").copy()
    q[..., :3] *= -1.0
    return q


def normalize(q, positive: bool = False) -> np.ndarray:
    """Unit quaternion(s) along ``q``; with ``positive`` the sign is chosen so that ``qw >= 0``."""
    return _rows(_normalize_rows, (4,), _as(q, 4, "q"), flag=bool(positive))


def to_rotation(q) -> np.ndarray:
    """Rotation matrix ``C(q)`` of Trawny eq. 78 (..., 4) -> (..., 3, 3); ``q`` is assumed to be
    unit. For ``q_AtoB`` it maps A-vectors to B. (:func:`quat_to_rot_kernel` is the same matrix
    with the diagonal expanded, the estimator's rounding.)"""
    q = _as(q, 4, "q")
    qv, qw = q[..., :3], q[..., 3]
    eye = np.broadcast_to(np.eye(3), q.shape[:-1] + (3, 3))
    return (
        (2.0 * qw**2 - 1.0)[..., None, None] * eye
        - 2.0 * qw[..., None, None] * skew(qv)
        + 2.0 * qv[..., :, None] * qv[..., None, :]
    )


def from_rotation(C) -> np.ndarray:
    """Quaternion ``q`` with ``to_rotation(q) == C`` (..., 3, 3) -> (..., 4), ``qw >= 0``.

    Shepperd's method: the largest of ``qw^2, qx^2, qy^2, qz^2`` is taken from the diagonal, the
    other components from the off-diagonal sums/differences, so no branch divides by a small number.
    From ``C = (2qw^2-1)I - 2qw[q_v x] + 2 q_v q_v^T`` (Trawny eq. 78): ``tr C = 4qw^2 - 1``,
    ``qw qx = (C23 - C32)/4`` etc. (1-based).
    """
    C = _as(C)
    shape = C.shape[:-2]
    C = C.reshape(-1, 3, 3)
    tr = np.trace(C, axis1=1, axis2=2)
    cand = np.stack(
        [1.0 + 2.0 * C[:, 0, 0] - tr, 1.0 + 2.0 * C[:, 1, 1] - tr, 1.0 + 2.0 * C[:, 2, 2] - tr, 1.0 + tr], axis=1
    )  # 4 * (qx^2, qy^2, qz^2, qw^2)
    k = np.argmax(cand, axis=1)
    q = np.empty((C.shape[0], 4))
    # products 4*qi*qj (i != j) and 4*qw*qi
    wx = C[:, 1, 2] - C[:, 2, 1]
    wy = C[:, 2, 0] - C[:, 0, 2]
    wz = C[:, 0, 1] - C[:, 1, 0]
    xy = C[:, 0, 1] + C[:, 1, 0]
    xz = C[:, 0, 2] + C[:, 2, 0]
    yz = C[:, 1, 2] + C[:, 2, 1]
    for idx in range(4):
        m = k == idx
        if not np.any(m):
            continue
        s = np.sqrt(cand[m, idx])  # = 2 |q_idx|
        if idx == 3:
            q[m] = np.stack([wx[m] / (2 * s), wy[m] / (2 * s), wz[m] / (2 * s), s / 2], axis=1)
        elif idx == 0:
            q[m] = np.stack([s / 2, xy[m] / (2 * s), xz[m] / (2 * s), wx[m] / (2 * s)], axis=1)
        elif idx == 1:
            q[m] = np.stack([xy[m] / (2 * s), s / 2, yz[m] / (2 * s), wy[m] / (2 * s)], axis=1)
        else:
            q[m] = np.stack([xz[m] / (2 * s), yz[m] / (2 * s), s / 2, wz[m] / (2 * s)], axis=1)
    q = normalize(q, positive=True)
    return q.reshape(shape + (4,))


def omega(w) -> np.ndarray:
    """``Omega(w) = [[-[w x], w], [-w^T, 0]]`` (..., 3) -> (..., 4, 4), so ``dq/dt = Omega(w) q / 2``
    (the paper's eq. 6 with the sign fixed)."""
    w = _as(w, 3, "w")
    out = np.zeros(w.shape[:-1] + (4, 4))
    out[..., :3, :3] = -skew(w)
    out[..., :3, 3] = w
    out[..., 3, :3] = -w
    return out


def small_angle(dtheta) -> np.ndarray:
    """Error quaternion ``dq = [dtheta/2, 1]`` normalized (..., 3) -> (..., 4) (paper eq. 3,
    Trawny eq. 155: the filter's injection ``q = dq (x) q_hat``)."""
    return _rows(_small_angle_rows, (4,), _as(dtheta, 3, "dtheta"))


def exp_rotvec(theta) -> np.ndarray:
    """Exact quaternion of the rotation vector ``theta`` (rad) (..., 3) -> (..., 4).

    ``product(exp_rotvec(w * dt), q)`` is the exact solution of ``dq/dt = Omega(w) q / 2`` over
    ``dt`` for constant ``w`` (the rotation of the moving frame by ``|w| dt`` about ``w``):
    ``[sin(|theta|/2) theta/|theta|; cos(|theta|/2)]``, whose ``C`` is
    ``cos a I - sin a [n x] + (1 - cos a) n n^T`` (``a = |theta|``, ``n = theta / a``).
    :func:`trawny_step_kernel` forms this quaternion of ``w_bar dt`` from the rate itself (its
    own rounding, the estimator's; for the simulator's records this one is kept).
    """
    theta = _as(theta, 3, "theta")
    ang = np.linalg.norm(theta, axis=-1, keepdims=True)
    half = 0.5 * ang
    # sin(x)/x without the 0/0 at x = 0 (series below 1e-4 rad: error < 1e-17)
    with np.errstate(invalid="ignore", divide="ignore"):
        sinc = np.where(ang > 1e-4, np.sin(half) / np.where(ang > 0, ang, 1.0), 0.5 - ang**2 / 48.0)
    return np.concatenate([theta * sinc, np.cos(half)], axis=-1)


def to_rotvec(q) -> np.ndarray:
    """Rotation vector (rad) of unit quaternion ``q`` (..., 4) -> (..., 3), angle in [0, pi].

    Inverse of :func:`exp_rotvec`; the sign of ``q`` is irrelevant (``q`` and ``-q`` give the same
    vector).
    """
    q = normalize(q, positive=True)
    v = q[..., :3]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    ang = 2.0 * np.arctan2(s, q[..., 3:4])
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(s > 1e-12, ang / np.where(s > 0, s, 1.0), 2.0 / np.maximum(q[..., 3:4], 1e-300))
    return v * scale


def angle_between(q1, q2) -> np.ndarray:
    """Angle (rad) of the rotation ``q1 (x) q2^-1`` (..., 4) -> (...): the attitude error norm."""
    return np.linalg.norm(to_rotvec(product(q1, conjugate(q2))), axis=-1)


def quat_error_angle(q_true, q_est) -> np.ndarray:
    """Attitude error ``dtheta = 2 vec(q_true (x) q_est^-1)`` (..., 4) -> (..., 3) in rad,
    sign-aligned (scalar part >= 0).

    With ``q_true = dq (x) q_est`` this is the filter's error-state convention (paper eq. 3), so it
    is the attitude block of the true error used for NEES (the small-angle form of
    :func:`angle_between`'s vector).
    """
    dq = product(q_true, conjugate(q_est))
    dq = np.where(dq[..., 3:4] < 0.0, -dq, dq)
    return 2.0 * dq[..., :3]


def integrate_coning(q, w0, w1, dt) -> np.ndarray:
    """One step of Trawny's first-order quaternion integrator with the commutator (coning) term
    (Trawny & Roumeliotis 2005, eq. 130; :func:`trawny_step_kernel`, the estimator's).

    ``q_{k+1} = (exp(Omega(w_bar) dt / 2) + dt^2/48 (Omega(w1) Omega(w0) - Omega(w0) Omega(w1))) q_k``,
    ``w_bar = (w0 + w1)/2``, renormalized. Exact for constant ``w``; the error for a rate that
    changes linearly over the step is third order in ``dt``.

    Parameters
    ----------
    q : (..., 4) attitude at the start of the step (``q_GtoB``)
    w0, w1 : (..., 3) body angular rates (rad/s, relative to the frame ``q`` rotates from, in B)
        at the start and at the end of the step
    dt : float or (...,) step (s)

    Returns
    -------
    (..., 4) unit quaternion at the end of the step, ``qw >= 0``.
    """
    return _rows(_coning_rows, (4,), _as(q, 4, "q"), _as(w0, 3, "w0"), _as(w1, 3, "w1"), _as(dt)[..., None])


def _lagrange(t_nodes: np.ndarray, w_nodes: np.ndarray, t: float) -> np.ndarray:
    out = np.zeros(w_nodes.shape[1:])
    for i in range(len(t_nodes)):
        li = 1.0
        for j in range(len(t_nodes)):
            if j != i:
                li *= (t - t_nodes[j]) / (t_nodes[i] - t_nodes[j])
        out = out + li * w_nodes[i]
    return out


def integrate_interpolated(q, t_nodes, w_nodes, t_a: float, t_b: float, substeps: int = 2) -> np.ndarray:
    """Integrate ``dq/dt = Omega(w(t)) q / 2`` from ``t_a`` to ``t_b`` with RK4, ``w(t)`` the
    Lagrange polynomial through the rate samples ``(t_nodes, w_nodes)``.

    With instantaneous IMU samples and a fast roll the rate's *curvature* within one step
    dominates the error of two-sample integrators (the transverse rate rotates with the spin):
    a cubic through four samples (``k-2, k-1, k, k+1``: causal, available at ``t_{k+1}``) removes it.
    On the paper's 50 Hz profile this reproduces each next attitude to ~1e-8 rad, against
    ~5e-6 rad for :func:`integrate_coning` (tests/test_sim_imu.py).

    Parameters
    ----------
    q : (4,) attitude at ``t_a``
    t_nodes : (M,) sample times (s), w_nodes : (M, 3) rates there (rad/s); M = 4 for a cubic
    t_a, t_b : step (s); substeps : RK4 substeps

    Returns
    -------
    (4,) unit quaternion at ``t_b``, ``qw >= 0``.
    """
    q = _as(q, 4, "q")
    t_nodes = _as(t_nodes)
    w_nodes = _as(w_nodes)
    h = (t_b - t_a) / substeps

    def f(t, qq):
        return 0.5 * omega(_lagrange(t_nodes, w_nodes, t)) @ qq

    t = t_a
    for _ in range(substeps):
        k1 = f(t, q)
        k2 = f(t + 0.5 * h, q + 0.5 * h * k1)
        k3 = f(t + 0.5 * h, q + 0.5 * h * k2)
        k4 = f(t + h, q + h * k3)
        q = q + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += h
    return normalize(q, positive=True)
