"""The FFT map matcher: agreement with OpenCV and with its float reference, the map-spectrum reuse,
flat regions, and bad input.

Images: real photographs and textures that ship inside scikit-image (``skimage.data``: moon,
camera, brick, grass, gravel, astronaut, coffee, immunohistochemistry - no download), cut by
``frontend.fft_stats.match_cases``: the template is cut from the map at a textured position
(std >= 12 grey levels) and given a gain (0.8..1.2), an offset (-20..20) and Gaussian noise
(sigma 3), rounded to u8.
"""

import cv2
import numpy as np
import pytest

from frontend import fft_match_ref
from frontend.fft_stats import match_cases, match_study
from fixedpoint import Format
from hdl_models.fft import FFTConfig
from hdl_models.fft_match import FFTError, FFTMatchConfig, fft_match, map_spectrum


@pytest.fixture(scope="module")
def small_cfg():
    return FFTMatchConfig(template_size=64, fft=FFTConfig(size=256))


def test_fixed_peak_equals_opencv_on_at_least_99_percent_of_textured_cases(small_cfg):
    """240 cases, 64 x 64 templates in 256 x 256 maps, 8 images: >= 99 % the same integer peak as
    cv2.matchTemplate(TM_CCOEFF_NORMED), and the float reference agrees everywhere."""
    out = match_study(small_cfg, cases=240, seed=11)
    assert out["cases"] == 240 and len(out["images"]) == 8
    assert out["agree_cv2_rate"] >= 0.99, [r for r in out["records"] if r["fixed"] != r["cv2"]]
    assert out["agree_float_rate"] >= 0.99
    assert out["overflows"] == 0
    assert out["peak_value_error_max"] < 0.02
    for r in out["records"]:
        assert r["float"] == r["cv2"] or abs(r["float_peak"] - r["cv2_peak"]) < 1e-4


def test_full_size_128_in_1024_matches_opencv():
    """The design case: 128 x 128 templates in 1024 x 1024 maps (default configuration), 6 cases
    from moon, camera and gravel (2x upsampled to 1024)."""
    cfg = FFTMatchConfig()
    assert (cfg.map_size, cfg.template_size) == (1024, 128)
    cases = match_cases(cfg, 6, seed=2, images=("moon", "camera", "gravel"))
    out = match_study(cfg, cases_list=cases)
    assert out["agree_cv2"] == 6 and out["at_truth"] == 6
    assert out["peak_value_error_max"] < 0.01


def test_surface_is_tm_ccoeff_normed(small_cfg):
    """The whole surface, fixed and float, against OpenCV (float64 inputs)."""
    tp, mp, truth, _ = match_cases(small_cfg, 1, seed=3)[0]
    ref = cv2.matchTemplate(mp.astype(np.float32), tp.astype(np.float32), cv2.TM_CCOEFF_NORMED)
    fx = fft_match(tp, mp, small_cfg)
    fl = fft_match_ref.fft_match(tp, mp, small_cfg)
    assert fx.score.shape == fl.score.shape == ref.shape == (193, 193)
    assert fx.score.dtype == np.int64 and fx.score_format == small_cfg.score
    assert np.abs(fl.score_float - ref).max() < 2e-4
    assert np.abs(fx.score_float - ref).max() < 0.02
    assert np.sqrt(np.mean((fx.score_float - ref) ** 2)) < 2e-3
    assert fx.offset == fl.offset == tuple(truth)


