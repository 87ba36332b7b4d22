"""The coarse alignment's pre-filter (CoarseConfig.prefilter) and the coarse-alignment harness
(studies.coarse_probe) at a low descent sun."""

import numpy as np
import pytest

import sim
from fixedpoint.errors import ConfigError
from frontend.ml_matcher import CoarseAligner, CoarseConfig, coarse_prefilter, hypothesis_rank
from studies.coarse_probe import drawn_priors, probe_coarse, scenario_dict, summarize


def _texture(shape=(160, 160), seed=0):
    import cv2

    rng = np.random.default_rng(seed)
    a = cv2.GaussianBlur(rng.standard_normal(shape).astype(np.float32), (0, 0), 1.2)
    return np.exp(0.25 * a / a.std())       # an albedo-like multiplicative texture around 1


def test_prefilter_none_is_the_identity():
    assert CoarseConfig().prefilter == "log_dog" and CoarseConfig().hypothesis_score == "significance"
    cfg = CoarseConfig(prefilter="none")
    img = np.random.default_rng(1).integers(0, 256, (40, 50)).astype(np.uint8)
    assert coarse_prefilter(img, cfg) is img

    class M:
        ortho = img
    m = M()
    assert CoarseAligner(None, cfg).ortho(m) is m.ortho           # the map window: the map itself
    f = CoarseAligner(None, CoarseConfig(prefilter="log_dog")).ortho(m)
    assert f.dtype == np.uint8 and f.shape == img.shape and f is not img
    for bad, msg in (({"prefilter": "sobel"}, "prefilter: must be one of none, dog, log_dog"),
                     ({"prefilter_inner_sigma_px": 0.0}, "prefilter_inner_sigma_px: must be a number > 0"),
                     ({"prefilter_outer_sigma_px": 1.0}, "prefilter_outer_sigma_px: must exceed"),
                     ({"prefilter_clip_sigma": float("nan")}, "prefilter_clip_sigma")):
        with pytest.raises(ConfigError, match=msg):
            CoarseConfig(**bad)


def test_hypothesis_rank_peak_and_significance_weighs_the_template_size():
    cfg = CoarseConfig(hypothesis_score="peak")
    assert hypothesis_rank(0.498, 32, cfg) == 0.498 > hypothesis_rank(0.494, 128, cfg)
    sig = CoarseConfig(hypothesis_score="significance")
    # 3800 m, 25 deg sun: a 32-px template's chance peak against the true 128-px one
    assert hypothesis_rank(0.494, 128, sig) > 3 * hypothesis_rank(0.498, 32, sig)
    assert np.isfinite(hypothesis_rank(1.0, 128, sig)) and hypothesis_rank(-0.2, 64, sig) < 0
    with pytest.raises(ConfigError, match="hypothesis_score"):
        CoarseConfig(hypothesis_score="z")


def test_log_dog_removes_a_slow_multiplicative_shading_that_the_grey_levels_keep():
    """An albedo texture under a slowly varying light (a shading ramp of 3:1 across the
    template): its log-DoG is nearly that of the texture alone, its grey levels are not."""
    alb = _texture()
    yy, xx = np.mgrid[0:160, 0:160]
    light = 0.5 + 0.5 * np.sin(xx / 40.0) * np.cos(yy / 55.0) ** 2 + 0.25
    a = np.clip(110 * alb, 0, 255).astype(np.uint8)
    b = np.clip(110 * alb * light, 0, 255).astype(np.uint8)

    def corr(x, y):
        x, y = x.astype(float) - x.mean(), y.astype(float) - y.mean()
        return float((x * y).sum() / np.sqrt((x * x).sum() * (y * y).sum()))

    cfg = CoarseConfig(prefilter="log_dog")
    fa, fb = coarse_prefilter(a, cfg), coarse_prefilter(b, cfg)
    assert corr(fa, fb) > 0.99 > 0.85 > corr(a, b)   # measured 0.999 and 0.79
    assert abs(float(fa.mean()) - 128.0) < 3.0 and fa.min() >= 0 and fa.max() <= 255
    # the linear DoG keeps the shading's modulation of the texture's contrast (measured 0.983)
    d = CoarseConfig(prefilter="dog")
    assert corr(coarse_prefilter(a, d), coarse_prefilter(b, d)) < corr(fa, fb) - 0.01


@pytest.fixture(scope="module")
def low_sun_world():
    # the realistic world (map product at its specifications, the descent camera's effects) of
    # the last 120 s (ML phase 2 from ~1150 m), the descent sun 20 deg high and 60 deg in
    # azimuth from the map's (40 deg at 135 deg)
    return sim.load_world("short", seed=1, **scenario_dict(1.0, 20.0, 195.0))


def test_coarse_harness_at_a_low_sun_and_the_log_dog_prefilter(low_sun_world):
    """The harness on four ML phase 2 images with the prior a filter has at that phase's start
    (30 m per axis, 0.02 deg): the log-DoG pre-filter with the size-fair ranking of the height
    hypotheses aligns at least as many as the grey levels, and at least three of the four."""
    w = low_sun_world
    evs = [e for e in w.image_schedule if e.ml][:16:4]
    frames = drawn_priors(w, evs, sigma_p_m=30.0, sigma_theta_deg=0.02, seed=3)
    rates = {}
    for pf, rank in (("none", "peak"), ("log_dog", "significance")):
        rows = probe_coarse(w, frames, "float", config={"coarse": {"prefilter": pf, "hypothesis_score": rank}},
                            seed=1)
        assert all(r["coarse_used"] for r in rows) and len(rows) == 4
        s = summarize(rows)["all"]
        assert s["images"] == 4
        rates[pf] = s["rate"]
        for r in rows:
            assert r["correct"] == (r["ok"] and r["err_m"] <= r["tol_m"])
    assert rates["log_dog"] >= max(rates["none"], 0.75), rates
