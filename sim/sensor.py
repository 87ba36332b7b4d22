"""The descent camera's effects between the ray caster and the 8-bit image.

The ray caster (:mod:`sim.render`) gives the noise-free brightness of every pixel at the
mid-exposure pose, in DN (float, not clipped; the model of :mod:`sim.shading` at the configured
gain ``camera.exposure``). This module turns it into the image a real descent camera returns, in
the order light meets it:

1. **Cast shadows** (:func:`shadow_lit`; used *inside* the ray caster): a shadow depth grid per
   render raster and sun, from one O(posts) sweep toward the sun
   (:func:`sim.kernels.shadow_depth_kernel`), looked up bilinearly at the ray's hit, so a frame
   pays one bilinear lookup per pixel. A finer raster inherits the enclosing raster's shadows at
   its sun-side border (hills outside a small raster still cast into it).
2. **Auto-exposure** (:func:`auto_exposure`): the exposure time that brings the mean noise-free
   level of the map pixels to the target, within the shutter's range; the brightness scales
   with it. The camera meters the frame it exposes (an ideal, converged loop: at 30 Hz the scene
   changes by far less between frames than a real loop's one-frame lag matters).
3. **Motion blur** (:func:`motion_blur`): the image integrated over the exposure time along the
   trajectory's pose (a box shutter): the mid-exposure image resampled at each sub-exposure pose,
   with the exact rotation and the translation on the ground plane below, one sample per pixel
   of image motion (at least two).
4. **Optics PSF** (:func:`gaussian_psf`): a separable Gaussian of ``psf_sigma_px``.
5. **Sensor** (:func:`sensor`): PRNU (fixed pattern, seeded once per camera), then either
   today's additive noise in DN or electrons (255 DN = full well; Poisson shot noise, read
   noise, full-well clipping), rounded half up to uint8.

Every step is off by default (:class:`sim.config.CameraConfig`) and, when off, does not touch the
values: the default image is today's bit for bit. The numba kernels are in :mod:`sim.kernels`;
the two standard image operations (bilinear remap, separable filter) are OpenCV's.
"""

from __future__ import annotations

import math

import numpy as np

import cv2

from .kernels import blur_maps_kernel, prnu_kernel, sensor_kernel, shadow_depth_kernel

__all__ = ["shadow_depth", "shadow_lit", "auto_exposure", "motion_blur", "gaussian_psf", "sensor", "prnu_map",
           "blur_sample_count", "SHADOW_TOL"]

SHADOW_TOL = 0.02
"""A post is shadowed where its depth below the shadow surface exceeds ``SHADOW_TOL * res`` (m):
the linear interpolation of the sweep must not shadow a lit convex slope."""


def shadow_depth(dem: np.ndarray, geo, sun: np.ndarray, outer: np.ndarray | None = None) -> np.ndarray:
    """Depth (m) of each post of a north-up raster below the terrain's shadow surface, (H, W)
    float32, >= 0 (0: lit by the sun unless the surface faces away from it).

    dem : (H, W) heights (m), rows going south; geo : ``[n0, e0, res, outer_n0, outer_e0,
    outer_res]`` (m; the last three only with ``outer``); sun : (3,) unit vector toward the sun in
    NED; outer : the enclosing raster's depth grid or None.
    """
    sun = np.asarray(sun, dtype=np.float64)
    horiz = math.hypot(sun[0], sun[1])
    H, W = dem.shape
    if horiz < 1e-9:  # the sun at the zenith casts no shadow
        return np.zeros((H, W), dtype=np.float32)
    tan_el = -sun[2] / horiz
    # toward the sun in raster units: north is -row, east is +col
    dr, dc = -sun[0] / horiz, sun[1] / horiz
    m = max(abs(dr), abs(dc))
    depth = np.empty((H, W), dtype=np.float64)
    g = np.zeros(6)
    g[:len(geo)] = np.asarray(geo, dtype=np.float64)
    has = outer is not None
    o = np.ascontiguousarray(outer, dtype=np.float32) if has else np.zeros((2, 2), dtype=np.float32)
    shadow_depth_kernel(np.ascontiguousarray(dem, dtype=np.float32), g, dr / m, dc / m, tan_el, o, has, depth)
    return depth.astype(np.float32)