def test_map_spectrum_is_reusable_and_checked(small_cfg):
    """A stored spectrum gives bit-identical results; one of another map or design is refused."""
    cases = match_cases(small_cfg, 2, seed=4, images=("moon", "gravel"))
    (tp, mp, _, _), (tp2, mp2, _, _) = cases
    ms = map_spectrum(mp, small_cfg)
    a = fft_match(tp, mp, small_cfg)
    b = fft_match(tp, mp, small_cfg, ms)
    c = fft_match(tp, None, small_cfg, map_spectrum=ms)
    assert a.offset == b.offset == c.offset and a.peak == b.peak == c.peak
    assert np.array_equal(a.score, b.score) and np.array_equal(a.score, c.score)
    with pytest.raises(FFTError, match="different map window"):
        fft_match(tp, mp2, small_cfg, ms)
    # the map beside a stored spectrum is compared, not converted: any integer dtype of the same
    # values is that map; one pixel off, or the caller's array changed afterwards, is another
    d = fft_match(tp, mp.astype(np.int64), small_cfg, ms)
    assert np.array_equal(d.score, a.score)
    one_off = mp.copy()
    one_off[7, 9] ^= 1
    with pytest.raises(FFTError, match="different map window"):
        fft_match(tp, one_off, small_cfg, ms)
    assert not ms.map_u8.flags.writeable and not np.shares_memory(ms.map_u8, mp)
    with pytest.raises(FFTError, match="values must lie in 0..255"):
        fft_match(tp, mp.astype(np.int16) + 256, small_cfg, ms)
    other = FFTMatchConfig(template_size=64, fft=FFTConfig(size=256, rounding="TRUNCATE"))
    with pytest.raises(FFTError, match="different fft_match configuration"):
        fft_match(tp, mp, other, ms)
    with pytest.raises(FFTError, match="float reference"):
        fft_match(tp, mp, small_cfg, fft_match_ref.map_spectrum(mp, small_cfg))
    with pytest.raises(FFTError, match="bit-accurate model"):
        fft_match_ref.fft_match(tp, mp, small_cfg, ms)
    fl = fft_match_ref.fft_match(tp, None, small_cfg, fft_match_ref.map_spectrum(mp, small_cfg))
    assert fl.offset == a.offset


def test_flat_map_region_scores_zero_like_opencv(small_cfg):
    """Windows inside a constant patch have zero variance: score exactly 0 (OpenCV gives 0)."""
    tp, mp, _, _ = match_cases(small_cfg, 1, seed=5)[0]
    mp = mp.copy()
    mp[100:200, 20:140] = 77
    fx = fft_match(tp, mp, small_cfg)
    fl = fft_match_ref.fft_match(tp, mp, small_cfg)
    ref = cv2.matchTemplate(mp, tp, cv2.TM_CCOEFF_NORMED)
    inside = (slice(100, 200 - 64 + 1), slice(20, 140 - 64 + 1))
    assert np.all(fx.score[inside] == 0) and np.all(fl.score[inside] == 0)
    assert np.all(np.abs(ref[inside]) < 1e-6)
    assert np.isfinite(fl.score).all() and fx.status["flat_windows"] == 37 * 57
    # a completely flat map: every score 0, no NaN, a defined (ambiguous) result
    flat = np.full((256, 256), 9, np.uint8)
    r = fft_match(tp, flat, small_cfg)
    assert np.all(r.score == 0) and r.peak == 0 and r.ambiguity == 1.0
    assert np.all(fft_match_ref.fft_match(tp, flat, small_cfg).score == 0)


def test_ambiguity_separates_unique_from_repeated_texture(small_cfg):
    """A template of a periodic pattern has a second peak as high as the first; a lunar crop not."""
    tp, mp, _, _ = match_cases(small_cfg, 1, seed=6, images=("moon",), noise_sigma=1.0)[0]
    unique = fft_match(tp, mp, small_cfg)
    yy, xx = np.mgrid[:256, :256]
    stripes = (128 + 100 * np.sin(2 * np.pi * xx / 32) * np.cos(2 * np.pi * yy / 48)).astype(np.uint8)
    rep = fft_match(stripes[40:104, 40:104], stripes, small_cfg)
    assert unique.ambiguity < 0.8 < rep.ambiguity
    assert rep.second_value > 0.95
    fl = fft_match_ref.fft_match(stripes[40:104, 40:104], stripes, small_cfg)
    assert fl.ambiguity > 0.95


