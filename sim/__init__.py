"""The synthetic landing world: terrain map, descent trajectory, IMU, camera model and renderer.

A world whose truth is known and which looks like the paper's experiment (Mourikis et al. 2007,
section V, Tables I and II): the main-parachute descent at White Sands from 4200 m above ground to
touchdown in 376 s, a 50 Hz IMU, a nadir 768 x 484 camera and a co-registered DEM + orthoimage of
7 x 8 km. Nothing is downloaded: the relief is matplotlib's sample DEM (Jacksboro fault), the
albedo scikit-image's lunar photograph, both rescaled to the footprint, plus seeded detail.
Knows nothing of the estimator or of hardware.

Quick start::

    import sim
    w = sim.load_world("paper", seed=0)          # or "short", "mars", or a TOML file
    st = w.trajectory.state(w.image_times[0])     # truth at the first image
    imu = w.imu_samples(noise=True)               # t, wm, am, bg, ba
    img, info = w.render(w.image_times[0])        # uint8 (484, 768), info.offmap_pixels
    p_l = w.terrain.pixel_to_G([500.0], [600.0])  # landmark lookup -> (1, 3) in G
    R_GtoC, p_CinG = w.camera.pose(st.q_GtoB, st.p_BinG)
    uv = w.camera.project((p_l - p_CinG) @ R_GtoC.T)   # (1, 2) (x = col, y = row)

Conventions
-----------
SI units; angles in radians (degrees only in config fields ``*_deg``). Frames: ``G`` planet-centred
planet-fixed, rotating at ``planet.omega_G``; ``B`` body/IMU; ``C`` camera (z optical axis,
x columns, y rows); the site's NED frame (``world.local``) for maps and reporting. Quaternions are
JPL, ``[qx, qy, qz, qw]``, ``q_GtoB`` rotates G to B, ``C(q) = (2qw^2-1)I - 2qw[q_v x] + 2 q_v q_v^T``
(:mod:`sim.quaternion`; the estimator imports these helpers, and only such math, from ``sim``:
sim and estimator are siblings). Images are uint8 (row, col), pixel centres at integers. Every
random draw comes from a ``numpy.random.Generator`` seeded from the world's seed: the same seed
gives the same bytes.

Public API
----------
``load_world(scenario: str | ScenarioConfig = "paper", seed: int = 0, **overrides) -> World``
    Presets in ``SCENARIOS``: ``"paper"`` (White Sands, Earth, Tables I/II), ``"short"`` (its last
    120 s from ~1150 m: ML phase 2, OFs, touchdown), ``"mars"`` (Table I's Mars column at Jezero).
    A ``*.toml`` path loads a file (``base = "paper"`` plus overrides). Overrides:
    ``imu={"rate_hz": 200.0}``, ``imu__rate_hz=200.0`` or ``sim_start=700.0``.
``World``
    ``.config`` (frozen :class:`ScenarioConfig`), ``.seed``;
    ``.planet``: ``.omega_G`` (3,) rad/s in G, ``.gravity(p_inG) -> (..., 3)`` (point mass + J2,
    gravitational only: eq. 7's ``g``), ``.gravity_gradient(p_inG) -> (..., 3, 3)``,
    ``.centrifugal(p)``, ``.geodetic_to_G``, ``.G_to_geodetic``;
    ``.terrain``: the 7 x 8 km map (:class:`Map`): ``.dem`` (H, W) float64 m, ``.ortho`` (H, W)
    uint8, ``.m_per_px``, ``.north0``, ``.east0``, ``.pixel_to_G(rows, cols) -> (n, 3)``,
    ``.G_to_pixel(p_inG) -> (n, 2)`` (row, col), ``.height_above_terrain(p_inG) -> (n,)`` (true
    terrain), ``.height_above_map(p_inG)`` (this DEM), ``.map_at_resolution(m_per_px, center_G,
    size_px) -> Map``, ``.georeference() -> dict``; ``.fine_map`` (2 x 2 km at 1 m/px around the
    second ML phase), ``.paper_maps() -> (terrain, fine_map)``;
    ``.local``: ``.R_GtoN`` (3, 3), ``.p_origin_inG`` (3,), ``.to_ned(p)``, ``.from_ned(p)``,
    ``.vec_to_ned(v)``, ``.vec_from_ned(v)``;
    ``.trajectory``: ``.t0``, ``.t_end``, ``.state(t)`` (scalar or (K,) t) -> ``TrajectoryState``
    with ``p_BinG, v_BinG, a_BinG`` (dv/dt in G), ``q_GtoB``, ``w_BinB`` (B relative to G, in B),
    ``alt`` (above the true terrain), and NED ``p_N, v_N, a_N, C_BtoN``; ``.off_nadir(t)``,
    ``.time_at_altitude(alt)``;
    ``.imu``: :class:`ImuParams` ``rate_hz, sigma_g, sigma_wg, sigma_a, sigma_wa`` (continuous-time
    densities, SI), ``bias_g0, bias_a0`` (initial bias sigmas);
    ``.imu_samples(noise: bool = True, seed: int | None = None) -> ImuSamples`` with ``t`` (K,),
    ``wm, am, bg, ba`` (K, 3) — instantaneous samples, see :mod:`sim.imu`;
    ``.camera``: the true :class:`Camera` ``width, height, fx, fy, cx, cy, K, q_BtoC, R_BtoC, p_CinB,
    dist`` (Brown-Conrady k1 k2 p1 p2 k3), ``.project(p_inC) -> (n, 2)`` (x = col, y = row, through
    the lens), ``.pose(q_GtoB, p_BinG) -> (R_GtoC, p_CinG)``, ``.normalized(p_inC)``,
    ``.pixel_to_ray(x, y)``; ``.calibrated_camera``: the camera the filter and the front end use
    (seeded calibration errors of ``camera.calib_*``; the same object as ``.camera`` at zero);
    ``.image_schedule`` (list of :class:`ImageEvent`: ``t, alt, frame, ml, of, phase``),
    ``.image_times`` (K,);
    ``.render(t, seed=None, noise=True, sun_elevation_deg=None, sun_azimuth_deg=None) ->
    (uint8 (height, width), RenderInfo)`` with ``RenderInfo.offmap_pixels`` (pixels filled with
    ``camera.offmap_fill``); ``.render_pose(q_GtoB, p_BinG, ...)``; ``.describe() -> dict``.
``write_simulation(world, out_dir, noise=True, frames=0) -> Path``: the ``visinav simulate`` files.

Errors (all :class:`fixedpoint.errors.WorkbenchError`): :class:`UnknownNameError` (scenario,
planet, source), :class:`TimeRangeError` (a time outside the trajectory), :class:`OffMapError`
(a pose or point off the map), :class:`ConfigError` (bad configuration values, e.g. negative rates).

Camera effects (``CameraConfig``: cast shadows, motion blur, PSF, electron sensor with PRNU,
auto-exposure, lens distortion, calibration error) are all off by default; ``REALISTIC_CAMERA``
holds sourced values for the paper's camera that switch them on (``camera=REALISTIC_CAMERA``).

Modules: config, planet, frames, quaternion, jet, noise, surface, shading, terrain, trajectory,
imu, camera, render, sensor (kernels: every numba kernel), schedule, world, export.
"""

