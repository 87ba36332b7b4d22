"""Covariance math on a :class:`~estimator.state.State` (OpenVINS ``StateHelper`` style).

Updaters build Jacobians that are *compact*: only the columns of the state blocks they touch,
listed in ``blocks``. These functions expand nothing: they index the covariance with the touched
columns, so an update with 80 landmarks seen from one clone costs O(n² m) with m the (compressed)
number of rows, not O(n³).

- :func:`propagate_covariance`  — eq. 9 with Φ and Q_d of eqs. 10–11
- :func:`augment_clone`         — eqs. 12–13 (covariance part): ``P ← [[P, PJᵀ], [JP, JPJᵀ]]``
- :func:`kalman_gain`, :func:`joseph_update`, :func:`ekf_update` — section IV-F
- :func:`add_consider`, :func:`gain_rows`, :func:`schmidt_slices` — consider (Schmidt–Kalman) parameters
- :func:`inject_correction`     — ``x ← δx ⊞ x``, quaternions by ``q ← δq ⊗ q``
- :func:`marginalize`           — drop a clone's rows and columns
- :func:`resize_consider` (:func:`extend_consider`, :func:`shrink_consider` for one block),
  :func:`decay_consider` — consider blocks that grow, shrink or partly renew
- :func:`commit_update`         — an update's covariance and correction, applied
- :func:`repair_covariance`     — the health check's repair (:mod:`estimator.health`)
"""

from __future__ import annotations

from typing import Hashable, Sequence

import numpy as np
import scipy.linalg

from sim.quaternion import qmul_kernel, qnormalize_kernel, small_angle_quat_kernel

from .health import check_and_repair
from .propagation import cov_kernel
from .state import CLONE_DIM, IMU_DIM, Clone, State, uncorrelated

__all__ = [
    "propagate_covariance",
    "augment_clone",
    "covariance_product",
    "kalman_gain",
    "joseph_update",
    "gain_rows",
    "ekf_update",
    "inject_correction",
    "marginalize",
    "add_consider",
    "resize_consider",
    "extend_consider",
    "shrink_consider",
    "schmidt_slices",
    "decay_consider",
    "commit_update",
    "repair_covariance",
]


def _runs(idx: np.ndarray, dst: np.ndarray | None = None) -> list[tuple[int, int, int]]:
    """The sorted indices ``idx`` as contiguous runs: (source start, source stop, destination
    start), the destinations ``dst`` (sorted, one per index; default ``0, 1, ...``) contiguous too."""
    if idx.size == 0:
        return []
    dst = np.arange(idx.size) if dst is None else dst
    cut = np.flatnonzero((np.diff(idx) != 1) | (np.diff(dst) != 1)) + 1
    starts = np.r_[0, cut]
    stops = np.r_[cut, idx.size]
    return [(int(idx[a]), int(idx[b - 1]) + 1, int(dst[a])) for a, b in zip(starts, stops)]