def shadow_lit(depth: np.ndarray, res: float) -> np.ndarray:
    """Lit fraction per post (H, W) uint8 in 1/255: 255 where the depth is within
    ``SHADOW_TOL * res``, else 0 (the ray caster interpolates it bilinearly: a one-post penumbra;
    one byte a post keeps the lookup's memory traffic a quarter of a float grid's)."""
    return np.where(depth <= SHADOW_TOL * res, np.uint8(255), np.uint8(0))


def auto_exposure(dn: np.ndarray, offmap: np.ndarray, cfg, rowsum: np.ndarray | None = None) -> tuple[float, float]:
    """``(exposure_time, scale)``: the exposure time (s) that brings the mean noise-free DN of the
    on-map pixels of ``dn`` (taken at ``cfg.exposure_time``) to ``cfg.auto_exposure_target_dn``,
    clipped to [``exposure_time_min``, ``exposure_time_max``], and the brightness scale it gives.
    The mean is of the unclipped signal (the camera's metering sees the linear signal);
    ``rowsum`` (H, >= 2): the ray caster's per-row sums and counts of it, if at hand."""
    if rowsum is not None:
        tot = rowsum[:, :2].sum(axis=0)
        mean = float(tot[0] / tot[1]) if tot[1] > 0 else 0.0
    else:
        on = offmap == 0
        mean = float(dn[on].mean()) if on.any() else 0.0
    t = float(cfg.exposure_time)
    if mean > 0.0:
        t = t * float(cfg.auto_exposure_target_dn) / mean
    t = min(max(t, float(cfg.exposure_time_min)), float(cfg.exposure_time_max))
    return t, t / float(cfg.exposure_time)


def blur_sample_count(motion_px: float, max_samples: int) -> int:
    """Sub-exposure poses for an image motion of ``motion_px`` (px over the exposure): one per
    pixel of motion, at least 2, at most ``max_samples``. The K samples sit at the centres of K
    equal parts of the exposure, ``motion_px / K <= 1`` px apart: bilinear samples at most one
    pixel apart along a line sum to (nearly) a box, their tents overlapping without gaps."""
    return int(min(max(math.ceil(motion_px - 1e-9), 2), max_samples))


