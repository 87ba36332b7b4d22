"""The world: a scenario's planet, map, trajectory, IMU, camera and renderer, from one seed.

Randomness: the seed feeds a ``numpy.random.SeedSequence`` whose six children draw, each in its
own stream, the terrain detail, the trajectory, the IMU noise, the image noise, the map product's
errors (:mod:`sim.mapping`) and the camera itself (its PRNU pattern and its calibration error).
The first four are those of the four-child worlds before them, so a pristine world with the camera
effects off renders the same bytes. Changing the IMU settings does not move the terrain, and the
"short" scenario (the last 120 s of "paper") has, for the same seed, the same terrain, trajectory
and image times as "paper".
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import zlib

import numpy as np

from .camera import Camera
from .config import ScenarioConfig, apply_overrides, scenario_config
from .errors import SimError
from .frames import LocalFrame
from .imu import ImuParams, ImuSamples, simulate_imu
from .mapping import MapProduct
from .planet import Planet, get_planet
from .render import RayCaster, RenderInfo
from .schedule import ImageEvent, build_schedule
from .surface import build_surface
from .terrain import Map, MapShading, footprint_map, make_map
from .trajectory import Trajectory, build_trajectory

__all__ = ["World", "load_world"]


class World:
    """See :mod:`sim` for the interface. Build with :func:`load_world`."""

    def __init__(self, config: ScenarioConfig, seed: int = 0):
        if not isinstance(seed, (int, np.integer)) or seed < 0:
            raise SimError(f"seed must be a non-negative integer, got {seed!r}")
        self.config = config
        self.seed = int(seed)
        ss = np.random.SeedSequence(self.seed)
        s_terrain, s_traj, s_imu, s_img, s_map, s_cam = ss.spawn(6)
        self._imu_seed = s_imu
        self._img_entropy = int(s_img.generate_state(1, dtype=np.uint64)[0])
        self.planet: Planet = get_planet(config.site.planet)
        self.local = LocalFrame.at(self.planet, math.radians(config.site.lat_deg), math.radians(config.site.lon_deg))
        self.surface = build_surface(config.terrain, config.site.elevation, np.random.default_rng(s_terrain))
        g_up = float(np.linalg.norm(self.planet.gravity(self.local.p_origin_inG)
                                    + self.planet.centrifugal(self.local.p_origin_inG)))
        self.trajectory: Trajectory = build_trajectory(config.trajectory, self.local, self.surface, g_up,
                                                       np.random.default_rng(s_traj), t0=config.t0)
        self.imu = ImuParams.from_config(config.imu)
        self.camera = Camera.from_config(config.camera)
        # the camera's own draws: the PRNU pattern's seed, then the calibration error
        cam_rng = np.random.default_rng(s_cam)
        self._prnu_seed = int(cam_rng.integers(0, 2**63 - 1, dtype=np.int64))
        cc = config.camera
        self.calibrated_camera = self.camera.calibrated(cam_rng, cc.calib_focal_sigma, cc.calib_principal_point_sigma_px,
                                                        cc.calib_distortion_sigma)
        self.map_shading = MapShading(config.terrain.sun_elevation_deg, config.terrain.sun_azimuth_deg,
                                      config.terrain.ambient, config.terrain.exposure)
        # the fine (1 m/px) map and render raster: centred on the ground track of ML phase 2
        tr = self.trajectory
        t_a = self._ml2_start_time()
        ends = tr._eval(np.array([t_a, tr.t_end])).p_N  # noqa: SLF001
        self.fine_center_ne = (float(ends[:, 0].mean()), float(ends[:, 1].mean()))
        self.touchdown_ne = (float(ends[1, 0]), float(ends[1, 1]))
        # the map product's errors: their own seed stream
        mp = config.map_product
        self.map_product: MapProduct | None = (
            MapProduct(mp, self.surface, self.local, np.random.default_rng(s_map)) if mp.scale > 0 else None)
        self.caster = RayCaster(self.surface, self.local, self.camera, config.terrain, config.camera,
                                self.fine_center_ne, self.touchdown_ne, prnu_seed=self._prnu_seed)

    def _ml2_start_time(self) -> float:
        # the bisection for the ML phase 2 start costs ~0.5 s of trajectory jets, and is a pure
        # function of (config, seed): kept in the disk cache of the maps (sim.mapcache)
        from fixedpoint.settings import to_dict

        from .mapcache import cached_arrays

        tr, alt = self.trajectory, self.config.schedule.ml2_start_alt
        arrays, _ = cached_arrays("ml2-start", {"config": to_dict(self.config), "seed": self.seed}, ("t",),
                                  lambda: ({"t": np.array([tr.time_at_altitude(alt, whole_descent=True)])}, {}))
        return float(arrays["t"][0])

    # -- maps --------------------------------------------------------------------------------------
    @functools.cached_property
    def terrain(self) -> Map:
        """The map of the whole footprint at ``terrain.map_m_per_px`` (paper: 7x8 km at ~7 m/px)."""
        m = self.config.terrain.map_m_per_px
        return self._cached_map("coarse", {"m_per_px": m}, lambda: footprint_map(
            self.surface, self.local, self.map_shading, m, self.map_product))

    @functools.cached_property
    def fine_map(self) -> Map:
        """The second ML phase's map (paper: 2x2 km at 1 m/px) around the ground track below 1600 m."""
        c = self.config.terrain
        size = int(round(c.fine_size / c.fine_m_per_px))
        return self._cached_map("fine", {"m_per_px": c.fine_m_per_px, "center_ne": self.fine_center_ne, "size": size},
                                lambda: make_map(self.surface, self.local, self.map_shading, c.fine_m_per_px,
                                                 self.fine_center_ne, size, self.map_product))

    def _cached_map(self, kind: str, args: dict, build) -> Map:
        # a map is the same bytes for one (config, seed): made once, then read from the disk cache
        # (sim.mapcache: keyed by the whole config, the seed and the map-making code; verified)
        from fixedpoint.settings import to_dict

        from .mapcache import cached_map

        return cached_map(to_dict(self.config), self.seed, kind, args, build, self.local, self.surface,
                          self.map_shading, self.map_product)

    def map_registration_covariance(self) -> np.ndarray:
        """The map product's specified registration covariance ((5, 5), block
        :data:`sim.mapping.REGISTRATION_DIM`): what a lander knows of the error common to its
        maps' landmarks; zero for a pristine map."""
        from .mapping import registration_covariance

        return registration_covariance(self.config.map_product)

    def paper_maps(self) -> tuple[Map, Map]:
        """``(terrain, fine_map)``: the maps of ML phases 1 and 2."""
        return self.terrain, self.fine_map

    # -- truth, IMU --------------------------------------------------------------------------------
    def state(self, t):
        """Shortcut for ``trajectory.state(t)``."""
        return self.trajectory.state(t)

    def imu_samples(self, noise: bool = True, seed: int | None = None) -> ImuSamples:
        """IMU samples over the simulated span (:mod:`sim.imu`); ``seed=None`` uses the world's
        seed (the same bytes every call)."""
        rng = np.random.default_rng(self._imu_seed if seed is None else seed)
        return simulate_imu(self.trajectory, self.planet, self.imu, noise, rng)

    # -- images ------------------------------------------------------------------------------------
    @functools.cached_property
    def image_schedule(self) -> list[ImageEvent]:
        """The image events inside the simulated span (:mod:`sim.schedule`)."""
        return build_schedule(self.trajectory, self.config.schedule)

    @property
    def image_times(self) -> np.ndarray:
        """Times (s) of :attr:`image_schedule` (K,)."""
        return np.array([e.t for e in self.image_schedule])

    def frame_seed(self, t: float) -> int:
        """The image-noise seed used by :meth:`render` when none is given: a function of the world's
        seed and ``t`` (microseconds), so every frame has its own, reproducible noise."""
        key = np.int64(round(float(t) * 1e6)).tobytes()
        return (self._img_entropy ^ zlib.crc32(key) * 0x9E3779B1) % (2**63)

    def render(self, t: float, seed: int | None = None, noise: bool = True, **kw) -> tuple[np.ndarray, RenderInfo]:
        """The descent image at time ``t`` (s): ``(uint8 (height, width), RenderInfo)``.

        Keyword arguments go to :meth:`sim.render.RayCaster.render` (``sun_elevation_deg``,
        ``sun_azimuth_deg``, ``level``). A time outside the trajectory raises
        :class:`sim.errors.TimeRangeError`; a pose that sees no map, :class:`sim.errors.OffMapError`.
        """
        st = self.trajectory.state(float(t))
        if self.config.camera.motion_blur and "motion" not in kw:
            kw["motion"] = self.exposure_motion(st)
        return self.render_pose(st.q_GtoB, st.p_BinG, seed=self.frame_seed(t) if seed is None else seed,
                                noise=noise, **kw)

    def exposure_motion(self, st):
        """The callable :meth:`sim.render.RayCaster.render` integrates motion blur with: for an
        exposure time ``T`` (s) and ``K`` steps, the true camera poses ``(R_GtoC (K, 3, 3),
        p_CinG (K, 3))`` at ``tau_k = T ((k + 1/2)/K - 1/2)`` about the state ``st`` (a
        :class:`sim.TrajectoryState` at the image time: the exposure is centred on it).

        Over an exposure (<= 1/60 s) the trajectory's pose is its first-order expansion about
        ``st``: ``C(q_GtoB(t + tau)) = exp(-[w_BinB tau]x) C(q_GtoB(t))``, ``p_BinG(t + tau) =
        p_BinG + v_BinG tau``. The neglected terms are the angular acceleration and the
        acceleration: the swing's (11 deg at 4.2 s: <= 1.5 rad/s^2) moves the image by
        0.5 * 1.5 * (T/2)^2 * 1140 px <= 0.02 px at T = 1/60 s; evaluating the trajectory's jets
        per sub-exposure would cost more than the blur itself.
        """
        from .quaternion import exp_rotvec, to_rotation

        C = to_rotation(np.asarray(st.q_GtoB, dtype=np.float64))
        w = np.asarray(st.w_BinB, dtype=np.float64)
        v = np.asarray(st.v_BinG, dtype=np.float64)
        p = np.asarray(st.p_BinG, dtype=np.float64)
        cam = self.camera
        R_BtoC = cam.R_BtoC

        def motion(T: float, K: int):
            taus = T * ((np.arange(K) + 0.5) / K - 0.5)
            R = np.empty((K, 3, 3))
            P = np.empty((K, 3))
            for k, tau in enumerate(taus):
                # exp_rotvec is the JPL quaternion of a rotation by the vector; C(dq) = exp(-[w tau]x)
                Ck = to_rotation(exp_rotvec(w * tau)) @ C
                R[k] = R_BtoC @ Ck
                P[k] = p + v * tau + Ck.T @ cam.p_CinB
            return R, P

        return motion

    def render_pose(self, q_GtoB, p_BinG, seed: int | None = None, noise: bool = True, **kw):
        """Render an arbitrary body pose (``q_GtoB`` JPL (4,), ``p_BinG`` (3,) m); no motion blur
        unless ``motion=`` is given (:meth:`exposure_motion`)."""
        R_GtoC, p_CinG = self.camera.pose(q_GtoB, p_BinG)
        return self.caster.render(R_GtoC, p_CinG, seed, noise=noise, **kw)

    def times_at_altitudes(self, altitudes) -> np.ndarray:
        """Times (s) at which the body is at the given heights above the terrain (m)."""
        return np.array([self.trajectory.time_at_altitude(float(a)) for a in np.atleast_1d(altitudes)])

    def describe(self) -> dict:
        """Plain values for ``scenario.json`` (everything but the samples)."""
        from fixedpoint.settings import to_dict

        tr = self.trajectory
        return {
            "scenario": self.config.name,
            "seed": self.seed,
            "planet": self.planet.name,
            "planet_rate": self.planet.omega_G.tolist(),
            "gravity_model": {
                "kind": "point mass + J2 (gravitational only; centrifugal is -[w x]^2 p, eq. 7)",
                "GM": self.planet.GM, "J2": self.planet.J2, "a": self.planet.a, "f": self.planet.f,
            },
            "frames": {"G": "planet-centred planet-fixed, rotating at planet_rate",
                       "B": "body/IMU", "C": "camera (z optical axis, x columns, y rows)",
                       "quaternions": "JPL [qx, qy, qz, qw], q_GtoB rotates G to B"},
            "trajectory": {"t0": tr.t0, "t_end": tr.t_end, "t_start": tr.t_start,
                           "pendulum_length": tr.pendulum_length},
            "imu": {"rate_hz": self.imu.rate_hz, "sigma_g": self.imu.sigma_g, "sigma_wg": self.imu.sigma_wg,
                    "sigma_a": self.imu.sigma_a, "sigma_wa": self.imu.sigma_wa, "bias_g0": self.imu.bias_g0,
                    "bias_a0": self.imu.bias_a0, "sampling": "instantaneous values at t_k"},
            "camera": self.camera.as_dict(),
            **({"calibrated_camera": self.calibrated_camera.as_dict()}
               if self.calibrated_camera is not self.camera else {}),
            "images": [{"t": e.t, "alt": e.alt, "frame": e.frame, "ml": e.ml, "of": e.of, "phase": e.phase}
                       for e in self.image_schedule],
            "map": {"site": {"lat_deg": self.config.site.lat_deg, "lon_deg": self.config.site.lon_deg,
                             "elevation": self.config.site.elevation},
                    "local_frame": {"R_GtoN": self.local.R_GtoN.tolist(),
                                    "p_origin_inG": self.local.p_origin_inG.tolist()},
                    "coarse": self.terrain.georeference(), "fine": self.fine_map.georeference(),
                    "product_errors": self.map_product.describe() if self.map_product is not None else None},
            "config": to_dict(self.config),
        }


