"""Template warp: OpenCV-compatible interpolation, fixed vs float accuracy, datapath, bad input."""

from fractions import Fraction

import cv2
import numpy as np
import pytest

import fixedpoint as fp
from fixedpoint import Format, Rounding
from fixedpoint.errors import ConfigError, WorkbenchError
from frontend import warp_ncc_stats, warp_ref
from hdl_models.warp import (Mapping, WarpConfig, WarpError, WeightTable, affine_approximation, interpolate,
                             normalize_homography, quantize_homography, warp, warp_raw, weight_table)
from hdl_models.units.recip import RecipConfig, max_relative_error, reciprocal
from tests.fixedpoint_oracle import exact_round

OPENCV = WarpConfig.opencv_compatible()


def _remap(src, coords, frac, border_value):
    """cv2.remap with the CV_16SC2 maps cv2.convertMaps makes from the coordinates (x, y)."""
    mx = (coords[..., 0] / 2.0 ** frac).astype(np.float32)
    my = (coords[..., 1] / 2.0 ** frac).astype(np.float32)
    m1, m2 = cv2.convertMaps(mx, my, cv2.CV_16SC2)
    return cv2.remap(src, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=int(border_value))


@pytest.fixture(scope="module")
def cases():
    """1000 seeded real-texture warps of 21x21 templates from 64x64 sources."""
    return warp_ncc_stats.warp_cases(1000, seed=11)


def test_opencv_weight_table_is_bilineartab_i():
    t = weight_table(OPENCV)
    assert t.shape == (1024, 4)
    assert t[0].tolist() == [32767, 0, 0, 1]  # the saturated short and the sum correction on w11
    ay, ax = np.divmod(np.arange(1024), 32)
    expect = np.stack([(32 - ay) * (32 - ax), (32 - ay) * ax, ay * (32 - ax), ay * ax], axis=1) * 32
    assert np.array_equal(t[1:], expect[1:])
    assert np.all(t.sum(axis=1) == 32768) and t.max() < 32768  # u15 weights
    p = weight_table(WarpConfig())  # default: exact products, 2**16 at integer coordinates
    assert p[0].tolist() == [65536, 0, 0, 0] and np.all(p.sum(axis=1) == 65536)


def test_opencv_compatible_on_random_coordinates():
    """The interpolator alone equals cv2.remap on 1000 random images and coordinates (incl. outside)."""
    rng = np.random.default_rng(5)
    bad = 0
    for k in range(1000):
        s = int(rng.integers(2, 40))
        src = rng.integers(0, 256, (s, int(rng.integers(2, 40))), dtype=np.uint8)
        coords = np.stack([rng.integers(-3 * 32, (src.shape[1] + 2) * 32, (6, 7)),
                           rng.integers(-3 * 32, (src.shape[0] + 2) * 32, (6, 7))], axis=-1)
        if k % 10 == 0:  # integer coordinates, where OpenCV's table differs from the exact one
            coords &= ~31
        bv = int(rng.integers(0, 256))
        dst, border = interpolate(src, coords, WarpConfig.opencv_compatible(border_value=bv))
        bad += int(np.count_nonzero(dst != _remap(src, coords, 5, bv)))
        outside = ((coords[..., 0] < 0) | (coords[..., 0] > (src.shape[1] - 1) * 32)
                   | (coords[..., 1] < 0) | (coords[..., 1] > (src.shape[0] - 1) * 32))
        assert int(border) == int(outside.sum())
    assert bad == 0


def test_opencv_compatible_warp_coordinates(cases):
    """The warp's own quantized coordinates, fed to cv2.remap, give its output bit for bit."""
    src, H = cases
    res = warp(src, H, (21, 21), OPENCV)
    assert res.coord_fmt == Format(18, 5) and res.coords.shape == (1000, 21, 21, 2)
    mismatches = sum(int(np.count_nonzero(res.dst[k] != _remap(src[k], res.coords[k], 5, 0))) for k in range(1000))
    assert mismatches == 0
    assert res.status["border_pixels"] > 0  # the cases do exercise the border


def test_fixed_warp_within_one_grey_level_of_float(cases):
    src, H = cases
    st = warp_ncc_stats.warp_error(src, H, (21, 21), WarpConfig())
    assert st["pixels"] > 400_000
    assert st["within_1"] >= 0.999
    assert st["coord_error"]["max_abs"] < 2.0 ** -8  # 1/512 px rounding + generator error
    assert st["border_fixed"] == st["border_float"] and st["overflow"] == {"coords": 0, "dst": 0, "num": 0}


