"""Consistency helpers: NEES per state block and its Monte Carlo acceptance band.

The normalized estimation error squared of an n-dimensional block, ``ε = x̃ᵀ P⁻¹ x̃``, is χ²_n
distributed for a consistent filter; the average over R independent runs, times R, is χ²_{Rn}.
So the two-sided 95 % band of the average NEES is ``[χ²_{Rn}(0.025)/R, χ²_{Rn}(0.975)/R]``
(Bar-Shalom, Li & Kirubarajan, *Estimation with Applications to Tracking and Navigation*, 5.4.2).
"""

from __future__ import annotations

import math

import numpy as np

from sim.quaternion import quat_error_angle

__all__ = ["nees", "attitude_error", "imu_errors", "imu_nees", "nees_band"]

attitude_error = quat_error_angle


def nees(err, P) -> float:
    """``errᵀ P⁻¹ err`` for an error (n,) and its covariance (n, n)."""
    err = np.asarray(err, dtype=np.float64).reshape(-1)
    return float(err @ np.linalg.solve(np.asarray(P, dtype=np.float64), err))


def imu_errors(state_or_ekf, q_GtoB_true, v_BinG_true, p_BinG_true) -> dict:
    """True errors of the evolving state, in the filter's error convention.

    Returns ``{"attitude": δθ (3,) rad, "velocity": (3,) m/s, "position": (3,) m}`` with
    ``δθ = 2·vec(q_true ⊗ q̂⁻¹)`` sign-aligned (``q_true = δq ⊗ q̂``, paper eq. 3) and the
    additive errors ``true − estimate``.
    """
    st = getattr(state_or_ekf, "state", state_or_ekf)
    return {
        "attitude": quat_error_angle(q_GtoB_true, st.x[0:4]),
        "velocity": np.asarray(v_BinG_true, dtype=np.float64) - st.x[7:10],
        "position": np.asarray(p_BinG_true, dtype=np.float64) - st.x[13:16],
    }


def imu_nees(state_or_ekf, q_GtoB_true, v_BinG_true, p_BinG_true) -> dict:
    """NEES of the position, velocity and attitude blocks (3 dof each) against the truth.

    Returns ``{"position": ε_p, "velocity": ε_v, "attitude": ε_θ}``.
    """
    st = getattr(state_or_ekf, "state", state_or_ekf)
    e = imu_errors(st, q_GtoB_true, v_BinG_true, p_BinG_true)
    P = st.P
    return {
        "position": nees(e["position"], P[12:15, 12:15]),
        "velocity": nees(e["velocity"], P[6:9, 6:9]),
        "attitude": nees(e["attitude"], P[0:3, 0:3]),
    }


def nees_band(dof: int, runs: int, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided band of the average NEES over ``runs`` Monte Carlo runs of a ``dof``-dim block.

    ``[χ²_{R·n}((1−c)/2)/R, χ²_{R·n}((1+c)/2)/R]``; e.g. n = 3, R = 20 gives [2.02, 4.17].
    """
    if dof < 1 or runs < 1 or not (0 < confidence < 1):
        raise ValueError(f"nees_band: need dof >= 1, runs >= 1, 0 < confidence < 1; "
                         f"got {dof}, {runs}, {confidence}")
    k = dof * runs
    lo = chi2_ppf((1 - confidence) / 2, k) / runs
    hi = chi2_ppf((1 + confidence) / 2, k) / runs
    return float(lo), float(hi)


def chi2_ppf(q: float, dof: float) -> float:
    """``scipy.stats.chi2.ppf(q, dof)``, bit for bit, without importing ``scipy.stats`` (~2.5 s
    of a landing's start): for 0 < q < 1 and dof > 0 that is its own formula,
    ``2 gammaincinv(dof / 2, q)`` (``tests/test_estimator_consistency_chi2.py`` checks the
    identity); the edge cases go to scipy.stats."""
    q, dof = float(q), float(dof)
    if 0.0 < q < 1.0 and dof > 0.0 and math.isfinite(dof):
        from scipy.special import gammaincinv

        return float(2 * gammaincinv(dof / 2, q))
    import scipy.stats

    return float(scipy.stats.chi2.ppf(q, dof))
