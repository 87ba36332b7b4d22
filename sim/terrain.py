"""Georeferenced maps: a co-registered DEM + orthoimage on a north-up grid in the site's NED frame.

Georeference. Pixel ``(row, col)`` (centres at integer coordinates) is the ground point
``north = north0 - row * m_per_px``, ``east = east0 + col * m_per_px`` of the site's local NED frame
(:mod:`sim.frames`); the DEM value there is the height ``-D`` (m). A map point's global position is
``p_inG = p_origin_inG + R_GtoN^T [north, east, -h]``. Grids are aligned to multiples of
``m_per_px`` from the site, so two maps of one resolution share their pixel centres.

A map is a band-limited sample of the true surface (:mod:`sim.surface`): it holds the octaves of
detail whose lattice spacing is at least two pixels. So the 7 m/px map lacks the metre-scale
detail the camera sees at low altitude, like a real satellite map, and the 1 m/px map holds all
the height detail (the truth's finest height octave is 4 m).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .errors import OffMapError, SimError
from .frames import LocalFrame
from .shading import shade_grid, sun_vector
from .surface import Surface

__all__ = ["Map", "MapShading", "make_map", "bilinear", "bilinear_numpy"]

_MAX_PIXELS = 64_000_000  # refuse maps above ~0.5 GB of float64 DEM


@dataclasses.dataclass(frozen=True)
class MapShading:
    """The orthoimage's illumination (see :mod:`sim.shading`)."""

    sun_elevation_deg: float
    sun_azimuth_deg: float
    ambient: float
    exposure: float

    @property
    def sun(self) -> np.ndarray:
        return sun_vector(self.sun_elevation_deg, self.sun_azimuth_deg)


def bilinear(grid: np.ndarray, rows, cols) -> np.ndarray:
    """Bilinear interpolation of ``grid`` at fractional (rows, cols) inside the grid (n,) -> (n,)."""
    rows = np.asarray(rows, dtype=np.float64)
    cols = np.asarray(cols, dtype=np.float64)
    if (grid.dtype == np.float64 and grid.ndim == 2 and min(grid.shape) >= 2 and rows.ndim == 1
            and rows.shape == cols.shape):
        from .kernels import bilinear_points  # compiled: the same operations per point, ~10x faster

        out = np.empty(rows.shape[0])
        bilinear_points(np.ascontiguousarray(grid), np.ascontiguousarray(rows), np.ascontiguousarray(cols), out)
        return out
    return bilinear_numpy(grid, rows, cols)


def bilinear_numpy(grid, rows, cols) -> np.ndarray:
    """:func:`bilinear` in numpy (any shapes; the reference of its compiled case)."""
    H, W = grid.shape
    r0 = np.clip(np.floor(rows).astype(np.int64), 0, H - 2)
    c0 = np.clip(np.floor(cols).astype(np.int64), 0, W - 2)
    tr = rows - r0
    tc = cols - c0
    g = grid
    top = g[r0, c0] * (1 - tc) + g[r0, c0 + 1] * tc
    bot = g[r0 + 1, c0] * (1 - tc) + g[r0 + 1, c0 + 1] * tc
    return top * (1 - tr) + bot * tr


