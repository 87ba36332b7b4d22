"""The oracle front end: true projections of mapped landmarks and opportunistic features, plus noise.

It stands in for the image pipeline so that the estimator's accuracy and consistency can be judged
before any image processing is in the loop, and so that fast Monte Carlo studies can run with a
noise model measured from the closed loop (:mod:`frontend.noise_model`).

Mapped landmarks (ML) are map pixels (on a grid of ``ml_spacing_px``, the template spacing of a
matcher) inside the image, at most ``max_mls`` spread over the image: near the ground the
footprint shrinks and so does the count, as in the paper's Fig. 4. ML phase 1 uses the coarse map
(~7 m/px), phase 2 the fine one (1 m/px). Opportunistic features (OF) are ground points tracked
over consecutive OF images for up to ``of_track_length`` images; a track ends when its point
leaves the image or reaches that length, and then feeds an OF update. Measurement error per
coordinate: the noise model's bias + N(0, σ²), and with its outlier rate, a uniform error in
±``outlier_px``. Occlusion by relief is ignored (a nadir camera over gentle terrain).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fixedpoint.errors import ConfigError

from .harris import spread_select
from .noise_model import NoiseModel


@dataclass(frozen=True)
class OracleConfig:
    """Settings of the oracle front end.

    Attributes
    ----------
    sigma_px : float
        Image noise σ per coordinate (px) when no noise model file is given (default 0.5).
    outlier_fraction : float
        Fraction of ML measurements that are outliers (default 0).
    outlier_px : float
        Outliers are off by a uniform error in ±outlier_px per coordinate (default 40).
    noise_model : str
        Path of a measured noise model (JSON, ``visinav-noise/1``); empty: the stated model above.
    max_mls : int
        Mapped landmarks per image at most (paper: up to 80).
    ml_spacing_px : int
        Map pixels between landmark candidates (a matcher's template spacing).
    max_ofs : int
        Opportunistic-feature tracks kept alive at once.
    of_track_length : int
        Images per OF track at most (must stay below the filter's window N).
    border_px : float
        Measurements closer than this to the image border are not taken.
    ml_sigma_map_px : float
        Matching error of an ML on its map, in map pixels (default 0.3), added to ``sigma_px``
        as seen at the camera's ground resolution: what makes MLs against a 7 m/px map worth
        less than against a 1 m/px one, and MLs near the ground (fine camera pixels) noisy.
    map_bias_m : float
        1σ per axis (m) of a registration error of each map, drawn once per run: every landmark
        looked up in that map is off by the same 3-D vector, which the filter does not know
        (default 0). The paper's maps (USGS orthoimagery on SRTM heights) had such errors; with
        a few metres here the touchdown error becomes metres as in Table II, and the position
        NEES grows, since no filter can see a common bias of all its landmarks.
    common_error : bool
        With a measured ``noise_model`` whose bins record ``correlated_px`` (the part of the
        error one image's MLs share, :mod:`frontend.characterize`): draw it once per image and
        tell the filter the σ that covers it (``sigma_filter_px``), as the image front end does
        (default true). False draws independent errors only.
    """

    sigma_px: float = 0.5
    outlier_fraction: float = 0.0
    outlier_px: float = 40.0
    noise_model: str = ""
    max_mls: int = 80
    ml_spacing_px: int = 24
    max_ofs: int = 40
    of_track_length: int = 8
    border_px: float = 12.0
    ml_sigma_map_px: float = 0.3
    map_bias_m: float = 0.0
    common_error: bool = True

    def __post_init__(self):
        if not (self.sigma_px > 0):
            raise ConfigError(f"oracle.sigma_px must be > 0, got {self.sigma_px}")
        if not 0 <= self.outlier_fraction < 1:
            raise ConfigError(f"oracle.outlier_fraction must be in [0, 1), got {self.outlier_fraction}")
        if not self.map_bias_m >= 0:
            raise ConfigError(f"oracle.map_bias_m must be >= 0, got {self.map_bias_m}")
        for name in ("max_mls", "ml_spacing_px", "max_ofs"):
            if getattr(self, name) < 1:
                raise ConfigError(f"oracle.{name} must be >= 1, got {getattr(self, name)}")
        if self.of_track_length < 2:
            raise ConfigError(f"oracle.of_track_length must be >= 2, got {self.of_track_length}")

    def noise(self) -> NoiseModel:
        if self.noise_model:
            return NoiseModel.load(self.noise_model)
        return NoiseModel.constant(self.sigma_px, self.outlier_fraction, self.outlier_px)


@dataclass
class _Track:
    p_FinG: np.ndarray
    obs: list = field(default_factory=list)  # [(clone_id, (u, v))]
    key: tuple = ()


@dataclass
class MlMeasurement:
    """The ML measurements of one image: pixels (K, 2) (u = col, v = row), landmarks (K, 3) in G,
    their true pixels and which are outliers, and the σ the filter should use."""

    uv: np.ndarray
    p_LinG: np.ndarray
    uv_true: np.ndarray
    outlier: np.ndarray
    sigma_px: float


class OracleFrontend:
    """Measurements of a :class:`sim.World` at its image events, seeded."""

    def __init__(self, world, cfg: OracleConfig | None = None, seed: int = 0):
        self.world = world
        self.cfg = cfg or OracleConfig()
        self.noise = self.cfg.noise()
        self.rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x0AC1E]))
        self._rng_outlier = np.random.default_rng(np.random.SeedSequence([int(seed), 0x0071E5]))
        self._rng_common = np.random.default_rng(np.random.SeedSequence([int(seed), 0xC0AA0]))
        self.tracks: list[_Track] = []
        self._tracked_keys: set = set()
        self.cam = world.camera  # the true camera: poses, the field of view
        # the filter's camera: measurements are pixels of its rectified pinhole image
        self.cal = getattr(world, "calibrated_camera", world.camera)
        self._poses = None
        bias_rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0xB1A5]))
        self._map_bias = {"coarse": self.cfg.map_bias_m * bias_rng.standard_normal(3),
                          "fine": self.cfg.map_bias_m * bias_rng.standard_normal(3)}

    # -- geometry ---------------------------------------------------------------------------------
    def _candidates(self, m, R_GtoC, p_CinG, alt, spacing, want_keys: bool = True):
        """Map grid points inside the image: (keys, landmark lookups in G (n, 3), pixels (n, 2));
        keys None unless ``want_keys`` (the MLs need none: a Python tuple per point costs).

        Pixels here are those of the DEM points; :meth:`_truth` gives the true ground below the
        few that are picked (the DEM is band-limited, the ground is not: that is a map error).
        """
        cam = self.cam
        ned_c = self.world.local.to_ned(p_CinG[None, :])[0]
        # ground radius that contains the view (FOV diagonal + tilt margin)
        half = np.hypot(cam.width / cam.fx, cam.height / cam.fy) * 0.5
        radius = max(alt, 1.0) * (half + 0.6) + 50.0
        rc = m.ned_to_pixel(ned_c[0:1], ned_c[1:2])[0]
        r_px = radius / m.m_per_px
        H, W = m.shape
        r0 = max(0, int(max(0.0, rc[0] - r_px) // spacing) * spacing)
        c0 = max(0, int(max(0.0, rc[1] - r_px) // spacing) * spacing)
        r1, c1 = min(H - 1, int(rc[0] + r_px)), min(W - 1, int(rc[1] + r_px))
        if r1 < r0 or c1 < c0:
            return None
        rows, cols = np.meshgrid(np.arange(r0, r1 + 1, spacing), np.arange(c0, c1 + 1, spacing), indexing="ij")
        rows, cols = rows.ravel().astype(float), cols.ravel().astype(float)
        if rows.size == 0:
            return None
        p_L = m.pixel_to_G(rows, cols)                    # what the map says (DEM lookup)
        uv, inside = self._project(R_GtoC, p_CinG, p_L)
        keys = [(id(m), int(r), int(c)) for r, c in zip(rows[inside], cols[inside])] if want_keys else None
        return keys, p_L[inside], uv[inside]

    def _project(self, R_GtoC, p_CinG, p_inG):
        cam, b = self.cam, self.cfg.border_px
        p_C = (p_inG - p_CinG) @ R_GtoC.T
        front = p_C[:, 2] > 1.0
        uv = np.full((len(p_C), 2), np.nan)
        if self.cal is cam and not cam.distorted:
            uv[front, 0] = cam.fx * p_C[front, 0] / p_C[front, 2] + cam.cx
            uv[front, 1] = cam.fy * p_C[front, 1] / p_C[front, 2] + cam.cy
        else:
            # where a front end sees them: the true lens, then the calibrated model's undistortion,
            # for the points whose pinhole pixel can be on the sensor (sim.camera.sensor_box; ~7 %
            # of the candidates: the rest would come back NaN from the lens round trip)
            from sim.camera import measured_pixels, sensor_box

            u_lo, u_hi, v_lo, v_hi = sensor_box(cam)
            with np.errstate(divide="ignore", invalid="ignore"):
                u = cam.fx * p_C[:, 0] / p_C[:, 2] + cam.cx
                v = cam.fy * p_C[:, 1] / p_C[:, 2] + cam.cy
            near = front & (u >= u_lo) & (u <= u_hi) & (v >= v_lo) & (v <= v_hi)
            uv[near] = measured_pixels(cam, self.cal, p_C[near])
        with np.errstate(invalid="ignore"):
            inside = front & (uv[:, 0] >= b) & (uv[:, 0] <= cam.width - 1 - b) & (uv[:, 1] >= b) \
                & (uv[:, 1] <= cam.height - 1 - b)
        return uv, inside

    def _truth(self, p_inG):
        """The true ground point below (same north/east as) each of ``p_inG`` (n, 3)."""
        ned = self.world.local.to_ned(p_inG)
        ned = np.atleast_2d(ned).copy()
        ned[:, 2] = -self.world.surface.height(ned[:, 0], ned[:, 1])
        return self.world.local.from_ned(ned)

    def _true_pose(self, t):
        """True camera pose and altitude at an image time (the schedule's, computed in one batch)."""
        if self._poses is None:
            ts = np.array(sorted({float(e.t) for e in self.world.image_schedule}))
            st = self.world.trajectory.state(ts)
            self._poses = {}
            for i, ti in enumerate(ts):
                self._poses[ti] = (self.cam.pose(st.q_GtoB[i], st.p_BinG[i]), float(st.alt[i]))
        key = float(t)
        if key not in self._poses:
            st = self.world.trajectory.state(key)
            self._poses[key] = (self.cam.pose(st.q_GtoB, st.p_BinG), float(st.alt))
        return self._poses[key]

    def _noisy(self, uv_true, kind, alt, outliers: bool, sigma=None):
        sig0, bias, rate = self.noise.table(kind).at(alt)
        sigma = sig0 if sigma is None else sigma
        n = len(uv_true)
        uv = uv_true + bias + sigma * self.rng.standard_normal((n, 2))
        out = np.zeros(n, dtype=bool)
        if outliers and n:
            # a stream of its own, the same draws whatever the rate: runs with different noise
            # models see the same random numbers (common random numbers for design comparisons)
            u = self._rng_outlier.random(n)
            e = self._rng_outlier.uniform(-self.noise.outlier_px, self.noise.outlier_px, (n, 2))
            out = u < rate
            uv[out] = uv_true[out] + e[out]
        return uv, out, sigma

    # -- ML ---------------------------------------------------------------------------------------
    def ml_map(self, event):
        """The map an image's ML matching uses: the coarse one in phase 1, the fine one after."""
        return self.world.terrain if event.phase == "ml1" else self.world.fine_map

    def ml(self, event) -> MlMeasurement:
        """The ML measurements of image ``event`` (a :class:`sim.ImageEvent` with ``ml`` set)."""
        (R_GtoC, p_CinG), alt = self._true_pose(event.t)
        m = self.ml_map(event)
        c = self._candidates(m, R_GtoC, p_CinG, alt, self.cfg.ml_spacing_px, want_keys=False)
        sigma = self._ml_sigma(m, alt)
        if c is None or not len(c[1]):
            z = np.zeros((0, 2))
            return MlMeasurement(z, np.zeros((0, 3)), z, np.zeros(0, bool), sigma)
        _, p_L, uv_dem = c
        pick = spread_select(uv_dem[:, 1], uv_dem[:, 0], self.rng.random(len(uv_dem)),
                             (self.cam.height, self.cam.width), (5, 8), self.cfg.max_mls)
        p_L = p_L[pick]
        # the true point the map's template shows there (the map product's errors put it
        # elsewhere than the landmark the map gives; pristine: the true ground below it)
        uv_true, inside = self._project(R_GtoC, p_CinG, m.true_G_of(p_L))
        p_L, uv_true = p_L[inside], uv_true[inside]
        if self.cfg.map_bias_m > 0:
            bias_N = self._map_bias["coarse" if m is self.world.terrain else "fine"]
            p_L = p_L + self.world.local.vec_from_ned(bias_N[None, :])
        uv, out, _ = self._noisy(uv_true, "ml", alt, outliers=True, sigma=sigma)
        if self.cfg.common_error and self.cfg.noise_model and len(uv):
            # a measured model's per-image common error (map errors shared by a region's
            # landmarks): one draw per image, and the filter is told the σ that covers it
            z = self._rng_common.standard_normal(2)
            corr, told = self.noise.common_at("ml", alt)
            if corr > 0:
                uv = uv + corr * z
                sigma = told
        return MlMeasurement(uv, p_L, uv_true, out, sigma)

    def _ml_sigma(self, m, alt):
        """σ of an ML measurement (px): the model's σ, and the matching error on the map
        (``ml_sigma_map_px`` map pixels) seen at the camera's ground resolution (alt / fx)."""
        sigma = self.noise.table("ml").at(alt)[0]
        if self.cfg.ml_sigma_map_px > 0 and not self.cfg.noise_model:
            gsd = max(alt, 1.0) / self.cam.fx
            sigma = float(np.hypot(sigma, self.cfg.ml_sigma_map_px * m.m_per_px / gsd))
        return sigma

    # -- OF ---------------------------------------------------------------------------------------
    def of(self, event, clone_id: int) -> tuple[list, float]:
        """Observe the OF tracks in image ``event`` (cloned as ``clone_id``).

        Returns (ended tracks as lists of ``(clone_id, (u, v))``, σ px). Tracks end when their
        point leaves the image or after ``of_track_length`` images; new tracks start to keep
        ``max_ofs`` alive.
        """
        (R_GtoC, p_CinG), alt = self._true_pose(event.t)
        ended, alive = [], []
        cam, b = self.cam, self.cfg.border_px
        # every live track projected in one batch (one measured_pixels call per image, not one
        # per track); each value is the one-track computation's bit for bit: the same mat-vec per
        # track, the lens round trip per point (per_point), the noise drawn in track order
        n_tr = len(self.tracks)
        uv_all = np.full((n_tr, 2), np.nan)
        if n_tr:
            p_C = np.array([R_GtoC @ (tr.p_FinG - p_CinG) for tr in self.tracks])
            front = p_C[:, 2] > 1.0
            if self.cal is cam and not cam.distorted:
                uv_all[front, 0] = cam.fx * p_C[front, 0] / p_C[front, 2] + cam.cx
                uv_all[front, 1] = cam.fy * p_C[front, 1] / p_C[front, 2] + cam.cy
            elif front.any():
                # as the MLs: the true lens, then the calibrated model (sim.camera.measured_pixels)
                from sim.camera import measured_pixels

                uv_all[front] = measured_pixels(cam, self.cal, p_C[front], per_point=True)
            with np.errstate(invalid="ignore"):
                seen = front & (b <= uv_all[:, 0]) & (uv_all[:, 0] <= cam.width - 1 - b) \
                    & (b <= uv_all[:, 1]) & (uv_all[:, 1] <= cam.height - 1 - b)
            # one (n, 2) draw is the n one-row draws of the per-track loop, in the same order
            uv_seen, _, _ = self._noisy(uv_all[seen], "of", alt, outliers=False)
            j = 0
            for tr, ok in zip(self.tracks, seen):
                if ok:
                    tr.obs.append((clone_id, (float(uv_seen[j, 0]), float(uv_seen[j, 1]))))
                    j += 1
                    if len(tr.obs) >= self.cfg.of_track_length:
                        ended.append(tr)
                    else:
                        alive.append(tr)
                else:
                    ended.append(tr)
        self.tracks = alive
        need = self.cfg.max_ofs - len(alive)
        if need > 0:
            m = self.world.fine_map
            c = self._candidates(m, R_GtoC, p_CinG, alt, max(2, int(round(alt * 0.02 / m.m_per_px)) + 1))
            if c is not None and len(c[0]):
                keys, p_L, uv_dem = c
                fresh = np.array([k not in self._tracked_keys for k in keys], dtype=bool)
                idx = np.flatnonzero(fresh)
                pick = idx[spread_select(uv_dem[idx, 1], uv_dem[idx, 0], self.rng.random(idx.size),
                                         (cam.height, cam.width), (4, 6), need)]
                p_true = self._truth(p_L[pick])
                uv_true, inside = self._project(R_GtoC, p_CinG, p_true)
                uv, _, _ = self._noisy(uv_true, "of", alt, outliers=False)
                for j, i in enumerate(pick):
                    self._tracked_keys.add(keys[i])
                    if inside[j]:
                        self.tracks.append(_Track(p_true[j], [(clone_id, (float(uv[j, 0]), float(uv[j, 1])))], keys[i]))
        sigma = self.noise.table("of").at(alt)[0]
        return [t.obs for t in ended if len(t.obs) >= 2], sigma

    def end_tracks_with(self, clone_id: int) -> list:
        """End (and return) every live track observed from ``clone_id``: it is about to be
        marginalized, and a track that loses a clone must be used before it does."""
        ended = [t for t in self.tracks if any(c == clone_id for c, _ in t.obs)]
        self.tracks = [t for t in self.tracks if t not in ended]
        return [t.obs for t in ended if len(t.obs) >= 2]
