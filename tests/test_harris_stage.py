"""The Harris stage (hdl_models/stages/harris): the data path bit for bit against OpenCV's integer
Sobel and an exact Python-integer computation, the model against OpenCV's float response, bad input
refused by both sides, the pipeline's corner selection on either, and the engine in the frame."""

from __future__ import annotations

import dataclasses
from fractions import Fraction

import cv2
import numpy as np
import pytest

from fixedpoint import Format, Overflow, Rounding
from fixedpoint.errors import ConfigError
from hdl_models.config import FrontendConfig
from hdl_models.stages.harris import model, reference
from hdl_models.stages.harris.contract import (GRAD_EXACT_BITS, HarrisConfig, HarrisError, k_raw, response_lsb_exp,
                                               sum_shift)
from tests.fixedpoint_oracle import exact_fit, exact_round
from vectors.stages.warp import textured_sources


def _textures(n, size, seed):
    return textured_sources(np.random.default_rng(seed), n, size)


def _square(size=32, lo=20, hi=230):
    img = np.full((size, size), lo, np.uint8)
    q = size // 4
    img[q:size - q, q:size - q] = hi
    return img


def _exact_datapath(img: np.ndarray, cfg: HarrisConfig) -> dict:
    """The contract's data path in Python integers and Fractions, pixel by pixel (no numpy maths)."""
    H, W = img.shape
    p = [[int(v) for v in row] for row in img.tolist()]

    def refl(i, n):
        return -i if i < 0 else (2 * n - 2 - i if i >= n else i)

    def cast(v: int, shift: int, word: int, overflow=Overflow.SATURATE) -> int:
        return exact_fit(exact_round(Fraction(v, 2 ** shift), cfg.rounding), Format(word, 0), overflow)

    g = GRAD_EXACT_BITS - cfg.grad_bits
    gx = [[0] * W for _ in range(H)]
    gy = [[0] * W for _ in range(H)]
    for r in range(H):
        for c in range(W):
            def px(i, j):
                return p[refl(r + i, H)][refl(c + j, W)]
            dx = sum(wt * (px(i, 1) - px(i, -1)) for i, wt in ((-1, 1), (0, 2), (1, 1)))
            dy = sum(wt * (px(1, j) - px(-1, j)) for j, wt in ((-1, 1), (0, 2), (1, 1)))
            gx[r][c], gy[r][c] = cast(dx, g, cfg.grad_bits), cast(dy, g, cfg.grad_bits)
    h, s = cfg.block_size // 2, sum_shift(cfg)
    kq = k_raw(cfg)
    out = {n: np.zeros((H, W), np.int64) for n in ("gx", "gy", "A", "B", "C", "response")}
    for r in range(H):
        for c in range(W):
            a = b = cc = 0
            for i in range(-h, h + 1):
                for j in range(-h, h + 1):
                    x, y = gx[refl(r + i, H)][refl(c + j, W)], gy[refl(r + i, H)][refl(c + j, W)]
                    a, b, cc = a + x * x, b + x * y, cc + y * y
            a, b, cc = cast(a, s, cfg.sum_bits), cast(b, s, cfg.sum_bits), cast(cc, s, cfg.sum_bits)
            resp = a * cc - b * b - exact_round(Fraction(kq * (a + cc) ** 2, 2 ** cfg.k_frac), cfg.rounding)
            out["gx"][r, c], out["gy"][r, c] = gx[r][c], gy[r][c]
            out["A"][r, c], out["B"][r, c], out["C"][r, c] = a, b, cc
            out["response"][r, c] = cast(resp, cfg.response_shift, cfg.response_bits, cfg.overflow)
    return out


def test_derivatives_are_opencvs_integer_sobel_bit_for_bit():
    cfg = HarrisConfig()
    for img in list(_textures(4, 96, 1)) + [_square(), np.random.default_rng(2).integers(0, 256, (40, 57)).astype(np.uint8)]:
        d = model.harris_datapath(img, cfg)
        assert np.array_equal(d["gx"], cv2.Sobel(img, cv2.CV_16S, 1, 0, ksize=3, borderType=cv2.BORDER_REFLECT_101))
        assert np.array_equal(d["gy"], cv2.Sobel(img, cv2.CV_16S, 0, 1, ksize=3, borderType=cv2.BORDER_REFLECT_101))


