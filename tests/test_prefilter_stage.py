"""The template pre-filter stage (hdl_models/stages/prefilter): the engine bit for bit against an
exact Python-integer computation, against the pipeline's float pre-filter, bad input refused by both
sides, and the coarse alignment on it."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fixedpoint import Rounding
from fixedpoint.errors import ConfigError
from hdl_models.config import FrontendConfig
from hdl_models.units.rsqrt import RsqrtConfig, rsqrt
from hdl_models.stages.prefilter import model, reference
from hdl_models.stages.prefilter.contract import (C_FRAC, FilterShape, PrefilterConfig, PrefilterError, gaussian_kernel,
                                                  kernel_taps, log_rom)
from vectors.stages.warp import textured_sources
from tests.fixedpoint_oracle import exact_round
from fractions import Fraction


def _textures(n, size, seed):
    return textured_sources(np.random.default_rng(seed), n, size)


def test_the_log_rom_and_the_taps_are_what_they_claim():
    for lf in (2, 5, 8, 12):
        assert log_rom(lf).tolist() == [int(math.floor(math.log1p(g) * 2 ** lf + 0.5)) for g in range(256)]
    for sigma, cf in ((1.0, 14), (4.0, 14), (2.3, 9), (0.7, 18)):
        q = kernel_taps(sigma, cf)
        assert int(q.sum()) == 1 << cf and np.array_equal(q, q[::-1])
        err = np.abs(q - gaussian_kernel(sigma) * 2 ** cf)
        assert np.delete(err, len(q) // 2).max() <= 0.5 and err.max() <= len(q)   # the centre takes the remainder
    assert len(kernel_taps(1.0, 14)) == 9 and len(kernel_taps(4.0, 14)) == 33      # cv2.GaussianBlur's sizes


def _exact(tpl, cfg: PrefilterConfig, shape: FilterShape) -> dict:
    """The engine in Python integers and Fractions, pixel by pixel (the rsqrt unit is the shared one,
    verified on its own in tests/test_units.py and tests/test_ncc_rsqrt.py)."""
    H, W = tpl.shape
    rom = [int(math.floor(math.log1p(g) * 2 ** cfg.log_frac + 0.5)) for g in range(256)]
    x = [[rom[v] if shape.log else int(v) for v in row] for row in tpl.tolist()]

    def refl(i, n):
        return -i if i < 0 else (2 * n - 2 - i if i >= n else i)

    def rnd(v, sh):
        return exact_round(Fraction(v, 2 ** sh), cfg.rounding)

    def blur(q):
        r = len(q) // 2
        rows = [[rnd(sum(q[t + r] * x[i][refl(j + t, W)] for t in range(-r, r + 1)), cfg.coef_frac - cfg.guard_bits)
                 for j in range(W)] for i in range(H)]
        return [[rnd(sum(q[t + r] * rows[refl(i + t, H)][j] for t in range(-r, r + 1)), cfg.coef_frac)
                 for j in range(W)] for i in range(H)]

    qi = [int(v) for v in kernel_taps(shape.inner_sigma_px, cfg.coef_frac)]
    qo = [int(v) for v in kernel_taps(shape.outer_sigma_px, cfg.coef_frac)]
    bi, bo = blur(qi), blur(qo)
    d = [[bi[i][j] - bo[i][j] for j in range(W)] for i in range(H)]
    n = H * W
    S = sum(map(sum, d))
    Q = sum(v * v for row in d for v in row)
    D = n * Q - S * S
    if D <= 0:
        G = 0
    else:
        y, k = rsqrt(np.array([D], np.int64), 0, cfg.rsqrt)
        c = int(math.floor(127.0 / shape.clip_sigma * 2 ** C_FRAC + 0.5))
        G = rnd(c * n * int(y[0]), cfg.rsqrt.frac + int(k[0]) + C_FRAC - cfg.gain_frac)
    img = [[min(255, max(0, 128 + rnd(v * G, cfg.gain_frac))) for v in row] for row in d]
    return {"inner": np.array(bi), "outer": np.array(bo), "d": np.array(d), "S": S, "Q": Q, "D": D, "G": G,
            "image": np.array(img, np.uint8)}


@pytest.mark.parametrize("cfg,shape", [
    (PrefilterConfig(), FilterShape(1.0, 2.0, 3.0, True)),
    (PrefilterConfig(log_frac=5, coef_frac=10, guard_bits=1, gain_frac=10, rounding=Rounding.TRUNCATE,
                     rsqrt=RsqrtConfig(lut_bits=6, frac=12)), FilterShape(0.8, 1.6, 2.0, True)),
    (PrefilterConfig(rounding=Rounding.HALF_AWAY, guard_bits=0), FilterShape(1.2, 2.4, 4.0, False)),
], ids=["default", "narrow", "plain_dog"])
def test_the_engine_matches_exact_integer_arithmetic(cfg, shape):
    for tpl in list(_textures(2, 14, 1)) + [np.full((12, 12), 77, np.uint8)]:
        got = model.prefilter_datapath(tpl, cfg, shape)
        want = _exact(tpl, cfg, shape)
        for name in ("inner", "outer", "d", "image"):
            assert np.array_equal(got[name], want[name]), name
        for name in ("S", "Q", "D", "G"):
            assert got[name] == want[name], name


def test_the_engine_agrees_with_the_pipelines_float_prefilter():
    from frontend.ml_matcher import CoarseConfig, coarse_prefilter

    cfg = PrefilterConfig()
    eq = tot = 0
    for tpl in _textures(6, 128, 2):
        f = reference.prefilter(tpl, cfg)
        assert np.array_equal(f.image, coarse_prefilter(tpl, CoarseConfig()))     # the float path itself
        x = model.prefilter(tpl, cfg)
        a, b = f.image.astype(float), x.image.astype(float)
        diff = np.abs(a - b)
        # the ln ROM's step (2**-9) times the normalization's gain: on a low-contrast texture a few
        # levels; what the FFT matcher sees, the normalized correlation of the two, stays > 0.995
        assert diff.max() <= 8
        a, b = a - a.mean(), b - b.mean()
        assert np.sum(a * b) / np.sqrt(np.sum(a * a) * np.sum(b * b)) > 0.995
        eq += int(np.sum(diff == 0))
        tot += diff.size
    assert eq >= 0.75 * tot


def test_a_flat_template_is_all_128_on_both_sides():
    flat = np.full((40, 40), 93, np.uint8)
    for side in (model, reference):
        assert np.all(side.prefilter(flat, PrefilterConfig()).image == 128)
    assert model.prefilter(flat, PrefilterConfig()).status["flat"]


def test_bad_input_is_refused_by_both_sides():
    cfg = PrefilterConfig()
    for bad, msg in ((np.zeros((40, 40), np.int16), "dtype int16"), (np.zeros((16, 40), np.uint8), "radius of 16 px"),
                     ([[1, 2], [3, 4]], "list")):
        for side in (model, reference):
            with pytest.raises(PrefilterError, match=msg):
                side.prefilter(bad, cfg)
    with pytest.raises(PrefilterError, match="outer_sigma_px 1.0 must exceed inner_sigma_px 2.0"):
        model.prefilter(np.zeros((40, 40), np.uint8), cfg, inner_sigma_px=2.0, outer_sigma_px=1.0)
    # a bool sigma was taken as 1.0, a string log as true
    for kw, msg in ((dict(inner_sigma_px=True), "prefilter.inner_sigma_px must be a finite number, got True"),
                    (dict(clip_sigma=-1.0), r"prefilter.clip_sigma must be in \(0.0, inf\], got -1.0"),
                    (dict(log="no"), "prefilter.log must be true or false, got 'no'")):
        with pytest.raises(PrefilterError, match=msg):
            FilterShape(**kw)
    with pytest.raises(ConfigError, match="prefilter.on_fpga must be true or false, got 'no'"):
        PrefilterConfig(on_fpga="no")
    with pytest.raises(PrefilterError, match="needs a kernel radius of 24 px|exceeds the engine's line buffers"):
        model.prefilter(np.zeros((64, 64), np.uint8), cfg, outer_sigma_px=6.0)
    with pytest.raises(PrefilterError, match="exceeds prefilter.max_template_px = 128"):
        model.prefilter(np.zeros((129, 129), np.uint8), cfg)


@pytest.mark.parametrize("kw,msg", [
    ({"log_frac": 13}, "prefilter.log_frac must be an integer in 2..12, got 13"),
    ({"gain_frac": 24, "rsqrt": RsqrtConfig(lut_bits=6, frac=6)}, "prefilter.gain_frac = 24 exceeds prefilter.rsqrt.frac"),
    ({"max_template_px": 256, "log_frac": 12, "guard_bits": 8}, "exact statistics exceed 62 bits"),
])
def test_impossible_configurations_name_their_field(kw, msg):
    with pytest.raises(ConfigError, match=msg):
        PrefilterConfig(**kw)


def test_the_datapath_preset_keeps_the_default_at_16_bits_and_fits_every_width():
    from hdl_models.presets import DATAPATH_BITS, with_datapath

    d = FrontendConfig()
    assert with_datapath(d, 16).prefilter == d.prefilter
    for b in DATAPATH_BITS:
        cfg = with_datapath(d, b).prefilter                 # validated by its own __post_init__
        tpl = _textures(1, 64, 3)[0]
        assert model.prefilter(tpl, cfg).image.shape == (64, 64)


def test_the_engine_enters_the_frame_only_on_the_fpga():
    from hdl_models.timing import frontend_timing

    base = FrontendConfig()
    off = frontend_timing(base)
    on = frontend_timing(dataclasses.replace(base, prefilter=dataclasses.replace(base.prefilter, on_fpga=True)))
    assert not any(r.engine == "prefilter" for r in off.rows)
    row = next(r for r in on.rows if r.engine == "prefilter")
    T = base.fft_match.template_size
    assert row.interval == 2 * T * T and row.ops_per_frame == base.platform.fft_matches_per_frame
    assert on.frame_hz < off.frame_hz           # in series before the FFT engine's matches
    assert on.engine_resources["prefilter"]["dsp"] > 0


def test_the_coarse_step_runs_the_engine_when_selected():
    from frontend.stages import StageSelection, Stages

    d = FrontendConfig()
    float_step = Stages(StageSelection(all="fixed"), d).step("template_prefilter")
    st = Stages(StageSelection(all="fixed", prefilter="fixed"), d)
    tpl = _textures(1, 64, 4)[0]
    assert np.array_equal(float_step(tpl).image, reference.prefilter(tpl, d.prefilter).image)
    assert np.array_equal(st.step("template_prefilter")(tpl).image, model.prefilter(tpl, d.prefilter).image)
    assert st.calls["prefilter"] == 1


@pytest.mark.slow
def test_the_coarse_alignment_holds_on_the_bit_accurate_prefilter_at_a_low_sun():
    """The harness of tests/test_ml_matcher_coarse.py (20 deg sun, the map at its specifications,
    four ML phase 2 images): the engine's pre-filter aligns as many images as the float one."""
    import sim
    from studies.coarse_probe import drawn_priors, probe_coarse, scenario_dict, summarize

    w = sim.load_world("short", seed=1, **scenario_dict(1.0, 20.0, 195.0))
    evs = [e for e in w.image_schedule if e.ml][:16:4]
    frames = drawn_priors(w, evs, sigma_p_m=30.0, sigma_theta_deg=0.02, seed=3)
    rates = {}
    for kind in ("float", "fixed"):
        rows = probe_coarse(w, frames, "float", config={"coarse": {"prefilter": "log_dog"},
                                                        "stages": {"prefilter": kind}}, seed=1)
        rates[kind] = summarize(rows)["all"]["rate"]
    assert rates["fixed"] >= rates["float"] >= 0.75, rates


@pytest.mark.parametrize("coarse,msg", [
    ({"template_px": 192}, "stages.prefilter = fixed: coarse.template_px = 192 exceeds the engine's prefilter.max_template_px = 128"),
    ({"prefilter_outer_sigma_px": 5.0}, "needs a kernel radius of 20 px, beyond the engine's prefilter.max_radius_px = 16"),
])
def test_a_pipeline_the_engine_cannot_serve_is_refused_before_any_image(coarse, msg):
    from frontend.pipeline import PipelineError, load_pipeline_config, make_frontend

    cfg = load_pipeline_config({"coarse": coarse, "stages": {"prefilter": "fixed"}})
    with pytest.raises(PipelineError, match=msg.replace("(", r"\(")):
        make_frontend("fixed", config=cfg)
    make_frontend("fixed", config=load_pipeline_config({"coarse": coarse}))     # the float pre-filter serves it
