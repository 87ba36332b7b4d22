"""The OF updater (eqs. 18–19): an ended feature track → a triangulated, projected, gated block.

:class:`UpdaterOF` turns one :class:`OfTrack` into the block the joint update
(:meth:`estimator.ekf.Ekf.update`) stacks; it never changes the state. Pipeline of
:meth:`UpdaterOF.prepare`:

1. keep the usable observations (finite, of a clone in the window, one per clone);
2. correct the pixels by the estimated camera blocks;
3. triangulate the feature from the clones (Gauss–Newton, inverse depth);
4. residuals and Jacobians of every observation (eq. 18);
5. project onto the left nullspace of the feature's Jacobian (eq. 19, Givens rotations);
6. χ² gate of the track (2M − 3 dof) against the prior (section IV-F).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.quaternion import quat_to_rot_kernel

from .measurements import TRI_BEHIND, TRI_OK, nullspace_project, project_jacobians, triangulate
from .state import CLONE_DIM
from .updater_helper import Updater, UpdateReport, bump, chi2_threshold

__all__ = ["OfTrack", "UpdaterOF"]


@dataclass
class OfTrack:
    """An opportunistic feature: its observations ``[(clone_id, (u, v)), ...]`` (eq. 18)."""

    observations: list
    feature_id: Any = None


@dataclass
class _OfBlock:
    """A projected OF residual (eq. 19), whitened: rows of ``H`` over ``clone_ids`` blocks."""

    clone_ids: list
    H: np.ndarray  # (2M−3, 6M)
    r: np.ndarray  # (2M−3,)
    consider: tuple = ()  # ((camera consider block name, (2M−3, d) rows), ...)


class UpdaterOF(Updater):
    """Opportunistic-feature rows for the joint update (parameters: :class:`Updater`)."""

    def __init__(self, params, camera, pixels):
        super().__init__(params, camera, pixels)
        self._cache: dict | None = None      # clone rotations for the update in progress

    def begin(self) -> None:
        """Start an update: the clones' rotations are taken afresh at the next track."""
        self._cache = None

    def clone_cache(self, state) -> dict:
        """{clone id: (position in the window, C(q_GtoC), p_CinG)} for the current update."""
        if self._cache is None:
            self._cache = {cid: (i, quat_to_rot_kernel(c.q_GtoC), c.p_CinG)
                           for i, (cid, c) in enumerate(state.clones.items())}
        return self._cache

    def prepare(self, state, track, sigma, rep: UpdateReport) -> _OfBlock | None:
        """The accepted block of one :class:`OfTrack` (or list of observations), or None.

        Rejections and dropped observations are counted in ``rep``.
        """
        obs = track.observations if isinstance(track, OfTrack) else track
        prm = self.params
        cam = self.camera
        st = state
        cache = self.clone_cache(state)
        # 1. usable observations
        ids: list[int] = []
        uvs: list = []
        seen = set()
        for cid, uv in obs:
            cid = int(cid)
            try:
                u, v = float(uv[0]), float(uv[1])
                ok = len(uv) == 2 and math.isfinite(u + v)
            except (TypeError, IndexError, ValueError):
                ok = False
            if not ok:
                bump(rep.of_obs_dropped, "nan")
            elif cid not in cache:
                bump(rep.of_obs_dropped, "clone_gone")
            elif cid in seen:
                bump(rep.of_obs_dropped, "duplicate")
            else:
                seen.add(cid)
                ids.append(cid)
                uvs.append((u, v))
        M = len(ids)
        if M < prm.of_min_observations:
            bump(rep.of_rejected, "too_short")
            return None
        # 2. the estimated calibration's correction
        uv = np.array(uvs)
        if st.estimated:
            uv = self.pixels.calibrated(st, uv)
        # 3. triangulation
        R = np.array([cache[c][1] for c in ids])
        pC = np.array([cache[c][2] for c in ids])
        xy = np.empty((M, 2))
        xy[:, 0] = (uv[:, 0] - cam.cx) / cam.fx
        xy[:, 1] = (uv[:, 1] - cam.cy) / cam.fy
        pf, status, _ = triangulate(R, pC, xy, cam.fx, cam.fy, prm.tri_max_iterations,
                                    prm.tri_max_condition, prm.min_depth_m)
        if status != TRI_OK:
            bump(rep.of_rejected, "behind" if status == TRI_BEHIND else "triangulation")
            return None
        # 4. residuals and Jacobians: observation i fills rows 2i..2i+1, columns of its clone
        # block 6i..6i+5 (eq. 18)
        uv_hat, Hth, Hp, pc = project_jacobians(R, pC, pf, cam.fx, cam.fy, cam.cx, cam.cy)
        r = ((uv - uv_hat) / sigma).reshape(-1)
        Hx4 = np.zeros((M, 2, M, CLONE_DIM))
        ar = np.arange(M)
        Hx4[ar, :, ar, 0:3] = Hth / sigma
        Hx4[ar, :, ar, 3:6] = Hp / sigma
        Hx = Hx4.reshape(2 * M, CLONE_DIM * M)
        Hf = (-Hp / sigma).reshape(-1, 3)
        pix = self.pixels.jacobians(st, uv)
        if pix:
            # the calibration's error moves every observation: its columns are projected with the rest
            Hx = np.concatenate([Hx] + [J.reshape(2 * M, -1) / sigma for _, J in pix], axis=1)
        # 5. eq. 19 by Givens rotations
        Ho, ro = nullspace_project(Hf, Hx, r)
        consider, at = [], CLONE_DIM * M
        for name, J in pix:
            consider.append((name, Ho[:, at:at + J.shape[2]]))
            at += J.shape[2]
        # 6. χ² gate of the whole track
        if prm.gate_confidence > 0:
            idx = st.indices(ids + [name for name, _ in pix])
            S = Ho @ st.P[np.ix_(idx, idx)] @ Ho.T
            S[np.diag_indices_from(S)] += 1.0
            try:
                g = float(ro @ np.linalg.solve(S, ro))
            except np.linalg.LinAlgError:
                g = math.inf
            if not (g <= chi2_threshold(prm.gate_confidence, Ho.shape[0])):
                bump(rep.of_rejected, "chi2")
                return None
            rep.of_chi2.append(g)
        rep.of_used += 1
        return _OfBlock(ids, Ho[:, :CLONE_DIM * M], ro, tuple(consider))
