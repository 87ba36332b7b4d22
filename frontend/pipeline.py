"""The image front end in the closed loop: rendered images -> ML matches and OF tracks -> the EKF.

:func:`make_frontend` builds an :class:`ImageFrontend` whose FPGA stages (``fft_match``, ``warp``,
``ncc``) are the float references (``"float"``) or the bit-accurate models of a hardware design
(``"fixed"``), selectable per stage (:mod:`frontend.stages`). It offers the interface
:func:`studies.descend.run_descent` expects of an image front end::

    fe = make_frontend("fixed", design="design.toml")     # or design=FrontendConfig(...)
    fe.start(world, seed)
    m = fe.ml(event, estimate)            # -> frontend.oracle.MlMeasurement (uv, p_LinG, sigma_px)
    tracks, sigma = fe.of(event, clone_id, estimate)       # ended OF tracks, σ px
    tracks = fe.end_tracks_with(clone_id)                  # before that clone is marginalized
    fe.noise                                               # the NoiseModel the σ come from
    fe.image_stats, fe.summary()                           # per-image and run statistics

Per image (docs/design.md, "The closed loop, one image"):

1. Render the image at the event time (the simulator's true camera; seeded per frame); rectify
   it with the calibrated camera's distortion when it has one (``world.calibrated_camera``: the
   front end and the filter never see the true intrinsics).
2. ML images (:mod:`frontend.ml_matcher`): predict the homography from the estimate, FFT
   pre-alignment while the pose is very uncertain, Harris corners, warped templates, NCC in
   covariance-sized map windows, subpixel, rejection, DEM lookup. The coarse map (~7 m/px) in ML
   phase 1, the fine one (1 m/px) after, as the oracle does.
3. OF images (:mod:`frontend.of_tracker`): track features with motion-predicted, warped
   templates; hand the ended tracks to the filter.
4. Statistics against the truth the simulator knows: each landmark projected with the true pose
   against its measured pixel; each OF observation against the projection of its true ground
   point. They never feed back into the measurements.

The σ told to the filter is a stated model (:class:`NoiseConfig`: a pixel floor and the map
matching error seen at the camera's scale, close to what the default design measures) or a noise
model measured from closed-loop runs (``noise.noise_model``, :mod:`frontend.characterize`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, make_dataclass
from pathlib import Path

import numpy as np

from fixedpoint.errors import ConfigError, WorkbenchError
from fixedpoint.settings import from_dict, load_toml, to_dict

from . import geometry as G
from .ml_matcher import ML_REASONS, CoarseAligner, CoarseConfig, MatchError, MlConfig, Pyramid, consensus, \
    match_templates, plane_height, predict, search_sigma3
from .noise_model import NoiseModel
from .of_tracker import OF_REASONS, OfConfig, OfTracker
from .oracle import MlMeasurement
from hdl_models import stages as stage_registry

from .stages import STAGES, StageSelection, Stages

KINDS = ("float", "fixed")


class PipelineError(WorkbenchError):
    """A front end that cannot be built or run as asked."""


@dataclass(frozen=True)
class NoiseConfig:
    """What σ the front end tells the filter, and what counts as an outlier in its statistics.

    Attributes
    ----------
    ml_sigma_px : float
        Floor of the ML σ per coordinate, image pixels (default 0.08).
    ml_sigma_map_px : float
        Matching error on the fine map in map pixels (default 0.15), seen at the camera's scale:
        the ML σ is ``hypot(ml_sigma_px, ml_sigma_map_px * image px per map px)``. A 1 m/px map
        seen from 230 m (0.2 m/px) makes 0.15 map px 0.75 image px. The default design measures
        0.12-0.14 map px from 1600 m to 230 m (``frontend.characterize``).
    ml_sigma_coarse_map_px : float
        The same for the coarse map of ML phase 1 (default 0.6): at ~7 m/px the band-limited map
        and the image at half its resolution differ more (measured 0.5 map px, ~1.1 image px at
        3800 m), and the errors of one region repeat in every image that sees it, so the
        stated value is above the measured one.
    of_sigma_px : float
        OF σ per coordinate at the tracker's pyramid level (default 0.08, scaled by 2**level;
        measured 0.05 px at 300 m to 0.10 px below 100 m).
    noise_model : str
        A measured noise model (JSON, ``visinav-noise/1``, :mod:`frontend.characterize`); when
        set, its σ at the estimated altitude replace the stated ones above.
    use_filter_sigma : bool
        With a measured model, tell the filter its ``sigma_filter_px`` (the σ that also covers
        the error common to one image's measurements, which a filter assuming independent
        errors cannot see) where the file has it, else its ``sigma_px`` (default true).
    outlier_sigma : float
        In the statistics, a measurement whose error exceeds this many told σ (and 2 px) is an
        outlier (default 5).
    """

    ml_sigma_px: float = 0.08
    ml_sigma_map_px: float = 0.15
    ml_sigma_coarse_map_px: float = 0.6
    of_sigma_px: float = 0.08
    noise_model: str = ""
    use_filter_sigma: bool = True
    outlier_sigma: float = 5.0

    def __post_init__(self):
        for n in ("ml_sigma_px", "of_sigma_px", "outlier_sigma"):
            if not getattr(self, n) > 0:
                raise ConfigError(f"noise.{n} must be > 0, got {getattr(self, n)}")
        for n in ("ml_sigma_map_px", "ml_sigma_coarse_map_px"):
            if not getattr(self, n) >= 0:
                raise ConfigError(f"noise.{n} must be >= 0, got {getattr(self, n)}")


def _check_overrides(self):
    for s in STAGES:
        v = getattr(self, s)
        if v not in ("",) + KINDS:
            raise ConfigError(f"stages.{s} must be float, fixed or empty, got {v!r}")


#: Per-stage implementation overrides, the ``[stages]`` table: one field per pipeline stage of the
#: registry, ``"float"``/``"fixed"``; empty: the front end's kind.
StageOverrides = make_dataclass("StageOverrides", [(s, str, "") for s in STAGES], frozen=True,
                                namespace={"__post_init__": _check_overrides})
StageOverrides.__module__ = __name__
StageOverrides.__doc__ = "Per-stage implementation overrides (``\"float\"``/``\"fixed\"``; empty: the front end's kind)."


@dataclass(frozen=True)
class PipelineConfig:
    """The image pipeline (TOML tables ``[ml]``, ``[coarse]``, ``[of]``, ``[noise]``, ``[stages]``).

    Attributes
    ----------
    ml : MlConfig
    coarse : CoarseConfig
    of : OfConfig
    noise : NoiseConfig
    stages : StageOverrides
    render_noise : bool
        Render images with sensor noise (default true).
    truth_stats : bool
        Compute the error statistics against the truth (default true; costs a back-projection
        per new OF track).
    """

    ml: MlConfig = field(default_factory=MlConfig)
    coarse: CoarseConfig = field(default_factory=CoarseConfig)
    of: OfConfig = field(default_factory=OfConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    stages: StageOverrides = field(default_factory=StageOverrides)
    render_noise: bool = True
    truth_stats: bool = True


def load_pipeline_config(path_or_dict) -> PipelineConfig:
    """A :class:`PipelineConfig` from a TOML file (table ``[pipeline]`` or the top level) or dict."""
    if path_or_dict is None:
        return PipelineConfig()
    if isinstance(path_or_dict, PipelineConfig):
        return path_or_dict
    data = path_or_dict if isinstance(path_or_dict, dict) else load_toml(path_or_dict)
    data = data.get("pipeline", data)
    return from_dict(PipelineConfig, data, "pipeline")


# ----------------------------------------------------------------------------------------------
# the simulator's truth, for statistics only


class TruthView:
    """True camera pose of one image: projection of points and back-projection onto the true
    terrain (``world.surface``). Statistics only; never used for a measurement.

    Pixels are those of the image the front end works in: the rectified image of the calibrated
    camera (``world.calibrated_camera``). :meth:`project` gives the pixel the filter's model
    predicts under the true pose (calibrated intrinsics), so an error against it is the error the
    filter sees, calibration error included; :meth:`backproject` follows a pixel's physical ray
    (the calibrated model's distortion back to the raw image, the true lens to the ray). With
    the true camera as the calibrated one both are the plain pinhole of ``world.camera``.
    """

    def __init__(self, world, t: float):
        st = world.trajectory.state(float(t))
        self.R_GtoC, self.p_CinG = world.camera.pose(st.q_GtoB, st.p_BinG)
        self.true_cam = world.camera
        self.cam = getattr(world, "calibrated_camera", world.camera)
        self.local = world.local
        self.surface = world.surface

    def project(self, p_inG) -> np.ndarray:
        p = (np.atleast_2d(np.asarray(p_inG, float)) - self.p_CinG) @ self.R_GtoC.T
        out = np.full((len(p), 2), np.nan)
        ok = p[:, 2] > 1e-6
        out[ok, 0] = self.cam.fx * p[ok, 0] / p[ok, 2] + self.cam.cx
        out[ok, 1] = self.cam.fy * p[ok, 1] / p[ok, 2] + self.cam.cy
        return out

    def _rays(self, xy) -> np.ndarray:
        # physical rays (Z = 1) in C of rectified pixels xy (n, 2)
        cal, tru = self.cam, self.true_cam
        if cal is tru and not tru.distorted:
            return cal.pixel_to_ray(xy[:, 0], xy[:, 1])
        raw = cal.normalized_to_pixel(np.stack([(xy[:, 0] - cal.cx) / cal.fx, (xy[:, 1] - cal.cy) / cal.fy], axis=1))
        return tru.pixel_to_ray(raw[:, 0], raw[:, 1])

    def backproject(self, xy) -> np.ndarray:
        """Ground points (n, 3) in G seen at full-resolution pixels ``xy`` (n, 2): the ray meets
        the true surface (fixed-point iteration on the height: slopes are gentle)."""
        xy = np.atleast_2d(np.asarray(xy, float))
        d_C = self._rays(xy)
        d_N = self.local.vec_to_ned(d_C @ self.R_GtoC)
        o = self.local.to_ned(self.p_CinG)
        h = np.full(len(xy), float(self.surface.height(o[0], o[1])))
        for _ in range(30):
            s = (-o[2] - h) / d_N[:, 2]
            n, e = o[0] + s * d_N[:, 0], o[1] + s * d_N[:, 1]
            h_new = np.asarray(self.surface.height(n, e), float)
            if np.max(np.abs(h_new - h)) < 1e-4:
                h = h_new
                break
            h = h_new
        s = (-o[2] - h) / d_N[:, 2]
        ned = o[None, :] + s[:, None] * d_N
        return self.local.from_ned(ned)


# ----------------------------------------------------------------------------------------------


def _plain(obj):
    """JSON-safe copy: numpy scalars to Python, non-finite floats to None (results.json refuses NaN)."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(float(obj)) else None
    return obj


def _err_stats(e: np.ndarray, sigma: float | None = None, outlier_sigma: float = 5.0) -> dict:
    """Summary of measured-minus-true pixel errors (n, 2)."""
    e = np.asarray(e, float).reshape(-1, 2)
    e = e[np.isfinite(e).all(axis=1)]
    if not len(e):
        return {"n": 0}
    norm = np.linalg.norm(e, axis=1)
    out = {"n": int(len(e)), "bias_u": float(e[:, 0].mean()), "bias_v": float(e[:, 1].mean()),
           "std": float(np.std(e, axis=0).mean()), "rms": float(np.sqrt(np.mean(e ** 2))),
           "median_abs": float(np.median(np.abs(e))), "max": float(norm.max())}
    if sigma is not None:
        thr = max(2.0, outlier_sigma * sigma)
        inl = e[norm <= thr]
        out["outliers"] = int(len(e) - len(inl))
        out["std_inliers"] = float(np.std(inl, axis=0).mean()) if len(inl) > 1 else float("nan")
    return out


class ImageFrontend:
    """The image pipeline with float or bit-accurate FPGA stages (see module docstring)."""

    needs_estimate = True

    def __init__(self, kind: str, design, config: PipelineConfig):
        if kind not in KINDS:
            raise PipelineError(f"front end kind must be one of {', '.join(KINDS)}, got {kind!r}")
        self.kind = kind
        self.design = design
        self.config = config
        o = config.stages
        self.selection = StageSelection(all=kind, **{s: getattr(o, s) or None for s in STAGES})
        self.stages = Stages(self.selection, design)
        self._check_design()
        self.noise = self._noise_model(config)
        self.aligner = CoarseAligner(self.stages, config.coarse)
        self.tracker = OfTracker(config.of, self.stages)
        self.world = None
        self.seed = 0
        self._reset_stats()

    # -- setup ------------------------------------------------------------------------------------
    @staticmethod
    def _noise_model(config) -> NoiseModel:
        """What the σ told to the filter come from: the measured model (its filter σ where it
        has them) or the stated constant one."""
        n = config.noise
        if not n.noise_model:
            return NoiseModel.constant(n.ml_sigma_px, 0.0, 40.0, of_sigma_px=n.of_sigma_px * 2 ** config.of.level)
        model = NoiseModel.load(n.noise_model)
        if n.use_filter_sigma:
            import dataclasses

            from .characterize import filter_sigma_table

            ml, of = filter_sigma_table(n.noise_model, "ml"), filter_sigma_table(n.noise_model, "of")
            model = dataclasses.replace(model, ml=ml or model.ml, of=of or model.of,
                                        source=f"{model.source} (filter σ)")
        return model

    def _check_design(self):
        nc = self.design.ncc
        c = self.config
        for name, T, W in (("ml", c.ml.template_px, c.ml.template_px + 2 * (c.ml.min_search_px + 1)),
                           ("of", c.of.template_px, c.of.template_px + 2 * (c.of.search_px + 1))):
            if T > nc.template_size:
                raise PipelineError(f"{name}.template_px {T} exceeds the design's ncc.template_size {nc.template_size}")
            if W > nc.window_size:
                raise PipelineError(f"{name}: a {T}-px template searched +-{(W - T) // 2 - 1} px needs {W}-px windows, "
                                    f"beyond the design's ncc.window_size {nc.window_size}")
            msg = nc.word_problem(T * T, W * W)
            if msg:
                raise PipelineError(f"{name}: {msg}")
        if c.of.track_length < 2:
            raise PipelineError("of.track_length must be >= 2")
        # what a registered stage's engine cannot serve of this configuration (StageSpec.check)
        for name in STAGES:
            spec = stage_registry.get(name)
            if spec.check and self.selection.kind(name) == "fixed":
                msg = stage_registry.resolve(spec.check)(self.stages.config(name), c)
                if msg:
                    raise PipelineError(f"stages.{name} = fixed: {msg}")

    def _reset_stats(self):
        self.image_stats: list[dict] = []
        self._by_t: dict = {}
        self.ml_errors: list = []   # rows (alt, e_u, e_v, u, v) of accepted ML measurements
        self.of_errors: list = []   # rows (alt, e_u, e_v, u, v) of OF observations after the first
        self.ml_peaks: list = []    # rows (alt, NCC peak) of accepted ML measurements
        self.ml_match_errors: list = []  # rows (alt, e_u, e_v, u, v): accepted MLs against what their map template shows
        self._images: dict = {}
        self._marginalized = 0
        self._coarse_failures: dict = {}  # consecutive failed coarse alignments per ML phase
        self.stages.reset_timing()

    def start(self, world, seed: int = 0) -> None:
        """Begin a descent over ``world`` (called by :func:`studies.descend.run_descent`)."""
        self.world = world
        self.seed = int(seed)
        # the filter's and the front end's camera is the calibrated one, never the truth; an image
        # of a lens with distortion is rectified with the calibrated model once per frame, so
        # every projection and back-projection after it is the calibrated pinhole (self.K)
        cam = getattr(world, "calibrated_camera", world.camera)
        self.K = np.asarray(cam.K, float)
        self.shape = (int(cam.height), int(cam.width))
        self._rectify = None
        if cam.distorted:
            from sim.camera import rectify_maps

            self._rectify = rectify_maps(cam)
        self.tracker.reset()
        self.aligner = CoarseAligner(self.stages, self.config.coarse)
        self._reset_stats()

    def _need_world(self):
        if self.world is None:
            raise PipelineError("the front end has not been started: call start(world, seed) first")

    def _frame_seed(self, event) -> int:
        ss = np.random.SeedSequence([self.seed, int(event.frame), 0x1A6E])
        return int(ss.generate_state(1, np.uint64)[0] % (2 ** 63))

    def _image(self, event) -> tuple[Pyramid, float]:
        """The rendered image of an event (cached: ML and OF of one frame share it)."""
        key = float(event.t)
        if key not in self._images:
            t0 = time.perf_counter()
            img, _ = self.world.render(event.t, seed=self._frame_seed(event), noise=self.config.render_noise)
            if self._rectify is not None:
                import cv2

                img = cv2.remap(img, self._rectify[0], self._rectify[1], cv2.INTER_LINEAR,
                                borderMode=cv2.BORDER_REPLICATE)
            self._images = {k: v for k, v in self._images.items() if abs(k - key) < 1.0}
            self._images[key] = (Pyramid(img), time.perf_counter() - t0)
        return self._images[key]

    def _row(self, event) -> dict:
        key = float(event.t)
        if key not in self._by_t:
            row = {"t": float(event.t), "alt": float(event.alt), "phase": event.phase, "fe_seconds": 0.0,
                   "render_seconds": 0.0}
            self._by_t[key] = row
            self.image_stats.append(row)
        return self._by_t[key]

    # -- σ ----------------------------------------------------------------------------------------
    def ml_sigma(self, scale: float, alt_est: float, coarse_map: bool = False) -> float:
        """σ (px) of an ML measurement: the measured model at the estimated altitude, or the
        stated floor and map matching error seen at ``scale`` image px per map px."""
        if self.config.noise.noise_model:
            return self.noise.table("ml").at(alt_est)[0]
        n = self.config.noise
        s_map = n.ml_sigma_coarse_map_px if coarse_map else n.ml_sigma_map_px
        return float(math.hypot(n.ml_sigma_px, s_map * scale))

    def of_sigma(self, alt_est: float) -> float:
        return self.noise.table("of").at(alt_est)[0]

    # -- ML ---------------------------------------------------------------------------------------
    def ml_map(self, event):
        """Coarse map in ML phase 1, fine map after (as the oracle)."""
        return (self.world.terrain, "coarse") if event.phase == "ml1" else (self.world.fine_map, "fine")

    def ml(self, event, estimate) -> MlMeasurement:
        """ML measurements of image ``event`` given the filter's estimate of its camera pose."""
        self._need_world()
        pyr, t_render = self._image(event)
        t0 = time.perf_counter()
        cfg = self.config
        row = self._row(event)
        row["render_seconds"] = t_render
        m, name = self.ml_map(event)
        terrain = self.world.terrain
        K, shape = self.K, self.shape
        R, p, P6 = np.asarray(estimate.R_GtoC, float), np.asarray(estimate.p_CinG, float), np.asarray(estimate.P, float)
        rej = {r: 0 for r in ML_REASONS}
        stats = {"ml_map": name, "ml_corners": 0, "ml_matched": 0, "ml_accepted": 0}
        T = cfg.ml.template_px
        Wmax = self.design.ncc.window_size
        cover = (Wmax - T) // 2 - 1
        z2, z3 = np.zeros((0, 2)), np.zeros((0, 3))
        sigma = cfg.noise.ml_sigma_px
        try:
            pred = predict(m, terrain, K, shape, R, p)
        except (MatchError, G.GeometryError):
            pred = None  # the estimate is at or under the terrain: only the coarse step can help
        if pred is None and not cfg.coarse.enabled:
            rej["no_plane"] += 1
            return self._ml_done(row, stats, rej, t0, MlMeasurement(z2, z3, z2, np.zeros(0, bool), sigma), None)
        coarse = None
        if pred is not None:
            r3 = search_sigma3(pred, K, R, p, P6, shape)
            stats.update(ml_sigma3_px=r3, alt_est=pred.height)
            search = int(max(cfg.ml.min_search_px, math.ceil(r3 * cfg.ml.search_sigma / 3.0)))
        else:
            search = cover + 1
        if search > cover and cfg.coarse.enabled:
            failed = self._coarse_failures.get(event.phase, 0)
            if cfg.coarse.max_failed_images and failed >= cfg.coarse.max_failed_images:
                # this phase's coarse alignment has been given up (CoarseConfig.max_failed_images)
                rej["coarse_failed"] += 1
                stats["coarse_abandoned"] = 1
                return self._ml_done(row, stats, rej, t0, MlMeasurement(z2, z3, z2, np.zeros(0, bool), sigma), None)
            maps = [(name, m)] + ([("coarse", terrain)] if m is not terrain else [])
            coarse = self.aligner.align(pyr, maps, K, R, p, P6, terrain, cfg.ml.max_scale)
            if not coarse.ok:
                self._coarse_failures[event.phase] = failed + 1
                rej["coarse_failed"] += 1
                return self._ml_done(row, stats, rej, t0, MlMeasurement(z2, z3, z2, np.zeros(0, bool), sigma),
                                     coarse)
            self._coarse_failures[event.phase] = 0
            try:
                pred = predict(m, terrain, K, shape, R, coarse.p_CinG)
            except (MatchError, G.GeometryError):
                rej["no_plane"] += 1
                return self._ml_done(row, stats, rej, t0, MlMeasurement(z2, z3, z2, np.zeros(0, bool), sigma),
                                     coarse)
            # the search windows now only need to hold the alignment's error (paper, Sec. III:
            # "the dimensions of the search areas for ML matching are significantly reduced")
            r3 = search_sigma3(pred, K, R, coarse.p_CinG, coarse.P6, shape)
            search = int(max(cfg.ml.min_search_px, math.ceil(r3 * cfg.ml.search_sigma / 3.0)))
        search = min(search, cover)
        sigma = self.ml_sigma(pred.scale, pred.height, coarse_map=m is terrain)
        mt = match_templates(pyr, m, pred, search, cfg.ml, self.stages, Wmax)
        for k, v in mt.rejected.items():
            rej[k] += v
        stats.update(ml_level=mt.level, ml_scale=pred.scale, ml_search_px=mt.search_px, ml_window_px=mt.window_px,
                     ml_corners=mt.corners, ml_matched=len(mt.uv), ml_sigma_px=sigma)
        uv, rc, score = mt.uv, mt.map_rc, mt.score
        p_L = m.pixel_to_G(rc[:, 0], rc[:, 1]) if len(rc) else z3
        if len(uv) and cfg.ml.consensus_px > 0:
            thr = max(cfg.ml.consensus_px, 4.0 * sigma)
            keep = consensus(uv, m.local.to_ned(p_L), K, thr, cfg.ml.min_consensus)
            rej["consensus"] += int((~keep).sum())
            uv, p_L, score = uv[keep], p_L[keep], score[keep]
        if coarse is not None and len(uv) < cfg.coarse.min_confirmed:
            # an alignment that too few landmarks confirm may be a false peak: nothing for the
            # filter from this image (its prior is too wide to gate them), retry on the next
            rej["coarse_unconfirmed"] += len(uv)
            uv, p_L, score = uv[:0], p_L[:0], score[:0]
            stats["coarse_confirmed"] = 0
        elif coarse is not None:
            stats["coarse_confirmed"] = 1
        stats["ml_accepted"] = len(uv)
        if len(uv):
            stats["ml_peak_median"] = float(np.median(score))
            self.ml_peaks.extend(np.column_stack([np.full(len(score), event.alt), score]).tolist())
        # statistics against the truth: the matched landmark under the true pose
        uv_true = np.full_like(uv, np.nan)
        outlier = np.zeros(len(uv), bool)
        if cfg.truth_stats and len(uv):
            tv = TruthView(self.world, event.t)
            uv_true = tv.project(p_L)
            e = uv - uv_true
            outlier = ~(np.linalg.norm(e, axis=1) <= max(2.0, cfg.noise.outlier_sigma * sigma))
            self.ml_errors.extend(np.column_stack([np.full(len(e), event.alt), e, uv]).tolist())
            es = _err_stats(e, sigma, cfg.noise.outlier_sigma)
            stats.update({f"ml_err_{k}": v for k, v in es.items() if k != "n"})
            # the matching alone: against the true point the map's template shows (a map product
            # puts it elsewhere than the landmark it gives; the difference is the map's error)
            em = uv - tv.project(m.true_G_of(p_L))
            self.ml_match_errors.extend(np.column_stack([np.full(len(em), event.alt), em, uv]).tolist())
            stats.update({f"ml_match_err_{k}": v for k, v in _err_stats(em).items() if k != "n"})
        return self._ml_done(row, stats, rej, t0, MlMeasurement(uv, p_L, uv_true, outlier, sigma), coarse)

    def _ml_done(self, row, stats, rej, t0, meas, coarse):
        self.last_coarse = coarse  # the image's CoarseResult (None: no coarse step), for harnesses
        row.update(stats)
        row.update({f"ml_rejected_{k}": int(v) for k, v in rej.items()})
        if coarse is not None:
            row.update(coarse_used=1, coarse_ok=int(coarse.ok), coarse_map=coarse.map_name,
                       coarse_template_px=coarse.template_px, coarse_map_px=coarse.map_px,
                       coarse_hypotheses=coarse.hypotheses, coarse_peak=coarse.peak,
                       coarse_ambiguity=coarse.ambiguity, coarse_shift_n=coarse.shift_m[0],
                       coarse_shift_e=coarse.shift_m[1], coarse_height=coarse.height_m,
                       coarse_seconds=coarse.seconds, coarse_reason=coarse.reason)
        row["ml_outliers"] = int(np.sum(meas.outlier))
        dt = time.perf_counter() - t0
        row["fe_seconds"] = row.get("fe_seconds", 0.0) + dt
        row["ml_seconds"] = dt
        return meas

    # -- OF ---------------------------------------------------------------------------------------
    def of(self, event, clone_id: int, estimate) -> tuple[list, float]:
        """Track the OFs into image ``event`` (clone ``clone_id``); returns (ended tracks, σ px)."""
        self._need_world()
        pyr, t_render = self._image(event)
        t0 = time.perf_counter()
        row = self._row(event)
        row["render_seconds"] = t_render
        R, p = np.asarray(estimate.R_GtoC, float), np.asarray(estimate.p_CinG, float)
        fine, terrain = self.world.fine_map, self.world.terrain
        h = plane_height(fine, terrain, R, p, self.K, self.shape)
        plane = G.Plane.of_map(fine, h)
        alt_est = G.camera_depth_to_plane(plane, p)
        sigma = self.of_sigma(alt_est)
        truth = TruthView(self.world, event.t) if self.config.truth_stats else None
        try:
            r = self.tracker.step(pyr, clone_id, plane, self.K, R, p, float(event.alt), truth)
        except G.GeometryError:
            # the estimate puts the camera in the terrain plane: nothing can be predicted
            r = {"ended": [], "tracked": 0, "started": 0, "rejected": {"no_plane": 1}, "errors": np.zeros((0, 4)),
                 "live": 0}
        ended = r["ended"]
        e = r["errors"]
        if len(e):
            self.of_errors.extend(np.column_stack([np.full(len(e), event.alt), e]).tolist())
        e = e[:, :2] if len(e) else np.zeros((0, 2))
        row.update(of_tracked=int(r["tracked"]), of_started=int(r["started"]), of_ended=len(ended),
                   of_live=int(r["live"]), of_sigma_px=sigma)
        row.update({f"of_rejected_{k}": int(v) for k, v in r["rejected"].items()})
        if len(e):
            row.update({f"of_err_{k}": v for k, v in _err_stats(e, sigma, self.config.noise.outlier_sigma).items()
                        if k != "n"})
        dt = time.perf_counter() - t0
        row["fe_seconds"] = row.get("fe_seconds", 0.0) + dt
        row["of_seconds"] = dt
        return ended, sigma

    def end_tracks_with(self, clone_id: int) -> list:
        """End and return the live tracks observed from ``clone_id`` (about to be marginalized)."""
        ended, gone = self.tracker.end_tracks_with(clone_id)
        self._marginalized += len(gone)
        return ended

    # -- statistics -------------------------------------------------------------------------------
    def summary(self, edges=None) -> dict:
        """Run statistics: counts, rejection reasons, error statistics (overall and per altitude
        bin), per-frame front-end times and per-stage totals."""
        rows = self.image_stats
        ml_rows = [r for r in rows if "ml_corners" in r]
        of_rows = [r for r in rows if "of_tracked" in r]
        out = {"kind": self.kind, "stages": self.selection.describe(), "images": len(rows),
               "ml_images": len(ml_rows), "of_images": len(of_rows),
               "ml_corners": int(sum(r.get("ml_corners", 0) for r in ml_rows)),
               "ml_matched": int(sum(r.get("ml_matched", 0) for r in ml_rows)),
               "ml_accepted": int(sum(r.get("ml_accepted", 0) for r in ml_rows)),
               "ml_rejected": {k: int(sum(r.get(f"ml_rejected_{k}", 0) for r in ml_rows)) for k in ML_REASONS},
               "of_observations": int(sum(r.get("of_tracked", 0) for r in of_rows)),
               "of_tracks_started": int(sum(r.get("of_started", 0) for r in of_rows)),
               "of_rejected": {k: int(sum(r.get(f"of_rejected_{k}", 0) for r in of_rows)) for k in OF_REASONS},
               "of_tracks_ended_by_marginalization": int(self._marginalized),
               "coarse": [{k: r[k] for k in r if k.startswith("coarse_") or k in ("t", "alt")}
                          for r in rows if r.get("coarse_used")]}
        out["ml_accept_rate"] = out["ml_accepted"] / out["ml_corners"] if out["ml_corners"] else 0.0
        n = self.config.noise
        for kind, errs in (("ml", self.ml_errors), ("of", self.of_errors)):
            a = np.asarray(errs, float).reshape(-1, 5)
            sig = np.median([r.get(f"{kind}_sigma_px", np.nan) for r in (ml_rows if kind == "ml" else of_rows)]
                            or [np.nan])
            out[f"{kind}_errors"] = _err_stats(a[:, 1:3], float(sig) if np.isfinite(sig) else None, n.outlier_sigma)
            bins = []
            e = list(edges) if edges is not None else [0, 100, 230, 330, 600, 1000, 1600, 3000, 3500, 4000]
            for lo, hi in zip(e[:-1], e[1:]):
                sel = (a[:, 0] >= lo) & (a[:, 0] < hi)
                if sel.sum() >= 5:
                    bins.append({"alt_lo": lo, "alt_hi": hi, **_err_stats(a[sel, 1:3])})
            out[f"{kind}_errors_by_altitude"] = bins
        # the accepted MLs' NCC peaks and matching errors (against what the map shows) per band
        e = list(edges) if edges is not None else [0, 100, 230, 330, 600, 1000, 1600, 3000, 3500, 4000]
        pk = np.asarray(self.ml_peaks, float).reshape(-1, 2)
        me = np.asarray(self.ml_match_errors, float).reshape(-1, 5)
        out["ml_match_errors"] = _err_stats(me[:, 1:3])
        out["ml_peak_by_altitude"], out["ml_match_errors_by_altitude"] = [], []
        for lo, hi in zip(e[:-1], e[1:]):
            sel = (pk[:, 0] >= lo) & (pk[:, 0] < hi)
            if sel.any():
                q = np.percentile(pk[sel, 1], [25, 50, 75])
                out["ml_peak_by_altitude"].append({"alt_lo": lo, "alt_hi": hi, "n": int(sel.sum()),
                                                   "p25": float(q[0]), "median": float(q[1]), "p75": float(q[2])})
            sel = (me[:, 0] >= lo) & (me[:, 0] < hi)
            if sel.sum() >= 5:
                out["ml_match_errors_by_altitude"].append({"alt_lo": lo, "alt_hi": hi, **_err_stats(me[sel, 1:3])})
        fe = np.array([r["fe_seconds"] for r in rows]) if rows else np.zeros(0)
        out["frame_seconds"] = {"mean": float(fe.mean()) if fe.size else 0.0,
                                "median": float(np.median(fe)) if fe.size else 0.0,
                                "p95": float(np.percentile(fe, 95)) if fe.size else 0.0,
                                "max": float(fe.max()) if fe.size else 0.0,
                                "total": float(fe.sum())}
        out["stage_seconds"] = dict(self.stages.timing)
        out["stage_calls"] = dict(self.stages.calls)
        out["render_seconds_total"] = float(sum(r.get("render_seconds", 0.0) for r in rows))
        out["config"] = {"pipeline": to_dict(self.config), "design": to_dict(self.design)}
        return _plain(out)

    def error_table(self) -> dict:
        """The raw error rows (alt, e_u, e_v, u, v) for :mod:`frontend.characterize`: measured
        minus true pixel and the measured pixel, of every ML handed to the filter and every OF
        observation after its track's first.

        An ML's true pixel is that of the point its map template shows (the matching's own
        error): with a map product that point is not the landmark the map gives, and the
        difference, the map's error, is the filter's to carry (its map-error consider blocks),
        not the front end's σ. Measured against the landmark instead, a realistic map told the
        filter σ of 12-21 px below 1100 m (map errors of metres at that range) on top of the
        consider blocks that already hold them. In the pristine world the two differ by the
        map DEM's interpolation (millimetres)."""
        return {"ml": np.asarray(self.ml_match_errors, float).reshape(-1, 5),
                "of": np.asarray(self.of_errors, float).reshape(-1, 5)}


def make_frontend(kind: str, design=None, config=None) -> ImageFrontend:
    """The image front end with ``kind`` = ``"float"`` or ``"fixed"`` stages.

    Parameters
    ----------
    kind : str
    design : None, path of a design TOML, or hdl_models.config.FrontendConfig
        The hardware design whose sections configure the stages (default: the default design).
    config : None, path of a pipeline TOML, dict, or PipelineConfig
    """
    from hdl_models.config import FrontendConfig, load_design

    if kind not in KINDS:
        raise PipelineError(f"front end kind must be one of {', '.join(KINDS)}, got {kind!r}")
    if design is None or isinstance(design, (str, Path)):
        design = load_design(design)
    elif not isinstance(design, FrontendConfig):
        raise PipelineError(f"design must be a path or a FrontendConfig, got {type(design).__name__}")
    if not isinstance(config, PipelineConfig):
        config = load_pipeline_config(config)
    return ImageFrontend(kind, design, config)