@dataclasses.dataclass(frozen=True, eq=False)
class Map:
    """A DEM + orthoimage pair with its georeference.

    Attributes
    ----------
    dem : (H, W) float64, heights (m)
    ortho : (H, W) uint8, the orthoimage (:mod:`sim.shading` under ``shading``)
    log_albedo : (H, W) float32, the albedo field the orthoimage was shaded from
    m_per_px : float, ground size of a pixel (m)
    north0, east0 : float, NED coordinates of pixel (0, 0)'s centre (m)
    local : :class:`sim.frames.LocalFrame`
    surface : :class:`sim.surface.Surface`, the truth the map samples
    shading : :class:`MapShading`
    product : :class:`sim.mapping.MapProduct` or None
        The map-making model whose errors this map carries (None: the pristine map, a
        band-limited sample of the truth at its exact georeference).
    """

    dem: np.ndarray
    ortho: np.ndarray
    log_albedo: np.ndarray
    m_per_px: float
    north0: float
    east0: float
    local: LocalFrame
    surface: Surface
    shading: MapShading
    product: object = None

    # -- geometry --------------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        return self.dem.shape

    @property
    def extent_ned(self) -> tuple[float, float, float, float]:
        """(north_min, north_max, east_min, east_max) of the pixel centres (m)."""
        H, W = self.dem.shape
        return (self.north0 - (H - 1) * self.m_per_px, self.north0, self.east0, self.east0 + (W - 1) * self.m_per_px)

    def ned_to_pixel(self, n, e) -> np.ndarray:
        """Ground NED (north, east) -> fractional (row, col) (n, 2); no bounds check."""
        n = np.atleast_1d(np.asarray(n, dtype=np.float64))
        e = np.atleast_1d(np.asarray(e, dtype=np.float64))
        return np.stack([(self.north0 - n) / self.m_per_px, (e - self.east0) / self.m_per_px], axis=-1)

    def contains(self, rows, cols) -> np.ndarray:
        """True where fractional (rows, cols) lie inside the grid of pixel centres."""
        rows = np.asarray(rows, dtype=np.float64)
        cols = np.asarray(cols, dtype=np.float64)
        H, W = self.dem.shape
        return (rows >= 0) & (rows <= H - 1) & (cols >= 0) & (cols <= W - 1)

    def height_at(self, rows, cols) -> np.ndarray:
        """DEM height (m) at fractional pixels, bilinear; outside the map -> :class:`OffMapError`."""
        rows = np.atleast_1d(np.asarray(rows, dtype=np.float64))
        cols = np.atleast_1d(np.asarray(cols, dtype=np.float64))
        inside = self.contains(rows, cols)
        if not np.all(inside):
            k = int(np.argmin(inside))
            raise OffMapError(
                f"map pixel ({rows[k]:.2f}, {cols[k]:.2f}) is outside the {self.dem.shape[0]}x{self.dem.shape[1]} map"
            )
        return bilinear(self.dem, rows, cols)

    def pixel_to_ned(self, rows, cols) -> np.ndarray:
        """Map pixels -> NED points on the DEM surface (n, 3) (m)."""
        rows = np.atleast_1d(np.asarray(rows, dtype=np.float64))
        cols = np.atleast_1d(np.asarray(cols, dtype=np.float64))
        h = self.height_at(rows, cols)
        return np.stack([self.north0 - rows * self.m_per_px, self.east0 + cols * self.m_per_px, -h], axis=-1)

    def pixel_to_G(self, rows, cols) -> np.ndarray:
        """Landmark lookup: map pixels (fractional allowed) -> 3-D global points on the DEM (n, 3) (m)."""
        return self.local.from_ned(self.pixel_to_ned(rows, cols))

    def true_ned(self, rows, cols) -> np.ndarray:
        """The true ground points (NED, (n, 3) m) that the orthoimage shows at fractional pixels:
        for a product, where its errors put them (:meth:`sim.mapping.MapProduct.true_ned`); for the
        pristine map, the true surface below the pixel. Statistics only: a lander cannot know it."""
        rows = np.atleast_1d(np.asarray(rows, dtype=np.float64))
        cols = np.atleast_1d(np.asarray(cols, dtype=np.float64))
        return self._true_ned_ne(self.north0 - rows * self.m_per_px, self.east0 + cols * self.m_per_px)

    def _true_ned_ne(self, n, e) -> np.ndarray:
        if self.product is not None:
            return self.product.true_ned(n, e)
        return np.stack([n, e, -self.surface.height(n, e)], axis=-1)

    def true_G(self, rows, cols) -> np.ndarray:
        """:meth:`true_ned` in G (n, 3) (m)."""
        return self.local.from_ned(self.true_ned(rows, cols))

    def true_G_of(self, p_inG) -> np.ndarray:
        """The true points (n, 3) in G shown where the map puts landmarks ``p_inG`` (n, 3) (at
        their claimed north/east; for the pristine map, the true surface below them)."""
        ned = np.atleast_2d(self.local.to_ned(p_inG))
        return self.local.from_ned(self._true_ned_ne(ned[:, 0], ned[:, 1]))

    # -- what the map's specification says of its errors (a lander knows these) ------------------
    def landmark_errors_G(self, p_inG, dem_field: bool = True,
                          rect: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """The specification's error model at landmarks ``p_inG`` (K, 3) as this map gives them:
        ``(J (K, 3, 5), cov (K, 3, 3))`` in G: the Jacobian of the true point with respect to the
        registration block (:func:`sim.mapping.registration_jacobian_ned`) and each landmark's own
        error covariance (:func:`sim.mapping.landmark_covariance_ned`, m²), both with the slope of
        this map's DEM there; ``dem_field=False`` / ``rect=False`` leave the DEM's correlated
        relative error / the orthorectification displacement out of the covariance (for a
        filter that carries those fields itself). A pristine map has neither: ``(None, None)``."""
        if self.product is None:
            return None, None
        from .mapping import landmark_covariance_ned, registration_jacobian_ned

        p = np.atleast_2d(np.asarray(p_inG, dtype=np.float64))
        grad = self.slope_ne(p)
        ned = np.atleast_2d(self.local.to_ned(p))
        J = registration_jacobian_ned(ned[:, :2], grad, self.product.errors.center_ne)
        cov = landmark_covariance_ned(self.product.cfg, grad, np.hypot(ned[:, 0], ned[:, 1]), dem_field, rect)
        R = self.local.R_GtoN  # NED -> G is R^T
        return np.einsum("ji,kjl->kil", R, J), np.einsum("ji,kjl,lm->kim", R, cov, R)

    def slope_ne(self, p_inG) -> np.ndarray:
        """This map's DEM slope (∂h/∂north, ∂h/∂east) at the ground below ``p_inG`` (K, 3): (K, 2),
        central differences of the bilinear DEM one pixel either side."""
        rc = self.G_to_pixel(np.atleast_2d(np.asarray(p_inG, dtype=np.float64)))
        H, W = self.dem.shape
        r = np.clip(rc[:, 0], 1, H - 2)
        c = np.clip(rc[:, 1], 1, W - 2)
        m = self.m_per_px
        return np.stack([-(bilinear(self.dem, r + 1, c) - bilinear(self.dem, r - 1, c)) / (2 * m),
                         (bilinear(self.dem, r, c + 1) - bilinear(self.dem, r, c - 1)) / (2 * m)], axis=1)

    def G_to_pixel(self, p_inG) -> np.ndarray:
        """Global points (n, 3) -> fractional map (row, col) (n, 2) below them (the map is a vertical
        projection in the site frame: the height of the point does not matter)."""
        ned = np.atleast_2d(self.local.to_ned(p_inG))
        return self.ned_to_pixel(ned[:, 0], ned[:, 1])

    def height_above_terrain(self, p_inG) -> np.ndarray:
        """Height (m) of global points (n, 3) above the *true* terrain below them (the ``alt`` of
        the truth files); outside the footprint -> :class:`OffMapError`."""
        ned = np.atleast_2d(self.local.to_ned(p_inG))
        self._check_footprint(ned)
        return -ned[:, 2] - self.surface.height(ned[:, 0], ned[:, 1])

    def height_above_map(self, p_inG) -> np.ndarray:
        """Height (m) of global points above this map's DEM (what a map user can compute)."""
        rc = self.G_to_pixel(p_inG)
        ned = np.atleast_2d(self.local.to_ned(p_inG))
        return -ned[:, 2] - self.height_at(rc[:, 0], rc[:, 1])

    def _check_footprint(self, ned: np.ndarray) -> None:
        n_min, n_max, e_min, e_max = self.surface.extent
        out = (ned[:, 0] < n_min) | (ned[:, 0] > n_max) | (ned[:, 1] < e_min) | (ned[:, 1] > e_max)
        if np.any(out):
            k = int(np.argmax(out))
            raise OffMapError(
                f"point at north {ned[k, 0]:.1f} m, east {ned[k, 1]:.1f} m is outside the terrain footprint "
                f"(north {n_min:.0f}..{n_max:.0f}, east {e_min:.0f}..{e_max:.0f} m)"
            )

    # -- derived maps ----------------------------------------------------------------------------
    def map_at_resolution(self, m_per_px: float, center_G, size_px) -> "Map":
        """A map of the same world at ``m_per_px``, ``size_px`` pixels (int: square; or (rows, cols)),
        centred (to the nearest pixel of the aligned grid) below ``center_G`` (3,) in G."""
        ned = np.atleast_2d(self.local.to_ned(np.asarray(center_G, dtype=np.float64)))[0]
        return make_map(self.surface, self.local, self.shading, m_per_px, (ned[0], ned[1]), size_px, self.product)

    def decimated(self, factor: int) -> "Map":
        """This map with ``factor`` x ``factor`` pixel blocks averaged into one (a level of the map
        pyramid a lander stores for coarse matching): DEM and log-albedo block means, orthoimage
        block means rounded half up, pixel (0, 0) at the centre of the first block. Rows and
        columns that do not fill a block are dropped."""
        f = int(factor)
        if f < 1 or f != factor:
            raise SimError(f"map decimation factor must be a positive integer, got {factor!r}")
        H, W = (d // f for d in self.dem.shape)
        if H < 2 or W < 2:
            raise SimError(f"a {self.dem.shape[0]}x{self.dem.shape[1]} map decimated by {f} has no pixels left")

        def blocks(a):
            return a[:H * f, :W * f].reshape(H, f, W, f).astype(np.float64).sum(axis=(1, 3))

        ortho = ((blocks(self.ortho) + (f * f) // 2) // (f * f)).astype(np.uint8)
        half = 0.5 * (f - 1) * self.m_per_px
        return dataclasses.replace(self, dem=blocks(self.dem) / (f * f), ortho=ortho,
                                   log_albedo=(blocks(self.log_albedo) / (f * f)).astype(np.float32),
                                   m_per_px=self.m_per_px * f, north0=self.north0 - half, east0=self.east0 + half)

    def georeference(self) -> dict:
        """The georeference as plain values (for ``scenario.json``)."""
        H, W = self.dem.shape
        return {
            "m_per_px": self.m_per_px,
            "rows": H,
            "cols": W,
            "north0": self.north0,
            "east0": self.east0,
            "pixel_to_ned": "north = north0 - row * m_per_px, east = east0 + col * m_per_px, down = -dem[row, col]",
            "ned_to_G": "p_inG = p_origin_inG + R_GtoN^T p_inN",
            "p_origin_inG": self.local.p_origin_inG.tolist(),
            "R_GtoN": self.local.R_GtoN.tolist(),
            "site_lat_deg": self.local.lat_deg,
            "site_lon_deg": self.local.lon_deg,
            "sun_elevation_deg": self.shading.sun_elevation_deg,
            "sun_azimuth_deg": self.shading.sun_azimuth_deg,
            "ambient": self.shading.ambient,
            "exposure": self.shading.exposure,
        }


def make_map(surface: Surface, local: LocalFrame, shading: MapShading, m_per_px: float, center_ne,
             size_px, product=None) -> Map:
    """Sample ``surface`` into a :class:`Map` (see the module docstring for the band limit).

    Parameters
    ----------
    m_per_px : ground pixel size (m), > 0
    center_ne : (north, east) of the requested centre (m, site NED)
    size_px : int or (rows, cols)
    product : None (the pristine map) or a :class:`sim.mapping.MapProduct` whose DEM and
        orthoimage the map holds instead of the truth's

    Raises
    ------
    OffMapError if the map would leave the terrain footprint; SimError for bad sizes.
    """
    m = float(m_per_px)
    if not (math.isfinite(m) and m > 0):
        raise SimError(f"m_per_px must be positive, got {m_per_px!r}")
    if np.ndim(size_px) == 0:
        H = W = int(size_px)
    else:
        H, W = (int(s) for s in size_px)
    if H < 2 or W < 2:
        raise SimError(f"map size must be at least 2x2 pixels, got {H}x{W}")
    if H * W > _MAX_PIXELS:
        raise SimError(f"map of {H}x{W} pixels is too large (limit {_MAX_PIXELS} pixels)")
    cn, ce = float(center_ne[0]), float(center_ne[1])
    north0 = round((cn + 0.5 * (H - 1) * m) / m) * m
    east0 = round((ce - 0.5 * (W - 1) * m) / m) * m
    n_min, n_max, e_min, e_max = surface.extent
    tol = 1e-6 * m
    if north0 > n_max + tol or north0 - (H - 1) * m < n_min - tol or east0 < e_min - tol or east0 + (W - 1) * m > e_max + tol:
        raise OffMapError(
            f"a {H}x{W} map at {m} m/px centred at north {cn:.0f} m, east {ce:.0f} m leaves the terrain "
            f"footprint (north {n_min:.0f}..{n_max:.0f}, east {e_min:.0f}..{e_max:.0f} m)"
        )
    if product is None:
        dem, la = surface.sample(north0, east0, m, (H, W), 2.0 * m, 2.0 * m)
        ortho = shade_grid(dem, la, m, shading.sun, shading.ambient, shading.exposure)
    else:
        dem = product.dem(north0, east0, m, (H, W))
        ortho, la = product.ortho(north0, east0, m, (H, W), shading.sun, shading.ambient, shading.exposure)
    for a in (dem, la, ortho):
        a.setflags(write=False)
    return Map(dem=dem, ortho=ortho, log_albedo=la, m_per_px=m, north0=float(north0), east0=float(east0),
               local=local, surface=surface, shading=shading, product=product)


def footprint_map(surface: Surface, local: LocalFrame, shading: MapShading, m_per_px: float, product=None) -> Map:
    """The map of the whole footprint at ``m_per_px`` (the paper's 7x8 km at ~7 m/px)."""
    n_min, n_max, e_min, e_max = surface.extent
    H = int(math.floor((n_max - n_min) / m_per_px + 1e-9)) + 1
    W = int(math.floor((e_max - e_min) / m_per_px + 1e-9)) + 1
    # the aligned grid may not fit an odd extent symmetrically: shrink by one pixel where needed
    for _ in range(3):
        try:
            return make_map(surface, local, shading, m_per_px, (0.0, 0.0), (H, W), product)
        except OffMapError:
            H, W = H - 1, W - 1
    return make_map(surface, local, shading, m_per_px, (0.0, 0.0), (H, W), product)