@pytest.mark.parametrize("template,map_,msg", [
    (np.zeros((64, 64), np.uint8) + 5, None, "template is flat"),
    (np.ones((300, 300), np.uint8), None, "larger than the map window 256 x 256"),
    (np.ones((32, 32), np.uint8), None, "the configuration's is 64 x 64"),
    ("rnd", np.ones((128, 128), np.uint8), "map window is 128 x 128"),
    ("rnd", np.ones((32, 32), np.uint8), "larger than the map window 32 x 32"),
    (np.full((64, 64), 1.5), None, "dtype float64"),
    ("rnd", np.full((256, 256), 300), "values must lie in 0..255"),
])
def test_bad_input_is_a_clear_error(small_cfg, template, map_, msg):
    rng = np.random.default_rng(0)
    if isinstance(template, str):
        template = rng.integers(0, 256, (64, 64)).astype(np.uint8)
    if map_ is None:
        map_ = rng.integers(0, 256, (256, 256)).astype(np.uint8)
    for impl in (fft_match, fft_match_ref.fft_match):
        with pytest.raises(FFTError, match=msg):
            impl(template, map_, small_cfg)


def test_config_errors_name_the_field():
    from fixedpoint.errors import ConfigError
    from fixedpoint.settings import from_dict

    with pytest.raises(ConfigError, match="fft_match.template_size must be in 2..256"):
        FFTMatchConfig(template_size=300, fft=FFTConfig(size=256))
    with pytest.raises(ConfigError, match="fft_match.fft.size must be a power of two"):
        from_dict(FFTMatchConfig, {"fft": {"size": 1000}}, "fft_match")
    with pytest.raises(ConfigError, match="rsqrt_mantissa_bits must be even"):
        FFTMatchConfig(rsqrt_mantissa_bits=21)
    with pytest.raises(ConfigError, match="fft_match.score frac"):
        FFTMatchConfig(score="s16.0")
    with pytest.raises(ConfigError, match="vector_template_size"):
        FFTMatchConfig(vector_template_size=100)
    with pytest.raises(ConfigError, match="fft_match.rsqrt_algorithm: 'cordic' is not one of NEWTON, DIGIT_RECURRENCE"):
        from_dict(FFTMatchConfig, {"rsqrt_algorithm": "cordic"}, "fft_match")
    # the NEWTON unit's own fields: the unit's bounds under our names, and only with NEWTON
    with pytest.raises(ConfigError, match="fft_match.rsqrt_lut_bits must be an integer in 2..16"):
        FFTMatchConfig(rsqrt_algorithm="newton", rsqrt_lut_bits=17)
    with pytest.raises(ConfigError, match="fft_match.rsqrt_newton_steps must be an integer in 0..4, got 5"):
        from_dict(FFTMatchConfig, {"rsqrt_algorithm": "NEWTON", "rsqrt_newton_steps": 5}, "fft_match")
    with pytest.raises(ConfigError, match="fft_match.rsqrt_newton_rounding = HALF_EVEN applies to rsqrt_algorithm "
                                          "= NEWTON only"):
        from_dict(FFTMatchConfig, {"rsqrt_newton_rounding": "HALF_EVEN"}, "fft_match")


