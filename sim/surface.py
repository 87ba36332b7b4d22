"""The true terrain: continuous height and albedo fields over the map footprint.

Height (m, ``-D`` in the site's NED frame):

    h(n, e) = bicubic(real DEM rescaled to the footprint)(n, e) + sum of seeded height octaves

Log-albedo (dimensionless, ``albedo = exp(.)``):

    la(n, e) = bicubic(real image + height coupling)(n, e) + sum of seeded albedo octaves

The real data ship inside installed packages (no download): the relief is matplotlib's sample DEM
``jacksboro_fault_dem.npz`` (344 x 403 posts of 3 arc-second SRTM over the Jacksboro fault,
Tennessee, 236-1076 m), lightly smoothed (its 1 m quantization would otherwise show as shading
ripples), rescaled to the footprint (7 km north-south x 8 km east-west by default: ~20 m per post)
and to a peak-to-peak relief of ``relief`` metres around the site elevation. The albedo's large
scales are scikit-image's ``moon()`` (a 512 x 512 photograph of the lunar surface) stretched over
the footprint, plus a coupling to height (``albedo_height_coupling``: negative makes the valley
floors brighter than the ridges, as bright alluvium and gypsum under darker rock and scrub).
Below those resolutions the seeded octaves of :mod:`sim.noise` add detail: height down to
``detail_min_spacing`` (4 m by default, so that a 1 m/px DEM represents the truth surface to
centimetres) and albedo: smooth mottling down to ``albedo_min_spacing`` and ground cover down to
``cover_min_spacing`` (3 cm: texture at the camera's ground resolution down to ~30 m altitude).

All functions of (n, e) here are numba kernels; :class:`Surface` holds their arrays. Outside the
footprint the real data are clamped at their edge (maps there are refused, see :mod:`sim.terrain`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .errors import UnknownNameError
from .kernels import heights_kernel, heights_kernel_serial, sample_grid_kernel
from .noise import Octaves, make_octaves, octave_table

__all__ = ["Surface", "build_surface", "sample_grid", "surface_height"]


@dataclasses.dataclass(frozen=True, eq=False)
class Surface:
    """Arrays of the true terrain fields (see the module docstring).

    Attributes
    ----------
    base_h : (Hb, Wb) float64 rescaled real heights (m); ``base_h_geo = [n0, e0, dn, de]``
    base_la : (Ha, Wa) float64 large-scale log-albedo; ``base_la_geo`` likewise
    height_octaves, albedo_octaves : :class:`sim.noise.Octaves`
    extent : (n_min, n_max, e_min, e_max) of the footprint (m, site NED)
    h_min, h_max : bounds of the true height (m; the detail's full amplitude included)
    """

    base_h: np.ndarray
    base_h_geo: np.ndarray
    base_la: np.ndarray
    base_la_geo: np.ndarray
    height_octaves: Octaves
    albedo_octaves: Octaves
    extent: tuple
    h_min: float
    h_max: float

    def height(self, n, e) -> np.ndarray:
        """True terrain height (m) at ground points (n, e) (site NED, m); any matching shapes."""
        n, e = np.broadcast_arrays(np.asarray(n, dtype=np.float64), np.asarray(e, dtype=np.float64))
        shape = n.shape
        kernel = heights_kernel if n.size > 2000 else heights_kernel_serial
        out = kernel(np.ascontiguousarray(n).ravel(), np.ascontiguousarray(e).ravel(), self.base_h,
                     self.base_h_geo, self.height_octaves.table, self.height_octaves.salt)
        return out.reshape(shape)

    def sample(self, n0: float, e0: float, res: float, shape: tuple, height_min_spacing: float,
               albedo_min_spacing: float) -> tuple[np.ndarray, np.ndarray]:
        """Heights (float64) and log-albedo (float32) on a north-up grid.

        Pixel (i, j) is at north ``n0 - i res``, east ``e0 + j res``. Octaves finer than the given
        spacings are left out (band limit of the raster).
        """
        H, W = int(shape[0]), int(shape[1])
        return sample_grid_kernel(float(n0), float(e0), float(res), H, W, self.base_h, self.base_h_geo,
                            self.height_octaves.table, self.height_octaves.salt, float(height_min_spacing),
                            self.base_la, self.base_la_geo, self.albedo_octaves.table, self.albedo_octaves.salt,
                            float(albedo_min_spacing))


def sample_grid(surface: Surface, n0, e0, res, shape, height_min_spacing, albedo_min_spacing):
    """Functional form of :meth:`Surface.sample`."""
    return surface.sample(n0, e0, res, shape, height_min_spacing, albedo_min_spacing)


def surface_height(surface: Surface, n, e) -> np.ndarray:
    """Functional form of :meth:`Surface.height`."""
    return surface.height(n, e)


def _gauss_smooth(a: np.ndarray, sigma: float) -> np.ndarray:
    from scipy.ndimage import gaussian_filter

    return gaussian_filter(a, sigma, mode="nearest")


def _load_relief(source: str, rng: np.random.Generator) -> np.ndarray:
    """Real (or, for ``"fractal"``, flat) relief normalized to zero mean and unit peak-to-peak."""
    if source == "jacksboro":
        from matplotlib import cbook

        with cbook.get_sample_data("jacksboro_fault_dem.npz") as d:
            z = np.asarray(d["elevation"], dtype=np.float64)
        z = _gauss_smooth(z, 0.7)  # removes the 1 m quantization steps of the int16 posts
    elif source == "fractal":
        z = np.zeros((344, 403))
    else:
        raise UnknownNameError(f"unknown dem_source {source!r} (known: jacksboro, fractal)")
    span = float(z.max() - z.min())
    z = z - z.mean()
    return z / span if span > 0 else z


def _load_albedo_image(source: str) -> np.ndarray:
    """Real image normalized to zero mean, unit standard deviation."""
    if source == "moon":
        import skimage.data

        img = skimage.data.moon().astype(np.float64)
    elif source == "gravel":
        import skimage.data

        img = skimage.data.gravel().astype(np.float64)
    elif source == "flat":
        return np.zeros((512, 512))
    else:
        raise UnknownNameError(f"unknown albedo_source {source!r} (known: moon, gravel, flat)")
    img = _gauss_smooth(img, 0.6)  # JPEG-like noise of the photograph would alias when magnified
    return (img - img.mean()) / img.std()


def _base_rasters(dem_source: str, albedo_source: str, rng: np.random.Generator):
    """The normalized real relief and albedo image and the relief at the albedo posts (the
    height coupling): ``(z, img, zr)``. They depend on the two source names only (and the
    libraries that load and smooth them), so they come from the disk cache of
    :mod:`sim.mapcache` when it has them: loading them costs ~1 s of imports and filtering."""

    def build():
        z = _load_relief(dem_source, rng)
        img = _load_albedo_image(albedo_source)
        # height coupling: sample the normalized relief at the albedo posts
        rr = np.linspace(0, z.shape[0] - 1, img.shape[0])
        cc = np.linspace(0, z.shape[1] - 1, img.shape[1])
        from scipy.ndimage import map_coordinates

        R, Cc = np.meshgrid(rr, cc, indexing="ij")
        return {"z": z, "img": img, "zr": map_coordinates(z, [R, Cc], order=1, mode="nearest")}, {}

    from importlib.metadata import version

    from .mapcache import cached_arrays

    libs = {n: version(n) for n in ("scipy", "matplotlib", "scikit-image")}
    arrays, _ = cached_arrays("surface-inputs", {"dem_source": dem_source, "albedo_source": albedo_source,
                                                  "libraries": libs}, ("z", "img", "zr"), build)
    return arrays["z"], arrays["img"], arrays["zr"]


def build_surface(terrain_cfg, site_elevation: float, rng: np.random.Generator) -> Surface:
    """The true terrain for a :class:`sim.config.TerrainConfig`, centred on the site.

    ``rng`` draws the octave tables (height first, then albedo): the seed fixes the detail.
    """
    c = terrain_cfg
    half_n, half_e = 0.5 * c.size_north, 0.5 * c.size_east
    z, img, zr = _base_rasters(c.dem_source, c.albedo_source, rng)
    base_h = site_elevation + c.relief * z
    Hb, Wb = base_h.shape
    bh_geo = np.array([half_n, -half_e, c.size_north / (Hb - 1), c.size_east / (Wb - 1)])
    Ha, Wa = img.shape
    la_geo = np.array([half_n, -half_e, c.size_north / (Ha - 1), c.size_east / (Wa - 1)])
    zstd = float(z.std()) or 1.0
    base_la = (np.log(c.albedo_mean) + c.albedo_contrast * img + c.albedo_height_coupling * zr / zstd)
    hoct = octave_table(rng, make_octaves(rng, c.detail_max_spacing, c.detail_min_spacing, c.detail_amplitude,
                                          c.detail_hurst))
    aoct = octave_table(
        rng,
        make_octaves(rng, c.albedo_max_spacing, c.albedo_min_spacing, c.albedo_detail_amplitude,
                     c.albedo_detail_hurst),
        make_octaves(rng, c.cover_max_spacing, c.cover_min_spacing, c.cover_amplitude, c.cover_hurst, kind=1),
    )
    for a in (base_h, bh_geo, base_la, la_geo):
        a.setflags(write=False)
    # Catmull-Rom overshoots by at most 12.5% of a neighbouring step; 0.25 * relief is safe
    amp = float(np.sum(hoct.amplitudes))
    h_min = float(base_h.min()) - 0.25 * c.relief * 0.5 - amp
    h_max = float(base_h.max()) + 0.25 * c.relief * 0.5 + amp
    return Surface(base_h=np.ascontiguousarray(base_h), base_h_geo=bh_geo, base_la=np.ascontiguousarray(base_la),
                   base_la_geo=la_geo, height_octaves=hoct, albedo_octaves=aoct,
                   extent=(-half_n, half_n, -half_e, half_e), h_min=h_min, h_max=h_max)
