"""The ML updater (eqs. 14–17): mapped landmarks seen from one clone → a gated, whitened block.

:class:`UpdaterML` turns one :class:`MlBatch` into the block the joint update
(:meth:`estimator.ekf.Ekf.update`) stacks; it never changes the state. Pipeline of
:meth:`UpdaterML.prepare`:

1. check the inputs (consider blocks named, clone in the window, shapes, map Jacobians);
2. drop non-finite measurements and landmarks;
3. correct the pixels by the estimated camera blocks and take their Jacobians;
4. residuals and Jacobians (eqs. 14–16, :meth:`UpdaterML.rows`);
5. drop landmarks behind the camera or predicted far outside the image;
6. χ² gate per landmark (2 dof) against the prior (section IV-F).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.quaternion import quat_to_rot_kernel

from .errors import EstimatorError, UnknownCloneError
from .measurements import project_jacobians
from .state_helper import covariance_product, schmidt_slices
from .updater_helper import Updater, UpdateReport, bump, chi2_threshold

__all__ = ["MlBatch", "UpdaterML"]


@dataclass
class MlBatch:
    """Mapped-landmark measurements of one image (eq. 14).

    clone_id : the clone of the image's own time (from :meth:`Ekf.augment`).
    uv : (K, 2) measured pixels (u = column, v = row).
    p_LinG : (K, 3) landmark positions in G as the map gives them, m.
    map_block : name of a consider block (:meth:`Ekf.add_map_consider`) holding error common to
        these landmarks (the map's registration), or a sequence of names (e.g. the registration
        and the error local to this image's footprint), or None: the landmarks are exact.
    map_jac : per block, (K, 3, d) ``∂p_L,true/∂b`` in G for the block's d parameters (e.g.
        shift, offset, rotation, scale: :func:`sim.mapping.registration_jacobian_ned`) or None
        for a 3-D shift in G (the identity); one array/None, or a sequence like ``map_block``.
    p_cov : (3, 3) or (K, 3, 3) covariance (m², in G) of each landmark's own map error (the part
        not common to the map: DEM noise, rectification), or None. It enters each measurement's
        noise as ``σ² I + J Σ_L Jᵀ`` (J the projection's Jacobian with respect to the landmark).
    """

    clone_id: int
    uv: np.ndarray
    p_LinG: np.ndarray
    map_block: str | None = None
    p_cov: np.ndarray | None = None
    map_jac: np.ndarray | None = None


@dataclass
class _MlBlock:
    """Accepted landmarks of one clone, kept so an iterated update can relinearize them."""

    clone_id: int
    uv: np.ndarray      # (K, 2)
    p_LinG: np.ndarray  # (K, 3)
    sigma: float
    maps: tuple = ()                   # ((consider block name, (K, 3, d) Jacobian or None), ...)
    p_cov: np.ndarray | None = None    # (K, 3, 3) or None
    pix: tuple = ()                    # ((camera consider block name, (K, 2, d) pixel Jacobian), ...)

    def consider_names(self) -> list:
        return [name for name, _ in self.maps] + [name for name, _ in self.pix]

    def blocks(self) -> list:
        return [self.clone_id] + self.consider_names()

    def subset(self, keep: np.ndarray) -> "_MlBlock":
        return _MlBlock(self.clone_id, self.uv[keep], self.p_LinG[keep], self.sigma,
                        tuple((n, None if J is None else J[keep]) for n, J in self.maps),
                        None if self.p_cov is None else self.p_cov[keep],
                        tuple((n, J[keep]) for n, J in self.pix))

    def corrected_uv(self, d_consider: dict) -> np.ndarray:
        """The measurements less what camera-block corrections ``{name: (d,)}`` explain."""
        uv = self.uv
        for n, J in self.pix:
            if n in d_consider:
                uv = uv - J @ d_consider[n]
        return uv

    def shifted(self, d_consider: dict) -> np.ndarray:
        """The landmarks moved by consider-block corrections ``{name: (d,)}``."""
        p = self.p_LinG
        for n, J in self.maps:
            db = d_consider[n]
            p = p + (db if J is None else J @ db)
        return p


class UpdaterML(Updater):
    """Mapped-landmark rows for the joint update (parameters: :class:`Updater`)."""

    def rows(self, q_GtoC, p_CinG, uv, p_LinG, sigma, maps=(), p_cov=None, pix=()):
        """Whitened residuals (K, 2) and Jacobians (K, 2, 6) over [δθ_C, p̃_C] — (K, 2, 6 + Σd) with
        consider blocks ``maps`` ((name, J), ...), whose errors move the landmarks:
        ``∂h/∂b = ∂h/∂p_L ∂p_L/∂b`` with ``∂h/∂p_L = −∂h/∂p_C`` and ``∂p_L/∂b = J`` (identity
        when None), then camera blocks ``pix`` ((name, (K, 2, d)), ...), whose errors move the
        measured pixels directly —; depths (K,); predicted pixels (K, 2).

        Whitening: by σ, or with ``p_cov`` by the Cholesky factor of each landmark's
        ``σ² I + Hp Σ_L Hpᵀ`` (the landmark's own map error seen in the image).
        """
        cam = self.camera
        R = quat_to_rot_kernel(q_GtoC)
        uv_hat, Hth, Hp, pc = project_jacobians(R, p_CinG, p_LinG, cam.fx, cam.fy, cam.cx, cam.cy)
        parts = [Hth, Hp] + [-Hp if J is None else -Hp @ J for _, J in maps] + [J for _, J in pix]
        H = np.concatenate(parts, axis=2)
        r = uv - uv_hat
        if p_cov is None:
            return r / sigma, H / sigma, pc[:, 2], uv_hat
        C = Hp @ p_cov @ np.transpose(Hp, (0, 2, 1))
        C[:, 0, 0] += sigma * sigma
        C[:, 1, 1] += sigma * sigma
        # closed-form 2x2 Cholesky C = L Lᵀ and L⁻¹ applied to r and H
        l11 = np.sqrt(C[:, 0, 0])
        l21 = C[:, 1, 0] / l11
        l22 = np.sqrt(np.maximum(C[:, 1, 1] - l21 * l21, 1e-30))
        r0 = r[:, 0] / l11
        r1 = (r[:, 1] - l21 * r0) / l22
        H0 = H[:, 0, :] / l11[:, None]
        H1 = (H[:, 1, :] - l21[:, None] * H0) / l22[:, None]
        return np.stack([r0, r1], axis=1), np.stack([H0, H1], axis=1), pc[:, 2], uv_hat

    def prepare(self, state, item, sigma, rep: UpdateReport, pending=()) -> _MlBlock | None:
        """The accepted block of one :class:`MlBatch` (or ``(clone_id, uv, p_LinG)``), or None.

        ``pending``: the ``(t, clone id)`` augmentations scheduled but not yet carried out.
        Rejections are counted in ``rep``; bad inputs (not bad measurements) raise.
        """
        # 1. inputs: the batch, its consider blocks and Jacobians, its clone
        map_block, p_cov, map_jac = None, None, None
        if isinstance(item, MlBatch):
            cid, uv, pl = item.clone_id, item.uv, item.p_LinG
            map_block, p_cov, map_jac = item.map_block, item.p_cov, item.map_jac
        else:
            cid, uv, pl = item
        cid = int(cid)
        names = [] if map_block is None else [map_block] if isinstance(map_block, str) else list(map_block)
        jacs = [map_jac] * len(names) if map_jac is None or isinstance(map_jac, np.ndarray) else list(map_jac)
        if len(jacs) != len(names):
            raise EstimatorError(f"ML update: {len(names)} consider blocks but {len(jacs)} Jacobians")
        for name in names:
            if name not in state.consider:
                raise EstimatorError(f"ML update: no consider block {name!r} (add it with add_map_consider)")
        if any(pid == cid for _, pid in pending):
            raise UnknownCloneError(f"clone {cid} is scheduled for a time not yet reached "
                                    f"(filter time {state.t}); propagate past it first")
        clone = state.clone(cid)
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        pl = np.asarray(pl, dtype=np.float64).reshape(-1, 3)
        if uv.shape[0] != pl.shape[0]:
            raise EstimatorError(f"ML update: {uv.shape[0]} measurements but {pl.shape[0]} landmarks")
        if uv.shape[0] == 0:
            return None
        if p_cov is not None:
            p_cov = np.asarray(p_cov, dtype=np.float64)
            p_cov = np.broadcast_to(p_cov, (uv.shape[0], 3, 3)).copy() if p_cov.shape == (3, 3) else p_cov
            if p_cov.shape != (uv.shape[0], 3, 3) or not np.all(np.isfinite(p_cov)):
                raise EstimatorError(f"ML update: p_cov must be a finite (3, 3) or ({uv.shape[0]}, 3, 3) array, "
                                     f"got shape {p_cov.shape}")
        maps = []
        for name, J in zip(names, jacs):
            sl = state.block_slice(name)
            d = sl.stop - sl.start
            if J is None and d != 3:
                raise EstimatorError(f"ML update: block {name!r} has {d} parameters; give map_jac (K, 3, {d})")
            if J is not None:
                J = np.asarray(J, dtype=np.float64)
                if J.shape != (uv.shape[0], 3, d) or not np.all(np.isfinite(J)):
                    raise EstimatorError(f"ML update: map_jac of {name!r} must be a finite ({uv.shape[0]}, 3, {d}) "
                                         f"array, got shape {J.shape}")
            maps.append((name, J))
        prm = self.params
        cam = self.camera
        # 2. non-finite measurements or landmarks
        good = np.isfinite(uv).all(axis=1) & np.isfinite(pl).all(axis=1)
        bump(rep.ml_rejected, "nan", int((~good).sum()))
        blk = _MlBlock(clone.id, uv, pl, sigma, tuple(maps), p_cov).subset(good)
        uv, pl = blk.uv, blk.p_LinG
        if uv.shape[0] == 0:
            return None
        # 3. the estimated calibration's correction and the camera blocks' Jacobians
        if state.estimated:
            blk.uv = uv = self.pixels.calibrated(state, uv)
        blk.pix = self.pixels.jacobians(state, uv)
        # 4. residuals and Jacobians (eqs. 14–16)
        r, H, Z, uv_hat = self.rows(clone.q_GtoC, clone.p_CinG, uv, pl, sigma, blk.maps, blk.p_cov, blk.pix)
        # 5. behind the camera, or predicted far outside the image
        front = Z > prm.min_depth_m
        bump(rep.ml_rejected, "behind", int((~front).sum()))
        inside = np.ones(front.shape, dtype=bool)
        if cam.width is not None and cam.height is not None:
            m = prm.max_outside_px
            with np.errstate(invalid="ignore"):
                inside = ((uv_hat[:, 0] > -0.5 - m) & (uv_hat[:, 0] < cam.width - 0.5 + m)
                          & (uv_hat[:, 1] > -0.5 - m) & (uv_hat[:, 1] < cam.height - 0.5 + m))
        out = front & ~inside
        bump(rep.ml_rejected, "outside", int(out.sum()))
        keep = front & inside
        if not keep.any():
            return None
        r, H, blk = r[keep], H[keep], blk.subset(keep)
        # 6. χ² gate per landmark (2 dof) against the prior covariance of the blocks it touches
        if prm.gate_confidence > 0:
            ix = state.indices(blk.blocks())
            # one (k, k) x (k, 2K) product (P's consider blocks kept apart when uncorrelated),
            # then each landmark's 2 x 2 (a stacked matmul over K landmarks is not one BLAS call)
            HP = covariance_product(state.P, ix, ix, H.reshape(-1, H.shape[2]).T,
                                    schmidt_slices(state, blk.consider_names())).T.reshape(H.shape)
            S = np.einsum("kij,klj->kil", HP, H) + np.eye(2)
            det = S[:, 0, 0] * S[:, 1, 1] - S[:, 0, 1] * S[:, 1, 0]
            g = (S[:, 1, 1] * r[:, 0] ** 2 - (S[:, 0, 1] + S[:, 1, 0]) * r[:, 0] * r[:, 1]
                 + S[:, 0, 0] * r[:, 1] ** 2) / det
            ok = np.isfinite(g) & (g <= chi2_threshold(prm.gate_confidence, 2))
            bump(rep.ml_rejected, "chi2", int((~ok).sum()))
            rep.ml_chi2.extend(g[ok].tolist())
            if not ok.any():
                return None
            blk = blk.subset(ok)
        rep.ml_used += blk.uv.shape[0]
        return blk