def test_the_newton_rsqrt_runs_the_matcher_within_the_units_error():
    """fft_match.rsqrt_algorithm = NEWTON really runs the stage: map_spectrum stores the energies'
    (y, e) in the digit recurrence's convention (e the same, y within the two units' errors), and
    the score surface stays within the resulting error of the default's, with the same peaks."""
    import math

    from hdl_models.units.params import RsqrtAlgorithm
    from hdl_models.units.rsqrt import RsqrtConfig, digits_error_bound, max_relative_error

    base = FFTMatchConfig(template_size=24, fft=FFTConfig(size=128))
    newton = FFTMatchConfig(template_size=24, fft=FFTConfig(size=128), rsqrt_algorithm="newton")
    assert newton.rsqrt_algorithm is RsqrtAlgorithm.NEWTON
    R, mfrac = base.rsqrt_bits, base.rsqrt_mantissa_bits - 2
    assert newton.newton_unit() == RsqrtConfig(frac=R)  # the unit's defaults, frac = R
    err = max_relative_error(newton.newton_unit()) + digits_error_bound(mfrac, R)
    rng = np.random.default_rng(12)
    img = cv2.GaussianBlur(rng.integers(0, 256, (160, 160)).astype(np.uint8), (5, 5), 1.2)
    mp = img[:128, :128].copy()
    mp[:30, :40] = 50  # flat windows
    msa, msb = map_spectrum(mp, base), map_spectrum(mp, newton)
    assert np.array_equal(msa.box_var, msb.box_var) and np.array_equal(msa.rsqrt_e, msb.rsqrt_e)
    flat = msa.box_var == 0
    assert flat.any() and not msb.rsqrt_y[flat].any() and msb.rsqrt_y[~flat].all()
    assert np.abs(msb.rsqrt_y - msa.rsqrt_y).max() <= math.ceil(err * 2 ** R)
    S = base.score.frac
    # |score| <= 1; y_T y_I moves by 2 err, and p', the score and b' round once more each
    bound = math.floor((2 * err + 2.0 ** -(R - 2)) * 2 ** S) + 2
    worst = 0
    for y0, x0 in ((40, 50), (70, 20), (10, 90)):
        tp = mp[y0:y0 + 24, x0:x0 + 24].copy()
        a, b = fft_match(tp, mp, base), fft_match(tp, mp, newton)
        assert a.offset == b.offset == (y0, x0)
        worst = max(worst, int(np.abs(a.score - b.score).max()))
    assert 0 < worst <= bound
    # the unit's fields are the unit's: a 6-bit ROM without a Newton step is another y, within
    # that unit's own (larger) error, and the same exponents
    small = FFTMatchConfig(template_size=24, fft=FFTConfig(size=128), rsqrt_algorithm="newton", rsqrt_lut_bits=6,
                           rsqrt_newton_steps=0)
    msc = map_spectrum(mp, small)
    err_s = max_relative_error(small.newton_unit()) + digits_error_bound(mfrac, R)
    assert np.array_equal(msc.rsqrt_e, msa.rsqrt_e) and not np.array_equal(msc.rsqrt_y, msb.rsqrt_y)
    assert err_s > err and np.abs(msc.rsqrt_y - msa.rsqrt_y).max() <= math.ceil(err_s * 2 ** R)


