"""Rendering 8-bit descent images by ray casting onto the terrain.

For every pixel the ray from the camera centre through the pixel centre is intersected with the
bilinear height field of a *render raster* (a band-limited sample of the true surface, see
below): conservative marching from the top of the height slab (steps that cannot pass the first
intersection, since the raster's slope is bounded), then safeguarded Newton steps to 1e-4 m. The
hit is shaded with the world's one model (:mod:`sim.shading`: the orthoimage's model, under the
descent's own sun), with the albedo of the raster plus the procedural albedo octaves finer than
the raster, each faded by the pixel's ground footprint (:mod:`sim.noise`): texture at the
camera's resolution down to ~50 m altitude, the same in every frame because it is a function of
ground position. Then sensor noise of variance ``read_noise^2 + shot_noise * DN`` per pixel from a counter-based
generator (a hash of the seed and the pixel index: reproducible and independent of the thread
schedule; approximately normal, the sum of four uniforms), and rounding half up to uint8.
Pixels whose ray leaves the raster or the horizon get ``offmap_fill`` and are counted.

The camera's effects (:mod:`sim.sensor`, each switched by one :class:`sim.config.CameraConfig`
field, all off by default): cast shadows (a shadow grid per raster and sun, looked up at the
hit), lens distortion (the rays of the true lens's pixels), auto-exposure, motion blur over the
exposure (given the pose over time: :meth:`sim.World.render` passes the trajectory's), the optics
PSF, and the electron sensor with PRNU.

Render rasters. A coarse raster covers the whole footprint (4 m by default), a fine one (1 m) the
square around the fine map, and a touchdown one (0.25 m) the square around the touchdown point
where the last ~250 m of the descent look. A frame uses the finest raster that holds its whole
footprint (so the low frames evaluate fewer octaves per pixel); the marching starts at the highest raster height inside
the frame's view (block maxima), not at the raster's maximum. A raster of spacing ``m`` holds the height octaves down to
a lattice spacing of ``2m`` and the albedo octaves down to a band of ``4m``; the renderer adds
the finer albedo octaves per pixel.

The kernels are :func:`sim.kernels.render_kernel` (numba, ``cache=True``, parallel over rows) and
those of :mod:`sim.sensor`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .camera import Camera
from .errors import OffMapError
from .frames import LocalFrame
from . import sensor as SN
from .kernels import octave_consts, render_kernel, shadow_lit_blocks_kernel
from .shading import height_gradient, sun_vector
from .surface import Surface

__all__ = ["RenderLevel", "RenderInfo", "build_level", "render_pose", "RayCaster"]


@dataclasses.dataclass(frozen=True, eq=False)
class RenderLevel:
    """A render raster: float32 height, gradient and log-albedo grids with their georeference."""

    dem: np.ndarray
    gn: np.ndarray
    ge: np.ndarray
    la: np.ndarray
    north0: float
    east0: float
    res: float
    h_min: float
    h_max: float
    slope: float
    albedo_band: float
    block: int
    block_max: np.ndarray
    block_min: np.ndarray

    @property
    def extent_ned(self) -> tuple[float, float, float, float]:
        H, W = self.dem.shape
        return (self.north0 - (H - 1) * self.res, self.north0, self.east0, self.east0 + (W - 1) * self.res)

    def slab(self, n_lo: float, n_hi: float, e_lo: float, e_hi: float) -> tuple[float, float]:
        """(min, max) height of the raster over a ground box (m), from the block extrema."""
        B = self.block
        H, W = self.dem.shape
        r0 = int(np.clip(np.floor((self.north0 - n_hi) / self.res), 0, H - 1)) // B
        r1 = int(np.clip(np.ceil((self.north0 - n_lo) / self.res), 0, H - 1)) // B
        c0 = int(np.clip(np.floor((e_lo - self.east0) / self.res), 0, W - 1)) // B
        c1 = int(np.clip(np.ceil((e_hi - self.east0) / self.res), 0, W - 1)) // B
        return (float(self.block_min[r0:r1 + 1, c0:c1 + 1].min()), float(self.block_max[r0:r1 + 1, c0:c1 + 1].max()))

    def contains(self, n, e, margin: float = 0.0) -> np.ndarray:
        n_min, n_max, e_min, e_max = self.extent_ned
        n = np.asarray(n)
        e = np.asarray(e)
        return (n >= n_min + margin) & (n <= n_max - margin) & (e >= e_min + margin) & (e <= e_max - margin)


def build_level(surface: Surface, res: float, center_ne=(0.0, 0.0), size: float | None = None) -> RenderLevel:
    """Sample a render raster of spacing ``res`` (m): the whole footprint (``size=None``) or a
    square of side ``size`` (m) around ``center_ne``, clipped to the footprint; grid aligned to
    multiples of ``res``."""
    n_min, n_max, e_min, e_max = surface.extent
    if size is None:
        lo_n, hi_n, lo_e, hi_e = n_min, n_max, e_min, e_max
    else:
        half = 0.5 * size
        lo_n, hi_n = max(n_min, center_ne[0] - half), min(n_max, center_ne[0] + half)
        lo_e, hi_e = max(e_min, center_ne[1] - half), min(e_max, center_ne[1] + half)
    north0 = math.floor(hi_n / res + 1e-9) * res
    east0 = math.ceil(lo_e / res - 1e-9) * res
    H = int(math.floor((north0 - lo_n) / res + 1e-9)) + 1
    W = int(math.floor((hi_e - east0) / res + 1e-9)) + 1
    dem, la = surface.sample(north0, east0, res, (H, W), 2.0 * res, 4.0 * res)
    gn, ge = height_gradient(dem, res)
    # slope bound of the bilinear interpolant, cell by cell: |grad| <= sqrt(max|d_row|^2 + max|d_col|^2)
    drow = np.abs(np.diff(dem, axis=0))
    dcol = np.abs(np.diff(dem, axis=1))
    mr = np.maximum(drow[:, :-1], drow[:, 1:])
    mc = np.maximum(dcol[:-1, :], dcol[1:, :])
    slope = float(np.sqrt(mr**2 + mc**2).max() / res) * 1.001 + 1e-6
    f32 = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731 - halves memory traffic
    dem32 = f32(dem)
    # block extrema (blocks overlap their neighbours by one post: a cell never straddles blocks)
    B = 32
    nb_r, nb_c = -(-H // B), -(-W // B)
    bmax = np.empty((nb_r, nb_c))
    bmin = np.empty((nb_r, nb_c))
    for i in range(nb_r):
        for j in range(nb_c):
            blk = dem32[i * B:(i + 1) * B + 1, j * B:(j + 1) * B + 1]
            bmax[i, j] = blk.max()
            bmin[i, j] = blk.min()
    return RenderLevel(dem=dem32, gn=f32(gn), ge=f32(ge), la=f32(la), north0=float(north0), east0=float(east0),
                       res=float(res), h_min=float(dem32.min()), h_max=float(dem32.max()), slope=slope,
                       albedo_band=4.0 * res, block=B, block_max=bmax, block_min=bmin)


@dataclasses.dataclass(frozen=True)
class RenderInfo:
    """What a render did: ``offmap_pixels`` (count of pixels filled with ``offmap_fill``),
    the raster used (``level_m_per_px``), the camera's height above the terrain below (``alt``, m)
    and the ground size of a nadir pixel (``gsd``, m); the camera effects: on-map pixels in a cast
    shadow (``shadowed_pixels``), the exposure time used (``exposure_time``, s), the motion-blur
    sub-exposure poses (``blur_samples``, 1: no blur) and the largest image motion over the
    exposure (``blur_px``, px)."""

    offmap_pixels: int
    offmap_fill: int
    level_m_per_px: float
    alt: float
    gsd: float
    seed: int | None
    shadowed_pixels: int = 0
    exposure_time: float = float("nan")
    blur_samples: int = 1
    blur_px: float = 0.0


class RayCaster:
    """Renders camera poses over a surface with the render rasters (built lazily, then cached)."""

    LEVELS = ("touchdown", "fine", "coarse")  # finest first

    def __init__(self, surface: Surface, local: LocalFrame, camera: Camera, terrain_cfg, camera_cfg,
                 fine_center_ne=(0.0, 0.0), touchdown_ne=(0.0, 0.0), prnu_seed: int = 0):
        self.prnu_seed = np.uint64(int(prnu_seed) % (2**64))
        self._shadows: dict = {}
        self._tables: dict = {}  # per-raster tables of the ray caster (octave constants)
        self._rays = None
        self._prnu = None
        self.surface = surface
        self.local = local
        self.camera = camera
        self.tcfg = terrain_cfg
        self.ccfg = camera_cfg
        self.fine_center_ne = tuple(float(x) for x in fine_center_ne)
        self.touchdown_ne = tuple(float(x) for x in touchdown_ne)
        self._levels: dict[str, RenderLevel] = {}

    def _spec(self, which: str):
        c = self.tcfg
        if which == "coarse":
            return c.render_coarse_m_per_px, (0.0, 0.0), None
        if which == "fine":
            return c.render_fine_m_per_px, self.fine_center_ne, c.render_fine_size
        if which == "touchdown":
            return c.render_touchdown_m_per_px, self.touchdown_ne, c.render_touchdown_size
        raise ValueError(f"unknown render level {which!r} (known: {', '.join(self.LEVELS)})")

    def level(self, which: str) -> RenderLevel:
        """The ``"coarse"``, ``"fine"`` or ``"touchdown"`` raster (built on first use)."""
        if which not in self._levels:
            res, center, size = self._spec(which)
            self._levels[which] = build_level(self.surface, res, center, size)
        return self._levels[which]

    def _octave_consts(self, lv: RenderLevel):
        """The albedo octaves finer than the raster's band with their constants
        (:func:`sim.kernels.octave_consts`), once per raster."""
        key = ("octaves", self._name_of(lv))
        if key not in self._tables:
            atab = self.surface.albedo_octaves
            self._tables[key] = octave_consts(atab.table, atab.salt, lv.albedo_band)
        return self._tables[key]

    def _name_of(self, lv: RenderLevel) -> str:
        return next(k for k, v in self._levels.items() if v is lv)

    def shadow_grid(self, which: str, sun: np.ndarray) -> np.ndarray:
        """Lit fraction (H, W) uint8 in 1/255 of raster ``which`` under ``sun`` (NED unit vector), from
        :func:`sim.sensor.shadow_depth` (cached per raster and sun). The fine and touchdown
        rasters take the coarse raster's shadows at their borders."""
        key = (which, tuple(float(v) for v in sun))
        if key not in self._shadows:
            lv = self.level(which)
            outer, geo = None, [lv.north0, lv.east0, lv.res]
            if which != "coarse":
                co = self.level("coarse")
                outer = self._shadow_depth("coarse", sun)
                geo += [co.north0, co.east0, co.res]
            if which == "coarse":
                depth = self._shadow_depth("coarse", sun)
            else:
                # a finer raster's depth is needed only for its lit grid: not kept (tens of MB)
                depth = SN.shadow_depth(lv.dem, geo, sun, outer)
            self._shadows[key] = SN.shadow_lit(depth, lv.res)
        return self._shadows[key]

    SHADOW_BLOCK = 16  # posts a side of the lit grid's blocks (sim.kernels.shadow_lit_blocks_kernel)

    def _shadow_blocks(self, which: str, sun: np.ndarray) -> np.ndarray:
        """The blocks of :meth:`shadow_grid` lit throughout (uint8 flags), cached beside it."""
        key = ("blocks", which, tuple(float(v) for v in sun))
        if key not in self._shadows:
            self._shadows[key] = shadow_lit_blocks_kernel(self.shadow_grid(which, sun), self.SHADOW_BLOCK)
        return self._shadows[key]

    def _shadow_depth(self, which, sun):
        # the coarse raster's depth, kept: the finer rasters take their borders from it
        key = ("depth", which, tuple(float(v) for v in sun))
        if key not in self._shadows:
            lv = self.level(which)
            self._shadows[key] = SN.shadow_depth(lv.dem, [lv.north0, lv.east0, lv.res], sun)
        return self._shadows[key]

    @property
    def rays(self) -> np.ndarray | None:
        """The true lens's undistorted rays per pixel (:meth:`Camera.ray_table`), None for a pinhole."""
        if self._rays is None and self.camera.distorted:
            # float32: 3e-5 px of precision, half the memory traffic of the per-pixel lookup
            self._rays = np.ascontiguousarray(self.camera.ray_table(), dtype=np.float32)
        return self._rays

    def _fixed_rays(self, which: str) -> np.ndarray:
        """The rays (n, 3) of the pixels the frame's bookkeeping looks at, once per camera (through
        the lens's inverse, Newton's method, when it has distortion): ``"footprint"`` the four
        corners and the centre, ``"motion"`` the corners and the edge centres."""
        key = ("rays", which)
        if key not in self._tables:
            cam = self.camera
            w1, h1 = cam.width - 1.0, cam.height - 1.0
            if which == "footprint":
                xs = np.array([0.0, w1, 0.0, w1, 0.5 * (cam.width - 1)])
                ys = np.array([0.0, 0.0, h1, h1, 0.5 * (cam.height - 1)])
            else:
                xs = np.array([0.0, w1, 0.0, w1, 0.5 * (cam.width - 1), 0.0, w1, 0.5 * (cam.width - 1)])
                ys = np.array([0.0, 0.0, h1, h1, 0.0, 0.5 * (cam.height - 1), 0.5 * (cam.height - 1), h1])
            r = cam.pixel_to_ray(xs, ys)
            r.setflags(write=False)
            self._tables[key] = r
        return self._tables[key]

    def _level_box(self, which: str) -> tuple[float, float, float, float]:
        # the level's extent without building it (for choosing)
        res, center, size = self._spec(which)
        n_min, n_max, e_min, e_max = self.surface.extent
        if size is None:
            return n_min, n_max, e_min, e_max
        h = 0.5 * size
        return (max(n_min, center[0] - h), min(n_max, center[0] + h), max(e_min, center[1] - h),
                min(e_max, center[1] + h))

    def _footprint(self, R_CtoN: np.ndarray, o: np.ndarray, h_ref: float) -> np.ndarray:
        # ground points of the four corner rays and the centre ray on the plane at height h_ref
        d = self._fixed_rays("footprint") @ R_CtoN.T
        if np.any(d[:, 2] <= 1e-3):
            return None
        s = np.maximum((-o[2] - h_ref) / d[:, 2], 0.0)
        return o[None, :2] + s[:, None] * d[:, :2]

    def _slab_top(self, lv: RenderLevel, R_CtoN: np.ndarray, o: np.ndarray) -> float:
        """Highest raster height the frame can see: the rays of the image rectangle between the
        planes at the raster's min and max heights project inside the hull of the corner points
        on those planes; the block maxima over that box bound the heights there."""
        lo = self._footprint(R_CtoN, o, lv.h_min)
        hi = self._footprint(R_CtoN, o, lv.h_max)
        if lo is None or hi is None:
            return lv.h_max
        pts = np.vstack([lo, hi])
        _, top = lv.slab(pts[:, 0].min(), pts[:, 0].max(), pts[:, 1].min(), pts[:, 1].max())
        return top

    def choose_level(self, R_CtoN: np.ndarray, o: np.ndarray, h_ref: float) -> RenderLevel:
        """The finest raster that holds the frame's whole footprint (corners on the plane at
        ``h_ref``, with a margin for relief)."""
        fp = self._footprint(R_CtoN, o, h_ref)
        if fp is not None:
            span = np.max(np.abs(fp - fp[4]))
            for which in self.LEVELS[:-1]:
                n_lo, n_hi, e_lo, e_hi = self._level_box(which)
                margin = 0.05 * span + 4.0 * self._spec(which)[0]
                if np.all((fp[:, 0] >= n_lo + margin) & (fp[:, 0] <= n_hi - margin)
                          & (fp[:, 1] >= e_lo + margin) & (fp[:, 1] <= e_hi - margin)):
                    return self.level(which)
        return self.level("coarse")

    def render(self, R_GtoC, p_CinG, seed: int | None, noise: bool = True, sun_elevation_deg: float | None = None,
               sun_azimuth_deg: float | None = None, level: str | None = None, motion=None) -> tuple[np.ndarray, RenderInfo]:
        """Render the camera pose ``(R_GtoC, p_CinG)``; see :func:`render_pose`.

        ``noise=False`` drops the temporal noise (shot and read noise); the PRNU pattern
        (``camera.prnu``), a property of the camera, stays.

        motion : with ``camera.motion_blur``, a callable ``motion(exposure_time, K) -> (R_GtoC_k
            (K, 3, 3), p_CinG_k (K, 3))`` giving the camera pose at K equal steps over an exposure
            centred on this pose (:meth:`sim.World.render` passes the trajectory's); None: no blur.
        """
        cam, cc = self.camera, self.ccfg
        R_CtoN = self.local.R_GtoN @ np.asarray(R_GtoC, dtype=np.float64).T
        o = self.local.to_ned(np.asarray(p_CinG, dtype=np.float64))
        n_min, n_max, e_min, e_max = self.surface.extent
        if not (n_min <= o[0] <= n_max and e_min <= o[1] <= e_max):
            raise OffMapError(f"the camera at north {o[0]:.0f} m, east {o[1]:.0f} m is not above the map")
        h_below = float(self.surface.height(o[0], o[1]))
        alt = -o[2] - h_below
        if alt <= 0.0:
            raise OffMapError(f"the camera is {-alt:.2f} m below the terrain")
        if R_CtoN[2, 2] <= 0.0:
            raise OffMapError("the camera looks above the horizon")
        lv = self.choose_level(R_CtoN, o, h_below) if level is None else self.level(level)
        sun = sun_vector(cc.sun_elevation_deg if sun_elevation_deg is None else sun_elevation_deg,
                         cc.sun_azimuth_deg if sun_azimuth_deg is None else sun_azimuth_deg)
        dn = np.empty((cam.height, cam.width), dtype=np.float64)
        off = np.empty((cam.height, cam.width), dtype=np.uint8)
        lit = np.empty((cam.height, cam.width), dtype=np.float32)
        rowsum = np.empty((cam.height, 3), dtype=np.float64)
        h_top = self._slab_top(lv, R_CtoN, o)
        noise_seed = np.uint64(0 if seed is None else int(seed) % (2**64))
        rays = self.rays
        if cc.shadows:
            shadow = self.shadow_grid(self._name_of(lv), sun)
            blocks = self._shadow_blocks(self._name_of(lv), sun)
        else:
            shadow = np.full((2, 2), 255, dtype=np.uint8)
            blocks = np.ones((1, 1), dtype=np.uint8)
        render_kernel(dn, off, lit, rowsum, np.ascontiguousarray(R_CtoN), np.ascontiguousarray(o), cam.fx, cam.fy, cam.cx,
                      cam.cy, rays if rays is not None else np.zeros((1, 1, 2), np.float32), rays is not None,
                      lv.dem, lv.gn, lv.ge, lv.la, lv.north0, lv.east0, lv.res, h_top, lv.slope,
                      *self._octave_consts(lv), sun, float(self.tcfg.ambient), float(cc.exposure),
                      0.5 * (cam.fx + cam.fy), 1e-4, shadow, bool(cc.shadows), blocks, self.SHADOW_BLOCK)
        n_off = int(off.sum())
        if n_off == off.size:
            raise OffMapError("no pixel of the image sees the map")
        t_exp = float(cc.exposure_time)
        if cc.auto_exposure:
            t_exp, scale = SN.auto_exposure(dn, off, cc, rowsum)
            dn *= scale
        blur_k, blur_px = 1, 0.0
        if cc.motion_blur and motion is not None:
            n_inC0 = R_CtoN[2, :].copy()  # NED down in C0: the ground plane's normal, away from the camera
            R2, p2 = motion(t_exp, 2)  # at -T/4 and +T/4: half the exposure's motion
            blur_px = 2.0 * self._image_motion(np.asarray(R_GtoC, dtype=np.float64), np.asarray(p_CinG, dtype=np.float64),
                                         np.asarray(R2), np.asarray(p2), n_inC0, alt)
            blur_k = SN.blur_sample_count(blur_px, cc.motion_blur_max_samples)
            Rk, pk = motion(t_exp, blur_k)
            dn = SN.motion_blur(dn, cam, R_GtoC, p_CinG, Rk, pk, n_inC0, alt, rays)
        if cc.prnu > 0.0 and self._prnu is None:
            self._prnu = SN.prnu_map(dn.shape, cc.prnu, self.prnu_seed)  # once per camera
        # the optics PSF (cc.psf_sigma_px) is applied inside the sensor pass
        img = SN.sensor(dn, off, cc, noise_seed, bool(noise), self.prnu_seed, self._prnu, psf=True)
        gsd = alt / (0.5 * (cam.fx + cam.fy)) / max(R_CtoN[2, 2], 1e-3)
        n_shadow = int(round(rowsum[:, 2].sum())) if cc.shadows else 0
        return img, RenderInfo(offmap_pixels=n_off, offmap_fill=int(cc.offmap_fill), level_m_per_px=lv.res,
                               alt=float(alt), gsd=float(gsd), seed=seed, shadowed_pixels=n_shadow,
                               exposure_time=t_exp, blur_samples=blur_k, blur_px=float(blur_px))

    def _image_motion(self, R0, p0, R2, p2, n_inC0, d_plane) -> float:
        """Largest displacement (px) of the frame's corner and edge-centre pixels between the two
        poses ``R2, p2`` (2, 3, 3), (2, 3), on the ground plane ``n_inC0 . P = d_plane`` of C0."""
        cam = self.camera
        r = self._fixed_rays("motion")
        uv = []
        for k in range(2):
            # the ground point each pixel sees at pose k, in C0 (on the plane), projected into C0
            M = R0 @ R2[k].T
            c = R0 @ (p2[k] - p0)
            a = r @ M.T
            lam = (d_plane - n_inC0 @ c) / np.maximum(a @ n_inC0, 1e-9)
            P = c[None, :] + lam[:, None] * a
            uv.append(cam.project(P) if np.all(P[:, 2] > 0) else np.zeros((len(r), 2)))
        return float(np.max(np.linalg.norm(uv[1] - uv[0], axis=1)))


def render_pose(caster: RayCaster, R_GtoC, p_CinG, seed: int | None = None, noise: bool = True, **kw):
    """Render one 8-bit image (H, W) of the pose ``(R_GtoC, p_CinG)``; returns ``(image, RenderInfo)``.

    Raises :class:`OffMapError` when the camera is not above the map, is below the terrain, looks
    above the horizon, or no pixel sees the map; a partly off-map footprint is filled and counted.
    """
    return caster.render(R_GtoC, p_CinG, seed, noise=noise, **kw)