def test_opencv_grid_costs_accuracy_the_default_does_not(cases):
    """Why the default keeps 8 coordinate bits: OpenCV's 1/32 px grid misses the 1-grey-level bound."""
    src, H = cases
    opencv = warp_ncc_stats.warp_error(src, H, (21, 21), OPENCV)
    default = warp_ncc_stats.warp_error(src, H, (21, 21), WarpConfig())
    assert opencv["within_1"] < 0.999 <= default["within_1"]
    assert opencv["error"]["max_abs"] > 1.5 > 1.1 > default["error"]["max_abs"]


def test_coordinates_follow_the_documented_datapath():
    """Coordinates recomputed step by step with exact integers, the reciprocal unit and requantize."""
    rng = np.random.default_rng(2)
    cfg = WarpConfig()
    src, H = warp_ncc_stats.warp_cases(20, seed=rng, out_size=13)
    Hr = quantize_homography(H, (13, 13), cfg)
    res = warp_raw(src, Hr, (13, 13), cfg)
    ys, xs = np.mgrid[0:13, 0:13]
    Fh, Fn, Fr = cfg.h_fmt.frac, cfg.num_fmt.frac, cfg.recip.frac
    for k in range(20):
        h = Hr[k]
        U = h[0, 0] * xs + h[0, 1] * ys + h[0, 2]
        V = h[1, 0] * xs + h[1, 1] * ys + h[1, 2]
        W = h[2, 0] * xs + h[2, 1] * ys + h[2, 2]
        r, e = reciprocal(W, Fh, cfg.recip)
        un = fp.requantize(U, Format.wide(62, Fh), cfg.num_fmt, cfg.num_rounding, "SATURATE")
        vn = fp.requantize(V, Format.wide(62, Fh), cfg.num_fmt, cfg.num_rounding, "SATURATE")
        for i in range(13):
            for j in range(13):
                src_fmt = Format.wide(62, Fn + Fr + int(e[i, j]))
                X = fp.requantize(np.array([un[i, j] * r[i, j]]), src_fmt, cfg.coord_fmt, cfg.coord_rounding, "SATURATE")
                Y = fp.requantize(np.array([vn[i, j] * r[i, j]]), src_fmt, cfg.coord_fmt, cfg.coord_rounding, "SATURATE")
                assert (res.coords[k, i, j, 0], res.coords[k, i, j, 1]) == (X[0], Y[0])
    # and the affine generator: the coordinates are U, V requantized, nothing else
    acfg = WarpConfig(mapping=Mapping.AFFINE)
    Ha = quantize_homography(H, (13, 13), acfg)
    ra = warp_raw(src, Ha, (13, 13), acfg)
    U = Ha[:, 0, 0, None, None] * xs + Ha[:, 0, 1, None, None] * ys + Ha[:, 0, 2, None, None]
    assert np.array_equal(ra.coords[..., 0], fp.requantize(U, Format.wide(62, Fh), acfg.coord_fmt, acfg.coord_rounding))


def _ref_weights(ax, ay, F, C, rounding):
    """Exact-rational reference of the PRODUCT weights for C < 2F (rounded, residual on the largest)."""
    one = 1 << F
    prods = [(one - ay) * (one - ax), (one - ay) * ax, ay * (one - ax), ay * ax]
    w = [exact_round(Fraction(p, 1 << (2 * F - C)), rounding) for p in prods]
    res = (1 << C) - sum(w)
    w[w.index(max(w))] += res
    return w


