"""The map is a product, not the truth: a seeded map-making model of an orthoimage + DEM product.

A lander carries a map made years before the flight by other cameras and other instruments; its
errors, not the matcher's, set the floor of a map-relative landing (the paper's Table II: 6.4 m at
touchdown on USGS 1 m DOQs with SRTM heights). This module makes such a product from the true
surface (:mod:`sim.surface`), with one error realization per world (its own seed stream), so the
coarse and the fine map of one world are two resolutions of one product, as on a real lander.

Geometry. A product pixel claims the ground point ``p_c = (north, east)`` of its georeference
(:mod:`sim.terrain`). What it *shows* is another point:

* orthoimage content at ``p_c`` is the true ground at
  ``T(p_c) = c + (1 + s) R(theta) (p_c - c) + t + dz_r(p_c) (p_c - nadir) / H``:
  the georeference error (shift ``t``, rotation ``theta``, scale ``s`` about the map centre ``c``)
  and the orthorectification error: the photo was rectified with a DEM off by ``dz_r`` (m), which
  moves the content radially from the photo's nadir by ``dz_r r / H`` (``H`` the flying height);
* the DEM value at ``p_c`` is the true height, band-limited to the DEM's posts, at ``p_c + t_d``
  (the DEM's own horizontal error), plus its vertical error ``dh = offset + field(p_c)``
  (a site-wide offset and a spatially correlated field), interpolated bilinearly between posts.

So a landmark looked up in the map, ``(p_c, dem(p_c))``, is off from the true point its template
shows, ``(T(p_c), h(T(p_c)))``, by a common part (shift, offset: what a Schmidt registration
state can describe) and a part that varies over the map (DEM field, rectification, relief between
posts). :meth:`MapProduct.true_ned` gives that true point, for statistics only.

Appearance. The orthoimage is the world's shading model (:mod:`sim.shading`) under the map's own
sun, of the albedo at the map's epoch (the truth plus a seeded log-albedo change field), blurred
by the map camera's PSF (Gaussian from its MTF at Nyquist), rounded to 8 bits and JPEG-compressed
(``cv2.imencode``). The numbers and their sources are in :class:`sim.config.MapProductConfig`.

At ``scale = 0`` nothing of this is made: the world uses :func:`sim.terrain.make_map` (the
pristine map of earlier versions, bit for bit).
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np

from .config import MapProductConfig
from .errors import SimError
from .frames import LocalFrame
from .kernels import fourier_field, fourier_field_serial, octave_field, octave_field_serial
from .noise import Octaves, make_octaves, octave_table
from .shading import shade_grid_float
from .surface import Surface

__all__ = ["MapErrors", "MapProduct", "CE90_PER_SIGMA", "LE90_PER_SIGMA", "REGISTRATION_DIM",
           "registration_covariance", "registration_jacobian_ned", "landmark_covariance_ned", "field_correlation",
           "split_footprint_covariance", "FIELD_WAVES", "GaussianField", "gaussian_field"]

CE90_PER_SIGMA = 2.1460  # circular error at 90 % of a circular bivariate normal, in sigmas per axis
LE90_PER_SIGMA = 1.6449  # linear error at 90 % of a normal, in sigmas


@dataclasses.dataclass(frozen=True)
class MapErrors:
    """One drawn realization of the product's errors (plain values; ``describe()`` writes them).

    Attributes
    ----------
    shift_ne : (2,) georeference shift ``t`` (m, north/east)
    rotation_rad, scale : georeference rotation (rad, about down) and scale error
    center_ne : (2,) centre of rotation and scale (m): the site origin's ground point
    dem_shift_ne : (2,) DEM horizontal error ``t_d`` (m)
    dem_offset_m : site-wide vertical offset of the DEM (m)
    dem_field_sigma_m : RMS of the correlated DEM error field (m)
    rect_sigma_m : RMS of the rectification DEM's error field (m)
    photo_nadir_ne : (2,) nadir of the source photo (m)
    albedo_change_sigma : RMS of the log-albedo change field
    """

    shift_ne: tuple
    rotation_rad: float
    scale: float
    center_ne: tuple
    dem_shift_ne: tuple
    dem_offset_m: float
    dem_field_sigma_m: float
    rect_sigma_m: float
    photo_nadir_ne: tuple
    albedo_change_sigma: float


def _unit_field(rng: np.random.Generator, correlation_m: float, extent, n_probe: int = 4096) -> tuple[Octaves, float]:
    """A seeded field of unit RMS over the footprint from octaves of value noise from
    ``2.5 L`` down to ``L / 4`` (Hurst 1; ``L = correlation_m``), and its normalizer (the RMS
    measured on ``n_probe`` seeded points of the footprint). Its correlation is only roughly
    Gaussian: at lags below ``L / 5`` its structure function is 1.7-2.1x that of
    ``exp(-(d / L)²)`` (rougher). Used for the albedo change, which no filter models; the error
    fields a filter is told of are :func:`gaussian_field`."""
    tab = octave_table(rng, make_octaves(rng, 2.5 * correlation_m, 0.25 * correlation_m, 1.0, 1.0))
    n_min, n_max, e_min, e_max = extent
    pn = rng.uniform(n_min, n_max, n_probe)
    pe = rng.uniform(e_min, e_max, n_probe)
    v = octave_field(pn, pe, tab.table, tab.salt)
    rms = float(np.sqrt(np.mean((v - v.mean()) ** 2)))
    return tab, (1.0 / rms if rms > 0 else 0.0)


#: random Fourier features per error field: the realized correlation is within ~1/sqrt(M) = 4 %
#: of the ensemble's at every lag
FIELD_WAVES = 640


@dataclasses.dataclass(frozen=True)
class GaussianField:
    """A stationary random field of unit variance whose correlation is
    :func:`field_correlation`, ``exp(-(d / L)²)``, at every lag (ensemble): ``M`` random Fourier
    features (Rahimi & Recht 2007), ``f(p) = sqrt(2 / M) sum_m cos(k_m . p + phi_m)`` with
    ``k_m ~ N(0, (2 / L²) I)`` (the Gaussian kernel's spectrum) and ``phi_m`` uniform.
    ``wave_ne`` (M, 2) rad/m, ``phase`` (M,) rad."""

    wave_ne: np.ndarray
    phase: np.ndarray
    # values at the points asked for so far, by exact (n, e) (a pure function of the point):
    # one image's landmarks are mostly the map points of the images before (92 % of the 22946
    # points of an oracle landing of ``paper``), at 640 cosines each
    _memo: dict = dataclasses.field(default_factory=dict, init=False, repr=False, compare=False)

    #: the memo is cleared when it holds this many points (a bound on its memory, ~9 MB; a
    #: landing of ``paper`` asks for ~1800 distinct points)
    MEMO_POINTS = 50_000

    def __call__(self, n: np.ndarray, e: np.ndarray) -> np.ndarray:
        n = np.ascontiguousarray(n, dtype=np.float64).ravel()
        e = np.ascontiguousarray(e, dtype=np.float64).ravel()
        if n.size > 2000:
            return fourier_field(n, e, self.wave_ne, self.phase)
        # few points (one image's landmarks): one thread, the same values (threads cost more),
        # each point computed once; the result never re-reads the memo after filling it, so a
        # world shared by two threads can clear it at any time
        memo = self._memo
        keys = list(zip(n.tolist(), e.tolist()))
        out = np.empty(n.size)
        miss = []
        for i, k in enumerate(keys):
            v = memo.get(k)
            if v is None:
                miss.append(i)
            else:
                out[i] = v
        if miss:
            idx = np.asarray(miss, dtype=np.int64)
            vals = fourier_field_serial(n[idx], e[idx], self.wave_ne, self.phase)
            out[idx] = vals
            if len(memo) + len(miss) > self.MEMO_POINTS:
                memo.clear()
            memo.update(zip((keys[j] for j in miss), vals.tolist()))
        return out


def gaussian_field(rng: np.random.Generator, correlation_m: float, n_waves: int = FIELD_WAVES) -> GaussianField:
    """Draw a :class:`GaussianField` of correlation length ``correlation_m`` (m) from ``rng``.

    The error fields of the map product are drawn with the very correlation the lander's model
    assumes (:func:`field_correlation`): the specification gives their size, not their shape, and
    one shape serves both. An earlier octave generator (:func:`_unit_field`) was rougher than
    that shape at short lags, and the filter, told the smoother one, read the extra tilt of the
    DEM error under a small footprint as velocity and attitude: oracle, ``paper``, seeds 0-9,
    the mean NEES p / v / att went from 3.72 / 7.52 / 6.58 to 4.22 / 4.99 / 4.46 with this
    field (``docs/world.md``)."""
    wave = rng.standard_normal((int(n_waves), 2)) * (math.sqrt(2.0) / float(correlation_m))
    phase = rng.uniform(0.0, 2.0 * math.pi, int(n_waves))
    wave.setflags(write=False)
    phase.setflags(write=False)
    return GaussianField(wave, phase)


REGISTRATION_DIM = 7
"""The registration block ``b = [dN, dE, dD, theta, s, tN, tE]``: the georeference shift (m, NED),
the DEM's site-wide offset (m, along down), the rotation (rad, about down, north toward east) and
scale error of the georeference about the site origin, and the DEM's own horizontal shift (m)."""


def registration_covariance(cfg: MapProductConfig) -> np.ndarray:
    """What the map's *specification* says of the error common to all its landmarks: the
    covariance (5, 5) of the registration block (:data:`REGISTRATION_DIM`). This is what a lander
    knows (the product's published accuracy), not the drawn errors."""
    k = cfg.scale
    s_h = k * cfg.horizontal_ce90_m / CE90_PER_SIGMA
    s_abs, s_rel = cfg.dem_abs_le90_m / LE90_PER_SIGMA, cfg.dem_rel_le90_m / LE90_PER_SIGMA
    s_v = k * math.sqrt(max(s_abs ** 2 - s_rel ** 2, 0.0))
    s_dh = k * cfg.dem_horizontal_ce90_m / CE90_PER_SIGMA
    return np.diag([s_h ** 2, s_h ** 2, s_v ** 2, (k * cfg.rotation_sigma_mrad * 1e-3) ** 2,
                    (k * cfg.scale_sigma_ppm * 1e-6) ** 2, s_dh ** 2, s_dh ** 2])


def registration_jacobian_ned(ne: np.ndarray, grad_ne: np.ndarray, center_ne=(0.0, 0.0)) -> np.ndarray:
    """``d(true point - map's landmark)/d b`` (K, 3, 5) in NED at landmarks of claimed ground
    position ``ne`` (K, 2) where the DEM's slope is ``grad_ne`` (K, 2) = (dh/dn, dh/de).

    A horizontal displacement ``d`` of what the orthoimage shows moves the true point's height by
    ``grad . d``, so every horizontal column has a down component ``-grad . d`` (NED down = -h);
    the DEM's own shift ``t`` makes it read the height of ``p + t``: ``+grad . t`` along down.
    """
    ne = np.atleast_2d(np.asarray(ne, dtype=np.float64))
    g = np.atleast_2d(np.asarray(grad_ne, dtype=np.float64))
    dn, de = ne[:, 0] - center_ne[0], ne[:, 1] - center_ne[1]
    J = np.zeros((len(ne), 3, REGISTRATION_DIM))
    J[:, 0, 0] = 1.0
    J[:, 1, 1] = 1.0
    J[:, 2, 2] = 1.0
    J[:, 0, 3], J[:, 1, 3] = -de, dn        # rotation theta: (dn, de) -> (-theta de, theta dn)
    J[:, 0, 4], J[:, 1, 4] = dn, de         # scale s: (dn, de) -> s (dn, de)
    for col in (0, 1, 3, 4):
        J[:, 2, col] = -(g[:, 0] * J[:, 0, col] + g[:, 1] * J[:, 1, col])
    J[:, 2, 5], J[:, 2, 6] = g[:, 0], g[:, 1]
    return J


def landmark_covariance_ned(cfg: MapProductConfig, grad_ne: np.ndarray, dist_m: np.ndarray,
                            dem_field: bool = True, rect: bool = True) -> np.ndarray:
    """The specification's covariance of each landmark's own map error (m², NED, (K, 3, 3)): what
    the registration block does not describe.

    Horizontal: the rectification displacement ``dz_r r / H`` (``r`` at its RMS over the possible
    photo nadirs and the landmark's distance ``dist_m`` (K,) from the map centre), with its down
    component through the local slope ``grad_ne`` (K, 2). Vertical: the DEM's relative error
    (left out with ``dem_field=False``, for a filter that carries that field on nodes); the
    DEM's own shift is in the registration block. ``rect=False`` leaves the rectification
    displacement out (for a filter that carries it as fields).
    """
    k = cfg.scale
    grad = np.atleast_2d(np.asarray(grad_ne, dtype=np.float64))
    d = np.atleast_1d(np.asarray(dist_m, dtype=np.float64))
    r2 = 0.5 * cfg.photo_nadir_spread_m ** 2 + d ** 2
    s_d2 = (k * cfg.rect_dem_rmse_m / cfg.photo_height_m) ** 2 * r2 if rect else np.zeros_like(r2)
    s_rel = k * cfg.dem_rel_le90_m / LE90_PER_SIGMA if dem_field else 0.0
    g2 = np.sum(grad ** 2, axis=1)
    out = np.zeros((len(d), 3, 3))
    out[:, 0, 0] = out[:, 1, 1] = s_d2
    out[:, 0, 2] = out[:, 2, 0] = -s_d2 * grad[:, 0]
    out[:, 1, 2] = out[:, 2, 1] = -s_d2 * grad[:, 1]
    out[:, 2, 2] = s_rel ** 2 + s_d2 * g2
    return out


def field_correlation(d_m, correlation_m: float) -> np.ndarray:
    """Correlation of the product's error fields between points ``d_m`` apart (m):
    ``exp(-(d / L)²)``, the shape of the fields :class:`MapProduct` draws (see
    ``tests/test_sim_mapping.py``, which measures it)."""
    return np.exp(-(np.asarray(d_m, dtype=np.float64) / correlation_m) ** 2)


def split_footprint_covariance(cov: np.ndarray, ne: np.ndarray, correlation_m: float):
    """Split the landmarks' own map errors of one image into the part they share and the rest.

    The map's error fields are correlated over ``correlation_m``; landmarks of one image closer
    than that see nearly the same error, which no filter may average away. With ``rho`` the mean
    correlation of the image's landmark pairs (:func:`field_correlation` of their distances),
    the shared part has covariance ``rho mean(cov)`` (one error for the whole footprint) and
    each landmark keeps ``(1 - rho) cov_i`` of its own.

    Parameters
    ----------
    cov : (K, 3, 3) each landmark's own error covariance (:func:`landmark_covariance_ned`, any frame)
    ne : (K, 2) the landmarks' ground (north, east) (m)
    correlation_m : the fields' correlation length (m)

    Returns
    -------
    shared : (3, 3); own : (K, 3, 3); rho : float; center_ne : (2,) the footprint's centre (m)
    """
    cov = np.asarray(cov, dtype=np.float64)
    ne = np.atleast_2d(np.asarray(ne, dtype=np.float64))
    K = len(ne)
    if K >= 2:
        d = np.hypot(ne[:, None, 0] - ne[None, :, 0], ne[:, None, 1] - ne[None, :, 1])
        rho = float((field_correlation(d, correlation_m).sum() - K) / (K * (K - 1)))
    else:
        rho = 1.0
    return rho * cov.mean(axis=0), (1.0 - rho) * cov, rho, ne.mean(axis=0)


class MapProduct:
    """The map product of one world (see the module docstring).

    Parameters
    ----------
    cfg : MapProductConfig, with ``scale > 0``
    surface : the truth
    local : the site frame
    rng : the product's own random stream (draws every error once, in a fixed order)
    """

    def __init__(self, cfg: MapProductConfig, surface: Surface, local: LocalFrame, rng: np.random.Generator):
        if not cfg.scale > 0:
            raise SimError("a MapProduct needs map_product.scale > 0 (scale 0 is the pristine map)")
        self.cfg = cfg
        self.surface = surface
        self.local = local
        k = cfg.scale
        s_h = k * cfg.horizontal_ce90_m / CE90_PER_SIGMA
        shift = s_h * rng.standard_normal(2)
        rot = k * cfg.rotation_sigma_mrad * 1e-3 * rng.standard_normal()
        scl = k * cfg.scale_sigma_ppm * 1e-6 * rng.standard_normal()
        dem_shift = k * cfg.dem_horizontal_ce90_m / CE90_PER_SIGMA * rng.standard_normal(2)
        sig_abs = cfg.dem_abs_le90_m / LE90_PER_SIGMA
        sig_rel = cfg.dem_rel_le90_m / LE90_PER_SIGMA
        offset = k * math.sqrt(max(sig_abs ** 2 - sig_rel ** 2, 0.0)) * rng.standard_normal()
        r = cfg.photo_nadir_spread_m * math.sqrt(rng.random())
        a = rng.uniform(0.0, 2.0 * math.pi)
        nadir = (r * math.cos(a), r * math.sin(a))
        self._dem_field = gaussian_field(rng, cfg.dem_correlation_m)
        self._rect_field = gaussian_field(rng, cfg.rect_correlation_m)
        self._alb_field, self._alb_norm = _unit_field(rng, cfg.albedo_change_correlation_m, surface.extent)
        self.errors = MapErrors(shift_ne=(float(shift[0]), float(shift[1])), rotation_rad=float(rot),
                                scale=float(scl), center_ne=(0.0, 0.0),
                                dem_shift_ne=(float(dem_shift[0]), float(dem_shift[1])),
                                dem_offset_m=float(offset), dem_field_sigma_m=k * sig_rel,
                                rect_sigma_m=k * cfg.rect_dem_rmse_m, photo_nadir_ne=nadir,
                                albedo_change_sigma=k * cfg.albedo_change_sigma)

    # -- error fields (functions of the claimed ground position) ----------------------------------
    def _field(self, which: str, n, e) -> np.ndarray:
        n, e = np.broadcast_arrays(np.asarray(n, np.float64), np.asarray(e, np.float64))
        if which == "albedo":
            sigma = self.errors.albedo_change_sigma
            if sigma == 0.0:
                return np.zeros(n.shape)
            tab = self._alb_field
            kernel = octave_field if n.size > 2000 else octave_field_serial
            v = kernel(np.ascontiguousarray(n).ravel(), np.ascontiguousarray(e).ravel(), tab.table, tab.salt)
            return (sigma * self._alb_norm * v).reshape(n.shape)
        field, sigma = {"dem": (self._dem_field, self.errors.dem_field_sigma_m),
                        "rect": (self._rect_field, self.errors.rect_sigma_m)}[which]
        if sigma == 0.0:
            return np.zeros(n.shape)
        return (sigma * field(n, e)).reshape(n.shape)

    def dem_error_field(self, n, e) -> np.ndarray:
        """The correlated part of the DEM's vertical error at claimed points (m) (the offset is
        :attr:`MapErrors.dem_offset_m`)."""
        return self._field("dem", n, e)

    def source_ne(self, n, e) -> tuple[np.ndarray, np.ndarray]:
        """``T(p_c)``: the true ground (north, east) the orthoimage shows at claimed (n, e) (m)."""
        er = self.errors
        n = np.asarray(n, np.float64)
        e = np.asarray(e, np.float64)
        dn, de = n - er.center_ne[0], e - er.center_ne[1]
        c, s = math.cos(er.rotation_rad), math.sin(er.rotation_rad)
        k = 1.0 + er.scale
        tn = er.center_ne[0] + k * (c * dn - s * de) + er.shift_ne[0]
        te = er.center_ne[1] + k * (s * dn + c * de) + er.shift_ne[1]
        dz = self._field("rect", n, e) / self.cfg.photo_height_m
        return tn + dz * (n - er.photo_nadir_ne[0]), te + dz * (e - er.photo_nadir_ne[1])

    def true_ned(self, n, e) -> np.ndarray:
        """The true 3-D point (NED, (..., 3) m) shown by the orthoimage at claimed (n, e)."""
        tn, te = self.source_ne(n, e)
        return np.stack([tn, te, -self.surface.height(tn, te)], axis=-1)

    # -- the product's rasters ---------------------------------------------------------------------
    def dem(self, north0: float, east0: float, m_per_px: float, shape: tuple) -> np.ndarray:
        """The product's DEM on a map grid (float64 (H, W) m): SRTM-like posts of the band-limited
        truth at the DEM's own shift, plus the vertical error, bilinear between posts."""
        H, W = shape
        post = self.cfg.dem_post_m
        er = self.errors
        # posts on the DEM's own grid (aligned to the site), covering the map with one post to spare
        n_hi, n_lo = north0 + post, north0 - (H - 1) * m_per_px - post
        e_lo, e_hi = east0 - post, east0 + (W - 1) * m_per_px + post
        pn0 = math.ceil(n_hi / post) * post
        pe0 = math.floor(e_lo / post) * post
        Hp = int(math.ceil((pn0 - n_lo) / post)) + 1
        Wp = int(math.ceil((e_hi - pe0) / post)) + 1
        h_post, _ = self.surface.sample(pn0 + er.dem_shift_ne[0], pe0 + er.dem_shift_ne[1], post, (Hp, Wp),
                                        2.0 * post, np.inf)
        PN, PE = np.meshgrid(pn0 - post * np.arange(Hp), pe0 + post * np.arange(Wp), indexing="ij")
        h_post = h_post + er.dem_offset_m + self.dem_error_field(PN, PE)
        rows = (pn0 - (north0 - m_per_px * np.arange(H))) / post
        cols = (east0 + m_per_px * np.arange(W) - pe0) / post
        mx, my = np.meshgrid(cols.astype(np.float32), rows.astype(np.float32))
        # cv2.remap interpolates in float32: heights relative to their mean keep millimetres
        mean = float(h_post.mean())
        dem = cv2.remap((h_post - mean).astype(np.float32), mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return dem.astype(np.float64) + mean

    def ortho(self, north0: float, east0: float, m_per_px: float, shape: tuple, sun, ambient: float,
              exposure: float) -> tuple[np.ndarray, np.ndarray]:
        """The product's orthoimage on a map grid: (uint8 (H, W), float32 log-albedo (H, W))."""
        H, W = shape
        n_c = north0 - m_per_px * np.arange(H)
        e_c = east0 + m_per_px * np.arange(W)
        # the source coordinates on a 32 m lattice, bilinear to every pixel: the georeference is
        # linear, and the rectification field has no power below ~L / 3 (Gaussian spectrum), so
        # bilinear over 32 m is off by (32² / 8) |f''| ~ 1 cm of dz_r, < 1 cm on the ground
        step = max(1, int(32.0 / m_per_px))
        rs, cs = np.arange(0, H + step, step).clip(max=H - 1), np.arange(0, W + step, step).clip(max=W - 1)
        rs, cs = np.unique(rs), np.unique(cs)
        CN, CE = np.meshgrid(n_c[rs], e_c[cs], indexing="ij")
        sn, se = self.source_ne(CN, CE)
        margin = int(math.ceil(max(np.abs(sn - CN).max(), np.abs(se - CE).max()) / m_per_px)) + 3
        gn0, ge0 = north0 + margin * m_per_px, east0 - margin * m_per_px
        Hg, Wg = H + 2 * margin, W + 2 * margin
        h_t, la_t = self.surface.sample(gn0, ge0, m_per_px, (Hg, Wg), 2.0 * m_per_px, 2.0 * m_per_px)
        if self.errors.albedo_change_sigma > 0:
            GN, GE = np.meshgrid(gn0 - m_per_px * np.arange(Hg), ge0 + m_per_px * np.arange(Wg), indexing="ij")
            la_t = (la_t + self._field("albedo", GN, GE)).astype(np.float32)
        img = shade_grid_float(h_t, la_t, m_per_px, sun, ambient, exposure).astype(np.float32)
        # source pixel of every map pixel in the truth grid
        r_src = ((gn0 - sn) / m_per_px).astype(np.float32)
        c_src = ((se - ge0) / m_per_px).astype(np.float32)
        fr = np.interp(np.arange(H), rs, np.arange(len(rs))).astype(np.float32)
        fc = np.interp(np.arange(W), cs, np.arange(len(cs))).astype(np.float32)
        FC, FR = np.meshgrid(fc, fr)
        my = cv2.remap(r_src, FC, FR, cv2.INTER_LINEAR)
        mx = cv2.remap(c_src, FC, FR, cv2.INTER_LINEAR)
        ortho = cv2.remap(img, mx, my, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REPLICATE)
        la = cv2.remap(la_t, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        sigma_px = math.sqrt(-2.0 * math.log(self.cfg.mtf_nyquist)) / math.pi * self.cfg.native_gsd_m / m_per_px
        if sigma_px > 0.05:
            ortho = cv2.GaussianBlur(ortho, (0, 0), sigma_px, borderType=cv2.BORDER_REFLECT)
        out = np.clip(np.floor(ortho + 0.5), 0, 255).astype(np.uint8)
        if self.cfg.jpeg_quality:
            ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(self.cfg.jpeg_quality)])
            if not ok:
                raise SimError("JPEG encoding of the map product failed")
            out = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)
        return out, la

    def describe(self) -> dict:
        """The drawn errors as plain values (for ``scenario.json``)."""
        d = dataclasses.asdict(self.errors)
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}