from fixedpoint.jitcache import track_kernel_sources as _track_kernel_sources

_track_kernel_sources()  # (before this package's kernels are defined: see fixedpoint.jitcache)

from . import quaternion
from .camera import Camera
from .config import (
    REALISTIC_CAMERA,
    SCENARIOS,
    CameraConfig,
    ImuConfig,
    ScenarioConfig,
    ScheduleConfig,
    SiteConfig,
    TerrainConfig,
    TrajectoryConfig,
    load_scenario_file,
    scenario_config,
)
from .errors import ConfigError, OffMapError, SimError, TimeRangeError, UnknownNameError
from .export import write_simulation
from .frames import LocalFrame
from .imu import ImuParams, ImuSamples
from .planet import EARTH, MARS, Planet
from .render import RenderInfo
from .schedule import ImageEvent
from .terrain import Map
from .trajectory import Trajectory, TrajectoryState
from .world import World, load_world

__all__ = [
    "load_world",
    "World",
    "SCENARIOS",
    "REALISTIC_CAMERA",
    "ScenarioConfig",
    "SiteConfig",
    "TerrainConfig",
    "TrajectoryConfig",
    "ImuConfig",
    "CameraConfig",
    "ScheduleConfig",
    "scenario_config",
    "load_scenario_file",
    "Planet",
    "EARTH",
    "MARS",
    "LocalFrame",
    "Map",
    "Trajectory",
    "TrajectoryState",
    "ImuParams",
    "ImuSamples",
    "Camera",
    "RenderInfo",
    "ImageEvent",
    "write_simulation",
    "quaternion",
    "SimError",
    "UnknownNameError",
    "TimeRangeError",
    "OffMapError",
    "ConfigError",
]