@pytest.mark.parametrize("F,C,rounding", [(6, 9, Rounding.HALF_EVEN), (4, 5, Rounding.TRUNCATE), (5, 7, Rounding.HALF_AWAY)])
def test_rounded_weight_table_and_interpolation(F, C, rounding):
    cfg = WarpConfig(coord_frac=F, coord_word=F + 12, coef_bits=C, weight_table=WeightTable.PRODUCT,
                     weight_rounding=rounding, out_rounding=Rounding.TRUNCATE, border_value=77)
    t = weight_table(cfg)
    for i in range(0, 1 << (2 * F), 7):
        ay, ax = divmod(i, 1 << F)
        assert t[i].tolist() == _ref_weights(ax, ay, F, C, rounding)
    assert np.all(t.sum(axis=1) == 1 << C)
    rng = np.random.default_rng(F)
    src = rng.integers(0, 256, (9, 11), dtype=np.uint8)
    coords = np.stack([rng.integers(-(2 << F), 12 << F, (5, 40)), rng.integers(-(2 << F), 10 << F, (5, 40))], axis=-1)
    dst, border = interpolate(src, coords, cfg)
    for y in range(5):
        for x in range(40):
            X, Y = coords[y, x]
            x0, y0 = X >> F, Y >> F
            w = t[(Y & ((1 << F) - 1)) * (1 << F) + (X & ((1 << F) - 1))]
            taps = [src[yy, xx] if 0 <= yy < 9 and 0 <= xx < 11 else 77
                    for yy, xx in ((y0, x0), (y0, x0 + 1), (y0 + 1, x0), (y0 + 1, x0 + 1))]
            assert dst[y, x] == sum(int(p) * int(q) for p, q in zip(taps, w)) >> C


def test_reciprocal_unit():
    cfg = RecipConfig()
    assert max_relative_error(cfg) < 2.0 ** -19.5
    assert max_relative_error(RecipConfig(lut_bits=8, newton_steps=2)) < 2.0 ** -23
    assert max_relative_error(RecipConfig(newton_steps=0)) > 2.0 ** -11  # the seed alone
    x = np.array([1, 3, 1 << 28, (1 << 40) + 12345, 7 << 30])
    r, e = reciprocal(x, 28, cfg)
    approx = r * 2.0 ** -(24 + e) * (x * 2.0 ** -28)
    assert np.all(np.abs(approx - 1) < 2.0 ** -19.5)
    assert reciprocal(np.array([0, -5]), 0, cfg)[0].tolist() == [0, 0]


def test_warp_matches_float_reference_on_one_large_image():
    """A 256x256 output of a 300x300 source: the projective path at large coordinates."""
    import skimage.data

    src = skimage.data.moon()[100:400, 50:350].copy()
    H = np.array([[0.9, 0.25, 20.0], [-0.2, 1.05, 10.0], [2e-4, 3e-4, 1.0]])
    fx = warp(src, H, (256, 256))
    fl = warp_ref.warp(src, H, (256, 256))
    assert np.abs(fx.coords_value - fl.coords).max() < 2.0 ** -8
    inside = (fl.coords >= 1).all(axis=-1) & (fl.coords[..., 0] <= 298) & (fl.coords[..., 1] <= 298)
    assert np.mean(np.abs(fx.dst_value - fl.dst)[inside] <= 1.0) >= 0.999
    # the same warp as one batch entry of the same image
    fb = warp(src, np.stack([H, H]), (256, 256))
    assert np.array_equal(fb.dst[1], fx.dst) and fb.border.tolist() == [int(fx.border)] * 2


def test_affine_mapping_error_is_the_taylor_remainder():
    src, H = warp_ncc_stats.warp_cases(200, seed=4, perspective=0.003)
    cfg = WarpConfig(mapping=Mapping.AFFINE)
    A = affine_approximation(H, (21, 21))
    assert np.allclose(A[:, 2], [0, 0, 1])
    res = warp(src, H, (21, 21), cfg)
    exact = warp_ref.warp(src, H, (21, 21)).coords
    err = np.abs(res.coords_value - exact).max(axis=(1, 2, 3))
    # bound: |J d| |g.d| / (1 + g.d) at the corners, plus the coordinate rounding
    hn = normalize_homography(H, (21, 21)) / 1.5
    J = np.abs(A[:, :2, :2]).sum(axis=2).max(axis=1) * 10
    g = (np.abs(hn[:, 2, 0]) + np.abs(hn[:, 2, 1])) * 10
    assert np.all(err <= J * g / (1 - g) + 2.0 ** -8)
    assert err.max() > 0.01  # it is a real approximation, visibly worse than PROJECTIVE's 1/512 px


def test_status_and_per_case_counts(cases):
    src, H = cases
    res = warp(src[:50], H[:50], (21, 21))
    assert res.per_case["border"].shape == (50,) and res.per_case["border"].sum() == res.status["border_pixels"]
    assert np.array_equal(res.border, res.per_case["border"])
    one = warp(src[3], H[3], (21, 21))
    assert one.dst.shape == (21, 21) and int(one.border) == int(res.border[3])
    assert np.array_equal(one.dst, res.dst[3])
    # a translation far outside: every pixel is border, all read the border value
    far = warp(src[0], np.array([[1.0, 0, 1000], [0, 1, 0], [0, 0, 1]]), (4, 4), WarpConfig(border_value=9))
    assert int(far.border) == 16 and np.all(far.dst == 9)


