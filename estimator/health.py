"""Covariance health: detect, report, repair — never silently, never fatally.

A covariance can lose symmetry (round-off accumulating, a caller writing into it), positive
definiteness (a bad update, huge dynamic range) or finiteness (an overflow). The filter checks
after every update and every ``FilterParams.health_check_every`` propagation steps (and the
diagonal of ``P_EE`` at every step). Each finding is a :class:`HealthEvent` in
:attr:`HealthMonitor.events`, counted in :attr:`HealthMonitor.counts` and logged at WARNING on
the ``estimator`` logger; the matrix is repaired and the filter goes on:

- asymmetry ``max |P_ij − P_ji| / sqrt(P_ii P_jj)`` above ``sym_tol`` → symmetrized;
- not positive semidefinite (a correlation eigenvalue below ``−psd_tol``, found by one Cholesky)
  → eigenvalues of the *correlation* matrix floored at ``eig_floor`` (scale-free: attitude in
  rad² and position in m² are treated alike);
- non-finite entries → those rows and columns are reset to a diagonal fallback (the caller's
  ``fallback_diag``, e.g. the initial covariance), which forgets the correlations of the
  affected states but keeps the filter running.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

__all__ = ["HealthEvent", "HealthMonitor", "check_and_repair", "check_and_repair_numpy"]

log = logging.getLogger("estimator")


@dataclass(frozen=True)
class HealthEvent:
    """One finding. ``kind``: ``"asymmetric"``, ``"not_positive_definite"``, ``"non_finite"``;
    ``where``: ``"propagate"``, ``"update"``, ``"check"``; ``value``: the asymmetry, the smallest
    correlation eigenvalue or the number of non-finite entries."""

    t: float
    kind: str
    where: str
    value: float
    repaired: bool
    detail: str = ""


@dataclass
class HealthMonitor:
    """Events and counters the caller can read (``ekf.health``)."""

    events: list = field(default_factory=list)
    counts: dict = field(default_factory=dict)
    max_events: int = 10000  # the counters keep counting past this; the list stops growing

    def record(self, event: HealthEvent) -> None:
        self.counts[event.kind] = self.counts.get(event.kind, 0) + 1
        if len(self.events) < self.max_events:
            self.events.append(event)
        log.warning("covariance %s at t=%.3f during %s (value %.3g)%s%s", event.kind, event.t,
                    event.where, event.value, ", repaired" if event.repaired else "",
                    f": {event.detail}" if event.detail else "")

    @property
    def ok(self) -> bool:
        """True when nothing has been found so far."""
        return not self.counts


def _asymmetry(P: np.ndarray) -> float:
    d = np.sqrt(np.abs(np.diag(P)))
    d = np.where(d > 0, d, 1.0)
    A = np.abs(P - P.T) / np.outer(d, d)
    return float(A.max()) if A.size else 0.0


@njit(cache=True)
def _scan_kernel(P, psd_tol, S, M):
    """One pass over a covariance for :func:`check_and_repair`'s healthy case, in place of six
    numpy passes (~0.4 ms of its ~1 ms at n = 333, after every update): returns
    ``(finite, asymmetry, diagonal > 0)`` and fills ``S = ½ (P + Pᵀ)`` and
    ``M = S + psd_tol diag(S)`` (the matrix Cholesky tests), each entry by the same operations as
    the numpy form (:func:`_asymmetry`; ``tests/test_estimator_health.py`` holds them equal). With
    a non-finite entry it stops early: the caller takes the numpy path."""
    n = P.shape[0]
    d = np.empty(n)
    pos = True
    for i in range(n):
        v = P[i, i]
        if not math.isfinite(v):
            return False, 0.0, False
        a = math.sqrt(abs(v))
        d[i] = a if a > 0 else 1.0
    asym = 0.0
    nan = False
    for i in range(n):
        for j in range(i, n):
            a, b = P[i, j], P[j, i]
            if not (math.isfinite(a) and math.isfinite(b)):
                return False, 0.0, False
            q = abs(a - b) / (d[i] * d[j])      # |P_ij − P_ji| = |P_ji − P_ij| and d_i d_j = d_j d_i exactly
            if q != q:
                nan = True                      # numpy's max of a NaN is NaN
            elif q > asym:
                asym = q
            s = 0.5 * (a + b)
            S[i, j] = s
            S[j, i] = s
            M[i, j] = s
            M[j, i] = s
    for i in range(n):
        g = S[i, i]
        if not g > 0:
            pos = False
        M[i, i] = g + psd_tol * g
    return True, (math.nan if nan else asym), pos


def check_and_repair(P: np.ndarray, sym_tol: float, eig_floor: float,
                     fallback_diag: np.ndarray | None = None, psd_tol: float = 1e-9):
    """Check a covariance and return a repaired copy with the findings.

    Parameters
    ----------
    P : (n, n) covariance (not modified).
    sym_tol : largest tolerated normalized asymmetry.
    eig_floor : floor of the correlation-matrix eigenvalues when repairing.
    psd_tol : correlation eigenvalues down to ``−psd_tol`` are round-off of a positive
        semidefinite matrix and accepted as healthy.
    fallback_diag : (m,) variances to reset the first m non-finite rows to (e.g. the initial
        covariance of the evolving state); the others, and all when None, take the largest finite
        variance of P ("know nothing").

    Returns
    -------
    P_ok : (n, n) symmetric positive definite covariance (P itself, symmetrized, when healthy).
    findings : list of ``(kind, value, detail)``; empty when healthy.
    """
    findings = []
    P = np.asarray(P, dtype=np.float64)
    n = P.shape[0]
    if n:
        # the healthy case, one pass (:func:`_scan_kernel`): the same findings and matrix as below
        S, M = np.empty((n, n)), np.empty((n, n))
        finite, asym, pos = _scan_kernel(np.ascontiguousarray(P), float(psd_tol), S, M)
        if finite:
            if asym > sym_tol:
                findings.append(("asymmetric", asym, ""))
            if pos:
                try:
                    if np.all(np.isfinite(np.linalg.cholesky(M))):
                        return S, findings
                except np.linalg.LinAlgError:
                    pass
    return check_and_repair_numpy(P, sym_tol, eig_floor, fallback_diag, psd_tol)


def check_and_repair_numpy(P, sym_tol, eig_floor, fallback_diag=None, psd_tol=1e-9):
    """:func:`check_and_repair` in numpy passes: the path of a covariance that is not healthy
    (and the reference its one-pass healthy case is tested against)."""
    findings = []
    P = np.array(P, dtype=np.float64)
    n = P.shape[0]
    bad = ~np.isfinite(P)
    if bad.any():
        rows = np.unique(np.nonzero(bad)[0])
        finite_d = np.diag(P)[np.isfinite(np.diag(P))]
        big = float(finite_d.max()) if finite_d.size and finite_d.max() > 0 else 1.0
        fb = np.full(n, big)
        if fallback_diag is not None:
            f = np.asarray(fallback_diag, dtype=np.float64).reshape(-1)[:n]
            fb[:f.shape[0]] = f
        P[rows, :] = 0.0
        P[:, rows] = 0.0
        P[rows, rows] = fb[rows]
        findings.append(("non_finite", float(bad.sum()), f"rows {rows.tolist()[:10]} reset"))
    asym = _asymmetry(P)
    if asym > sym_tol:
        findings.append(("asymmetric", asym, ""))
    P = 0.5 * (P + P.T)
    # Positive *semi*definite is healthy: right after an augmentation the new clone is a
    # deterministic function of the IMU state, so P is exactly singular and round-off makes some
    # eigenvalues −1e-16-ish. Cholesky of P + psd_tol·diag(P) (= D^½ (Corr + psd_tol I) D^½)
    # accepts correlation eigenvalues down to −psd_tol, at the price of one Cholesky.
    dg = np.diag(P)
    try:
        if np.any(dg <= 0):
            raise np.linalg.LinAlgError
        L = np.linalg.cholesky(P + np.diag(psd_tol * dg))
        if not np.all(np.isfinite(L)):
            raise np.linalg.LinAlgError
        return P, findings
    except np.linalg.LinAlgError:
        pass
    d = np.diag(P).copy()
    # a non-positive variance has no meaningful scale: use the largest one so the floor applies
    dpos = d[d > 0]
    d = np.where(d > 0, d, dpos.max() if dpos.size else 1.0)
    s = np.sqrt(d)
    Cn = P / np.outer(s, s)
    w, V = np.linalg.eigh(0.5 * (Cn + Cn.T))
    findings.append(("not_positive_definite", float(w.min()),
                     f"{int((w < eig_floor).sum())} correlation eigenvalues floored at {eig_floor:g}"))
    w = np.maximum(w, eig_floor)
    Cn = (V * w) @ V.T
    P = Cn * np.outer(s, s)
    return 0.5 * (P + P.T), findings
