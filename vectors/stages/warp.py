"""The template warp as a vector stage: ``src`` and ``H`` in, ``dst``, ``coords``, ``border`` out.

Ports (contract 2 of docs/architecture.md, first axis the case; S = the source side, T = ``warp.out_size``):

- in  ``src`` [N, S, S] u8.0: the source image.
- in  ``H`` [N, 3, 3] in ``warp.h_fmt``: the raw homography coefficients (output pixel (x, y, 1)
  -> source (u, v, w); x = column, y = row), as the host hands them to the FPGA.
- out ``dst`` [N, T, T] u8.0: dst(y, x) = bilinear src at H (x, y, 1).
- out ``coords`` [N, T, T, 2] in ``warp.coord_fmt``: the quantized source coordinates (x, y)
  of every output pixel. The interpolator alone can be checked from them: with
  :meth:`hdl_models.warp.WarpConfig.opencv_compatible`, ``cv2.remap`` of ``src`` with the
  CV_16SC2 maps of coords / 32 reproduces ``dst`` bit for bit.
- out ``border`` [N]: output pixels whose coordinate lies outside the source (they read
  ``warp.border_value``).
- out ``overflow`` [N] u16.0: saturations of the coordinate and numerator registers.

Seeded random cases: crops of real images that ship with scikit-image (``moon()``, ``camera()``,
``grass()``, ``brick()``: lunar terrain and man-made texture, no download) and plausible
template homographies: scale 0.5-2 (log-uniform), any rotation, up to 5 % shear, and a mild
perspective (w changes by up to 1 % from the output centre to a corner), centred near the source
centre so that a few cases run over the border.
"""

from __future__ import annotations

import numpy as np

from fixedpoint import Format
from hdl_models.warp import WarpError, quantize_homography, warp_raw

from ..format import VectorError
from .base import COUNT16, U8, PortSpec, Stage

TEXTURES = ("moon", "camera", "grass", "brick")


def _texture(name: str) -> np.ndarray:
    import skimage.data

    img = getattr(skimage.data, name)()
    return img if img.ndim == 2 else img[..., 0]


def textured_sources(rng: np.random.Generator, cases: int, size: int) -> np.ndarray:
    """uint8 [cases, size, size]: random crops of real scikit-image textures (seeded).

    Sources larger than the 512-px images are upscaled (bilinear) before cropping.
    """
    import cv2

    out = np.empty((cases, size, size), np.uint8)
    names = rng.integers(0, len(TEXTURES), cases)
    cache = {}
    for k in range(cases):
        name = TEXTURES[int(names[k])]
        if name not in cache:
            img = _texture(name)
            if min(img.shape) < size + 1:
                f = (size + 1) / min(img.shape)
                img = cv2.resize(img, (int(np.ceil(img.shape[1] * f)), int(np.ceil(img.shape[0] * f))),
                                 interpolation=cv2.INTER_LINEAR)
            cache[name] = img
        img = cache[name]
        r = int(rng.integers(0, img.shape[0] - size + 1))
        c = int(rng.integers(0, img.shape[1] - size + 1))
        out[k] = img[r:r + size, c:c + size]
    return out


