"""The EKF state: a passive container (paper section IV-A, eqs. 1–5).

``State`` holds the evolving state estimate ``X_E`` (eq. 1), the camera-pose clones (eq. 4), the
covariance of the error state (eq. 5) and the filter time. It does no math: the covariance
operations live in :mod:`estimator.state_helper` (propagate, augment, update, marginalize), which
the updaters call with Jacobians and the list of state blocks they touch (the OpenVINS
``ov_msckf::StateHelper`` pattern).

Error-state order (15 + C + 6N): ``[δθ_B, b̃_g, ṽ_B, b̃_a, p̃_B]``, then the *consider* blocks
(C in all, e.g. ``"map"``: the map's registration error, 3), then ``[δθ_Ci, p̃_Ci]`` for each clone
in window order (oldest first). Block keys accepted by :meth:`State.indices`: ``"imu"`` (15),
``"theta" | "bg" | "v" | "ba" | "p"`` (3 each), a consider block's name, or an ``int`` clone id (6).

Consider blocks (Schmidt–Kalman "consider" states) are parameters whose uncertainty the filter
carries and whose cross-covariances it tracks, but which it never corrects: their estimate stays
at zero (the value the map gives) and updates compute the gain on the other rows only
(:func:`estimator.state_helper.gain_rows`). They are constant in time (no process noise).

A consider block may instead be *estimated* (``State.estimated`` holds its estimate): its gain rows
are kept and its correction accumulates in the estimate, like a calibration state of OpenVINS
(``calib_cam_intrinsics``). The block keeps its place and its covariance rules; only the
Schmidt zeroing is skipped for it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Hashable, Iterable

import numpy as np

from .errors import UnknownCloneError

__all__ = ["State", "Clone", "IMU_DIM", "CLONE_DIM", "uncorrelated"]

IMU_DIM = 15
CLONE_DIM = 6
_IMU_BLOCKS = {"imu": (0, 15), "theta": (0, 3), "bg": (3, 3), "v": (6, 3), "ba": (9, 3), "p": (12, 3)}


@dataclass
class Clone:
    """A camera-pose clone (eqs. 12–13): ``q_GtoC`` (4,) JPL, ``p_CinG`` (3,) m, at time ``t`` (s)."""

    id: int
    t: float
    q_GtoC: np.ndarray
    p_CinG: np.ndarray


@dataclass
class State:
    """Estimate, clones and covariance at time ``t``.

    Attributes
    ----------
    t : float
        Filter time, s.
    x : (16,) ndarray
        ``[q_GtoB (4), b_g (3) rad/s, v_BinG (3) m/s, b_a (3) m/s², p_BinG (3) m]``.
    P : (15 + 6N, 15 + 6N) ndarray
        Error-state covariance.
    clones : dict[int, Clone]
        Clones by id, in window (covariance) order, oldest first.
    """

    t: float
    x: np.ndarray
    P: np.ndarray
    clones: dict = field(default_factory=dict)
    consider: dict = field(default_factory=dict)  # name -> dim, in error-state order after the IMU block
    estimated: dict = field(default_factory=dict)  # name -> (dim,) estimate, for consider blocks that are estimated

    # --- views of the evolving state
    @property
    def q_GtoB(self) -> np.ndarray:
        return self.x[0:4]

    @property
    def b_g(self) -> np.ndarray:
        return self.x[4:7]

    @property
    def v_BinG(self) -> np.ndarray:
        return self.x[7:10]

    @property
    def b_a(self) -> np.ndarray:
        return self.x[10:13]

    @property
    def p_BinG(self) -> np.ndarray:
        return self.x[13:16]

    @property
    def consider_dim(self) -> int:
        """Total dimension C of the consider blocks."""
        return sum(self.consider.values())

    @property
    def n(self) -> int:
        """Error-state dimension 15 + C + 6N."""
        return IMU_DIM + self.consider_dim + CLONE_DIM * len(self.clones)


    @property
    def clone_ids(self) -> list[int]:
        """Clone ids in window order (oldest first)."""
        return list(self.clones)

    def clone(self, clone_id: int) -> Clone:
        try:
            return self.clones[clone_id]
        except KeyError:
            raise UnknownCloneError(
                f"clone {clone_id} is not in the window (window holds {self.clone_ids})") from None

    def clone_index(self, clone_id: int) -> int:
        """Start of the clone's 6 error-state rows ``[δθ_C, p̃_C]`` in ``P``."""
        self.clone(clone_id)
        return IMU_DIM + self.consider_dim + CLONE_DIM * list(self.clones).index(clone_id)

    def block_slice(self, key: Hashable) -> slice:
        if isinstance(key, str):
            if key in self.consider:
                s = IMU_DIM
                for name, d in self.consider.items():
                    if name == key:
                        return slice(s, s + d)
                    s += d
            if key not in _IMU_BLOCKS:
                raise KeyError(f"unknown state block {key!r} (known: {', '.join([*_IMU_BLOCKS, *self.consider])} "
                               f"or a clone id)")
            s, d = _IMU_BLOCKS[key]
            return slice(s, s + d)
        i = self.clone_index(int(key))
        return slice(i, i + CLONE_DIM)

    def indices(self, blocks: Iterable[Hashable]) -> np.ndarray:
        """Concatenated error-state indices of the listed blocks (the column order of a compact H)."""
        parts = [np.arange(sl.start, sl.stop) for sl in (self.block_slice(b) for b in blocks)]
        return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)

    def copy(self) -> "State":
        return State(self.t, self.x.copy(), self.P.copy(),
                     {k: Clone(c.id, c.t, c.q_GtoC.copy(), c.p_CinG.copy()) for k, c in self.clones.items()},
                     dict(self.consider), {k: v.copy() for k, v in self.estimated.items()})


def uncorrelated(P: np.ndarray, blocks) -> bool:
    """Whether the diagonal blocks ``blocks`` (slices) of ``P`` are mutually uncorrelated: every
    cross block exactly zero (a filter's Schmidt consider blocks of independent map errors, which
    no update writes, stay so). Callers that use it to factor or multiply by blocks fall back to
    the whole matrix when it is False."""
    blocks = [sl for sl in blocks if sl.stop > sl.start]
    return all(not P[sa, sb].any() for a, sa in enumerate(blocks) for sb in blocks[a + 1:])
