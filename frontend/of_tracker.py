"""Opportunistic-feature (OF) tracking between consecutive descent images (the paper's section III).

A feature is a Harris corner of the image in which its track starts (its *reference* image).
In every later OF image:

1. predict where the feature is: the terrain is the plane at the local mean DEM height, so the
   reference image maps to the new one through the homography induced by the estimated motion,
   ``H_ref->k = H_map->k H_map->ref^-1`` (both from the filter's pose estimates);
2. warp a template of the reference image with that homography into the new image's geometry,
   centred on the prediction (one ``warp`` call for every track: the sources are patches cut
   around each feature in its reference image);
3. search it with ``ncc`` in a small window of the new image around the prediction (one call),
   refine to subpixel; the template centre is the feature itself, so every observation of a track
   is the same ground point (no drift from chaining image-to-image matches);
4. a track ends when its feature is lost (weak or ambiguous peak, peak on the window edge, the
   prediction leaving the image), when it reaches ``track_length`` observations (below the
   filter's window N), or when the clone of one of its observations is about to be marginalized
   (:meth:`OfTracker.end_tracks_with`); new tracks start at corners away from the live ones.

Observations are full-resolution pixels (u = col, v = row), as the filter expects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fixedpoint.errors import ConfigError

from . import geometry as G
from .harris import select_corners
from .ml_matcher import Pyramid, bump_count, peak_ratio

#: Why a track ended in an image (keys of the per-image ``rejected`` counts); ``no_plane``: the
#: estimate left no terrain plane to predict with.
OF_REASONS = ("left_image", "template_border", "weak", "ambiguous", "edge", "length", "no_plane")


@dataclass(frozen=True)
class OfConfig:
    """Opportunistic-feature tracking settings.

    Attributes
    ----------
    max_tracks : int
        Live tracks at most (new corners top them up every OF image; default 40).
    track_length : int
        Observations per track at most (default 8; must stay below the filter's window).
    level : int
        Pyramid level the tracker works at (default 0: full resolution).
    template_px : int
        Template side (odd, at most the design's ``ncc.template_size``; default 15).
    search_px : int
        Search radius around the prediction, level pixels (default 6).
    min_score, max_peak_ratio, peak_exclusion_px :
        Peak acceptance as in :class:`frontend.ml_matcher.MlConfig` (defaults 0.75, 0.9, 2).
    min_distance_px : int
        A new corner closer than this to a live track (level pixels) is not started (default 20).
    corner_grid : (rows, cols)
    """

    max_tracks: int = 40
    track_length: int = 8
    level: int = 0
    template_px: int = 15
    search_px: int = 6
    min_score: float = 0.75
    max_peak_ratio: float = 0.9
    peak_exclusion_px: int = 2
    min_distance_px: int = 20
    corner_grid: tuple[int, int] = (4, 6)

    def __post_init__(self):
        def bad(name, msg):
            raise ConfigError(f"of.{name}: {msg}")

        if not 1 <= self.max_tracks <= 500:
            bad("max_tracks", f"must be in 1..500, got {self.max_tracks}")
        if self.track_length < 2:
            bad("track_length", f"must be >= 2, got {self.track_length}")
        if not 0 <= self.level <= 4:
            bad("level", f"must be in 0..4, got {self.level}")
        if not (5 <= self.template_px <= 255 and self.template_px % 2 == 1):
            bad("template_px", f"must be odd and in 5..255, got {self.template_px}")
        if self.search_px < 2:
            bad("search_px", f"must be >= 2, got {self.search_px}")
        if not -1.0 <= self.min_score < 1.0:
            bad("min_score", f"must be in [-1, 1), got {self.min_score}")
        if not 0 < self.max_peak_ratio <= 1.0:
            bad("max_peak_ratio", f"must be in (0, 1], got {self.max_peak_ratio}")
        if self.peak_exclusion_px < 1:
            bad("peak_exclusion_px", f"must be >= 1, got {self.peak_exclusion_px}")
        if self.min_distance_px < 1:
            bad("min_distance_px", f"must be >= 1, got {self.min_distance_px}")
        if len(self.corner_grid) != 2 or min(self.corner_grid) < 1:
            bad("corner_grid", f"must be two positive integers, got {self.corner_grid}")

    @property
    def patch_px(self) -> int:
        """Side of the source patch cut around a feature in its reference image: holds the
        template at any rotation and up to 1.3x magnification (a descending camera sees the
        ground grow, so the reference image needs less than the template)."""
        return int(2 * math.ceil(0.5 * 1.3 * math.sqrt(2.0) * self.template_px) + 4)


@dataclass
class Track:
    """One opportunistic feature."""

    tid: int
    ref_patch: np.ndarray      # (P, P) uint8 around the feature in its reference image (level)
    ref_origin: tuple          # (x0, y0) level pixel of the patch's top-left in the reference image
    ref_xy: np.ndarray         # (2,) feature at the level of the reference image
    ref_pose: tuple            # (R_GtoC, p_CinG) estimate of the reference image
    obs: list = field(default_factory=list)   # [(clone_id, (u, v))] full resolution
    alts: list = field(default_factory=list)  # altitude of each observation's image
    last_xy: np.ndarray | None = None          # latest level position
    truth: np.ndarray | None = None            # the true ground point (G), for statistics
    errors: list = field(default_factory=list)  # measured - true pixel, per later observation


class OfTracker:
    """Track bookkeeping for the MSCKF and the per-image tracking (see module docstring)."""

    def __init__(self, cfg: OfConfig, stages):
        self.cfg = cfg
        self.stages = stages
        self.tracks: list[Track] = []
        self._next = 0

    def reset(self) -> None:
        self.tracks = []
        self._next = 0

    def _ended(self, tracks) -> list:
        return [list(t.obs) for t in tracks if len(t.obs) >= 2]

    def end_tracks_with(self, clone_id: int) -> tuple[list, list]:
        """End every live track observed from ``clone_id``; returns (observation lists, tracks)."""
        gone = [t for t in self.tracks if any(c == clone_id for c, _ in t.obs)]
        self.tracks = [t for t in self.tracks if t not in gone]
        return self._ended(gone), gone

    def step(self, pyr: Pyramid, clone_id: int, plane: G.Plane, K, R_GtoC, p_CinG, alt: float,
             truth=None) -> dict:
        """Track the live features into a new image and start new ones.

        Parameters
        ----------
        pyr : Pyramid of the new image
        clone_id : int, the filter's clone of this image
        plane : the terrain plane (geometry.Plane) for the motion homographies
        K, R_GtoC, p_CinG : intrinsics and the pose estimate of this image
        alt : altitude of the image (for statistics)
        truth : object or None
            The simulator's view of this image, for statistics only: ``truth.backproject(xy
            (n, 2) full-resolution pixels) -> (n, 3)`` true ground points in G, and
            ``truth.project(p (n, 3)) -> (n, 2)`` pixels of points under the true pose.

        Returns
        -------
        dict with ``ended`` (observation lists of the tracks that ended, >= 2 observations),
        ``ended_tracks``, ``tracked``, ``started``, ``rejected`` (reason counts), ``errors``
        ((n, 4): measured - true pixel (e_u, e_v) and the measured pixel (u, v) of this image's
        observations after their track's first).
        """
        cfg = self.cfg
        L = cfg.level
        f = 2.0 ** L
        img = pyr.level(L)
        rows, cols = img.shape
        T = cfg.template_px
        h = (T - 1) // 2
        P = cfg.patch_px
        rej: dict = {}
        H_m2k = G.map_to_image(plane, K, R_GtoC, p_CinG)
        S, Si = G.scaling(1.0 / f), G.scaling(f)
        ended: list[Track] = []
        alive: list[Track] = []
        errors = np.zeros((0, 4))
        # 1. predictions of every live track in the new image (level pixels)
        W = T + 2 * (cfg.search_px + 1)
        R = W - T + 1
        pend, Hs, srcs, origins = [], [], [], []
        for t in self.tracks:
            # reference level -> new level, both through the same terrain plane
            H_refk = S @ H_m2k @ np.linalg.inv(G.map_to_image(plane, K, *t.ref_pose)) @ Si
            q = G.apply(H_refk, t.ref_xy[None, :])[0]
            if not np.isfinite(q).all():
                bump_count(rej, "left_image")
                ended.append(t)
                continue
            r0 = int(round(q[1] - h - (R - 1) / 2))
            c0 = int(round(q[0] - h - (R - 1) / 2))
            if r0 < 0 or c0 < 0 or r0 + W > rows or c0 + W > cols:
                bump_count(rej, "left_image")
                ended.append(t)
                continue
            # template pixel (x, y) = new-level pixel (q - h + (x, y)) seen in the reference patch
            H_t = G.translation(-t.ref_origin[0], -t.ref_origin[1]) @ np.linalg.inv(H_refk) \
                @ G.translation(q[0] - h, q[1] - h)
            pend.append((t, q, r0, c0))
            Hs.append(H_t)
            srcs.append(t.ref_patch)
        # 2. one warp call and one NCC call for every live track
        if pend:
            wres = self.stages.warp(np.stack(srcs), np.stack(Hs), (T, T), keep_coords=False)
            tpl = wres.image_u8()
            inside = np.asarray(wres.border).reshape(-1) == 0
            win = np.stack([img[r0:r0 + W, c0:c0 + W] for _, _, r0, c0 in pend])
            for k in np.flatnonzero(~inside):
                bump_count(rej, "template_border")
                ended.append(pend[k][0])
            sel = np.flatnonzero(inside)
            if sel.size:
                res = self.stages.ncc(np.ascontiguousarray(tpl[sel]), np.ascontiguousarray(win[sel]))
                score = res.score_value.reshape(len(sel), R, R)
                peak = np.asarray(res.peak).reshape(len(sel), 2)
                top = np.asarray(res.peak_score_value).reshape(-1)
                loc = np.asarray(res.location).reshape(len(sel), 2)
                ratio = peak_ratio(score, peak, cfg.peak_exclusion_px)
                edge = (peak[:, 0] == 0) | (peak[:, 1] == 0) | (peak[:, 0] == R - 1) | (peak[:, 1] == R - 1)
                new_errs = []
                for j, k in enumerate(sel):
                    t, q, r0, c0 = pend[k]
                    if top[j] < cfg.min_score:
                        bump_count(rej, "weak")
                        ended.append(t)
                        continue
                    if ratio[j] > cfg.max_peak_ratio:
                        bump_count(rej, "ambiguous")
                        ended.append(t)
                        continue
                    if edge[j]:
                        bump_count(rej, "edge")
                        ended.append(t)
                        continue
                    xy = np.array([c0 + loc[j, 1] + h, r0 + loc[j, 0] + h])
                    u, v = float(xy[0] * f), float(xy[1] * f)
                    t.obs.append((clone_id, (u, v)))
                    t.alts.append(float(alt))
                    t.last_xy = xy
                    if truth is not None and t.truth is not None:
                        e = np.array([u, v]) - truth.project(t.truth[None, :])[0]
                        t.errors.append(e)
                        new_errs.append((e[0], e[1], u, v))
                    if len(t.obs) >= cfg.track_length:
                        bump_count(rej, "length")
                        ended.append(t)
                    else:
                        alive.append(t)
                if new_errs:
                    errors = np.array(new_errs)
        tracked = len(alive) + sum(1 for t in ended if t.obs and t.obs[-1][0] == clone_id)
        # 3. new tracks at corners away from the live ones
        started = 0
        need = cfg.max_tracks - len(alive)
        if need > 0:
            margin = P // 2 + 1
            if 2 * margin < min(rows, cols):
                cand = select_corners(img, min(4 * need, 400), margin=margin, grid=cfg.corner_grid,
                                      min_distance=max(3, cfg.min_distance_px // 2),
                                      response=self.stages.step("corner_response"))
                taken = np.array([t.last_xy for t in alive if t.last_xy is not None]).reshape(-1, 2)
                new = []
                for r, c in cand:
                    xy = np.array([float(c), float(r)])
                    if taken.size and np.min(np.max(np.abs(taken - xy), axis=1)) < cfg.min_distance_px:
                        continue
                    new.append(xy)
                    taken = np.vstack([taken, xy[None, :]])
                    if len(new) >= need:
                        break
                if new:
                    new = np.array(new)
                    truths = truth.backproject(new * f) if truth is not None else None
                    for i, xy in enumerate(new):
                        x0, y0 = int(xy[0]) - P // 2, int(xy[1]) - P // 2
                        t = Track(self._next, np.ascontiguousarray(img[y0:y0 + P, x0:x0 + P]), (x0, y0), xy.copy(),
                                  (np.asarray(R_GtoC, float), np.asarray(p_CinG, float)), [(clone_id, (float(xy[0] * f), float(xy[1] * f)))], [float(alt)], xy.copy(),
                                  None if truths is None else truths[i])
                        self._next += 1
                        alive.append(t)
                        started += 1
        self.tracks = alive
        return {"ended": self._ended(ended), "ended_tracks": ended, "tracked": tracked, "started": started,
                "rejected": rej, "errors": errors, "live": len(alive)}