def random_homographies(rng: np.random.Generator, cases: int, out_size: int, src_size: int,
                        perspective: float = 0.01, offset: float = 0.125) -> np.ndarray:
    """float64 [cases, 3, 3]: plausible output -> source homographies (seeded).

    Scale log-uniform in [0.5, 2], rotation uniform, shear up to 5 %, perspective such that w
    changes by up to ``perspective`` from the output centre to a corner, and the output centre
    mapped to the source centre plus up to ``offset`` * src_size per axis.
    """
    c_out = (out_size - 1) / 2.0
    half_diag = max(c_out * np.sqrt(2.0), 1.0)
    H = np.empty((cases, 3, 3))
    for k in range(cases):
        s = np.exp(rng.uniform(np.log(0.5), np.log(2.0)))
        th = rng.uniform(0.0, 2 * np.pi)
        sh = rng.uniform(-0.05, 0.05)
        rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        A = s * rot @ np.array([[1.0, sh], [0.0, 1.0]])
        d = rng.normal(size=2)
        g = d / np.linalg.norm(d) * rng.uniform(0.0, perspective) / half_diag
        M = np.eye(3)
        M[:2, :2] = A
        M[2, :2] = g
        to_out = np.array([[1.0, 0.0, -c_out], [0.0, 1.0, -c_out], [0.0, 0.0, 1.0]])
        cs = (src_size - 1) / 2.0 + rng.uniform(-offset, offset, 2) * src_size
        to_src = np.array([[1.0, 0.0, cs[0]], [0.0, 1.0, cs[1]], [0.0, 0.0, 1.0]])
        H[k] = to_src @ M @ to_out
    return H


#: The committed regression sets of this stage (vectors/golden/<name>), see vectors.golden.
GOLDEN = [
    {"name": "warp_default", "cases": 16, "seed": 301},
    {"name": "warp_opencv", "cases": 16, "seed": 302,
     "overrides": {"warp": {"coord_frac": 5, "coord_word": 18, "coef_bits": 15, "weight_table": "OPENCV",
                            "out_rounding": "HALF_UP", "border_value": 40}}},
    {"name": "warp_affine", "cases": 8, "seed": 303, "overrides": {"warp": {"mapping": "AFFINE"}}},
]


class WarpStage(Stage):
    name = "warp"
    section = "warp"
    description = "template warp: fixed-point homography coordinates + bilinear interpolation"

    def port_specs(self, cfg):
        border = Format(max(1, (cfg.out_size ** 2).bit_length()), 0, False)
        return [PortSpec("src", "in", U8), PortSpec("H", "in", cfg.h_fmt),
                PortSpec("dst", "out", U8), PortSpec("coords", "out", cfg.coord_fmt),
                PortSpec("border", "out", border), PortSpec("overflow", "out", COUNT16)]

    def random_inputs(self, cfg, cases, rng):
        src = textured_sources(rng, cases, cfg.src_size)
        H = random_homographies(rng, cases, cfg.out_size, cfg.src_size)
        return {"src": src.astype(np.int64), "H": quantize_homography(H, (cfg.out_size, cfg.out_size), cfg)}

    def validate_inputs(self, cfg, inputs):
        out = super().validate_inputs(cfg, inputs)
        src, H = out["src"], out["H"]
        if src.ndim != 3 or src.shape[1] != src.shape[2] or src.shape[1] < 2:
            raise VectorError(f"stage warp: input src must be [N, S, S] with S >= 2, got shape {list(src.shape)}")
        if src.shape[1] > (1 << (cfg.coord_word - cfg.coord_frac - 1)) - 2:
            raise VectorError(f"stage warp: a {src.shape[1]}-px source exceeds the coordinate format {cfg.coord_fmt}")
        if H.shape != (src.shape[0], 3, 3):
            raise VectorError(f"stage warp: input H must be [{src.shape[0]}, 3, 3], got shape {list(H.shape)}")
        return out

    def run(self, cfg, inputs):
        T = cfg.out_size
        try:
            res = warp_raw(inputs["src"].astype(np.uint8), inputs["H"], (T, T), cfg)
        except WarpError as exc:
            raise VectorError(f"stage warp: {exc}") from None
        ovf = res.status["overflow"]
        per_case = np.minimum(res.per_case["coords"] + res.per_case["num"], COUNT16.max_raw)
        outputs = {"dst": res.dst, "coords": res.coords, "border": res.border.astype(np.int64),
                   "overflow": per_case}
        status = {"overflow": {k: int(v) for k, v in ovf.items()}, "border_pixels": res.status["border_pixels"]}
        return outputs, status


STAGE = WarpStage()