def test_box_sums_are_the_exact_reflect101_window_sums():
    cfg = HarrisConfig(block_size=7, sum_bits=27)
    assert sum_shift(cfg) == 0                                # 49 x 1024² needs 27 signed bits
    img = _textures(1, 64, 3)[0]
    d = model.harris_datapath(img, cfg)
    h = 3
    for name, prod in (("A", d["gx"] ** 2), ("B", d["gx"] * d["gy"]), ("C", d["gy"] ** 2)):
        pad = np.pad(prod, h, mode="reflect")             # numpy's "reflect" is reflect-101
        win = np.lib.stride_tricks.sliding_window_view(pad, (7, 7)).sum(axis=(2, 3))
        assert np.array_equal(d[name], win), name


@pytest.mark.parametrize("cfg", [
    HarrisConfig(),
    HarrisConfig(block_size=3, grad_bits=8, sum_bits=16, response_bits=20, response_shift=4, rounding=Rounding.HALF_UP),
    HarrisConfig(grad_bits=6, sum_bits=12, response_bits=12, response_shift=2, rounding=Rounding.TRUNCATE,
                 overflow=Overflow.WRAP, k_frac=6),
    HarrisConfig(block_size=9, sum_bits=20, response_bits=24, rounding=Rounding.HALF_AWAY, k=0.06, k_frac=16),
], ids=["exact", "narrow", "wrap", "block9"])
def test_the_whole_data_path_matches_exact_integer_arithmetic(cfg):
    imgs = [_square(16), _textures(1, 17, 4)[0], np.random.default_rng(5).integers(0, 256, (13, 19)).astype(np.uint8)]
    for img in imgs:
        if min(img.shape) < cfg.block_size + 2:
            continue
        got = model.harris_datapath(img, cfg)
        want = _exact_datapath(img, cfg)
        for name, arr in want.items():
            assert np.array_equal(got[name], arr), name


def test_saturation_is_counted_and_reaches_the_rails():
    cfg = HarrisConfig(block_size=3, grad_bits=8, sum_bits=16, response_bits=12, response_shift=2)
    d = model.harris_datapath(_square(24, 0, 255), cfg)
    assert d["status"]["overflow"]["response"] > 0
    assert d["response"].max() == (1 << 11) - 1 or d["response"].min() == -(1 << 11)


def test_the_reference_is_the_pipelines_opencv_path_and_the_model_agrees_with_it():
    from frontend.harris import harris_response

    cfg = HarrisConfig()
    for img in _textures(4, 128, 6):
        f = reference.harris_response(img, cfg)
        assert f.response.dtype == np.float32 and np.array_equal(f.response, harris_response(img))
        x = model.harris_response(img, cfg)
        assert x.scale == 2.0 ** response_lsb_exp(cfg)
        fv, xv = f.response_value, x.response_value
        # k is 164/4096 in the engine (0.04 in float), the float path rounds to float32, the
        # output LSB is 2**19 units: within 0.1 % of the image's peak
        assert np.max(np.abs(fv - xv)) <= 1e-3 * np.max(np.abs(fv))


def test_bad_input_is_refused_by_both_sides_with_one_message():
    cfg = HarrisConfig()
    for bad, msg in ((np.zeros((20, 20), np.float32), "dtype float32"), (np.zeros(20, np.uint8), "2-D"),
                     (np.zeros((6, 40), np.uint8), "smaller than the 7-pixel window"), ([[1, 2], [3, 4]], "list")):
        for side in (model, reference):
            with pytest.raises(HarrisError, match=msg):
                side.harris_response(bad, cfg)


