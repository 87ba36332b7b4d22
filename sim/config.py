"""Scenario configuration: frozen dataclasses with documented defaults, TOML-loadable.

A scenario is a :class:`ScenarioConfig` tree. The presets in :data:`SCENARIOS` are built from the
defaults (which are the paper's sounding-rocket experiment, Tables I and II) by overriding fields.
A TOML file may name a preset to start from (``base = "paper"``) and override any field::

    base = "paper"
    [imu]
    rate_hz = 200.0
    [trajectory]
    roll_rate_start_deg = 300.0

SI units everywhere; angles in degrees only in fields whose names end in ``_deg``.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

from fixedpoint.settings import from_dict, load_toml, to_dict

from .errors import ConfigError, UnknownNameError

__all__ = [
    "SiteConfig",
    "TerrainConfig",
    "TrajectoryConfig",
    "ImuConfig",
    "CameraConfig",
    "REALISTIC_CAMERA",
    "ScheduleConfig",
    "MapProductConfig",
    "ScenarioConfig",
    "SCENARIOS",
    "scenario_config",
    "load_scenario_file",
    "apply_overrides",
]


def _positive(name: str, value: float) -> None:
    if not value > 0:
        raise ConfigError(f"{name} must be positive, got {value!r}")


def _nonneg(name: str, value: float) -> None:
    if not value >= 0:
        raise ConfigError(f"{name} must be >= 0, got {value!r}")


@dataclasses.dataclass(frozen=True)
class SiteConfig:
    """Where the landing happens.

    planet : ``"earth"`` (WGS-84) or ``"mars"``.
    lat_deg, lon_deg : geodetic site (map centre); default White Sands Missile Range, NM, where the
        paper's sounding rocket flew.
    elevation : mean terrain height above the ellipsoid (m).
    """

    planet: str = "earth"
    lat_deg: float = 32.38
    lon_deg: float = -106.48
    elevation: float = 1200.0

    def __post_init__(self):
        if self.planet not in ("earth", "mars"):
            raise ConfigError(f"site.planet must be 'earth' or 'mars', got {self.planet!r}")
        if not -89.0 <= self.lat_deg <= 89.0:
            raise ConfigError(f"site.lat_deg must be within +-89, got {self.lat_deg}")


@dataclasses.dataclass(frozen=True)
class TerrainConfig:
    """The map: real relief and imagery rescaled to the footprint, plus seeded detail.

    size_north, size_east : footprint (m); the paper's map is 7 x 8 km.
    dem_source : ``"jacksboro"`` (matplotlib's sample DEM) or ``"fractal"`` (detail only).
    relief : peak-to-peak height of the rescaled real DEM (m).
    detail_max_spacing, detail_min_spacing : lattice spacings of the coarsest/finest height octave (m).
    detail_amplitude, detail_hurst : peak amplitude of the coarsest height octave (m) and its decay
        ``(spacing / max)^hurst`` toward finer octaves.
    albedo_source : ``"moon"`` (scikit-image's lunar photograph), ``"gravel"`` or ``"flat"``.
    albedo_mean : mean albedo; albedo_contrast : log-albedo per standard deviation of the image.
    albedo_height_coupling : log-albedo per standard deviation of the relief (negative: bright valleys).
    albedo_max_spacing, albedo_min_spacing, albedo_detail_amplitude, albedo_detail_hurst : the albedo
        octaves (log-albedo amplitude), smooth mottling.
    cover_max_spacing, cover_min_spacing, cover_amplitude, cover_hurst : the ground-cover octaves
        (dark sharp-edged patches: scrub, rocks, pebbles; :mod:`sim.noise`); they carry the
        texture of the low-altitude images (3 cm lattice: texture down to ~30 m altitude).
    map_m_per_px : resolution of the default map (``World.terrain``); the paper's ~7 m/px.
    fine_m_per_px, fine_size : the second map (paper: 2 x 2 km at 1 m/px), centred on the ground
        track of the second ML phase.
    sun_elevation_deg, sun_azimuth_deg : the sun of the orthoimage (azimuth from north toward east).
    ambient : fraction of the light that is ambient (shadow side brightness).
    exposure : gain of the orthoimage: DN = 255 exposure albedo (ambient + (1-ambient) cos i).
    render_coarse_m_per_px : raster of the renderer over the whole footprint (m).
    render_fine_m_per_px, render_fine_size : finer raster of the renderer around the fine map (m).
    render_touchdown_m_per_px, render_touchdown_size : finest raster, around the touchdown point (m).
    """

    size_north: float = 7000.0
    size_east: float = 8000.0
    dem_source: str = "jacksboro"
    relief: float = 250.0
    detail_max_spacing: float = 64.0
    detail_min_spacing: float = 4.0
    detail_amplitude: float = 2.5
    detail_hurst: float = 0.9
    albedo_source: str = "moon"
    albedo_mean: float = 0.5
    albedo_contrast: float = 0.2
    albedo_height_coupling: float = -0.10
    albedo_max_spacing: float = 512.0
    albedo_min_spacing: float = 0.5
    albedo_detail_amplitude: float = 0.2
    albedo_detail_hurst: float = 0.3
    cover_max_spacing: float = 8.0
    cover_min_spacing: float = 0.03
    cover_amplitude: float = 0.4
    cover_hurst: float = 0.55
    map_m_per_px: float = 7.0
    fine_m_per_px: float = 1.0
    fine_size: float = 2000.0
    sun_elevation_deg: float = 40.0
    sun_azimuth_deg: float = 135.0
    ambient: float = 0.3
    exposure: float = 1.0
    render_coarse_m_per_px: float = 4.0
    render_fine_m_per_px: float = 1.0
    render_fine_size: float = 2400.0
    render_touchdown_m_per_px: float = 0.25
    render_touchdown_size: float = 500.0

    def __post_init__(self):
        for n in ("size_north", "size_east", "detail_max_spacing", "detail_min_spacing", "albedo_mean",
                  "albedo_max_spacing", "albedo_min_spacing", "cover_max_spacing", "cover_min_spacing", "map_m_per_px", "fine_m_per_px", "fine_size",
                  "exposure", "render_coarse_m_per_px", "render_fine_m_per_px", "render_fine_size",
                  "render_touchdown_m_per_px", "render_touchdown_size"):
            _positive(f"terrain.{n}", getattr(self, n))
        for n in ("relief", "detail_amplitude", "albedo_contrast", "albedo_detail_amplitude", "cover_amplitude"):
            _nonneg(f"terrain.{n}", getattr(self, n))
        if not 0.0 <= self.ambient <= 1.0:
            raise ConfigError(f"terrain.ambient must be within [0, 1], got {self.ambient}")
        if not 0.0 < self.sun_elevation_deg <= 90.0:
            raise ConfigError(f"terrain.sun_elevation_deg must be within (0, 90], got {self.sun_elevation_deg}")
        if self.detail_min_spacing > self.detail_max_spacing or self.albedo_min_spacing > self.albedo_max_spacing:
            raise ConfigError("terrain: a min_spacing exceeds its max_spacing")


@dataclasses.dataclass(frozen=True)
class TrajectoryConfig:
    """Main-parachute descent (paper: 4200 m above ground to touchdown in 376 s, from t = 429 s).

    Vertical: descent rate ``v_a + v_b tau/T + v_c exp(-tau/tau1)`` with ``v(0) = v_down_start``,
    ``v(T) = v_down_touchdown`` and the drop fixed by ``start_alt`` (solved in closed form).
    Horizontal (wind drift): canopy velocity from ``v_horizontal_start`` to the touchdown value by a
    smoothstep, veering by up to ``wind_veer_deg``, plus gusts of amplitude ``gust_amplitude``.
    Swing: a spherical pendulum's ellipse at period ``swing_period`` whose size ``env`` decays from
    ``swing_start_deg`` to ``swing_end_deg`` with time constant ``swing_decay``; the off-nadir
    angle stays below ``env`` and its rate below about ``env * 2 pi / swing_period`` (Table I:
    <= 12 deg and <= 19 deg/s; the defaults give 11.6 deg and ~18 deg/s at most).
    The payload hangs ``L = g / (2 pi / swing_period)^2`` below the canopy along its body z axis,
    so the specific force stays near the riser axis like a real pendulum's.
    Roll: rate decays from ``roll_rate_start_deg`` to ``roll_rate_end_deg`` (deg/s) with
    ``roll_decay``, plus an oscillation of ``roll_rate_wobble_deg``.
    ``variation`` scales the seeded perturbations of the magnitudes (0: nominal magnitudes; the
    phases and the wind direction are always drawn from the seed).
    ``landing_spread``: seeded offset (m) of the ground track's centre from the map centre.
    """

    start_time: float = 429.0
    duration: float = 376.0
    start_alt: float = 4200.0
    v_down_start: float = 20.0
    v_down_touchdown: float = 10.0
    v_decay_time: float = 8.0
    v_horizontal_start: float = 4.0
    v_horizontal_touchdown: float = 3.0
    wind_veer_deg: float = 40.0
    gust_amplitude: float = 0.4
    swing_start_deg: float = 11.0
    swing_end_deg: float = 3.0
    swing_decay: float = 150.0
    swing_period: float = 4.2
    roll_rate_start_deg: float = 340.0
    roll_rate_end_deg: float = 25.0
    roll_decay: float = 60.0
    roll_rate_wobble_deg: float = 8.0
    variation: float = 1.0
    landing_spread: float = 150.0

    def __post_init__(self):
        for n in ("duration", "start_alt", "v_down_start", "v_down_touchdown", "v_decay_time", "swing_decay",
                  "swing_period", "roll_decay"):
            _positive(f"trajectory.{n}", getattr(self, n))
        for n in ("v_horizontal_start", "v_horizontal_touchdown", "gust_amplitude", "swing_start_deg",
                  "swing_end_deg", "roll_rate_start_deg", "roll_rate_end_deg", "roll_rate_wobble_deg",
                  "variation", "landing_spread", "wind_veer_deg"):
            _nonneg(f"trajectory.{n}", getattr(self, n))
        if self.swing_start_deg >= 45.0 or self.swing_end_deg >= 45.0:
            raise ConfigError("trajectory: swing amplitudes must stay below 45 deg")


@dataclasses.dataclass(frozen=True)
class ImuConfig:
    """IMU sampling and noise, continuous-time densities in SI.

    Defaults: a tactical-grade LN-200-class IMU (Northrop Grumman LN-200 data-sheet class values,
    as commonly quoted): gyro angle random walk 0.07 deg/sqrt(h) -> ``sigma_g`` = 0.07 (pi/180)/60
    = 2.04e-5 rad/s/sqrt(Hz); gyro bias 1 deg/h (1 sigma) -> ``bias_g0`` = 4.85e-6 rad/s, taken as
    the in-run instability too, spread over a 300 s correlation time -> ``sigma_wg`` = 4.85e-6 /
    sqrt(300) = 2.8e-7 rad/s^2/sqrt(Hz); accelerometer velocity random walk 50 ug/sqrt(Hz) ->
    ``sigma_a`` = 4.9e-4 m/s^2/sqrt(Hz); accelerometer bias 300 ug -> ``bias_a0`` = 2.94e-3 m/s^2,
    in-run 50 ug over 300 s -> ``sigma_wa`` = 4.9e-4 / sqrt(300) = 2.8e-5 m/s^3/sqrt(Hz).

    rate_hz : sample rate (the paper's IMU: 50 Hz). Samples are instantaneous (see :mod:`sim.imu`).
    """

    rate_hz: float = 50.0
    sigma_g: float = 2.04e-5
    sigma_wg: float = 2.8e-7
    sigma_a: float = 4.9e-4
    sigma_wa: float = 2.8e-5
    bias_g0: float = 4.85e-6
    bias_a0: float = 2.94e-3

    def __post_init__(self):
        _positive("imu.rate_hz", self.rate_hz)
        for n in ("sigma_g", "sigma_wg", "sigma_a", "sigma_wa", "bias_g0", "bias_a0"):
            _nonneg(f"imu.{n}", getattr(self, n))


@dataclasses.dataclass(frozen=True)
class CameraConfig:
    """Descent camera (paper: Pulnix TM-9701, 768 x 484, 8 bit, FOV 38 x 24 deg, nadir).

    mount_yaw_deg, mount_pitch_deg, mount_roll_deg : camera axes in the body frame,
        ``R_CtoB = Rz(yaw) Ry(pitch) Rx(roll)``; the camera looks along body +z (nadir). The default
        90 deg yaw puts image right along body +y; the small pitch/roll are a known misalignment.
    p_CinB : camera origin in the body (IMU) frame (m).
    sun_elevation_deg, sun_azimuth_deg : the sun at the time of the descent (differs from the map's).
    read_noise : sensor read noise (DN, 1 sigma); shot_noise : variance per DN of signal (DN)
        (the ``sensor_model = "dn"`` noise).
    offmap_fill : value of pixels that see no map.
    exposure : gain, as the map's: the noise-free DN is ``255 exposure albedo (ambient + ...)``
        at the exposure time ``exposure_time``.

    The descent camera's effects (:mod:`sim.render`, :mod:`sim.sensor`). Each is one field whose
    default switches it off, so that the defaults render today's images bit for bit;
    :data:`REALISTIC_CAMERA` holds sourced values that switch them on.

    shadows : cast shadows of the terrain under the descent sun (bool; a shadow depth grid per
        render raster and sun, looked up at the ray's hit).
    exposure_time : s, > 0; the shutter time. Sets the motion-blur integration time and, with
        auto-exposure, the reference at which the gain ``exposure`` holds.
    motion_blur : integrate the image over the exposure along the trajectory's pose (bool).
    motion_blur_max_samples : most sub-exposure poses per frame (>= 2); the renderer takes one
        per half pixel of image motion up to this.
    psf_sigma_px : standard deviation (px) of the optics' Gaussian point-spread function; 0: none.
        The kernel (radius ``ceil(4 sigma)``) must fit the frame.
    sensor_model : ``"dn"`` (today's additive noise of ``read_noise`` and ``shot_noise`` in DN)
        or ``"electrons"``: the signal in electrons (255 DN = ``full_well_e``), Poisson shot
        noise, read noise ``read_noise_e`` (e-, 1 sigma), clipped at the full well.
    full_well_e : electrons at 255 DN (the ADC spans the full well), > 0.
    read_noise_e : electrons, 1 sigma, >= 0.
    prnu : photo-response non-uniformity, the relative gain spread between pixels (1 sigma,
        >= 0): a fixed pattern seeded once per camera (the same in every frame).
    auto_exposure : scale the exposure time per frame so that the mean noise-free level of the
        pixels that see the map is ``auto_exposure_target_dn`` (bool), within
        [``exposure_time_min``, ``exposure_time_max``] (s).
    distortion : Brown-Conrady ``(k1, k2, p1, p2, k3)`` of the true lens (:mod:`sim.camera`);
        must not fold the image inside the frame.
    calib_focal_sigma : relative 1-sigma error of the calibrated fx and fy (e.g. 0.002 = 0.2 %).
    calib_principal_point_sigma_px : 1-sigma error of the calibrated cx and cy (px).
    calib_distortion_sigma : 1-sigma errors of the calibrated ``(k1, k2, p1, p2, k3)``.
        All calibration sigmas zero: the filter and the front end get the true camera.
    """

    width: int = 768
    height: int = 484
    hfov_deg: float = 38.0
    vfov_deg: float = 24.0
    mount_yaw_deg: float = 90.0
    mount_pitch_deg: float = 0.4
    mount_roll_deg: float = -0.3
    p_CinB: tuple[float, float, float] = (0.12, -0.05, 0.35)
    sun_elevation_deg: float = 55.0
    sun_azimuth_deg: float = 200.0
    read_noise: float = 1.2
    shot_noise: float = 0.02
    offmap_fill: int = 0
    exposure: float = 1.0
    shadows: bool = False
    exposure_time: float = 1.0e-3
    motion_blur: bool = False
    motion_blur_max_samples: int = 32
    psf_sigma_px: float = 0.0
    sensor_model: str = "dn"
    full_well_e: float = 68000.0
    read_noise_e: float = 215.0
    prnu: float = 0.0
    auto_exposure: bool = False
    auto_exposure_target_dn: float = 110.0
    exposure_time_min: float = 1.0 / 16000.0
    exposure_time_max: float = 1.0 / 60.0
    distortion: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    calib_focal_sigma: float = 0.0
    calib_principal_point_sigma_px: float = 0.0
    calib_distortion_sigma: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def __post_init__(self):
        if self.width < 8 or self.height < 8:
            raise ConfigError("camera.width and camera.height must be at least 8 pixels")
        for n in ("hfov_deg", "vfov_deg"):
            v = getattr(self, n)
            if not 0.0 < v < 170.0:
                raise ConfigError(f"camera.{n} must be within (0, 170), got {v}")
        for n in ("read_noise", "shot_noise"):
            _nonneg(f"camera.{n}", getattr(self, n))
        _positive("camera.exposure", self.exposure)
        if not 0 <= self.offmap_fill <= 255:
            raise ConfigError(f"camera.offmap_fill must be within 0..255, got {self.offmap_fill}")
        if not 0.0 < self.sun_elevation_deg <= 90.0:
            raise ConfigError(f"camera.sun_elevation_deg must be within (0, 90], got {self.sun_elevation_deg}")
        self._check_effects()

    def _check_effects(self):
        # NaN fails every comparison: "not v > 0" / "not v >= 0" catch it with the sign
        for n in ("exposure_time", "full_well_e", "exposure_time_min", "exposure_time_max",
                  "auto_exposure_target_dn"):
            _positive(f"camera.{n}", getattr(self, n))
        for n in ("psf_sigma_px", "read_noise_e", "prnu", "calib_focal_sigma", "calib_principal_point_sigma_px"):
            _nonneg(f"camera.{n}", getattr(self, n))
        for n in ("shadows", "motion_blur", "auto_exposure"):
            if not isinstance(getattr(self, n), bool):
                raise ConfigError(f"camera.{n} must be true or false, got {getattr(self, n)!r}")
        if not isinstance(self.motion_blur_max_samples, int) or self.motion_blur_max_samples < 2:
            raise ConfigError(f"camera.motion_blur_max_samples must be an integer >= 2, got {self.motion_blur_max_samples!r}")
        if self.sensor_model not in ("dn", "electrons"):
            raise ConfigError(f"camera.sensor_model must be 'dn' or 'electrons', got {self.sensor_model!r}")
        if self.exposure_time_min > self.exposure_time_max:
            raise ConfigError("camera.exposure_time_min exceeds camera.exposure_time_max")
        if self.auto_exposure_target_dn >= 255.0:
            raise ConfigError(f"camera.auto_exposure_target_dn must be below 255, got {self.auto_exposure_target_dn}")
        if self.prnu >= 0.5:
            raise ConfigError(f"camera.prnu is a relative spread; must be below 0.5, got {self.prnu}")
        r = math.ceil(4.0 * self.psf_sigma_px)
        if 2 * r + 1 > min(self.width, self.height):
            raise ConfigError(f"camera.psf_sigma_px = {self.psf_sigma_px} px: its kernel ({2 * r + 1} px) is larger "
                              f"than the {self.width} x {self.height} frame")
        for n in ("distortion", "calib_distortion_sigma"):
            v = getattr(self, n)
            if len(v) != 5 or not all(math.isfinite(float(x)) for x in v):
                raise ConfigError(f"camera.{n} must be 5 finite numbers (k1, k2, p1, p2, k3), got {v!r}")
        if any(float(x) < 0 for x in self.calib_distortion_sigma):
            raise ConfigError(f"camera.calib_distortion_sigma must be >= 0, got {self.calib_distortion_sigma!r}")
        if any(float(x) != 0.0 for x in self.distortion):
            from .camera import distortion_problem

            fx = 0.5 * self.width / math.tan(math.radians(self.hfov_deg) / 2.0)
            fy = 0.5 * self.height / math.tan(math.radians(self.vfov_deg) / 2.0)
            why = distortion_problem(fx, fy, 0.5 * (self.width - 1), 0.5 * (self.height - 1), self.width,
                                     self.height, self.distortion)
            if why:
                raise ConfigError(f"camera.distortion {tuple(self.distortion)} {why}")


REALISTIC_CAMERA: dict[str, Any] = {
    "shadows": True,
    "motion_blur": True,
    "exposure_time": 1.0e-3,
    "psf_sigma_px": 0.5,
    "sensor_model": "electrons",
    "full_well_e": 68000.0,
    "read_noise_e": 215.0,
    "prnu": 0.01,
    "auto_exposure": True,
    "auto_exposure_target_dn": 110.0,
    "exposure_time_min": 1.0 / 16000.0,
    "exposure_time_max": 1.0 / 60.0,
    "distortion": (-0.061, 0.0, 0.0, 0.0, 0.0),
    "calib_focal_sigma": 0.002,
    "calib_principal_point_sigma_px": 1.0,
    "calib_distortion_sigma": (0.0026, 0.0104, 0.00014, 0.00014, 0.0),
}
"""``[camera]`` overrides for the paper's descent camera with every effect on (a Pulnix TM-9701:
2/3-inch progressive-scan interline CCD, 768 x 484, 8-bit digital output). Apply with
``load_world("paper", camera=REALISTIC_CAMERA)`` or a TOML ``[camera]`` table. Where each value
comes from (none is tuned to make a result come out):

- ``exposure_time_min`` / ``exposure_time_max`` = 1/16000 s and 1/60 s: the electronic-shutter
  range of the Pulnix TM-series progressive-scan cameras (TM-9701 data sheet; the same
  "1/60 - 1/16000" manual-shutter steps are printed in the TM-1300 operation manual, Fig. 13).
  ``exposure_time`` = 1 ms: a setting inside that range for a sunlit desert at f/8-class
  apertures (not a published flight value; the paper does not give the shutter time); with
  ``auto_exposure`` on it is only the starting point.
- ``full_well_e`` = 68,000 e-: the TM-9701's 11.6 x 13.6 um cell (data sheet) scaled by area
  from Sony's ICX285 interline CCD (6.45 um cell, ~18,000 e- full well as quoted on the data
  sheets of the cameras that use it, e.g. Basler/Hamamatsu): 18,000 x (11.6 x 13.6) / 6.45^2.
  An estimate, as the TM-9701's data sheet gives no electron count.
- ``read_noise_e`` = 215 e-: the data sheet's S/N of 50 dB (full scale / rms noise = 316) at
  that full well (68,000 / 316); the camera's analogue chain and 8-bit digitizer, not the CCD
  alone (whose read noise is ~10 e-), set the noise floor: ~0.8 DN.
- ``prnu`` = 1 %: the typical CCD photo-response non-uniformity (Janesick, *Photon Transfer*,
  SPIE Press 2007, ch. 8; EMVA 1288 defines the measure); a flat-field-uncorrected camera.
- ``psf_sigma_px`` = 0.5 px: the pixel's own aperture (the renderer samples the scene at pixel
  centres; a 1-px box has sigma = 1/sqrt(12) = 0.29 px) combined in quadrature with a lens blur of
  sigma ~0.4 px; system MTF at Nyquist exp(-2 pi^2 sigma^2 f^2) = 0.29 at f = 0.5 cycle/px. The
  lens part is an engineering assumption (no MTF is published for the flight lens); diffraction
  alone (sigma = 0.42 lambda N, Zhang, Zerubia & Olivo-Marin, Appl. Opt. 46(10), 2007) is only
  0.08 px at f/4 and 550 nm on the 11.6 um cell.
- ``distortion`` k1 = -0.061: barrel distortion of -1 % at the frame corner (normalized corner
  radius 0.405: -0.061 x 0.405^2 = -1.0 %), the order of the "TV distortion" of <= 1 % that
  data sheets of 12-16 mm C-mount 2/3-inch lenses state; k2, p1, p2, k3 not published (0).
- ``calib_focal_sigma`` = 0.2 %, ``calib_principal_point_sigma_px`` = 1 px: residual errors of
  a checkerboard calibration (Zhang, IEEE PAMI 22(11), 2000; focal length 0.1-0.3 % and a
  principal point to ~1 px in its real-data tables and in the Bouguet toolbox's examples).
- ``calib_distortion_sigma`` = (0.0026, 0.0104, 0.00014, 0.00014, 0): the uncertainties the
  Caltech Camera Calibration Toolbox (J.-Y. Bouguet) prints for its first example's ``kc``.
- ``auto_exposure_target_dn`` = 110 DN: the mean level of today's images (43 % of full scale),
  so auto-exposure changes brightness only where the scene departs from it.

Status: the data-sheet figures above (cell size, S/N, shutter range, lens distortion class, the
toolbox's printed uncertainties) were written down from the documents' commonly quoted values
and not re-read against the PDFs when this table was made; check them before a study relies
on them.
"""


@dataclasses.dataclass(frozen=True)
class ScheduleConfig:
    """When images are taken and what the paper does with them (Table II, section V-B).

    frame_rate_hz : the camera clock (the paper's camera: 30 Hz); every phase rate must divide it.
    ML phase 1 between ``ml1_start_alt`` and ``ml1_end_alt`` at ``ml1_rate_hz``; open-loop gap;
    ML phase 2 between ``ml2_start_alt`` and ``ml2_end_alt`` at ``ml2_rate_hz``; opportunistic
    features from ``of_start_alt`` to touchdown at ``of_rate_hz`` (the last image at ``of_end_alt``
    above the ground: below it the camera sees a few metres of ground). Altitudes are above the
    terrain below (m). ``window`` is the estimator's pose window N (recorded for the studies).
    """

    frame_rate_hz: float = 30.0
    ml1_start_alt: float = 3800.0
    ml1_end_alt: float = 3100.0
    ml1_rate_hz: float = 3.0
    ml2_start_alt: float = 1600.0
    ml2_end_alt: float = 230.0
    ml2_rate_hz: float = 1.0
    of_start_alt: float = 330.0
    of_rate_hz: float = 3.0
    of_end_alt: float = 10.0
    window: int = 20

    def __post_init__(self):
        _positive("schedule.frame_rate_hz", self.frame_rate_hz)
        for n in ("ml1_rate_hz", "ml2_rate_hz", "of_rate_hz"):
            v = getattr(self, n)
            if not v > 0:
                raise ConfigError(f"schedule.{n} must be positive, got {v!r}")
            ratio = self.frame_rate_hz / v
            if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
                raise ConfigError(f"schedule.{n} = {v} does not divide the frame rate {self.frame_rate_hz} Hz")
        for n in ("ml1_start_alt", "ml1_end_alt", "ml2_start_alt", "ml2_end_alt", "of_start_alt", "of_end_alt"):
            _nonneg(f"schedule.{n}", getattr(self, n))
        if self.ml1_start_alt < self.ml1_end_alt or self.ml2_start_alt < self.ml2_end_alt:
            raise ConfigError("schedule: an ML phase must start above the altitude where it ends")
        if self.window < 2:
            raise ConfigError("schedule.window must be at least 2")


@dataclasses.dataclass(frozen=True)
class MapProductConfig:
    """The map the lander carries: an orthoimage + DEM *product* made from the truth by a seeded
    map-making model with the errors of the paper's products (Sec. V: USGS 1 m Digital
    Orthophoto Quarter Quadrangles of 2001 on SRTM 1-arc-second heights, flown in 2006).
    See :mod:`sim.mapping` for the model.

    scale : multiplies every error sigma below (georeference, DEM, rectification, albedo change).
        0 (default) is the pristine map: exactly :func:`sim.terrain.make_map` of the truth,
        bit for bit, and no map-camera effects; 1 is the published specifications. At any
        scale > 0 the map camera's blur and JPEG compression apply as configured (they are
        not errors of a size).
    horizontal_ce90_m : horizontal accuracy of the orthoimage, circular error at 90 %: DOQs meet
        National Map Accuracy Standards for 1:12,000 products, 1/30 inch at scale = 10.16 m
        (USGS, *Standards for Digital Orthophotos*, 1996; NMAS 1947). Drawn as a bivariate
        normal shift of sigma = CE90 / 2.1460 per axis (4.73 m).
    rotation_sigma_mrad, scale_sigma_ppm : rotation (mrad) and scale error (ppm) of the
        georeference, 1 sigma. Derived from the shift spec, not published on their own: control
        points of 4.73 m error a quarter-quad apart (~6 km) fix the rotation and scale to
        sqrt(2) 4.73 / 6000 = 1.1e-3 (1.1 mrad, 1100 ppm).
    dem_post_m : DEM posting (m): SRTM 1 arc-second = 30.9 m north-south; the map's DEM is the
        bilinear interpolation of these posts, so relief finer than two posts is not in it.
    dem_abs_le90_m : SRTM absolute vertical accuracy, linear error at 90 % (16 m; mission
        specification, Rabus et al. 2003, Farr et al. 2007; RMSE 9.73 m). Split into a
        site-wide offset and a correlated field using ``dem_rel_le90_m``.
    dem_rel_le90_m : SRTM relative (point-to-point) vertical accuracy at 90 % (10 m; same
        specification): the correlated field's sigma is 10 / 1.6449 = 6.08 m, the common offset's
        sqrt(9.73^2 - 6.08^2) = 7.6 m.
    dem_correlation_m : correlation length of the relative DEM error (m). Assumed: SRTM height
        errors decorrelate over hundreds of metres (phase noise smoothed over a few posts, plus
        canopy and slope effects); 500 m, not a published figure.
    dem_horizontal_ce90_m : SRTM absolute horizontal accuracy, CE90 (20 m; same specification):
        the DEM's own shift against the truth, independent of the orthoimage's.
    rect_dem_rmse_m : RMSE of the DEM the orthoimage was rectified with (7 m: DOQs are
        rectified with USGS DEMs of RMSE <= 7 m, *Standards for Digital Orthophotos*). A height
        error dz there displaces the orthoimage by dz r / H (r: distance from the photo nadir).
    rect_correlation_m : correlation length of that DEM's error (m); assumed as ``dem_correlation_m``.
    photo_height_m : flying height of the source photography above ground (m): NAPP photography
        at 1:40,000 with a 152 mm (6 inch) lens, 6096 m.
    photo_nadir_spread_m : the photo nadir lies uniformly within this radius of the map centre
        (m): a DOQQ is cut from the central part of its photo (assumed 2000 m).
    native_gsd_m : ground sample distance of the source product (m): the DOQ's 1 m.
    mtf_nyquist : MTF of the map camera (lens, film, scanner) at the product's Nyquist
        frequency; a Gaussian PSF of sigma = sqrt(-2 ln MTF) / pi native pixels (0.3 -> 0.49 px).
        Assumed (typical of scanned aerial film), not in the DOQ standard.
    jpeg_quality : JPEG quality of the distributed orthoimage (``cv2.imencode``), 1..100, or 0
        for none. 75 is libjpeg's default; assumed.
    albedo_change_sigma : log-albedo change between the map's epoch and the flight (RMS),
        a seeded field (vegetation, disturbed soil, moisture over five years). Assumed 0.1
        (10 % reflectance change RMS); not a published figure.
    albedo_change_correlation_m : its correlation length (m), assumed 20 m (shrubs, patches).
    """

    scale: float = 0.0
    horizontal_ce90_m: float = 10.16
    rotation_sigma_mrad: float = 1.1
    scale_sigma_ppm: float = 1100.0
    dem_post_m: float = 30.9
    dem_abs_le90_m: float = 16.0
    dem_rel_le90_m: float = 10.0
    dem_correlation_m: float = 500.0
    dem_horizontal_ce90_m: float = 20.0
    rect_dem_rmse_m: float = 7.0
    rect_correlation_m: float = 500.0
    photo_height_m: float = 6096.0
    photo_nadir_spread_m: float = 2000.0
    native_gsd_m: float = 1.0
    mtf_nyquist: float = 0.3
    jpeg_quality: int = 75
    albedo_change_sigma: float = 0.1
    albedo_change_correlation_m: float = 20.0

    def __post_init__(self):
        for n in ("scale", "horizontal_ce90_m", "rotation_sigma_mrad", "scale_sigma_ppm", "dem_abs_le90_m",
                  "dem_rel_le90_m", "dem_horizontal_ce90_m", "rect_dem_rmse_m", "photo_nadir_spread_m",
                  "albedo_change_sigma"):
            v = getattr(self, n)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"map_product.{n} must be a finite number >= 0, got {v!r}")
        for n in ("dem_post_m", "dem_correlation_m", "rect_correlation_m", "photo_height_m", "native_gsd_m",
                  "albedo_change_correlation_m"):
            v = getattr(self, n)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"map_product.{n} must be a finite number > 0, got {v!r}")
        if self.dem_rel_le90_m > self.dem_abs_le90_m:
            raise ConfigError(f"map_product.dem_rel_le90_m ({self.dem_rel_le90_m}) exceeds dem_abs_le90_m "
                              f"({self.dem_abs_le90_m}): the relative error is part of the absolute one")
        if not (isinstance(self.mtf_nyquist, (int, float)) and 0.0 < self.mtf_nyquist <= 1.0):
            raise ConfigError(f"map_product.mtf_nyquist must be within (0, 1], got {self.mtf_nyquist!r}")
        if not (isinstance(self.jpeg_quality, int) and 0 <= self.jpeg_quality <= 100):
            raise ConfigError(f"map_product.jpeg_quality must be an integer 0..100 (0: none), got {self.jpeg_quality!r}")
        if self.scale * self.rotation_sigma_mrad > 50.0 or self.scale * self.scale_sigma_ppm > 50_000.0:
            raise ConfigError(f"map_product.scale = {self.scale} makes the rotation or scale error above 5 % "
                              "(scale x sigma): not a map of this world")

    def displacement_bound_m(self) -> float:
        """A bound (m) on how far the product's content can sit from its claimed place: 4 sigma of
        every horizontal error at a 5 km lever arm, plus the rectification displacement."""
        s = self.scale
        geo = 4.0 * (self.horizontal_ce90_m / 2.1460 + 5000.0 * 1e-3 * self.rotation_sigma_mrad
                     + 5000.0 * 1e-6 * self.scale_sigma_ppm)
        rect = 4.0 * self.rect_dem_rmse_m * (self.photo_nadir_spread_m + 5000.0) / self.photo_height_m
        return s * (geo + rect + 4.0 * self.dem_horizontal_ce90_m / 2.1460)


@dataclasses.dataclass(frozen=True)
class ScenarioConfig:
    """A whole scenario. ``sim_start``: time the simulation begins (s, within the trajectory;
    ``None`` = the trajectory's ``start_time``): the "short" scenario is the last 120 s."""

    name: str = "paper"
    site: SiteConfig = SiteConfig()
    terrain: TerrainConfig = TerrainConfig()
    trajectory: TrajectoryConfig = TrajectoryConfig()
    imu: ImuConfig = ImuConfig()
    camera: CameraConfig = CameraConfig()
    schedule: ScheduleConfig = ScheduleConfig()
    map_product: MapProductConfig = MapProductConfig()
    sim_start: float | None = None

    def __post_init__(self):
        bound = self.map_product.displacement_bound_m()
        half = 0.5 * min(self.terrain.size_north, self.terrain.size_east)
        if bound > 0.1 * half:
            raise ConfigError(
                f"map_product.scale = {self.map_product.scale} moves the map's content up to {bound:.0f} m from "
                f"its place, more than a tenth of the {2 * half:.0f} m world: the map would leave the world")
        if self.sim_start is not None:
            tr = self.trajectory
            if not tr.start_time <= self.sim_start < tr.start_time + tr.duration:
                raise ConfigError(
                    f"sim_start = {self.sim_start} is outside the trajectory "
                    f"[{tr.start_time}, {tr.start_time + tr.duration})"
                )

    @property
    def t0(self) -> float:
        return self.trajectory.start_time if self.sim_start is None else float(self.sim_start)

    @property
    def t_end(self) -> float:
        return self.trajectory.start_time + self.trajectory.duration


def _paper() -> dict:
    # the paper's descent in the world a real lander sees: the map is a product with the published
    # DOQ/SRTM errors (sim.mapping) and the descent camera has every effect of REALISTIC_CAMERA,
    # its calibration's seeded error included (the filter estimates it: DescendConfig.camera_errors)
    return {"name": "paper", "map_product": {"scale": 1.0}, "camera": dict(REALISTIC_CAMERA)}


def _short() -> dict:
    # the final 120 s of the paper's descent (from ~1150 m): ML phase 2, OFs and touchdown
    return {"name": "short", "sim_start": 429.0 + 376.0 - 120.0}


def _mars() -> dict:
    # Table I's Mars column: 2000 m above ground, 1 m/s vertical and < 0.5 m/s horizontal at
    # touchdown, off-nadir < 20 deg at < 60 deg/s, roll < 60 deg/s. Site: Jezero crater.
    return {
        "name": "mars",
        "site": {"planet": "mars", "lat_deg": 18.44, "lon_deg": 77.45, "elevation": -2600.0},
        # Mars' darker ground (albedo ~0.25) under an exposure set for it
        "terrain": {"relief": 350.0, "albedo_mean": 0.25, "albedo_height_coupling": 0.05,
                    "sun_elevation_deg": 35.0, "sun_azimuth_deg": 100.0, "exposure": 1.9},
        "trajectory": {"start_time": 0.0, "duration": 150.0, "start_alt": 2000.0, "v_down_start": 30.0,
                       "v_down_touchdown": 1.0, "v_decay_time": 20.0, "v_horizontal_start": 3.0,
                       "v_horizontal_touchdown": 0.4, "gust_amplitude": 0.15, "swing_start_deg": 15.0,
                       "swing_end_deg": 2.0, "swing_decay": 60.0, "swing_period": 2.4,
                       "roll_rate_start_deg": 45.0, "roll_rate_end_deg": 5.0, "roll_decay": 40.0,
                       "roll_rate_wobble_deg": 3.0, "landing_spread": 100.0},
        "camera": {"sun_elevation_deg": 45.0, "sun_azimuth_deg": 80.0, "exposure": 1.9},
        "schedule": {"ml1_start_alt": 1900.0, "ml1_end_alt": 1500.0, "ml2_start_alt": 1200.0},
    }


def _pristine() -> dict:
    # the world of the first versions: the matcher's map is the truth, exactly georeferenced, and
    # the descent camera an ideal pinhole with a mild sensor noise (the regression world)
    return {"name": "pristine", "map_product": {"scale": 0.0}}


def _realistic() -> dict:
    # the same world as ``paper`` (the name of the realistic world when ``paper`` lacked the
    # calibration error, kept so that scripts naming it still run it)
    return {**_paper(), "name": "realistic"}


SCENARIOS: dict[str, Any] = {"paper": _paper, "short": _short, "mars": _mars, "pristine": _pristine,
                             "realistic": _realistic}
"""Scenario presets by name: ``paper`` (the sounding-rocket descent at White Sands, Earth, against
a map product of the published DOQ/SRTM accuracy, :mod:`sim.mapping`, seen by the descent camera
with its effects: shadows, motion blur, PSF, shot/read noise, PRNU, auto-exposure, distortion,
and a calibration of seeded error), ``realistic`` (the same world under its former name), ``pristine`` (the
paper's descent with the map equal to the truth and an ideal camera: the world of the first
versions, the regression world), ``short`` (the final 120 s of ``pristine``: the closed-loop
baseline and the quick study) and ``mars`` (Table I's Mars dynamics at Jezero, pristine).
The dataclass defaults are the pristine world. Values are functions returning the override
dict applied to the defaults."""


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def scenario_config(name: str = "paper") -> ScenarioConfig:
    """The preset ``name`` (see :data:`SCENARIOS`) or a TOML file path ending in ``.toml``."""
    if isinstance(name, str) and name.endswith(".toml"):
        return load_scenario_file(name)
    if name not in SCENARIOS:
        raise UnknownNameError(f"unknown scenario {name!r} (known: {', '.join(sorted(SCENARIOS))})")
    return from_dict(ScenarioConfig, SCENARIOS[name]())


def load_scenario_file(path: str | Path) -> ScenarioConfig:
    """A scenario from TOML: optional ``base = "<preset>"`` then any fields to override."""
    data = load_toml(path)
    base = data.pop("base", "paper")
    if base not in SCENARIOS:
        raise UnknownNameError(f"{path}: unknown base scenario {base!r} (known: {', '.join(sorted(SCENARIOS))})")
    merged = _merge(SCENARIOS[base](), data)
    merged["name"] = data.get("name", Path(path).stem)
    return from_dict(ScenarioConfig, merged)


def apply_overrides(cfg: ScenarioConfig, overrides: dict) -> ScenarioConfig:
    """``cfg`` with overrides: ``{"imu": {"rate_hz": 200}}``, ``{"imu__rate_hz": 200}`` or
    ``{"imu.rate_hz": 200}``, or top-level fields (``{"sim_start": 700.0}``)."""
    if not overrides:
        return cfg
    nested: dict = {}
    for key, value in overrides.items():
        parts = key.replace("__", ".").split(".")
        d = nested
        for p in parts[:-1]:
            d = d.setdefault(p, {})
        if isinstance(value, dict) and isinstance(d.get(parts[-1]), dict):
            d[parts[-1]] = _merge(d[parts[-1]], value)
        else:
            d[parts[-1]] = value
    return from_dict(ScenarioConfig, _merge(to_dict(cfg), nested))


def deg(x: float) -> float:
    """Degrees -> radians (named for reading config fields ``*_deg``)."""
    return math.radians(x)