_CACHE: dict = {}
_CACHE_SIZE = 4


def load_world(scenario: str | ScenarioConfig = "paper", seed: int = 0, **overrides) -> World:
    """The world of a scenario preset (:data:`sim.SCENARIOS`), a TOML file (``*.toml``) or a
    :class:`ScenarioConfig`, with ``overrides`` (``imu={"rate_hz": 200}``, ``imu__rate_hz=200``,
    ``sim_start=700.0``). Worlds are cached (the last four (config, seed) pairs)."""
    cfg = scenario if isinstance(scenario, ScenarioConfig) else scenario_config(scenario)
    cfg = apply_overrides(cfg, overrides)
    s = int(seed) if isinstance(seed, (int, np.integer)) else seed
    key = (cfg, s)
    if key in _CACHE:
        return _CACHE[key]
    # a world that differs only in its image rates shares terrain, trajectory and maps (the
    # rate sweeps of a study); only the schedule is rebuilt
    base = next((w for (c, ws), w in _CACHE.items() if ws == s and _rates_free(c) == _rates_free(cfg)), None)
    if base is not None:
        base.terrain, base.fine_map  # noqa: B018 - build the maps once, so the copy shares them
        w = copy.copy(base)
        w.config = cfg
        w.__dict__.pop("image_schedule", None)
    else:
        w = World(cfg, seed)
    if len(_CACHE) >= _CACHE_SIZE:
        _CACHE.pop(next(iter(_CACHE)))
    _CACHE[key] = w
    return w


def _rates_free(cfg: ScenarioConfig) -> ScenarioConfig:
    """``cfg`` with the schedule's rates (which only :attr:`World.image_schedule` reads) blanked."""
    sch = cfg.schedule
    return dataclasses.replace(cfg, schedule=dataclasses.replace(sch, frame_rate_hz=1.0, ml1_rate_hz=1.0,
                                                                 ml2_rate_hz=1.0, of_rate_hz=1.0))