def _take_symmetric(P: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """``P[np.ix_(keep, keep)]`` for sorted ``keep``.

    Why not that formula: a covariance loses a clone or a few map nodes hundreds of times a
    landing. When the kept indices are a handful of runs, block copies cost a tenth of the
    fancy-indexed gather; when they are many (a map field's scattered nodes), the r² block copies
    cost more than a row gather and a column gather (``P[keep][:, keep]``, a third of ``np.ix_``'s).
    """
    keep = np.asarray(keep, dtype=np.int64)
    runs = _runs(keep)
    if len(runs) > 8:
        return P[keep][:, keep]
    out = np.empty((len(keep), len(keep)))
    for r0, r1, d0 in runs:
        for c0, c1, e0 in runs:
            out[d0:d0 + r1 - r0, e0:e0 + c1 - c0] = P[r0:r1, c0:c1]
    return out


def _open_gap(P: np.ndarray, at: int, a: int) -> np.ndarray:
    """A (n + a, n + a) matrix holding ``P`` with ``a`` uninitialized rows and columns at ``at``."""
    n = P.shape[0]
    Pn = np.empty((n + a, n + a))
    Pn[:at, :at] = P[:at, :at]
    Pn[:at, at + a:] = P[:at, at:]
    Pn[at + a:, :at] = P[at:, :at]
    Pn[at + a:, at + a:] = P[at:, at:]
    return Pn


def propagate_covariance(state: State, Phi: np.ndarray, Qd: np.ndarray) -> bool:
    """Eq. 9: ``P_EE ← Φ P_EE Φᵀ + Q_d``, ``P_EC ← Φ P_EC``, ``P_CC`` unchanged, in place.

    Returns False when the new ``P_EE`` has a non-finite or non-positive diagonal (the caller
    reports it; see :mod:`estimator.health`).
    """
    return bool(cov_kernel(state.P, np.ascontiguousarray(Phi), np.ascontiguousarray(Qd)))


def augment_clone(state: State, clone: Clone, J: np.ndarray, blocks: Sequence[Hashable]) -> None:
    """Append ``clone`` to the window and the covariance (paper IV-C, augmentation of [3]).

    Parameters
    ----------
    state : State, modified in place.
    clone : the new clone (its id must be new).
    J : (6, k) Jacobian of the new clone's error ``[δθ_C; p̃_C]`` with respect to the error of the
        listed blocks (k their total dimension).
    blocks : the blocks J's columns refer to, e.g. ``["imu"]``.
    """
    if clone.id in state.clones:
        raise ValueError(f"clone id {clone.id} already in the window")
    idx = state.indices(blocks)
    J = np.asarray(J, dtype=np.float64)
    n = state.n
    PJt = state.P[:, idx] @ J.T  # (n, 6)
    JPJt = J @ PJt[idx, :]
    Pn = np.empty((n + CLONE_DIM, n + CLONE_DIM))
    Pn[:n, :n] = state.P
    Pn[:n, n:] = PJt
    Pn[n:, :n] = PJt.T
    Pn[n:, n:] = 0.5 * (JPJt + JPJt.T)
    state.P = Pn
    state.clones[clone.id] = clone


def marginalize(state: State, clone_id: int) -> Clone:
    """Remove clone ``clone_id`` from the window: drop its 6 rows and columns of ``P``.

    Marginalizing a Gaussian is exactly deleting its rows and columns; nothing else changes.
    Returns the removed clone.
    """
    sl = state.block_slice(clone_id)
    state.P = _take_symmetric(state.P, np.r_[0:sl.start, sl.stop:state.n])
    return state.clones.pop(clone_id)


def covariance_product(P: np.ndarray, rows: np.ndarray, idx: np.ndarray, Xt: np.ndarray,
                       blocks: Sequence[slice] = ()) -> np.ndarray:
    """``P[np.ix_(rows, idx)] @ Xt`` (r, m) for ``rows`` (r,), ``idx`` (k,), ``Xt`` (k, m).

    ``blocks``: state slices of consider blocks (Schmidt: never updated) that may be mutually
    uncorrelated. When their cross blocks in ``P`` are all exactly zero (checked: they start so
    and no Schmidt update writes them), a row of block j meets only the columns outside every
    block and block j's own: the product of a map field's rows costs ``c_j (k_o + c_j) m``
    instead of ``c_j k m`` (a landing's four node fields: about a third of the products at
    n ≈ 380). Otherwise, with fewer than two blocks, or when that saves fewer than 5 million
    products (what the blocks' indexing costs), the dense product.
    """
    rows = np.asarray(rows)
    # the products the blocks save, against ~0.3 ms of indexing (≈ 5 million products here)
    sizes = [sl.stop - sl.start for sl in blocks]
    c, k, m = sum(sizes), idx.size, Xt.shape[1]
    saved = rows.size * k * m - (sum(d * (k - c + d) for d in sizes) + (rows.size - c) * k) * m
    if len(blocks) < 2 or saved < 5e6 or not uncorrelated(P, blocks):
        return P[np.ix_(rows, idx)] @ Xt
    which = np.full(P.shape[0], -1)
    for j, sl in enumerate(blocks):
        which[sl] = j
    col, row = which[idx], which[rows]
    free = np.flatnonzero(col < 0)
    out = np.empty((rows.size, Xt.shape[1]))
    o = np.flatnonzero(row < 0)
    if o.size:
        out[o] = P[np.ix_(rows[o], idx)] @ Xt
    for j, sl in enumerate(blocks):
        rj = np.flatnonzero(row == j)
        if rj.size:
            cj = np.flatnonzero(col == j)
            r_run, c_run = _run_of(rows, rj, sl), _run_of(idx, cj, sl)
            # a touched block is read whole: its rows and columns are the slice itself (views)
            P_jj = P[sl, sl] if r_run and c_run else P[np.ix_(rows[rj], idx[cj])]
            P_jf = P[sl][:, idx[free]] if r_run else P[np.ix_(rows[rj], idx[free])]
            prod = P_jf @ Xt[free] + P_jj @ Xt[cj]
            if rj[-1] - rj[0] + 1 == rj.size:
                out[rj[0]:rj[-1] + 1] = prod
            else:
                out[rj] = prod
    return out


def _run_of(ix: np.ndarray, pos: np.ndarray, sl: slice) -> bool:
    """Whether ``ix[pos]`` is the whole of ``sl``, in order."""
    return pos.size == sl.stop - sl.start and pos[-1] - pos[0] + 1 == pos.size and ix[pos[0]] == sl.start \
        and ix[pos[-1]] == sl.stop - 1


def kalman_gain(P: np.ndarray, idx: np.ndarray, Hc: np.ndarray, R: np.ndarray | None = None,
                rows: np.ndarray | None = None, r: np.ndarray | None = None, blocks: Sequence[slice] = ()):
    """Kalman gain for a compact Jacobian.

    Parameters
    ----------
    P : (n, n) covariance.
    idx : (k,) error-state indices of ``Hc``'s columns.
    Hc : (m, k) compact Jacobian (the full ``H`` is zero outside ``idx``).
    R : (m, m) noise covariance, identity when None (whitened residuals).
    rows : (g,) error-state indices, or None (all): the rows of ``K`` the caller keeps (a Schmidt
        update's estimated state, :func:`gain_rows`); ``K`` is zero elsewhere. ``P Hᵀ`` is then
        computed on ``rows`` ∪ ``idx`` only (``S`` needs its rows ``idx``) and the solve
        ``(P Hᵀ) S⁻¹`` on ``rows`` only: O((g + k) k m + g m²) instead of O(n k m + n m²).
    r : (m,) residual, with ``rows``: also return ``P Hᵀ S⁻¹ r`` on ``rows`` ∪ ``idx`` (zero
        elsewhere), the correction an estimator of the touched consider blocks would make (what
        the IEKF's post-fit check must not blame the measurements for), by one vector solve.
    blocks : with ``rows``, the touched consider blocks outside them (state slices):
        :func:`covariance_product` computes ``P Hᵀ`` with their independence when they have it.

    Returns
    -------
    K : (n, m) gain ``P Hᵀ S⁻¹`` (zero outside ``rows``).
    S : (m, m) innovation covariance ``H P Hᵀ + R``.
    dx_read : (n,), only when ``r`` is given (see ``r``).
    """
    read = None if rows is None else np.union1d(rows, idx)   # sorted: the rows of P Hᵀ computed
    PHt = P[:, idx] @ Hc.T if read is None else covariance_product(P, read, idx, Hc.T, blocks)
    # S from the rows idx of P Hᵀ (H P Hᵀ = Hc (P Hᵀ)[idx]); they lie in PHt either way
    S = Hc @ PHt[idx if read is None else np.searchsorted(read, idx), :]
    S += np.eye(Hc.shape[0]) if R is None else R
    S = 0.5 * (S + S.T)
    rhs = PHt if read is None else PHt[np.searchsorted(read, rows)]
    try:
        cf = scipy.linalg.cho_factor(S, lower=True, check_finite=False)
        Kc = scipy.linalg.cho_solve(cf, rhs.T, check_finite=False).T
        v = None if r is None else scipy.linalg.cho_solve(cf, r, check_finite=False)
    except np.linalg.LinAlgError:
        # S not numerically PD (only with a broken P): fall back to a least-squares solve
        Kc = np.linalg.lstsq(S, rhs.T, rcond=None)[0].T
        v = None if r is None else np.linalg.lstsq(S, r, rcond=None)[0]
    if read is None:
        return (Kc, S) if r is None else (Kc, S, Kc @ r)
    K = np.zeros((P.shape[0], Hc.shape[0]))
    K[rows] = Kc
    if r is None:
        return K, S
    dx = np.zeros(P.shape[0])
    dx[read] = PHt @ v
    return K, S, dx


def joseph_update(P: np.ndarray, idx: np.ndarray, Hc: np.ndarray, K: np.ndarray,
                  R: np.ndarray | None = None, rows: np.ndarray | None = None) -> np.ndarray:
    """Joseph form ``(I − KH) P (I − KH)ᵀ + K R Kᵀ`` with a compact H, in O(n² m).

    The factors are applied one after the other, as in the textbook form (not the algebraically
    equal ``P − K S Kᵀ``), so the result stays a sum of a congruence and a PSD term for any K:
    ``A = P − K (H P)``; ``B = A − (A Hᵀ) Kᵀ``; ``P⁺ = B + K R Kᵀ``.

    ``rows`` (g,): the only rows where ``K`` may be non-zero (a Schmidt gain, :func:`gain_rows`).
    Then, with ``KH = K_g H`` (g, k) and ``o`` the other rows: ``A`` differs from ``P`` only in
    its rows g, ``A_g = P_g − KH P[idx]``; ``A Hᵀ Kᵀ = A[:, idx] KHᵀ`` only reaches the columns
    g, and in the rows o it is ``P[o, idx] KHᵀ``, so ``B[o, g] = A_g[:, o]ᵀ`` — ``P⁺``'s rows g
    outside the block (g, g) and their transposes, and ``P⁺[g, g] = A_g[:, g] − A_g[:, idx] KHᵀ
    + K_g R K_gᵀ`` (symmetrized), the consider × consider block untouched: O(n g k) instead of
    O(n² m) (with the map's consider blocks n ≈ 200–430, g ≈ 30, k ≈ m ≈ 150: about twelve times
    fewer products), and ``P⁺`` exactly symmetric where ``P`` is. ``None``: every row.
    """
    if rows is None:
        HP = Hc @ P[idx, :]                 # (m, n)
        A = P - K @ HP                      # (I − KH) P
        AHt = A[:, idx] @ Hc.T              # (n, m)
        B = A - AHt @ K.T                   # (I − KH) P (I − KH)ᵀ
        if R is None:
            B += K @ K.T
        else:
            B += K @ R @ K.T
        return B
    Kg = K[rows]
    KH = Kg @ Hc                            # (g, k): the rows of K H that are not zero
    A_g = P[rows, :] - KH @ P[idx, :]       # (g, n): the rows of (I − KH) P that change
    B = P.copy()
    B[rows, :] = A_g
    B[:, rows] = A_g.T                      # (I − KH) P (I − KH)ᵀ outside (g, g): A_g's transpose
    Bgg = A_g[:, rows] - A_g[:, idx] @ KH.T
    Bgg += Kg @ Kg.T if R is None else Kg @ R @ Kg.T
    B[np.ix_(rows, rows)] = 0.5 * (Bgg + Bgg.T)
    return B


def schmidt_slices(state: State, names=None) -> list[slice]:
    """The state slices of the Schmidt consider blocks (never corrected: not in
    ``state.estimated``) among ``names`` (default: every consider block)."""
    return [state.block_slice(n) for n in (state.consider if names is None else names)
            if n in state.consider and n not in state.estimated]


def gain_rows(state: State) -> np.ndarray | None:
    """The rows a Schmidt–Kalman gain leaves non-zero (the estimated state: every row but the
    :func:`schmidt_slices`), or ``None`` when it leaves all (no consider blocks). With the Joseph
    form (:func:`joseph_update`, valid for any gain) the covariance of a gain restricted to them
    (:func:`kalman_gain` ``rows=``) stays the true one of the suboptimal, never-correcting
    estimator."""
    if not state.consider:
        return None
    keep = np.ones(state.n, dtype=bool)
    for sl in schmidt_slices(state):
        keep[sl] = False
    return np.flatnonzero(keep)


def inject_correction(state: State, dx: np.ndarray) -> None:
    """Apply an error-state correction ``δx`` (n,) to the estimate (section IV-F).

    Additive for biases, velocity and positions; the quaternions by ``q ← δq ⊗ q`` with
    ``δq = [½δθ; 1]`` normalized (eq. 3), for the body and for every clone.
    """
    x = state.x
    x[0:4] = qnormalize_kernel(qmul_kernel(small_angle_quat_kernel(dx[0:3]), x[0:4]))
    x[4:7] += dx[3:6]
    x[7:10] += dx[6:9]
    x[10:13] += dx[9:12]
    x[13:16] += dx[12:15]
    for name, est in state.estimated.items():   # estimated blocks take their correction (Schmidt blocks get 0)
        sl = state.block_slice(name)
        est += dx[sl]
    base = IMU_DIM + state.consider_dim
    for i, c in enumerate(state.clones.values()):
        s = base + CLONE_DIM * i
        c.q_GtoC = qnormalize_kernel(qmul_kernel(small_angle_quat_kernel(dx[s:s + 3]), c.q_GtoC))
        c.p_CinG = c.p_CinG + dx[s + 3:s + 6]


def add_consider(state: State, name: str, P_block: np.ndarray, estimate: bool = False) -> None:
    """Insert a consider block ``name`` of covariance ``P_block`` (d, d), uncorrelated with the
    rest, after the IMU block and any earlier consider blocks (before the clones). In place.
    ``d`` may be 0: a block that :func:`extend_consider` fills later. With ``estimate`` the block
    is estimated instead (its estimate starts at zero in ``state.estimated``; fixed size).

    A consider parameter (Schmidt 1966; the "consider" or Schmidt–Kalman filter) is an error the
    filter cannot observe well enough to estimate but must not ignore: a map's registration error
    seen through landmarks of that map. Its covariance enters every innovation covariance and its
    cross-covariance with the state grows with each update, so the filter stays consistent.
    """
    if name in state.consider or name in ("imu", "theta", "bg", "v", "ba", "p"):
        raise ValueError(f"state block {name!r} exists already")
    Pb = np.asarray(P_block, dtype=np.float64)
    Pb = Pb if Pb.size else np.zeros((0, 0))
    d = Pb.shape[0]
    if Pb.shape != (d, d) or not np.all(np.isfinite(Pb)):
        raise ValueError(f"consider block {name!r}: covariance must be a finite square matrix, got shape {Pb.shape}")
    at = IMU_DIM + state.consider_dim
    Pn = _open_gap(state.P, at, d)
    Pn[at:at + d, :] = 0.0
    Pn[:, at:at + d] = 0.0
    Pn[at:at + d, at:at + d] = 0.5 * (Pb + Pb.T)
    state.P = Pn
    state.consider[name] = d
    if estimate:
        state.estimated[name] = np.zeros(d)


def resize_consider(state: State, changes: Sequence) -> None:
    """Shrink and extend consider blocks in one re-layout of ``P``.

    ``changes``: ``(name, keep, B, P_cond)`` per block, each name once; ``keep`` (d,) bool drops
    the block's entries where False (marginalized: their rows and columns deleted, exact for a
    Gaussian), or None; then ``B`` (a, d_kept) and ``P_cond`` (a, a) append ``a`` entries
    ``new = B kept + w``, ``w ~ N(0, P_cond)`` independent of everything, or None. So every
    covariance with the new entries follows from the block's: ``P[:, new] = P[:, kept] Bᵀ``,
    ``P[new, new] = B P[kept, kept] Bᵀ + P_cond``. For a map error field on nodes: the values at
    new nodes given the nodes carried (``B = C_no C_oo⁻¹``, ``P_cond`` the conditional prior), so
    what the filter learnt through the old nodes carries over to their neighbours.

    The result is that of the blocks' shrinks and extensions one after the other, in the listed
    order (a later block's new entries see an earlier block's through ``P``), with one copy of
    ``P`` instead of two per block: a landing's four node fields resize hundreds of times.
    """
    # 1. check every change before anything moves
    plan, seen = [], set()
    for name, keep, B, P_cond in changes:
        if name in seen:
            raise ValueError(f"resize_consider: block {name!r} listed twice")
        seen.add(name)
        if name in state.estimated:
            raise ValueError(f"resize_consider {name!r}: an estimated block has a fixed size")
        sl = state.block_slice(name)
        d = sl.stop - sl.start
        if keep is None:
            keep = np.ones(d, dtype=bool)
        keep = np.asarray(keep, dtype=bool).reshape(-1)
        if keep.shape != (d,):
            raise ValueError(f"resize_consider {name!r}: keep must have {d} entries")
        dk = int(keep.sum())
        a = 0
        if P_cond is not None:
            P_cond = np.asarray(P_cond, dtype=np.float64)
            a = P_cond.shape[0] if P_cond.ndim == 2 else -1
            B = np.asarray(np.zeros((a, dk)) if a >= 0 and (B is None or np.size(B) == 0) else B, dtype=np.float64)
            if a < 0 or B.shape != (a, dk) or P_cond.shape != (a, a) \
                    or not (np.all(np.isfinite(B)) and np.all(np.isfinite(P_cond))):
                raise ValueError(f"resize_consider {name!r}: B must be finite ({a}, {dk}) and P_cond ({a}, {a})")
        plan.append((name, sl, keep, dk, a, B, P_cond))
    if all(dk == sl.stop - sl.start and a == 0 for _, sl, _, dk, a, _, _ in plan):
        return
    # 2. the new layout: each block's kept entries, then its new ones
    n = state.n
    kept = np.ones(n, dtype=bool)
    for name, sl, keep, dk, a, _, _ in plan:
        kept[sl] = keep
        state.consider[name] = dk + a
    src = np.flatnonzero(kept)
    fresh = np.zeros(state.n, dtype=bool)          # the new entries' rows in the new layout
    for name, _, _, dk, a, _, _ in plan:
        s = state.block_slice(name)
        fresh[s.start + dk:s.stop] = True
    Pk = _take_symmetric(state.P, src)             # the kept entries, in order ...
    runs = _runs(np.flatnonzero(~fresh))           # ... and where they go: a few runs between new entries
    Pn = np.empty((state.n, state.n))
    for r0, r1, d0 in runs:
        for c0, c1, e0 in runs:
            Pn[r0:r1, c0:c1] = Pk[d0:d0 + r1 - r0, e0:e0 + c1 - c0]
    # 3. the new entries, block by block: the rows of those still to come are zero meanwhile
    Pn[fresh, :] = 0.0
    Pn[:, fresh] = 0.0
    for name, _, _, dk, a, B, P_cond in plan:
        if not a:
            continue
        s = state.block_slice(name)
        kb, nb = slice(s.start, s.start + dk), slice(s.start + dk, s.stop)
        cross = Pn[:, kb] @ B.T                     # (n, a)
        Pn[:, nb] = cross
        Pn[nb, :] = cross.T
        nn = B @ cross[kb] + 0.5 * (P_cond + P_cond.T)
        Pn[nb, nb] = 0.5 * (nn + nn.T)
    state.P = Pn


def extend_consider(state: State, name: str, B: np.ndarray, P_cond: np.ndarray) -> None:
    """Append ``a`` parameters ``new = B old + w`` to consider block ``name``
    (:func:`resize_consider` of that block alone)."""
    resize_consider(state, [(name, None, B, P_cond)])


def shrink_consider(state: State, name: str, keep: np.ndarray) -> None:
    """Drop the entries of consider block ``name`` where ``keep`` (d,) is False
    (:func:`resize_consider` of that block alone)."""
    resize_consider(state, [(name, keep, None, None)])


def decay_consider(state: State, name: str, c: float, P_stationary: np.ndarray) -> None:
    """A first-order Gauss–Markov step of consider block ``name``: ``b ← c b + w``,
    ``cov(w) = (1 − c²) P_stationary``, in place: its rows and columns of ``P`` scaled by ``c``,
    ``(1 − c²) P_stationary`` added to its own block, and an estimated block's estimate scaled."""
    sl = state.block_slice(name)
    Ps = P_stationary
    P = state.P
    P[sl, :] *= c
    P[:, sl] *= c
    P[sl, sl] += (1.0 - c * c) * 0.5 * (Ps + Ps.T)
    if name in state.estimated:
        state.estimated[name] *= c          # the Gauss–Markov step's mean


def commit_update(state: State, P_new: np.ndarray, dx: np.ndarray) -> None:
    """Apply an update computed elsewhere: ``P ← P_new`` (e.g. :func:`joseph_update`'s) and the
    correction ``δx`` (:func:`inject_correction`). In place."""
    state.P = P_new
    inject_correction(state, dx)


def repair_covariance(state: State, sym_tol: float, eig_floor: float, fallback_diag: np.ndarray,
                      psd_tol: float) -> list:
    """Check ``P`` (symmetry, positive definiteness, finiteness) and replace it by its repair
    (:func:`estimator.health.check_and_repair`); returns the findings ``[(kind, value, detail)]``."""
    P, findings = check_and_repair(state.P, sym_tol, eig_floor, fallback_diag, psd_tol)
    state.P = P
    return findings


def ekf_update(state: State, Hc: np.ndarray, r: np.ndarray, blocks: Sequence[Hashable],
               R: np.ndarray | None = None) -> np.ndarray:
    """EKF update with a compact Jacobian: gain, Joseph-form covariance, injection. In place.

    Parameters
    ----------
    state : State.
    Hc : (m, k) Jacobian of the residual with respect to the listed blocks' errors.
    r : (m,) residual ``z − ẑ``.
    blocks : the blocks of ``Hc``'s columns.
    R : (m, m) noise covariance, identity when None (the residuals are whitened).

    Returns
    -------
    (n,) the applied correction ``δx = K r``.
    """
    idx = state.indices(blocks)
    rows = gain_rows(state)
    K, _ = kalman_gain(state.P, idx, Hc, R, rows=rows)     # the Schmidt gain: zero on the consider rows
    dx = K @ r
    Pn = joseph_update(state.P, idx, Hc, K, R, rows=rows)
    state.P = 0.5 * (Pn + Pn.T)
    inject_correction(state, dx)
    return dx
