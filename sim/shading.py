"""The one albedo + shading model of the world, used by the orthoimage *and* the renderer.

    DN = 255 * exposure * albedo * (ambient + (1 - ambient) * max(0, n . s))

``albedo = exp(log_albedo)``, ``n`` the upward unit normal of the height field ``h(n, e)``
(``(-dh/dn, -dh/de, -1)`` normalized, in NED), ``s`` the unit vector toward the sun (NED):
``(cos el cos az, cos el sin az, -sin el)``, azimuth from north toward east. Lambertian. The
orthoimage has no cast shadows; the descent renderer adds them with ``camera.shadows``
(:func:`shade_lit`, :mod:`sim.sensor`: the direct term scaled by the lit fraction at the point).
The height gradient is taken by central differences of the raster being shaded
(``numpy.gradient``), for the map and for the renderer's rasters alike, so a template cut from a
rendered image and one cut from the orthoimage differ only by the sun and the sensor (and, when
switched on, the camera's effects), never by the model: the image matcher's correlation sees the
same surface.
"""

from __future__ import annotations

import math

import numpy as np

from .kernels import shade, shade_grid_kernel, shade_lit

__all__ = ["sun_vector", "shade", "shade_lit", "shade_grid", "shade_grid_float", "height_gradient"]


def sun_vector(elevation_deg: float, azimuth_deg: float) -> np.ndarray:
    """Unit vector toward the sun in NED (3,)."""
    el, az = math.radians(elevation_deg), math.radians(azimuth_deg)
    return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), -math.sin(el)])


def height_gradient(dem: np.ndarray, m_per_px: float) -> tuple[np.ndarray, np.ndarray]:
    """(dh/dn, dh/de) of a north-up raster (rows go south) by central differences (one-sided at
    the border), shapes of ``dem``."""
    d_row, d_col = np.gradient(np.asarray(dem, dtype=np.float64), m_per_px)
    return -d_row, d_col


def shade_grid_float(dem: np.ndarray, log_albedo: np.ndarray, m_per_px: float, sun: np.ndarray, ambient: float,
                     exposure: float) -> np.ndarray:
    """:func:`shade` per pixel of a raster, before rounding (float DN, not clipped), shape of ``dem``."""
    gn, ge = height_gradient(dem, m_per_px)
    return shade_grid_kernel(np.asarray(log_albedo, dtype=np.float64), gn, ge, np.asarray(sun, dtype=np.float64),
                       float(ambient), float(exposure))


def shade_grid(dem: np.ndarray, log_albedo: np.ndarray, m_per_px: float, sun: np.ndarray, ambient: float,
               exposure: float) -> np.ndarray:
    """The 8-bit orthoimage of a raster: :func:`shade` per pixel, rounded half up, clipped to 0..255."""
    dn = shade_grid_float(dem, log_albedo, m_per_px, sun, ambient, exposure)
    return np.clip(np.floor(dn + 0.5), 0, 255).astype(np.uint8)