def motion_blur(src: np.ndarray, cam, R_GtoC0, p_CinG0, R_GtoC_k, p_CinG_k, n_inC0, d_plane: float,
                rays: np.ndarray | None = None) -> np.ndarray:
    """The exposure-integrated image (H, W) float32 of the mid-exposure image ``src``.

    cam : the true :class:`sim.camera.Camera` (its lens too); ``R_GtoC0`` (3, 3), ``p_CinG0``
    (3,) m: the mid-exposure pose; ``R_GtoC_k`` (K, 3, 3), ``p_CinG_k`` (K, 3): the sub-exposure
    poses at equal time steps over the exposure; ``n_inC0`` (3,): unit normal of the ground plane
    in C0 pointing away from the camera, ``d_plane`` (m): the plane's distance from the camera;
    rays : the camera's :meth:`~sim.camera.Camera.ray_table` when it has distortion.
    """
    R0 = np.asarray(R_GtoC0, dtype=np.float64)
    Rk = np.asarray(R_GtoC_k, dtype=np.float64)
    n = np.asarray(n_inC0, dtype=np.float64)
    # M_k = R_GtoC0 R_GtoCk^T rotates camera-k vectors into C0; c_k = R_GtoC0 (p_Ck - p_C0) is
    # camera k's centre in C0. The ray a = M_k r from c_k meets the plane n.P = d at
    # P = c_k + a (d - n.c_k) / (n.a), proportional to ((d - n.c_k) I + c_k n^T) a: one 3x3
    # matrix G_k = ((d - n.c_k) I + c_k n^T) M_k per sub-exposure pose (positive scale kept, so
    # the sign of G r's third component still tells front from back).
    M = np.einsum("ij,kmj->kim", R0, Rk)
    c = (np.asarray(p_CinG_k, dtype=np.float64) - np.asarray(p_CinG0, dtype=np.float64)) @ R0.T
    G = np.empty_like(M)
    for k in range(len(M)):
        G[k] = ((float(d_plane) - float(n @ c[k])) * np.eye(3) + np.outer(c[k], n)) @ M[k]
    K = len(G)
    H, W = src.shape
    mapx = np.empty((K, H, W), dtype=np.float32)
    mapy = np.empty((K, H, W), dtype=np.float32)
    use_rays = rays is not None
    blur_maps_kernel(mapx, mapy, np.ascontiguousarray(G), cam.fx, cam.fy, cam.cx, cam.cy,
                     rays if use_rays else np.zeros((1, 1, 2), np.float32), use_rays, np.asarray(cam.dist, dtype=np.float64),
                     bool(cam.distorted))
    # the gather is OpenCV's bilinear remap (SIMD; 1/32-px interpolation steps, far below what a
    # blur of >= 2 samples resolves); float32 holds DN to 1e-5
    img = np.ascontiguousarray(src, dtype=np.float32)
    acc = cv2.remap(img, mapx[0], mapy[0], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    for k in range(1, K):
        acc += cv2.remap(img, mapx[k], mapy[k], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    acc *= np.float32(1.0 / K)
    return acc


def gaussian_psf(img: np.ndarray, sigma_px: float) -> np.ndarray:
    """``img`` (H, W) convolved with a normalized Gaussian of ``sigma_px`` (px), radius
    ``ceil(4 sigma)``, border repeated; float32 (H, W) (DN to 1e-5: far below the noise)."""
    w = psf_weights(sigma_px).astype(np.float32)
    # OpenCV's separable filter: SIMD, ~5x a plain numba loop (a standard operation, nothing to model)
    return cv2.sepFilter2D(np.ascontiguousarray(img, dtype=np.float32), cv2.CV_32F, w, w,
                           borderType=cv2.BORDER_REPLICATE)


def prnu_map(shape, prnu: float, prnu_seed) -> np.ndarray:
    """The camera's PRNU gain map (H, W) float32, ``1 + prnu g`` (:func:`sim.kernels.prnu_kernel`):
    a function of the seed and the pixel, the same in every frame."""
    out = np.empty(shape, dtype=np.float32)
    prnu_kernel(out, float(prnu), np.uint64(prnu_seed))
    return out


def psf_weights(sigma_px: float) -> np.ndarray:
    """Normalized 1-D Gaussian taps (2R + 1,) of ``sigma_px`` (px), R = ceil(4 sigma)."""
    R = int(math.ceil(4.0 * sigma_px))
    k = np.arange(-R, R + 1, dtype=np.float64)
    w = np.exp(-0.5 * (k / sigma_px) ** 2)
    return w / w.sum()


def sensor(dn: np.ndarray, offmap: np.ndarray, cfg, noise_seed: np.uint64, add_noise: bool,
           prnu_seed: np.uint64, prnu: np.ndarray | None = None, psf: bool = False) -> np.ndarray:
    """The 8-bit image (H, W) uint8 of the noise-free DN ``dn`` (:func:`sim.kernels.sensor_kernel`)
    under the sensor of ``cfg`` (a :class:`sim.config.CameraConfig`); ``prnu``: the camera's
    :func:`prnu_map` if already made (else made from ``prnu_seed`` when ``cfg.prnu > 0``).
    ``psf``: apply the optics PSF of ``cfg.psf_sigma_px`` (:func:`gaussian_psf`) first."""
    img = np.empty(dn.shape, dtype=np.uint8)
    electrons = cfg.sensor_model == "electrons"
    gain = float(cfg.full_well_e) / 255.0  # e- per DN: the ADC's 255 DN span the full well
    use_prnu = float(cfg.prnu) > 0.0
    if use_prnu and prnu is None:
        prnu = prnu_map(dn.shape, cfg.prnu, prnu_seed)
    # float64 (the ray caster's) or float32 (after blur or PSF) as it comes: no conversion pass
    src = dn if dn.dtype in (np.float32, np.float64) and dn.flags.c_contiguous else np.ascontiguousarray(dn, np.float64)
    if psf and float(cfg.psf_sigma_px) > 0.0:
        src = gaussian_psf(src, float(cfg.psf_sigma_px))
    sensor_kernel(img, src, offmap, np.uint8(cfg.offmap_fill), bool(add_noise),
                  np.uint64(noise_seed), float(cfg.read_noise) ** 2, float(cfg.shot_noise), electrons, gain,
                  float(cfg.full_well_e), float(cfg.read_noise_e), prnu if use_prnu else np.ones((1, 1), np.float32),
                  use_prnu)
    return img