@pytest.mark.parametrize("kw,msg", [
    ({"block_size": 4}, "harris.block_size must be an odd integer in 3..9, got 4"),
    ({"k": float("nan")}, "harris.k must be in"), ({"k": 0.3}, "harris.k must be in"),
    ({"k": 0.001, "k_frac": 4}, "is 0 with harris.k_frac"),
    ({"sum_bits": 32, "k_frac": 12}, "does not fit 63 bits"),
    ({"grad_bits": 12}, "harris.grad_bits must be an integer in 4..11"),
    ({"vector_size": 8, "block_size": 9}, "harris.vector_size = 8 is smaller"),
    ({"on_fpga": "no"}, "harris.on_fpga must be true or false, got 'no'"),  # was taken as true
    ({"sum_bits": 26.0}, "harris.sum_bits must be an integer in 8..32, got 26.0"),
])
def test_impossible_configurations_name_their_field(kw, msg):
    with pytest.raises(ConfigError, match=msg.replace("(", r"\(").replace(")", r"\)")):
        HarrisConfig(**kw)


def test_the_design_carries_the_section_and_the_datapath_preset_sets_its_words():
    from hdl_models.presets import describe_datapath, with_datapath

    d = FrontendConfig()
    assert d.harris == HarrisConfig()
    for bits, (g, s, r) in ((16, (11, 26, 32)), (12, (11, 22, 24)), (10, (10, 18, 20))):
        h = with_datapath(d, bits).harris
        assert (h.grad_bits, h.sum_bits, h.response_bits) == (g, s, r)
        assert h.response_shift == 2 * s - 1 - r
        assert describe_datapath(with_datapath(d, bits))["harris.sum_bits"] == s


def test_the_corner_selection_runs_on_the_stage_float_by_default_fixed_when_selected():
    from frontend.harris import select_corners
    from frontend.stages import StageSelection, Stages

    d = FrontendConfig()
    default = Stages(StageSelection(all="fixed"), d)
    assert default.selection.kind("harris") == "float"          # adding the stage changed no front end
    fixed = Stages(StageSelection(all="fixed", harris="fixed"), d)
    agree = total = 0
    for img in _textures(6, 160, 7):
        before = select_corners(img, 60, margin=12)
        assert np.array_equal(select_corners(img, 60, margin=12, response=default.step("corner_response")), before)
        got = select_corners(img, 60, margin=12, response=fixed.step("corner_response"))
        total += len(before)
        agree += len({tuple(c) for c in before.tolist()} & {tuple(c) for c in got.tolist()})
    assert fixed.calls["harris"] == 6 and default.calls["harris"] == 6
    assert agree >= 0.9 * total


def test_the_image_pipeline_selects_its_corners_through_the_stage():
    from frontend.pipeline import load_pipeline_config, make_frontend

    fe = make_frontend("fixed", config=load_pipeline_config({"stages": {"harris": "fixed"}}))
    assert fe.selection.describe()["harris"] == "fixed"
    assert fe.stages.modules["harris"] is model
    assert make_frontend("fixed").stages.modules["harris"] is reference


def test_the_engine_enters_the_frame_only_when_the_design_puts_it_on_the_fpga():
    from hdl_models.timing import frontend_timing

    base = FrontendConfig()
    off = frontend_timing(base)
    on = frontend_timing(dataclasses.replace(base, harris=dataclasses.replace(base.harris, on_fpga=True)))
    assert not any(r.engine == "harris" for r in off.rows)
    row = next(r for r in on.rows if r.engine == "harris")
    assert row.interval == base.platform.image_height * base.platform.image_width
    assert row.ops_per_frame == 2
    # 2 x 768 x 484 px at 150 MHz (5 ms) hide behind the FFT engine's matches ...
    assert on.frame_hz == off.frame_hz and "harris" in on.path
    # ... 16 of them (40 ms) do not: the OF and ML templates wait for their corners
    slow = frontend_timing(dataclasses.replace(base, harris=dataclasses.replace(base.harris, on_fpga=True,
                                                                                images_per_frame=16)))
    assert slow.frame_hz < off.frame_hz
    assert on.resources.dsp > off.resources.dsp and on.engine_resources["harris"]["dsp"] > 0


def test_stage_statistics_record_float_against_fixed():
    from hdl_models.stages.harris.stats import stats

    s = stats(FrontendConfig(), seed=0, cases=3)
    assert s["harris_overflows"] == 0
    assert s["harris_response_err_max"] < 1e-3
    assert 0.9 <= s["harris_corner_agree"] <= 1.0
