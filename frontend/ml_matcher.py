"""Mapped-landmark (ML) matching of one descent image against a map (the paper's section III).

For one image and the filter's estimate of its camera pose:

1. Predict the image-to-map homography: the terrain is the horizontal plane at the mean DEM
   height under the predicted footprint (:mod:`frontend.geometry`).
2. While the pose is very uncertain (the 3σ of the predicted map position exceeds what the NCC
   windows can cover), align coarsely: warp a large central region of the image to map scale and
   orientation (``warp``), correlate it with the map window around the prediction
   (``fft_match``), and shift the prediction by the found offset (:class:`CoarseAligner`). The
   altitude is uncertain too at that point (the filter starts with kilometres of error on every
   axis), so the template is warped at a few camera heights spread over the 3σ range and the
   best-correlating height wins; a match whose second peak is too close to its peak is refused.
3. Pick Harris corners (up to ``max_mls``, spread over a grid) in the image pyramid level whose
   ground sampling matches the map's (templates are never minified by more than ``max_scale``:
   bilinear warping alone would alias), warp each template to the map frame (one ``warp`` call for
   all), search each in a map window sized from the covariance and clamped to the design's NCC
   window (one ``ncc`` call), refine to subpixel, reject weak and ambiguous peaks and peaks on
   the window edge, and look the landmark's 3-D position up in the DEM (``map.pixel_to_G``).
4. A consensus check (host side): the matches must agree with one camera pose (PnP + RANSAC on
   the DEM points), which removes the false matches a wide prior cannot gate.

The measurement of a landmark is the corner's image pixel (u = col, v = row, full resolution)
and the landmark is the matched map point; the χ² gate is the filter's.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from fixedpoint.errors import ConfigError, WorkbenchError
from hdl_models.contracts.images import check_u8

from . import geometry as G
from .harris import select_corners

#: Why a corner gave no measurement (keys of the per-image ``rejected`` counts).
ML_REASONS = ("off_map", "template_border", "weak", "ambiguous", "edge", "consensus", "coarse_failed",
              "coarse_unconfirmed", "no_plane")


#: Pre-filters of the coarse alignment (:attr:`CoarseConfig.prefilter`).
PREFILTERS = ("none", "dog", "log_dog")


class MatchError(WorkbenchError):
    """An image or estimate the matcher cannot work with."""


@dataclass(frozen=True)
class MlConfig:
    """Mapped-landmark matching (NCC stage) settings.

    Attributes
    ----------
    max_mls : int
        Harris corners (templates) per image at most (paper: up to 80).
    template_px : int
        Side of the warped template in map pixels (default 21, the JPL correlator's; at most the
        design's ``ncc.template_size``).
    corner_grid : (rows, cols)
        Grid over which corners are spread (:func:`frontend.harris.select_corners`).
    corner_min_distance : int
        Local-maximum suppression radius of the Harris response (pyramid-level pixels).
    search_sigma : float
        The search window covers this many σ of the predicted map position (default 3).
    min_search_px : int
        Search radius at least this many map pixels (covers the plane approximation and the
        DEM relief that the covariance does not know about; default 4).
    max_scale : float
        Image pixels per map pixel above which the template is taken from a coarser pyramid
        level (cv2.pyrDown, factor 2 each) so that the warp never minifies by more than this.
    min_score : float
        NCC peaks below this are "weak" (default 0.5).
    max_peak_ratio : float
        A peak whose second peak (the best other local maximum beyond ``peak_exclusion_px``,
        :func:`peak_ratio`) scores more than this fraction of it is "ambiguous" (default 0.9).
    peak_exclusion_px : int
        Radius (Chebyshev, map pixels) of the peak's own lobe when looking for a competitor.
    consensus_px : float
        RANSAC reprojection threshold (image pixels) of the one-pose consensus check; the
        threshold used is the larger of this and 4σ of the stated ML noise. 0 disables.
    min_consensus : int
        The consensus check needs at least this many matches (fewer are passed unchecked).
    relief_correction : bool
        Correct each match for the relief inside its template (default true). The template is
        warped through the terrain *plane*, so the texture of a point above the plane sits
        nearer the nadir in it (relief displacement); the correlation aligns the template as a
        whole, which puts its centre where the gradient-weighted mean height of the template
        would, not where the corner's own height does. The DEM knows both heights: the match
        moves by ``(h_centre - h_mean) * k`` toward the nadir, k the horizontal run of the
        ray per metre of height (map px / m). Without it, corners (which sit preferentially on
        local height extrema of this terrain) match ~0.13 px radially outward below ~430 m,
        a 5e-4 scale error that the filter reads as altitude.
    """

    max_mls: int = 80
    template_px: int = 21
    corner_grid: tuple[int, int] = (5, 8)
    corner_min_distance: int = 9
    search_sigma: float = 3.0
    min_search_px: int = 4
    max_scale: float = 1.5
    min_score: float = 0.5
    max_peak_ratio: float = 0.9
    peak_exclusion_px: int = 3
    consensus_px: float = 4.0
    min_consensus: int = 8
    relief_correction: bool = True

    def __post_init__(self):
        def bad(name, msg):
            raise ConfigError(f"ml.{name}: {msg}")

        if not 1 <= self.max_mls <= 1000:
            bad("max_mls", f"must be in 1..1000, got {self.max_mls}")
        if not (5 <= self.template_px <= 255 and self.template_px % 2 == 1):
            bad("template_px", f"must be odd and in 5..255, got {self.template_px}")
        if len(self.corner_grid) != 2 or min(self.corner_grid) < 1:
            bad("corner_grid", f"must be two positive integers, got {self.corner_grid}")
        if self.corner_min_distance < 1:
            bad("corner_min_distance", f"must be >= 1, got {self.corner_min_distance}")
        if not self.search_sigma > 0:
            bad("search_sigma", f"must be > 0, got {self.search_sigma}")
        if self.min_search_px < 1:
            bad("min_search_px", f"must be >= 1, got {self.min_search_px}")
        if not self.max_scale >= 1.0:
            bad("max_scale", f"must be >= 1, got {self.max_scale}")
        if not -1.0 <= self.min_score < 1.0:
            bad("min_score", f"must be in [-1, 1), got {self.min_score}")
        if not 0 < self.max_peak_ratio <= 1.0:
            bad("max_peak_ratio", f"must be in (0, 1], got {self.max_peak_ratio}")
        if self.peak_exclusion_px < 1:
            bad("peak_exclusion_px", f"must be >= 1, got {self.peak_exclusion_px}")
        if not self.consensus_px >= 0:
            bad("consensus_px", f"must be >= 0, got {self.consensus_px}")
        if self.min_consensus < 6:
            bad("min_consensus", f"must be >= 6 (a pose from fewer points is not a check), got {self.min_consensus}")


@dataclass(frozen=True)
class CoarseConfig:
    """The FFT pre-alignment (coarse map matching) settings.

    Attributes
    ----------
    enabled : bool
        Run the coarse step when the pose is too uncertain for the NCC windows (default true).
    template_px : int
        Side of the central image region warped to map scale (default 128, as the design's
        ``fft_match.template_size``); smaller (halving, down to ``min_template_px``) when the
        image does not hold it at that map's scale.
    min_template_px : int
        Smallest template tried (default 32).
    max_map_px : int
        Largest map window (FFT size, a power of two; default 1024). The window is the smallest
        power of two holding the 3σ region and the template, at most this.
    preferred_map_px : int
        Window the step aligns in when it can (default 512): besides each map, its 2x, 4x, ...
        2**decimations x block-averaged levels are candidates, and the finest of them whose
        window of at most this holds the 3σ region, and whose image scale holds a full
        ``template_px`` template, is used. A large uncertainty then costs a coarser map rather
        than a larger FFT (a 512-point 2-D FFT takes a quarter of a 1024-point one's time).
        Otherwise the finest map (undecimated) whose ``max_map_px`` window holds the region, else
        the coarsest map.
    decimations : int
        How many halvings of each map are candidates (default 2; 0: the maps alone).
    aligned_sigma_px : float
        σ of an alignment's horizontal position, in pixels of the map it was found on (default
        1.0: the integer peak, and the template's scale and height errors). The ML search windows
        after the step are sized from it instead of from the prior.
    min_peak : float
        Coarse matches whose peak score is below this fail (default 0.3).
    max_ambiguity : float
        Coarse matches whose second peak (beyond the design's ``fft_match.exclusion_radius``) is
        above this fraction of the peak fail (default 0.95: lunar-like texture has strong
        secondary peaks even at the true offset, measured 0.6-0.86).
    scale_step : float
        Ratio between consecutive camera-height hypotheses (default 1.1: a template at most 5 %
        off in scale, which costs a few percent of peak score).
    max_hypotheses : int
        Camera-height hypotheses at most (the step widens to cover the 3σ range with these).
    min_height_fraction : float
        The lowest height hypothesis is at least this fraction of the estimated one.
    min_height_m : float
        ... and at least this height (m) above the terrain plane (default 50); an estimate below
        it (or below the ground: kilometres of initial error allow that) is lifted to it.
    height_sigma_tolerance : float
        One hypothesis (the estimate) suffices when 3σ of the height is below this fraction of
        it (default 0.05).
    min_confirmed : int
        After a coarse alignment, the image's ML matches are handed to the filter only when at
        least this many pass the consensus check (default 12): the filter's prior is too wide to
        gate a wrong alignment, so the front end confirms it itself, and otherwise tries again
        on the next image.
    max_failed_images : int
        After this many consecutive images of one ML phase whose coarse alignment failed, the
        front end stops trying in that phase (default 6; 0: never stop). A front end that cannot
        align (e.g. an FFT whose scaling leaves no SQNR) would otherwise spend up to
        ``max_hypotheses`` FFT matches on every image - far beyond the design's
        ``platform.fft_matches_per_frame`` - to no avail; its MLs count as ``coarse_failed``.
    prefilter : str
        What template and map window are correlated as (:func:`coarse_prefilter`): ``"none"``
        (the grey levels, as in earlier versions), ``"dog"`` (a difference of Gaussians of the
        grey levels) or ``"log_dog"`` (default: a difference of Gaussians of their logarithm;
        shading and shadow multiply the albedo, so the log makes them additive and the band-pass
        removes them: with it and ``hypothesis_score = "significance"`` the coarse alignment held
        on 16 of 16 images at every sun from 15 to 55 deg, against 75 % at 25 deg without,
        ``docs/world.md``). Both sides get the
        same filter, in the pixels they are matched in (map pixels of the map level): the map once
        per map level (offline, as a lander stores it), the warped template per hypothesis (a
        per-pixel stage between ``warp`` and ``fft_match`` on the FPGA). Same code for the float
        and the bit-accurate stages (the filter itself is float here: no bit-accurate model yet).
    prefilter_inner_sigma_px : float
        σ (map pixels) of the inner Gaussian (default 1.0): removes what lies at the pixel scale,
        where the map (its camera's MTF, JPEG, block-averaged levels) and the warped image (PSF,
        motion blur, bilinear resampling, noise) differ most.
    prefilter_outer_sigma_px : float
        σ (map pixels) of the outer Gaussian, whose blur is subtracted (default 4.0): removes
        brightness that varies over more than a few pixels (shading of the large relief under the
        other sun, exposure), keeping the texture within a 128-px template's main lobe.
    hypothesis_score : str
        How the height hypotheses' matches are compared (the best one is the alignment):
        ``"peak"`` (the NCC peak, as in earlier versions) or ``"significance"`` (default):
        ``atanh(peak) * T``,
        the Fisher z of the peak times the square root of the template's sample count up to a
        constant (``T`` its side). Hypotheses low above the terrain see less of the map and take a
        smaller template (down to ``min_template_px``); over the same window the chance maximum of
        a 32-px template's NCC surface is about that of the true peak of a 128-px one (measured
        0.50 against 0.49 at 3800 m under a 25° sun), so comparing raw peaks lets noise win.
    prefilter_clip_sigma : float
        The filtered values are scaled to 8 bits as ``128 + (127 / clip) * v / std(v)`` and
        saturated (default 3.0): values beyond ``clip`` standard deviations (shadow edges, the
        map's and the image's own outliers) are limited instead of dominating the correlation.
    """

    enabled: bool = True
    template_px: int = 128
    min_template_px: int = 32
    max_map_px: int = 1024
    preferred_map_px: int = 512
    decimations: int = 2
    aligned_sigma_px: float = 1.0
    min_peak: float = 0.3
    max_ambiguity: float = 0.95
    scale_step: float = 1.1
    max_hypotheses: int = 25
    min_height_fraction: float = 0.25
    min_height_m: float = 50.0
    height_sigma_tolerance: float = 0.05
    min_confirmed: int = 12
    max_failed_images: int = 6
    prefilter: str = "log_dog"
    prefilter_inner_sigma_px: float = 1.0
    prefilter_outer_sigma_px: float = 4.0
    prefilter_clip_sigma: float = 3.0
    hypothesis_score: str = "significance"

    def __post_init__(self):
        def bad(name, msg):
            raise ConfigError(f"coarse.{name}: {msg}")

        if self.hypothesis_score not in ("peak", "significance"):
            bad("hypothesis_score", f"must be peak or significance, got {self.hypothesis_score!r}")
        if self.prefilter not in PREFILTERS:
            bad("prefilter", f"must be one of {', '.join(PREFILTERS)}, got {self.prefilter!r}")
        for n in ("prefilter_inner_sigma_px", "prefilter_outer_sigma_px", "prefilter_clip_sigma"):
            v = getattr(self, n)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                bad(n, f"must be a number > 0, got {v!r}")
        if not self.prefilter_outer_sigma_px > self.prefilter_inner_sigma_px:
            bad("prefilter_outer_sigma_px", f"must exceed prefilter_inner_sigma_px, got "
                                            f"{self.prefilter_outer_sigma_px} <= {self.prefilter_inner_sigma_px}")

        if not 8 <= self.min_template_px <= self.template_px <= 2048:
            bad("template_px", f"need 8 <= min_template_px <= template_px <= 2048, got "
                               f"{self.min_template_px}, {self.template_px}")
        if self.max_map_px < 16 or self.max_map_px & (self.max_map_px - 1) or self.max_map_px > 4096:
            bad("max_map_px", f"must be a power of two in 16..4096, got {self.max_map_px}")
        if self.max_map_px < 2 * self.min_template_px:
            bad("max_map_px", f"must be at least twice min_template_px, got {self.max_map_px}")
        if self.preferred_map_px & (self.preferred_map_px - 1) or \
                not 2 * self.min_template_px <= self.preferred_map_px <= self.max_map_px:
            bad("preferred_map_px", f"must be a power of two in 2 min_template_px..max_map_px, got "
                                    f"{self.preferred_map_px}")
        if isinstance(self.decimations, bool) or not isinstance(self.decimations, int) \
                or not 0 <= self.decimations <= 4:
            bad("decimations", f"must be an integer in 0..4, got {self.decimations!r}")
        if not (math.isfinite(self.aligned_sigma_px) and self.aligned_sigma_px > 0):
            bad("aligned_sigma_px", f"must be > 0, got {self.aligned_sigma_px}")
        if not -1 <= self.min_peak < 1:
            bad("min_peak", f"must be in [-1, 1), got {self.min_peak}")
        if not 0 < self.max_ambiguity <= 1:
            bad("max_ambiguity", f"must be in (0, 1], got {self.max_ambiguity}")
        if not self.scale_step > 1.0:
            bad("scale_step", f"must be > 1, got {self.scale_step}")
        if not 1 <= self.max_hypotheses <= 200:
            bad("max_hypotheses", f"must be in 1..200, got {self.max_hypotheses}")
        if not 0 < self.min_height_fraction < 1:
            bad("min_height_fraction", f"must be in (0, 1), got {self.min_height_fraction}")
        if not self.height_sigma_tolerance > 0:
            bad("height_sigma_tolerance", f"must be > 0, got {self.height_sigma_tolerance}")
        if not self.min_height_m > 1.0:
            bad("min_height_m", f"must be > 1, got {self.min_height_m}")
        if self.min_confirmed < 0:
            bad("min_confirmed", f"must be >= 0, got {self.min_confirmed}")
        if isinstance(self.max_failed_images, bool) or not isinstance(self.max_failed_images, int) \
                or self.max_failed_images < 0:
            bad("max_failed_images", f"must be an integer >= 0, got {self.max_failed_images!r}")


# ----------------------------------------------------------------------------------------------
# the coarse alignment's pre-filter


def coarse_prefilter(img: np.ndarray, cfg: CoarseConfig) -> np.ndarray:
    """``img`` (uint8, 2-D) as the coarse step correlates it (:attr:`CoarseConfig.prefilter`):
    ``img`` itself for ``"none"``; else the difference of two Gaussian blurs (σ
    ``prefilter_inner_sigma_px`` minus σ ``prefilter_outer_sigma_px``, mirrored borders) of the grey
    levels (``"dog"``) or of ``ln(1 + grey)`` (``"log_dog"``: a multiplicative shading or shadow
    factor becomes an additive one, which the outer blur removes where it varies slowly), scaled
    to ``128 ± 127`` at ``prefilter_clip_sigma`` standard deviations of the array and saturated."""
    if cfg.prefilter == "none":
        return img
    x = np.asarray(img, np.float32)
    if cfg.prefilter == "log_dog":
        x = np.log1p(x)
    b = cv2.BORDER_REFLECT_101
    v = cv2.GaussianBlur(x, (0, 0), cfg.prefilter_inner_sigma_px, borderType=b) \
        - cv2.GaussianBlur(x, (0, 0), cfg.prefilter_outer_sigma_px, borderType=b)
    sd = float(v.std())
    if not sd > 0:
        return np.full(x.shape, 128, np.uint8)
    return np.clip(np.rint(128.0 + (127.0 / (cfg.prefilter_clip_sigma * sd)) * v), 0, 255).astype(np.uint8)


# ----------------------------------------------------------------------------------------------
# image pyramid


class Pyramid:
    """Gaussian pyramid of one image (cv2.pyrDown), built lazily; level L pixel (x, y) is full
    pixel (2**L x, 2**L y)."""

    def __init__(self, image: np.ndarray):
        self.levels = [check_u8(image, "image", MatchError, require_array=True)]

    def level(self, L: int) -> np.ndarray:
        while len(self.levels) <= L:
            self.levels.append(cv2.pyrDown(self.levels[-1]))
        return self.levels[L]


def pyramid_level(scale: float, max_scale: float, max_level: int = 5) -> int:
    """Level L at which ``scale`` image px per map px becomes at most ``max_scale``."""
    if not scale > max_scale:
        return 0
    return int(min(max_level, math.ceil(math.log2(scale / max_scale))))


def local_scale(H_m2i: np.ndarray, c: np.ndarray) -> float:
    """Image pixels per map pixel at map point ``c`` (col, row): sqrt |det J| of the homography."""
    p = H_m2i @ np.array([c[0], c[1], 1.0])
    w = p[2]
    J = (H_m2i[:2, :2] * w - np.outer(p[:2], H_m2i[2, :2])) / (w * w)
    return float(math.sqrt(abs(np.linalg.det(J))))


# ----------------------------------------------------------------------------------------------
# prediction


@dataclass
class Prediction:
    """The homography prediction of one image against one map."""

    plane: G.Plane
    H_m2i: np.ndarray
    H_i2m: np.ndarray
    centre_map: np.ndarray  # (2,) map (col, row) seen at the image centre
    scale: float            # image px per map px there
    height: float           # camera height above the plane (m)
    nadir_map: np.ndarray | None = None  # (2,) map (col, row) below the camera


def plane_height(m, terrain, R_GtoC, p_CinG, K, shape, iterations: int = 2) -> float:
    """Mean DEM height under the predicted footprint (m): the "local mean height" plane.

    The footprint depends on the plane's height, so it is found twice; DEM samples come from
    ``m`` where it covers the footprint, else from ``terrain`` (the whole-site map), else the
    terrain's mean height.
    """
    # start from the DEM below the camera (the site's mean height can lie above a low camera)
    h = float(np.mean(terrain.dem))
    for src in (m, terrain):
        rc = src.G_to_pixel(np.asarray(p_CinG, float)[None, :])[0]
        if bool(src.contains(rc[0:1], rc[1:2])[0]):
            h = float(src.height_at(rc[0:1], rc[1:2])[0])
            break
    rows, cols = shape
    corners = np.array([[0.0, 0.0], [cols - 1.0, 0.0], [0.0, rows - 1.0], [cols - 1.0, rows - 1.0],
                        [0.5 * (cols - 1), 0.5 * (rows - 1)]])
    for _ in range(iterations):
        for src in (m, terrain):
            pl = G.Plane.of_map(src, h)
            if G.camera_depth_to_plane(pl, p_CinG) <= 1.0:
                break
            try:
                mp = G.ray_to_plane(pl, K, R_GtoC, p_CinG, corners)
            except G.GeometryError:
                break
            if not np.isfinite(mp).all():
                break
            r0, r1 = int(math.floor(mp[:, 1].min())), int(math.ceil(mp[:, 1].max()))
            c0, c1 = int(math.floor(mp[:, 0].min())), int(math.ceil(mp[:, 0].max()))
            H, W = src.dem.shape
            r0, r1, c0, c1 = max(r0, 0), min(r1, H - 1), max(c0, 0), min(c1, W - 1)
            if r1 - r0 < 1 or c1 - c0 < 1:
                continue  # footprint not on this map: try the next
            step = max(1, (r1 - r0) // 64, (c1 - c0) // 64)
            h = float(np.mean(src.dem[r0:r1 + 1:step, c0:c1 + 1:step]))
            break
    return h


def predict(m, terrain, K, shape, R_GtoC, p_CinG) -> Prediction:
    """The image-to-map homography of map ``m`` for the pose estimate (terrain plane at the mean
    DEM height under the footprint)."""
    h = plane_height(m, terrain, R_GtoC, p_CinG, K, shape)
    plane = G.Plane.of_map(m, h)
    height = G.camera_depth_to_plane(plane, p_CinG)
    if not height > 1.0:
        raise MatchError(f"the estimated camera is {height:.1f} m above the terrain plane: no prediction")
    H = G.map_to_image(plane, K, R_GtoC, p_CinG)
    Hi = np.linalg.inv(H)
    rows, cols = shape
    c = G.apply(Hi, np.array([[0.5 * (cols - 1), 0.5 * (rows - 1)]]))[0]
    if not np.isfinite(c).all():
        raise MatchError("the image centre does not see the terrain plane")
    nadir = m.G_to_pixel(np.asarray(p_CinG, float)[None, :])[0][::-1]
    return Prediction(plane, H, Hi, c, local_scale(H, c), height, nadir)


def search_sigma3(pred: Prediction, K, R_GtoC, p_CinG, P6, shape) -> float:
    """3σ (map pixels) of the predicted map position, the worst of the image centre and corners."""
    rows, cols = shape
    pts = np.array([[0.5 * (cols - 1), 0.5 * (rows - 1)], [0, 0], [cols - 1, 0], [0, rows - 1],
                    [cols - 1, rows - 1]], float)
    r3 = G.map_point_sigma3(pred.plane, K, R_GtoC, p_CinG, P6, pts)
    return float(np.nanmax(r3))


# ----------------------------------------------------------------------------------------------
# coarse alignment (FFT map matching)


@dataclass
class CoarseResult:
    """Outcome of :meth:`CoarseAligner.align`."""

    ok: bool
    p_CinG: np.ndarray | None = None   # the shifted (and re-heighted) camera position estimate
    map_name: str = ""
    template_px: int = 0
    map_px: int = 0
    hypotheses: int = 0
    peak: float = float("nan")
    ambiguity: float = float("nan")
    shift_m: tuple = (float("nan"), float("nan"))
    height_m: float = float("nan")
    reason: str = ""
    seconds: float = 0.0
    P6: np.ndarray | None = None       # covariance of (attitude, position) after the alignment


def aligned_covariance(P6, up_G, sigma_m: float, sigma_up_m: float = math.inf) -> np.ndarray:
    """The pose covariance after a coarse alignment, for sizing the search windows: the prior's
    attitude block; the horizontal position replaced by the alignment's isotropic σ (m); the
    vertical σ the prior's, or ``sigma_up_m`` (what the height hypotheses resolved) when smaller;
    attitude-position cross terms dropped (the alignment measured the position)."""
    P6 = np.asarray(P6, float)
    u = np.asarray(up_G, float)
    uu = np.outer(u, u)
    out = np.zeros((6, 6))
    out[:3, :3] = P6[:3, :3]
    var_up = min(float(u @ P6[3:, 3:] @ u), sigma_up_m ** 2)
    out[3:, 3:] = var_up * uu + sigma_m ** 2 * (np.eye(3) - uu)
    return out


def _window(ortho: np.ndarray, r0: int, c0: int, M: int) -> np.ndarray:
    """The M x M map window with top-left (r0, c0); what lies off the map reads the map's mean
    grey (a flat fill: the matcher scores flat windows 0)."""
    H, W = ortho.shape
    win = np.full((M, M), int(round(float(ortho.mean()))), np.uint8)
    rr0, cc0 = max(r0, 0), max(c0, 0)
    rr1, cc1 = min(r0 + M, H), min(c0 + M, W)
    if rr1 > rr0 and cc1 > cc0:
        win[rr0 - r0:rr1 - r0, cc0 - c0:cc1 - c0] = ortho[rr0:rr1, cc0:cc1]
    return win


def _fits(H_t2l: np.ndarray, T: int, shape) -> bool:
    """True when all four corners of a T x T template map inside the (level) image."""
    c = G.apply(H_t2l, np.array([[0, 0], [T - 1, 0], [0, T - 1], [T - 1, T - 1]], float))
    rows, cols = shape
    return bool(np.isfinite(c).all() and (c[:, 0] >= 0).all() and (c[:, 0] <= cols - 1).all()
                and (c[:, 1] >= 0).all() and (c[:, 1] <= rows - 1).all())


def _template_homography(pyr: Pyramid, pred: Prediction, T: int, max_scale: float):
    """(level image, template-to-level homography, template row, col in the map) of the T x T
    map-frame template centred on the prediction; the homography is None when the level image
    does not hold all of it."""
    L = pyramid_level(pred.scale, max_scale)
    lvl = pyr.level(L)
    c0, r0 = pred.centre_map[0] - 0.5 * (T - 1), pred.centre_map[1] - 0.5 * (T - 1)
    H = G.scaling(2.0 ** -L) @ pred.H_m2i @ G.translation(c0, r0)
    return lvl, (H if _fits(H, T, lvl.shape) else None), r0, c0


def height_hypotheses(h_est: float, sigma_h: float, cfg: CoarseConfig) -> np.ndarray:
    """Camera heights above the terrain plane (m) to try: the estimate, and geometric steps over
    its 3σ range, never below ``cfg.min_height_m`` (an estimate below it is lifted)."""
    floor = cfg.min_height_m
    if h_est >= floor and (3.0 * sigma_h <= cfg.height_sigma_tolerance * h_est or cfg.max_hypotheses == 1):
        return np.array([h_est])
    lo = max(h_est - 3.0 * sigma_h, cfg.min_height_fraction * h_est, floor)
    hi = max(h_est + 3.0 * sigma_h, lo * cfg.scale_step)
    n = int(math.ceil(math.log(hi / lo) / math.log(cfg.scale_step))) + 1
    n = max(2, min(n, cfg.max_hypotheses))
    hs = np.geomspace(lo, hi, n)
    if lo <= h_est <= hi:
        # the estimate itself replaces its nearest member
        hs[int(np.argmin(np.abs(np.log(hs / h_est))))] = h_est
    return hs


def hypothesis_rank(peak: float, T: int, cfg: CoarseConfig) -> float:
    """What the height hypotheses are compared by (:attr:`CoarseConfig.hypothesis_score`)."""
    if cfg.hypothesis_score == "peak":
        return float(peak)
    return float(math.atanh(min(max(float(peak), -0.999999), 0.999999)) * T)


def template_sides(cfg: CoarseConfig) -> list[int]:
    """Template sides to try, largest first: ``template_px``, then steps of 3/4 and 2/3 (128, 96,
    64, 48, 32, ...) down to ``min_template_px``. Every side needs its own stored map spectrum
    (the box sums depend on it), so the steps are few."""
    out, T = [], cfg.template_px
    while T >= cfg.min_template_px:
        out.append(T)
        T = (T * 3) // 4 if len(out) % 2 else (T * 2) // 3
    return out


class CoarseAligner:
    """FFT pre-alignment with a per-window cache of the map spectra (the hardware's stored map)."""

    def __init__(self, stages, cfg: CoarseConfig, cache_size: int = 8):
        self.stages = stages
        self.cfg = cfg
        self._cache: dict = {}
        self._order: list = []
        self.cache_size = cache_size
        self._levels: dict = {}
        self._filtered: dict = {}

    def ortho(self, m) -> np.ndarray:
        """The orthoimage the step correlates against: ``m.ortho`` pre-filtered once per map
        level (:func:`coarse_prefilter`), ``m.ortho`` itself without a pre-filter."""
        if self.cfg.prefilter == "none":
            return m.ortho
        key = id(m)
        if key not in self._filtered:
            self._filtered[key] = (m, coarse_prefilter(m.ortho, self.cfg))  # (m kept: its id stays unique)
        return self._filtered[key][1]

    def _prefilter(self, tpl: np.ndarray) -> np.ndarray:
        """The template as the coarse step correlates it: through the stage that serves the
        pipeline's ``template_prefilter`` step when one does (:meth:`frontend.stages.Stages.step`,
        the shape of the filter from this configuration), else :func:`coarse_prefilter`."""
        cfg = self.cfg
        step = self.stages.step("template_prefilter") if cfg.prefilter != "none" else None
        if step is None:
            return coarse_prefilter(tpl, cfg)
        return step(tpl, inner_sigma_px=cfg.prefilter_inner_sigma_px, outer_sigma_px=cfg.prefilter_outer_sigma_px,
                    clip_sigma=cfg.prefilter_clip_sigma, log=cfg.prefilter == "log_dog").image

    def candidates(self, maps: list) -> list:
        """``maps`` ((name, Map), finest first) with their decimated levels, finest first, as
        (name, Map, True for one of ``maps``)."""
        out = []
        for name, m in maps:
            for k in range(self.cfg.decimations + 1):
                f = 1 << k
                if f > 1 and min(m.ortho.shape) // f < 2 * self.cfg.min_template_px:
                    break  # no room for a template's window at this level
                key = (id(m), f)
                if key not in self._levels:
                    self._levels[key] = (m, m if f == 1 else m.decimated(f))  # (m kept: its id stays unique)
                out.append((name if f == 1 else f"{name}/{f}", self._levels[key][1], f == 1))
        return sorted(out, key=lambda c: c[1].m_per_px)

    def _spectrum(self, m, name, r0, c0, M, T):
        fcfg = self.stages.fft_config(T, M)
        key = (name, id(m), r0, c0, M, T, self.stages.selection.kind("fft_match"))
        if key not in self._cache:
            ms = self.stages.map_spectrum(_window(self.ortho(m), r0, c0, M), fcfg)
            self._cache[key] = ms
            self._order.append(key)
            if len(self._order) > self.cache_size:
                self._cache.pop(self._order.pop(0), None)
        return fcfg, self._cache[key]

    def align(self, pyr: Pyramid, maps: list, K, R_GtoC, p_CinG, P6, terrain, max_scale: float) -> CoarseResult:
        """Coarse alignment of the image against the first of ``maps`` ((name, Map), finest first)
        whose FFT window can hold the 3σ region (else the last, coarsest one).

        Returns a :class:`CoarseResult` whose ``p_CinG`` is the camera position that puts the
        best-correlating template where the map says it is (horizontal shift, and the winning
        height hypothesis along the vertical).
        """
        t0 = time.perf_counter()
        cfg = self.cfg
        shape = pyr.level(0).shape
        M_max = cfg.max_map_px
        p_CinG = np.asarray(p_CinG, float)
        # 0. an estimate too low above the terrain (or under it) is lifted to the lowest height
        # hypothesis, so that there is a prediction to centre the search on
        h_plane = plane_height(maps[0][1], terrain, R_GtoC, p_CinG, K, shape)
        up_G = np.asarray(terrain.local.R_GtoN, float).T @ np.array([0.0, 0.0, -1.0])
        height0 = G.camera_depth_to_plane(G.Plane.of_map(maps[0][1], h_plane), p_CinG)
        p_lift = p_CinG + max(0.0, cfg.min_height_m - height0) * up_G
        # 1. which map: the finest of the maps and their decimated levels whose window of at most
        # preferred_map_px holds the 3σ region and whose image scale holds a full template; else
        # the finest map whose largest window holds the 3σ region, else the last, coarsest map
        chosen = fit = None
        for name, m, original in self.candidates(maps):
            try:
                pred = predict(m, terrain, K, shape, R_GtoC, p_lift)
            except (MatchError, G.GeometryError):
                continue
            r3 = search_sigma3(pred, K, R_GtoC, p_lift, P6, shape)
            need = 2 * r3 + cfg.template_px
            if need + 16 <= cfg.preferred_map_px and \
                    _template_homography(pyr, pred, cfg.template_px, max_scale)[1] is not None:
                chosen = (name, m, pred, r3)
                break
            if original:
                chosen = (name, m, pred, r3)
                if fit is None and need <= M_max:
                    fit = chosen
        else:
            chosen = fit or chosen
        if chosen is None:
            return CoarseResult(False, reason="no_plane", seconds=time.perf_counter() - t0)
        name, m, pred, r3 = chosen
        sigma_h = float(math.sqrt(max(up_G @ np.asarray(P6)[3:6, 3:6] @ up_G, 0.0)))
        h_est = G.camera_depth_to_plane(pred.plane, p_CinG)   # may be below the floor (lifted)
        hyps = height_hypotheses(h_est, sigma_h, cfg)
        sides = template_sides(cfg)
        best, best_rank = None, -math.inf
        tried = 0
        for h in hyps:
            p_h = p_lift + (h - pred.height) * up_G
            try:
                ph = predict(m, terrain, K, shape, R_GtoC, p_h)
            except (MatchError, G.GeometryError):
                continue
            # 2. the largest template that the image holds at this scale and orientation
            for T in sides:
                lvl, H_t2l, r0, c0 = _template_homography(pyr, ph, T, max_scale)
                if H_t2l is not None:
                    break
            if H_t2l is None:
                continue
            # 3. the map window: smallest power of two holding the 3σ region, centred on the
            # unshifted prediction (one window for every hypothesis), snapped to a grid so that
            # consecutive images reuse the stored spectrum
            need = 2 * r3 + T + 16
            M = int(min(M_max, max(2 * T, 1 << int(math.ceil(math.log2(max(need, 16)))))))
            snap = max(1, M // 16)
            wr0 = int(round((pred.centre_map[1] - 0.5 * (M - 1)) / snap)) * snap
            wc0 = int(round((pred.centre_map[0] - 0.5 * (M - 1)) / snap)) * snap
            Hm, Wm = m.ortho.shape
            # keep the window on the map where the map is large enough
            wr0 = int(np.clip(wr0, min(0, Hm - M), max(0, Hm - M)))
            wc0 = int(np.clip(wc0, min(0, Wm - M), max(0, Wm - M)))
            wres = self.stages.warp(lvl, H_t2l, (T, T), keep_coords=False)
            if int(np.asarray(wres.border)) > 0:
                continue
            tpl = wres.image_u8()
            if int(tpl.max()) == int(tpl.min()):
                continue
            tpl = self._prefilter(tpl)
            fcfg, spec = self._spectrum(m, name, wr0, wc0, M, T)
            res = self.stages.fft_match(tpl, fcfg, spec)
            tried += 1
            d_row = res.offset[0] + wr0 - r0
            d_col = res.offset[1] + wc0 - c0
            cand_res = (res.peak_value, res.ambiguity, h, p_h, d_row, d_col, T, M)
            rank = hypothesis_rank(res.peak_value, T, cfg)
            if best is None or rank > best_rank:
                best, best_rank = cand_res, rank
        if best is None:
            return CoarseResult(False, map_name=name, hypotheses=tried, reason="no_template",
                                seconds=time.perf_counter() - t0)
        peak, amb, h, p_h, d_row, d_col, T, M = best
        mpp = m.m_per_px
        # the best of several height hypotheses is within half a step of the truth (uniform)
        sigma_up = h * (cfg.scale_step - 1.0) / math.sqrt(12.0) if len(hyps) > 1 else math.inf
        shift_N = np.array([-d_row * mpp, d_col * mpp, 0.0])   # map rows grow southwards
        p_new = p_h + pred.plane.R_GtoN.T @ shift_N
        ok = peak >= cfg.min_peak and amb <= cfg.max_ambiguity
        reason = "" if ok else ("weak" if peak < cfg.min_peak else "ambiguous")
        return CoarseResult(ok, p_new if ok else None, name, T, M, tried, float(peak), float(amb),
                            (float(shift_N[0]), float(shift_N[1])), float(h), reason, time.perf_counter() - t0,
                            aligned_covariance(P6, up_G, cfg.aligned_sigma_px * mpp, sigma_up) if ok else None)


# ----------------------------------------------------------------------------------------------
# NCC matching of the templates


@dataclass
class MlMatches:
    """What :func:`match_templates` found in one image (before the consensus check)."""

    uv: np.ndarray            # (n, 2) full-resolution image pixels (u = col, v = row)
    map_rc: np.ndarray        # (n, 2) matched map (row, col), fractional
    score: np.ndarray         # (n,) NCC peak
    ratio: np.ndarray         # (n,) competitor / peak
    level: int = 0
    window_px: int = 0
    search_px: int = 0
    corners: int = 0
    rejected: dict = field(default_factory=dict)


def bump_count(d: dict, k: str, n: int = 1) -> None:
    """Add ``n`` to the count ``d[k]`` (a rejection tally); a zero leaves ``d`` without the key."""
    if n:
        d[k] = d.get(k, 0) + int(n)


def peak_ratio(score: np.ndarray, peak: np.ndarray, radius: int) -> np.ndarray:
    """For each score map (N, R1, R2), its second peak divided by its peak (N, 2): the best *local
    maximum* farther than ``radius`` (Chebyshev) from the peak; 0 where there is none or the peak
    is not positive.

    A competitor is another peak of the surface (a position at least as high as its 8 neighbours
    in the window), not the shoulder of the peak's own lobe: the peak-to-second-peak ratio of
    template matching and particle-image velocimetry (Keane & Adrian 1992, "detectability"). A
    broad lobe - low-frequency texture, a small search window after the coarse alignment - stays
    above 0.9 of its top well beyond any fixed exclusion radius, and taking its shoulder for a
    competitor rejected ~80 % of the ML phase 1 templates at 3800 m as "ambiguous"
    (``studies.coarse_probe``, seeds 0-1, every sun from 25 to 55 degrees).
    """
    N, R1, R2 = score.shape
    pad = np.pad(score, ((0, 0), (1, 1), (1, 1)), constant_values=-np.inf)
    local_max = np.ones(score.shape, dtype=bool)
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            if di or dj:
                local_max &= score >= pad[:, 1 + di:1 + di + R1, 1 + dj:1 + dj + R2]
    ii = np.arange(R1)[None, :, None]
    jj = np.arange(R2)[None, None, :]
    near = (np.abs(ii - peak[:, 0, None, None]) <= radius) & (np.abs(jj - peak[:, 1, None, None]) <= radius)
    masked = np.where(near | ~local_max, -np.inf, score)
    second = masked.reshape(N, -1).max(axis=1)
    top = score[np.arange(N), peak[:, 0], peak[:, 1]]
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.where((top > 0) & np.isfinite(second), np.maximum(second, 0.0) / top, 0.0)
    return r


def match_templates(pyr: Pyramid, m, pred: Prediction, search_px: int, cfg: MlConfig, stages,
                    window_max: int) -> MlMatches:
    """Corners -> warped templates -> NCC in map windows -> subpixel matches (see module steps 3).

    Parameters
    ----------
    pyr : Pyramid of the descent image
    m : sim.Map, the ML map
    pred : Prediction against ``m`` (possibly shifted by the coarse step)
    search_px : int
        Search radius in map pixels (already clamped to what ``window_max`` allows).
    stages : frontend.stages.Stages
    window_max : int
        The design's NCC window side.
    """
    T = cfg.template_px
    h = (T - 1) // 2
    rej: dict = {}
    L = pyramid_level(pred.scale, cfg.max_scale)
    lvl = pyr.level(L)
    f = 2.0 ** L
    # 1. Harris corners at the level whose sampling matches the map, kept clear of the border by
    # the template's footprint there (any rotation)
    s_l = pred.scale / f
    margin = int(math.ceil(0.71 * T * s_l)) + 2
    if 2 * margin >= min(lvl.shape):
        return MlMatches(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0), L, 0, search_px, 0, rej)
    corners = select_corners(lvl, cfg.max_mls, margin=margin, grid=cfg.corner_grid,
                             min_distance=cfg.corner_min_distance, response=stages.step("corner_response"))
    n = len(corners)
    empty = MlMatches(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0), L, 0, search_px, n, rej)
    if n == 0:
        return empty
    uv = corners[:, ::-1].astype(np.float64) * f            # (x = col, y = row), full resolution
    mp = G.apply(pred.H_i2m, uv)                             # predicted map (col, row)
    # 2. map windows: W - T even so the predicted placement sits at the centre of the score map
    W = min(T + 2 * (search_px + 1), window_max)
    if (W - T) % 2:
        W -= 1
    R = W - T + 1
    origin_c = np.round(mp[:, 0] - h - (R - 1) / 2).astype(np.int64)
    origin_r = np.round(mp[:, 1] - h - (R - 1) / 2).astype(np.int64)
    Hm, Wm = m.ortho.shape
    on_map = np.isfinite(mp).all(axis=1) & (origin_r >= 0) & (origin_c >= 0) & (origin_r + W <= Hm) \
        & (origin_c + W <= Wm)
    bump_count(rej, "off_map", int((~on_map).sum()))
    keep = np.flatnonzero(on_map)
    if keep.size == 0:
        return empty
    uv, mp, origin_r, origin_c = uv[keep], mp[keep], origin_r[keep], origin_c[keep]
    # 3. warp every template to the map frame in one call: template pixel (x, y) is map pixel
    # (c - h + x, r - h + y), seen in the level image through the predicted homography
    Hs = np.empty((len(keep), 3, 3))
    base = G.scaling(1.0 / f) @ pred.H_m2i
    for k in range(len(keep)):
        Hs[k] = base @ G.translation(mp[k, 0] - h, mp[k, 1] - h)
    wres = stages.warp(lvl, Hs, (T, T), keep_coords=False)
    tpl = wres.image_u8()
    inside = np.asarray(wres.border).reshape(-1) == 0
    bump_count(rej, "template_border", int((~inside).sum()))
    # 4. the map windows and one NCC call for the batch
    idx_r = origin_r[:, None] + np.arange(W)[None, :]
    idx_c = origin_c[:, None] + np.arange(W)[None, :]
    windows = m.ortho[idx_r[:, :, None], idx_c[:, None, :]]
    sel = np.flatnonzero(inside)
    if sel.size == 0:
        return MlMatches(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0), L, W, search_px, n, rej)
    res = stages.ncc(np.ascontiguousarray(tpl[sel]), np.ascontiguousarray(windows[sel]))
    score = res.score_value.reshape(len(sel), R, R)
    peak = np.asarray(res.peak).reshape(len(sel), 2)
    top = np.asarray(res.peak_score_value).reshape(-1)
    loc = np.asarray(res.location).reshape(len(sel), 2)
    ratio = peak_ratio(score, peak, cfg.peak_exclusion_px)
    # 5. reject weak, ambiguous and edge peaks (an edge peak may be a slope toward a match
    # outside the window)
    edge = (peak[:, 0] == 0) | (peak[:, 1] == 0) | (peak[:, 0] == R - 1) | (peak[:, 1] == R - 1)
    weak = top < cfg.min_score
    amb = ~weak & (ratio > cfg.max_peak_ratio)
    edge &= ~weak & ~amb
    bump_count(rej, "weak", int(weak.sum()))
    bump_count(rej, "ambiguous", int(amb.sum()))
    bump_count(rej, "edge", int(edge.sum()))
    good = ~(weak | amb | edge)
    g = sel[good]
    # template centre at the found placement: the map point seen at the corner pixel
    rc = np.stack([origin_r[g] + loc[good, 0] + h, origin_c[g] + loc[good, 1] + h], axis=1)
    if cfg.relief_correction and len(rc) and pred.nadir_map is not None:
        rc = relief_corrected(m, rc, pred, T)
    return MlMatches(uv[g], rc, top[good], ratio[good], L, W, search_px, n, rej)


def relief_corrected(m, rc: np.ndarray, pred: Prediction, T: int) -> np.ndarray:
    """Matches (row, col) moved from the template's mean-height point to its centre's (see
    :attr:`MlConfig.relief_correction`).

    For a template at map point x (col, row), k = (x - nadir) / H (map px per metre of
    height, H the camera's height above the plane): a point higher by dh appears dh k nearer
    the nadir on the plane. The correlation's shift is the mean of those displacements weighted
    by the squared map gradient along k; the corner's own displacement uses its DEM height.
    """
    Hm, Wm = m.dem.shape
    h = (T - 1) // 2
    xy = rc[:, ::-1]
    k = (xy - pred.nadir_map[None, :]) / max(pred.height, 1.0)             # (n, 2) map px per m
    kn = np.linalg.norm(k, axis=1)
    khat = k / np.maximum(kn, 1e-12)[:, None]
    r0 = np.clip(np.round(rc[:, 0]).astype(np.int64) - h, 1, Hm - T - 1)
    c0 = np.clip(np.round(rc[:, 1]).astype(np.int64) - h, 1, Wm - T - 1)
    rr = r0[:, None] + np.arange(T)[None, :]
    cc = c0[:, None] + np.arange(T)[None, :]
    dem = m.dem[rr[:, :, None], cc[:, None, :]]
    # the templates' footprints with a one-pixel rim, gathered before the float conversion (not
    # the whole map: a 2000 x 2000 map in float64 is 32 MB per image)
    rr1 = r0[:, None] + np.arange(-1, T + 1)[None, :]
    cc1 = c0[:, None] + np.arange(-1, T + 1)[None, :]
    img = m.ortho[rr1[:, :, None], cc1[:, None, :]].astype(np.float64)
    gx = 0.5 * (img[:, 1:-1, 2:] - img[:, 1:-1, :-2])
    gy = 0.5 * (img[:, 2:, 1:-1] - img[:, :-2, 1:-1])
    w = (gx * khat[:, 0, None, None] + gy * khat[:, 1, None, None]) ** 2
    sw = w.sum(axis=(1, 2))
    h_mean = np.where(sw > 0, (w * dem).sum(axis=(1, 2)) / np.where(sw > 0, sw, 1.0), dem.mean(axis=(1, 2)))
    inside = m.contains(rc[:, 0], rc[:, 1])
    h_c = np.where(inside, m.height_at(np.where(inside, rc[:, 0], 0.0), np.where(inside, rc[:, 1], 0.0)), h_mean)
    shift = -(h_c - h_mean)[:, None] * k                                    # (col, row)
    return rc + shift[:, ::-1]


def consensus(uv: np.ndarray, p_LinN: np.ndarray, K: np.ndarray, threshold_px: float, min_points: int) -> np.ndarray:
    """Inliers (bool (n,)) of the one-pose consensus: PnP + RANSAC of the landmarks (NED, m) and
    their measured pixels; all True when there are too few points to check."""
    n = len(uv)
    if n < min_points:
        return np.ones(n, dtype=bool)
    obj = np.ascontiguousarray(p_LinN - p_LinN.mean(axis=0), dtype=np.float64)
    img = np.ascontiguousarray(uv, dtype=np.float64)
    try:
        ok, _, _, inl = cv2.solvePnPRansac(obj, img, np.asarray(K, float), None, iterationsCount=200,
                                           reprojectionError=float(threshold_px), confidence=0.999,
                                           flags=cv2.SOLVEPNP_EPNP)
    except cv2.error:
        return np.ones(n, dtype=bool)
    mask = np.zeros(n, dtype=bool)
    if ok and inl is not None and len(inl) >= min(min_points, n):
        mask[np.asarray(inl).reshape(-1)] = True
        return mask
    return mask