@pytest.mark.parametrize("mapping", [Mapping.PROJECTIVE, Mapping.AFFINE])
def test_warp_without_the_coords_port_gives_the_same_bits(cases, mapping):
    """keep_coords=False (what the front end calls: it only needs the image) changes nothing
    but the coords port, batched and single, including rows that leave the fast path."""
    src, H = cases
    cfg = WarpConfig(mapping=mapping)
    big = np.array([[2.0, 0.3, -40.0], [-0.2, 1.9, -30.0], [1e-3, -8e-4, 1.0]])  # border, saturation
    for s_, h_, shape in ((src[:40], H[:40], (21, 21)), (src[5], H[5], (21, 21)), (src[7], big, (48, 64))):
        full = warp(s_, h_, shape, cfg)
        lean = warp(s_, h_, shape, cfg, keep_coords=False)
        assert lean.coords is None and full.coords is not None
        assert np.array_equal(lean.dst, full.dst) and np.array_equal(lean.border, full.border)
        assert lean.status == full.status
        assert all(np.array_equal(lean.per_case[k], full.per_case[k]) for k in full.per_case)
    assert warp_ref.warp(src[5], H[5], (21, 21), keep_coords=False).coords is None
    with pytest.raises(WarpError, match="did not keep its coordinates"):
        lean.coords_value
    with pytest.raises(WarpError, match="keep_coords must be True or False"):
        warp(src[5], H[5], (21, 21), keep_coords="no")


def test_coordinate_saturation_is_counted_not_silent():
    cfg = WarpConfig(coord_word=14, src_size=8)  # +-16 px coordinates
    src = np.full((8, 8), 100, np.uint8)
    res = warp(src, np.array([[1.0, 0, 40.0], [0, 1, 0], [0, 0, 1]]), (3, 3), cfg)
    assert res.status["overflow"]["coords"] == 9 and res.per_case["coords"] == 9
    assert int(res.border) == 9 and np.all(res.dst == 0)


@pytest.mark.parametrize("H,msg", [
    (np.zeros((3, 3)), "singular"),
    (np.array([[1, 2, 3], [2, 4, 6], [0, 0, 1.0]]), "singular"),
    (np.array([[1, 0, 0], [0, 1, 0], [0, 0, np.nan]]), "not finite"),
    (np.array([[1, 0, 0], [0, 1, 0], [np.inf, 0, 1]]), "not finite"),
    (np.array([[1, 0, 0], [0, 1, 0], [-0.2, 0, 1.0]]), "horizon"),
    (np.array([[1, 0, 1e6], [0, 1, 0], [0, 0, 1.0]]), "exceeds the range of h_fmt"),
    (np.eye(2), r"\[3, 3\] or \[N, 3, 3\]"),
    (np.array([["a"] * 3] * 3), "real numbers"),
])
def test_bad_homographies(H, msg):
    src = np.zeros((16, 16), np.uint8)
    with pytest.raises(WarpError, match=msg):
        warp(src, H, (8, 8))
    if msg not in ("exceeds the range of h_fmt",):
        with pytest.raises(WarpError, match=msg):
            warp_ref.warp(src, H, (8, 8))