def test_rsqrt_unit_is_the_exact_floor():
    """y = floor(2**P / sqrt(m)) for the normalized mantissa m, checked with Python's math.isqrt on
    edge values (powers of two, their neighbours, the largest energies) and random ones, for two
    designs; and 1/sqrt(A) ~= y 2**-(P + e/2) to the stated precision."""
    import math

    from hdl_models.units.rsqrt import rsqrt_digits_block

    rng = np.random.default_rng(8)
    edge = [1, 2, 3, 4, 5, 2 ** 20 - 1, 2 ** 20, 2 ** 21 + 1, 2 ** 22 - 1, 2 ** 22, 2 ** 40 + 12345, 2 ** 60 - 1]
    a = np.array(edge + list(rng.integers(1, 2 ** 60, 3000)) + [0], np.int64)
    for k2, rbits in ((22, 20), (16, 12), (32, 16)):
        y = np.empty_like(a)
        k = np.empty_like(a)
        # the shared unit's digit recurrence, mantissa 2K - 2 fractional bits, in the matcher's
        # exponent convention e = 2k - (2K - 2) (what map_spectrum stores)
        rsqrt_digits_block(0, a.size, a, 0, k2 - 2, rbits, y, k)
        e = np.where(a > 0, 2 * k - (k2 - 2), 0)
        P = k2 // 2 + rbits - 1
        for ai, yi, ei in zip(a.tolist(), y.tolist(), e.tolist()):
            if ai == 0:
                assert yi == 0
                continue
            ee = ai.bit_length() - k2
            ee += ee & 1
            m = ai >> ee if ee >= 0 else ai << -ee
            assert 2 ** (k2 - 2) <= m < 2 ** k2 and ei == ee
            assert yi == math.isqrt((1 << (2 * P)) // m)
            assert 2 ** (rbits - 1) <= yi <= 2 ** rbits
            rel = yi * 2.0 ** -(P + ei / 2) * math.sqrt(ai) - 1
            assert -2.0 ** -(rbits - 2) < rel <= 2.0 ** -(k2 - 3)


def test_match_study_over_fft_configurations():
    """The statistics a word-length study needs, over a list of FFT cores on the same cases: the
    8-bit core loses agreement and peak accuracy, the default keeps both."""
    from frontend.fft_stats import match_study_over
    from fixedpoint import Format

    cores = [FFTConfig(size=128, input=Format(8, 7), twiddle_width=8, transpose_width=8), FFTConfig(size=128)]
    rows = match_study_over(cores, template_size=32, cases=24, seed=3)
    assert [r["config"]["input"] for r in rows] == ["s8.7", "s18.17"] and all(r["cases"] == 24 for r in rows)
    coarse, fine = rows
    assert fine["agree_cv2_rate"] == 1.0 and fine["peak_value_error_max"] < 0.01
    assert coarse["peak_value_error_max"] > 10 * fine["peak_value_error_max"]


@pytest.mark.parametrize("fft_kw, rounding", [
    ({}, "HALF_EVEN"),
    ({"rounding": "TRUNCATE"}, "TRUNCATE"),
    ({}, "HALF_AWAY"),
    ({"scaling": "scaled", "schedule": (1, 1, 0, 1, 1, 0, 1)}, "HALF_EVEN"),
    ({"scaling": "unscaled", "input": Format(12, 11), "transpose_width": 16}, "TRUNCATE"),
    ({"input": Format(12, 11), "transpose_width": 14, "twiddle_width": 12}, "HALF_UP"),
])
@pytest.mark.parametrize("real_fft", [False, True])
def test_matcher_fast_path_equals_the_traced_datapath(fft_kw, rounding, real_fft):
    """The matcher's fast path (the template's rows only into the FFT, narrow words, no kept
    intermediates, peaks from per-row maxima) gives every bit the traced datapath gives: surface,
    offset, peak, second and status; on a map with a flat patch and on a periodic map (ties);
    in the full-plane design and in the real-signal one."""
    cfg = FFTMatchConfig(template_size=24, fft=FFTConfig(size=128, **fft_kw), rounding=rounding, real_fft=real_fft)
    cases = [c[:2] for c in match_cases(cfg, 2, seed=5)]
    tp, mp = cases[0]
    flat = mp.copy()
    flat[10:70, 20:90] = 117
    rng = np.random.default_rng(1)
    tile = rng.integers(0, 256, (16, 16))
    periodic = np.tile(tile, (8, 8)).astype(np.uint8)
    cases += [(tp, flat), (periodic[:24, :24].copy(), periodic)]
    for tp, mp in cases:
        fast = fft_match(tp, mp, cfg)
        full = fft_match(tp, mp, cfg, trace=True)
        assert np.array_equal(fast.score, full.score)
        assert (fast.offset, fast.peak, fast.second) == (full.offset, full.peak, full.second)
        assert fast.status == full.status


def test_score_products_are_32_bit_only_where_the_operands_fit():
    """narrow_scores holds for the default design and not where an operand can pass 32 bits (a
    correlation register wider than 32 bits, the Newton rsqrt); the traced operands of a real
    match lie within the bounds it assumes (the bits themselves: the fast-equals-traced test,
    whose traced path multiplies in 64 bits)."""
    from hdl_models.fft_match import corr_format, narrow_scores

    assert narrow_scores(FFTMatchConfig()) and corr_format(FFTMatchConfig()).word == 31
    assert not narrow_scores(FFTMatchConfig(template_size=512))  # C: 35 bits
    assert not narrow_scores(FFTMatchConfig(rsqrt_algorithm="newton"))
    cfg = FFTMatchConfig(template_size=24, fft=FFTConfig(size=128))
    assert narrow_scores(cfg)
    tp, mp, _, _ = match_cases(cfg, 1, seed=9)[0]
    res = fft_match(tp, mp, cfg, trace=True)
    n, R = cfg.template_size ** 2, cfg.rsqrt_bits
    assert np.abs(res.trace["corr"]).max() < 2 ** (corr_format(cfg).word - 1)
    assert np.abs(res.trace["box_sum"]).max() <= 255 * n
    ms = map_spectrum(mp, cfg)
    assert 0 <= ms.rsqrt_y.min() and ms.rsqrt_y.max() <= 2 ** R
    assert ms.box_sum.dtype == ms.rsqrt_y.dtype == np.int32  # (the words the score pass reads)


def test_peaks_from_row_maxima_equal_the_contract_rule():
    """peaks_rows (the model's kernel) against the contract's peak rule (plain numpy): first maximum
    in C order, second outside the exclusion radius, on surfaces with many ties and with no pixel
    outside."""
    from hdl_models import fft_match_kernels as MK
    from hdl_models.contracts.fft_match import peaks

    rng = np.random.default_rng(4)
    for k in range(300):
        shape = tuple(rng.integers(1, 30, 2))
        s = rng.integers(-3, 4, shape).astype(np.int64)
        radius = int(rng.integers(0, 12))
        rmax = s.max(axis=1)
        rarg = s.argmax(axis=1)
        got = MK.peaks_rows(s, rmax, rarg, radius)
        want = peaks(s, radius)
        assert got[:3] == want[:3] and got[4] == want[4], (k, shape, radius)
        if want[4]:
            assert got[3] == want[3]


def test_real_fft_design_matches_like_the_full_plane_one(small_cfg):
    """fft_match.real_fft (two real rows per FFT frame, the half spectrum, the inverse on the rows
    the score reads): on the 240 textured cases of the full design's test, >= 99 % OpenCV's peak,
    no overflow, the peak value as close to OpenCV's; its surface differs from the full design's
    by FFT rounding only (below 2**-6 of the score's unit: 256 LSB of s16.14), and a spectrum of one design is refused by
    the other."""
    import dataclasses

    real = dataclasses.replace(small_cfg, real_fft=True)
    out = match_study(real, cases=240, seed=11)
    assert out["agree_cv2_rate"] >= 0.99 and out["overflows"] == 0
    assert out["peak_value_error_max"] < 0.02
    tp, mp, truth, _ = match_cases(small_cfg, 1, seed=3)[0]
    ref = cv2.matchTemplate(mp.astype(np.float32), tp.astype(np.float32), cv2.TM_CCOEFF_NORMED)
    a, b = fft_match(tp, mp, small_cfg), fft_match(tp, mp, real)
    assert a.offset == b.offset == tuple(truth)
    assert np.abs(b.score_float - ref).max() < 0.02 and np.sqrt(np.mean((b.score_float - ref) ** 2)) < 2e-3
    assert 0 < np.abs(a.score - b.score).max() < 2 ** (small_cfg.score.frac - 6)
    spec = map_spectrum(mp, real)
    assert spec.re.shape == (small_cfg.map_size // 2 + 1, small_cfg.map_size)
    assert fft_match(tp, None, real, spec).offset == b.offset
    with pytest.raises(FFTError, match="different fft_match configuration"):
        fft_match(tp, None, small_cfg, spec)


def test_real_fft_is_recorded_only_when_set():
    from fixedpoint.errors import ConfigError
    from fixedpoint.settings import from_dict, to_dict

    assert "real_fft" not in to_dict(FFTMatchConfig())
    assert to_dict(FFTMatchConfig(real_fft=True))["real_fft"] is True
    assert from_dict(FFTMatchConfig, {"real_fft": True}, "fft_match").real_fft is True
    with pytest.raises(ConfigError, match="fft_match.real_fft must be true or false, got 'yes'"):
        FFTMatchConfig(real_fft="yes")