def test_bad_inputs():
    H = np.eye(3)
    with pytest.raises(WarpError, match="uint8"):
        warp(np.zeros((8, 8), np.float32), H, (4, 4))
    with pytest.raises(WarpError, match="uint8"):
        warp_ref.warp(np.zeros((8, 8), np.int16), H, (4, 4))
    with pytest.raises(WarpError, match="out_shape"):
        warp(np.zeros((8, 8), np.uint8), H, (4, 0))
    with pytest.raises(WarpError, match="out_shape"):
        warp(np.zeros((8, 8), np.uint8), H, "4x4")
    with pytest.raises(WarpError, match=r"needs H of shape \[3, 3, 3\]"):
        warp(np.zeros((3, 8, 8), np.uint8), H, (4, 4))
    with pytest.raises(WarpError, match="behind the camera"):
        warp_raw(np.zeros((8, 8), np.uint8), np.array([[1, 0, 0], [0, 1, 0], [-1 << 28, 0, 1 << 28]]), (4, 4))
    with pytest.raises(WarpError, match="determinant 0"):
        warp_raw(np.zeros((8, 8), np.uint8), np.zeros((3, 3), np.int64), (4, 4))
    with pytest.raises(WarpError, match="last row is"):
        warp_raw(np.zeros((8, 8), np.uint8), quantize_homography(np.eye(3), (4, 4)), (4, 4), WarpConfig(mapping=Mapping.AFFINE))
    with pytest.raises(WarpError, match="do not fit format s40.28"):
        warp_raw(np.zeros((8, 8), np.uint8), np.full((3, 3), 1 << 45), (4, 4))
    with pytest.raises(WarpError, match="do not fit format s21.8"):
        interpolate(np.zeros((8, 8), np.uint8), np.full((2, 2, 2), 1 << 30))
    with pytest.raises(WarpError, match="WarpConfig"):
        warp(np.zeros((8, 8), np.uint8), H, (4, 4), cfg={"coord_frac": 5})
    assert issubclass(WarpError, WorkbenchError)


@pytest.mark.parametrize("kw,msg", [
    ({"coord_frac": 0}, "coord_frac"),
    ({"coef_bits": 8, "weight_table": WeightTable.OPENCV, "coord_frac": 5, "coord_word": 18}, "use PRODUCT"),
    ({"border_value": 300}, "border_value"),
    ({"num_fmt": Format(40, 8)}, "63 are exact"),
    ({"h_fmt": Format(20, 4)}, "fractional bits"),
    ({"coord_word": 14, "src_size": 64}, "does not fit the coordinate format"),
    ({"num_fmt": Format(32, 8, False)}, "must be signed"),
])
def test_config_errors(kw, msg):
    with pytest.raises(ConfigError, match=msg):
        WarpConfig(**kw)


def test_the_tap_pair_load_is_two_bytes_little_end_first():
    """The interpolator's unaligned 16-bit tap-pair load (shared_kernels.load_u16) at every offset,
    odd ones included, against the two byte loads it replaces."""
    from numba import njit

    from hdl_models.shared_kernels import load_u16

    @njit
    def pairs(a, signed_index):
        out = np.empty(a.size - 1, np.uint32)
        for i in range(a.size - 1):
            out[i] = load_u16(a, np.int64(i)) if signed_index else load_u16(a, np.uint64(i))
        return out

    a = np.random.default_rng(5).integers(0, 256, 4099, dtype=np.uint8)
    expect = a[:-1].astype(np.uint32) | (a[1:].astype(np.uint32) << 8)
    for signed_index in (True, False):
        got = pairs(a, signed_index)
        assert got.dtype == np.uint32 and np.array_equal(got, expect)


def test_the_wide_address_path_warps_the_same_bits():
    """The 64-bit tap-address rows (a framed source of 2**31 pixels or more) on a small source:
    the same image and counters as the 32-bit rows every smaller source takes."""
    from hdl_models.contracts.warp import broadcast_warps
    from hdl_models.units.recip import lut_for
    from hdl_models.warp_fast import kernels, run_framed
    from hdl_models.warp_spec import kernel_key

    rng = np.random.default_rng(9)
    src = cv2.GaussianBlur(rng.integers(0, 256, (300, 280), dtype=np.uint8), (5, 5), 1.5)
    H = np.array([[0.93, 0.11, -20.0], [-0.09, 0.96, 9.0], [2e-4, 1e-4, 1.0]])  # (part outside: border taps)
    for cfg in (WarpConfig(), OPENCV):
        ref = warp(src, H, (256, 256), cfg)
        srcb, hb, src_of, _ = broadcast_warps(src, quantize_homography(H, (256, 256), cfg), "H_raw")
        rows = kernels(kernel_key(cfg))[2]
        dst = np.empty((1, 256, 256), np.uint8)
        coords = np.empty((1, 256, 256, 2), cfg.coord_dtype)
        counts = np.zeros((256, 5), np.int64)
        run_framed(lambda lo, hi, psrc, *a: rows(lo, hi, psrc, *a, np.empty(256, np.int64), False), srcb, cfg,
                   (src_of, np.ascontiguousarray(hb), lut_for(cfg.recip), dst, coords, counts), dst, 1 << 40)
        assert np.array_equal(dst[0], ref.dst) and np.array_equal(coords[0], ref.coords)
        assert int(counts[:, 0].sum()) == ref.status["border_pixels"] > 0
