"""NCC correlator: scores against the exact NCC and OpenCV, peaks, subpixel, datapath, bad input."""

import math
from fractions import Fraction

import cv2
import numpy as np
import pytest
from numpy.lib.stride_tricks import sliding_window_view

import fixedpoint as fp
from fixedpoint import Format, Rounding
from fixedpoint.errors import ConfigError, WorkbenchError
from frontend import ncc_ref, warp_ncc_stats
from hdl_models.ncc import NCCConfig, NCCError, NCCResult, Subpixel, div_round, ncc
from hdl_models.units.params import RsqrtAlgorithm
from hdl_models.units.rsqrt import RsqrtConfig, digits_error_bound, max_relative_error, rsqrt
from tests.fixedpoint_oracle import exact_round


def exact_ncc(t: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, dict]:
    """Zero-mean NCC from exact int64 sums (sliding windows), float64 only at the division."""
    t = t.astype(np.int64)
    P = sliding_window_view(w.astype(np.int64), t.shape[-2:], axis=(-2, -1))
    n = t.shape[-1] * t.shape[-2]
    stp = np.einsum("kijab,kab->kij", P, t)
    sp = P.sum(axis=(-2, -1))
    spp = (P * P).sum(axis=(-2, -1))
    st = t.sum(axis=(-2, -1))[:, None, None]
    stt = (t * t).sum(axis=(-2, -1))[:, None, None]
    num = n * stp - st * sp
    den_t = n * stt - st * st
    den_w = n * spp - sp * sp
    with np.errstate(divide="ignore", invalid="ignore"):
        s = num / np.sqrt(den_t.astype(np.float64) * den_w.astype(np.float64))
    s[(den_w == 0) | (den_t == 0).repeat(den_w.shape[1], 1).repeat(den_w.shape[2], 2)] = 0.0
    return s, {"num": num, "den_w": den_w, "den_t": den_t[:, 0, 0], "sum_w": sp, "sum_ww": spp, "sum_tw": stp,
               "sum_t": st[:, 0, 0], "sum_tt": stt[:, 0, 0]}


@pytest.fixture(scope="module")
def cases():
    """The JPL workload: 100 templates of 21x21 in 100x100 windows of real texture, plus 1200 smaller."""
    big = warp_ncc_stats.ncc_cases(100, seed=21, template=21, window=100)
    small = warp_ncc_stats.ncc_cases(1200, seed=22, template=21, window=40)
    return big, small


@pytest.fixture(scope="module")
def results(cases):
    (tb, wb, _), (ts, ws, _) = cases
    return ((ncc(tb, wb, keep_sums=True), exact_ncc(tb, wb)), (ncc(ts, ws), exact_ncc(ts, ws)))


def test_scores_within_2_to_minus_10_of_exact_ncc(results):
    for fixed, (exact, sums) in results:
        assert fixed.score.dtype == np.int64 and fixed.score_fmt == Format(16, 14)
        err = np.abs(fixed.score_value - exact)
        assert err.max() <= 2.0 ** -10
        assert err.max() <= 2.0 ** -14  # in fact: the score LSB and the rsqrt's 2**-18.9
    fixed, (exact, sums) = results[0]
    for name, v in sums.items():  # the exact intermediates are the exact sums, bit for bit
        assert np.array_equal(fixed.sums[name], v), name


def test_scores_match_opencv_where_its_float32_is_accurate(cases, results):
    (tb, wb, _), _ = cases
    fixed, (exact, sums) = results[0]
    cv = np.stack([cv2.matchTemplate(wb[k], tb[k], cv2.TM_CCOEFF_NORMED) for k in range(100)])
    std = np.sqrt(sums["den_w"]) / 441
    keep = std >= 16  # OpenCV's float32 error grows like 0.005 / std: 3e-4 at 16 grey levels
    assert keep.mean() > 0.4
    assert np.abs(fixed.score_value - cv)[keep].max() <= 2.0 ** -10
    # and OpenCV itself is the exact NCC there, to float32 accuracy
    assert np.abs(cv - exact)[keep].max() < 1e-3


def test_integer_peaks_agree_on_unambiguous_cases(cases, results):
    total, agree = 0, 0
    for fixed, (exact, _) in results:
        s = exact.reshape(exact.shape[0], -1)
        top2 = np.sort(s, axis=1)[:, -2:]
        unamb = top2[:, 1] - top2[:, 0] > 2.0 ** -9
        ep = np.stack(np.unravel_index(np.argmax(s, axis=1), exact.shape[1:]), axis=1)
        total += int(unamb.sum())
        agree += int(np.sum(np.all(ep == fixed.peak, axis=1) & unamb))
    assert total >= 1000
    assert agree / total >= 0.999


def test_float_reference_same_interface(cases, results):
    (tb, wb, truth), _ = cases
    fixed, (exact, _) = results[0]
    fl = ncc_ref.ncc(tb, wb)
    assert isinstance(fl, NCCResult) and not fl.is_fixed and fixed.is_fixed
    assert np.abs(fl.score - exact).max() < 1e-12
    assert fl.peak.shape == fixed.peak.shape == (100, 2)
    assert np.abs(fl.location - fixed.location).max() < 0.02
    # the templates were cut at known positions: both find them to subpixel accuracy
    assert np.median(np.abs(fixed.location - truth)) < 0.1


def test_subpixel_std_on_known_shifts():
    t, w, truth = warp_ncc_stats.subpixel_cases(300, seed=31, template=21, window=41, noise=1.0)
    st = warp_ncc_stats.subpixel_error(t, w, truth, NCCConfig(), "fixed")
    assert st["error"]["std"] <= 0.1 and abs(st["error"]["mean"]) < 0.02
    assert st["integer_peak_correct"] > 0.8  # offsets near +-0.5 px may peak on the neighbour
    fl = warp_ncc_stats.subpixel_error(t, w, truth, NCCConfig(), "float")
    assert abs(st["error"]["std"] - fl["error"]["std"]) < 0.005  # the fixed point adds nothing visible
    par = warp_ncc_stats.subpixel_error(t, w, truth, NCCConfig(subpixel=Subpixel.PARABOLA), "fixed")
    assert par["error"]["std"] > st["error"]["std"]  # why the quadratic surface is the default


def _round_div(n, d, rounding):
    return exact_round(Fraction(int(n), int(d)), rounding)


def test_subpixel_is_the_documented_integer_fit(results):
    """Both fits recomputed from the raw 3x3 scores with exact rationals."""
    fixed, _ = results[1]
    P = 12
    degenerate = 0
    for k in range(400):
        i, j = fixed.peak[k]
        s = fixed.score[k, i - 1:i + 2, j - 1:j + 2].astype(object)
        if s.shape != (3, 3):
            continue
        a = np.arange(-1, 2)
        sx, sy = int((s * a[None, :]).sum()), int((s * a[:, None]).sum())
        sxy = int((s * np.outer(a, a)).sum())
        ss = int(s.sum())
        dxx, dyy = 3 * int((s * (a ** 2)[None, :]).sum()) - 2 * ss, 3 * int((s * (a ** 2)[:, None]).sum()) - 2 * ss
        det = 16 * dxx * dyy - 9 * sxy * sxy
        if not (det > 0 and dxx < 0):  # a saddle or a ridge: no maximum to refine to
            degenerate += 1
            assert fixed.subpixel[k].tolist() == [0, 0]
            continue
        dc = _round_div(-(8 * dyy * sx - 6 * sxy * sy) << P, det, Rounding.HALF_EVEN)
        dr = _round_div(-(8 * dxx * sy - 6 * sxy * sx) << P, det, Rounding.HALF_EVEN)
        clamp = lambda v: max(-(1 << P), min(1 << P, v))  # noqa: E731
        assert fixed.subpixel[k].tolist() == [clamp(dr), clamp(dc)]
    assert degenerate < 20
    assert fixed.status["subpixel_degenerate"] >= 2 * degenerate


def test_scores_follow_the_documented_datapath(results):
    """Scores recomputed from the exact sums with the rsqrt unit and requantize, bit for bit."""
    fixed, _ = results[0]
    cfg = NCCConfig()
    F = cfg.rsqrt.frac
    rng = np.random.default_rng(0)
    for k in rng.choice(100, 10, replace=False):
        yt, kt = rsqrt(np.array([fixed.sums["den_t"][k]]), 0, cfg.rsqrt)
        flat = fixed.sums["den_w"][k].reshape(-1)
        idx = rng.choice(flat.size, 40, replace=False)
        yw, kw = rsqrt(flat[idx], 0, cfg.rsqrt)
        c = fp.requantize(yt[0] * yw, Format.wide(2 * F + 4, 2 * F), Format(F + 3, F), cfg.norm_rounding)
        num = fixed.sums["num"][k].reshape(-1)[idx]
        for m in range(40):
            src = Format.wide(62, F + int(kt[0]) + int(kw[m]))
            want = fp.requantize(np.array([num[m] * c[m]]), src, cfg.score_fmt, cfg.score_rounding, cfg.score_overflow)
            assert fixed.score[k].reshape(-1)[idx[m]] == want[0]


def test_the_digit_recurrence_rsqrt_scores_within_the_units_error_of_newton():
    """ncc.rsqrt.algorithm = DIGIT_RECURRENCE really runs the stage: every score within the two
    units' documented errors of the default (NEWTON) scores, and the same integer peaks."""
    t, w, _ = warp_ncc_stats.ncc_cases(40, seed=31, template=21, window=60)
    t[0] = 90  # a flat template
    w[1, 10:40, :] = 17  # flat window positions
    base = NCCConfig()
    digits = NCCConfig(rsqrt=RsqrtConfig(algorithm=RsqrtAlgorithm.DIGIT_RECURRENCE))
    a, b = ncc(t, w, base), ncc(t, w, digits)
    F, S = base.rsqrt.frac, base.score_fmt.frac
    # |score| <= 1: each of c = yt yw's two factors moves by at most the sum of the units' errors,
    # c's rounding by 2**-F; then one more score rounding on each side
    rel = 2 * (max_relative_error(base.rsqrt) + digits_error_bound(F, F)) + 2.0 ** -(F - 1)
    bound = math.floor(rel * 2 ** S) + 1
    d = np.abs(a.score - b.score)
    assert 0 < d.max() <= bound
    assert np.array_equal(a.peak, b.peak)
    assert a.status["flat_windows"] == b.status["flat_windows"] > 0


def test_the_engine_rtl_is_refused_a_digit_recurrence_design():
    """ncc_engine's RTL has the NEWTON rsqrt only: synthesis parameters and replays refuse the other."""
    from hdl_models import synth
    from hdl_models.config import FrontendConfig
    from vectors.rtl_replay import RtlError, ncc_bench_params

    digits = NCCConfig(rsqrt=RsqrtConfig(algorithm=RsqrtAlgorithm.DIGIT_RECURRENCE))
    with pytest.raises(ConfigError, match="ncc.rsqrt.algorithm = DIGIT_RECURRENCE has no RTL"):
        synth.ncc_engine_params(digits)
    assert not synth.design_params(FrontendConfig(ncc=digits))["ncc_engine"]
    assert synth.design_params(FrontendConfig())["ncc_engine"]
    manifest = {"config": {"rsqrt": {"algorithm": "DIGIT_RECURRENCE"}, "template_size": 4, "window_size": 8},
                "ports": [{"name": "template", "shape": [1, 4, 4]}, {"name": "window", "shape": [1, 8, 8]}]}
    with pytest.raises(RtlError, match="no RTL to replay"):
        ncc_bench_params(manifest, "lut.hex")


def test_flat_windows_and_templates_score_zero():
    rng = np.random.default_rng(3)
    t = rng.integers(0, 256, (3, 9, 9), dtype=np.uint8)
    w = rng.integers(0, 256, (3, 30, 30), dtype=np.uint8)
    w[0, 5:16, :] = 77  # 3 rows of flat window positions (rows 5..7)
    t[1] = 200  # a flat template
    w[2] = 13  # an entirely flat window
    for impl in (ncc, ncc_ref.ncc):
        r = impl(t, w)
        assert np.all(r.score[0, 5:8] == 0) and np.all(r.score[1] == 0) and np.all(r.score[2] == 0)
        assert r.per_case["flat_windows"].tolist() == [3 * 22, 0, 22 * 22]
        assert r.per_case["flat_templates"].tolist() == [0, 1, 0]
        assert r.status["flat_windows"] == 66 + 484 and r.status["flat_templates"] == 1
        assert not np.isnan(np.asarray(r.score, dtype=np.float64)).any()
    assert np.array_equal(ncc(t, w).peak[1], [0, 0])


def test_perfect_match_scores_one_and_anticorrelation_minus_one():
    rng = np.random.default_rng(4)
    w = rng.integers(0, 256, (1, 40, 40), dtype=np.uint8)
    t = w[:, 7:28, 11:32].copy()
    r = ncc(t, w)
    assert r.peak[0].tolist() == [7, 11]
    assert abs(r.peak_score_value[0] - 1.0) <= 2.0 ** -14
    assert np.all(np.abs(r.subpixel_value[0]) < 0.05)  # a symmetric peak: the fit stays on it
    inv = ncc(255 - t, w)
    assert abs(inv.score_value[0, 7, 11] + 1.0) <= 2.0 ** -14


def test_single_case_and_list_inputs():
    rng = np.random.default_rng(5)
    t = rng.integers(0, 256, (11, 11), dtype=np.uint8)
    w = rng.integers(0, 256, (30, 30), dtype=np.uint8)
    one = ncc(t, w)
    assert one.score.shape == (20, 20) and one.peak.shape == (2,) and one.per_case["flat_windows"] == 0
    both = ncc([t, t], [w, w])
    assert np.array_equal(both.score[1], one.score)
    rect = ncc(t[:, :7], w[:25])  # rectangular templates and windows
    assert rect.score.shape == (15, 24)


def test_parallel_batches_are_independent():
    t, w, _ = warp_ncc_stats.ncc_cases(12, seed=8, template=15, window=30)
    whole = ncc(t, w)
    for k in (0, 5, 11):
        assert np.array_equal(ncc(t[k], w[k]).score, whole.score[k])


@pytest.mark.parametrize("n,d", [(7, 2), (-7, 2), (5, -2), (-5, -2), (9, 3), (1, 3), (-1, 3), (2, 3), (-2, 3), (123456789, 1000)])
def test_div_round_all_modes(n, d):
    for r in Rounding:
        assert div_round(n, d, int(r)) == exact_round(Fraction(n, d), r), (n, d, r)


def test_div_round_random():
    rng = np.random.default_rng(6)
    for _ in range(2000):
        n, d = int(rng.integers(-(1 << 40), 1 << 40)), int(rng.integers(1, 1 << 20)) * (1 if rng.random() < 0.5 else -1)
        r = Rounding(int(rng.integers(0, 4)))
        assert div_round(n, d, int(r)) == exact_round(Fraction(n, d), r)


def test_kernel_first_max_is_the_contract_rule():
    """The model's numba first_max (inside its kernel) against the contract's numpy rule: first
    maximum in row-major order, on integer and float surfaces with many ties."""
    from hdl_models.contracts.ncc import first_max as rule
    from hdl_models.ncc import first_max as kernel

    rng = np.random.default_rng(7)
    for k in range(300):
        shape = tuple(int(v) for v in rng.integers(1, 25, 2))
        s = rng.integers(-3, 4, shape).astype(np.int64)
        if k % 2:
            s = s / 3.0
        value, row, col = rule(s)
        assert kernel(s) == (value, row, col), (k, shape)
    batch = rng.integers(-3, 4, (5, 7, 9))
    value, row, col = rule(batch)
    assert [kernel(b) for b in batch] == list(zip(value, row, col))


def test_bad_inputs():
    t = np.zeros((2, 9, 9), np.uint8)
    w = np.zeros((2, 20, 20), np.uint8)
    for impl in (ncc, ncc_ref.ncc):
        with pytest.raises(NCCError, match="larger than its window"):
            impl(np.zeros((2, 21, 21), np.uint8), w)
        with pytest.raises(NCCError, match="different sizes in one batch"):
            impl([t[0], t[1]], [w[0], np.zeros((25, 25), np.uint8)])
        with pytest.raises(NCCError, match="must be uint8"):
            impl(t.astype(np.float64), w)
        with pytest.raises(NCCError, match="must be uint8"):
            impl(t, w.astype(np.int16))
        with pytest.raises(NCCError, match="2 templates but 3 windows"):
            impl(t, np.zeros((3, 20, 20), np.uint8))
        with pytest.raises(NCCError, match="exceeds the design's ncc.window_size"):
            impl(t, np.zeros((2, 120, 120), np.uint8))
        with pytest.raises(NCCError, match=r"\[rows, cols\] or \[N, rows, cols\]"):
            impl(np.zeros((9,), np.uint8), w)
    assert issubclass(NCCError, WorkbenchError)


def test_words_that_cannot_hold_the_sums_are_refused():
    with pytest.raises(ConfigError, match=r"acc_word 32 cannot hold.*must be at least 35"):
        NCCConfig(acc_word=32)
    cfg = NCCConfig(acc_word=33, template_size=15)  # enough for 15x15 templates...
    with pytest.raises(ConfigError, match=r"must be at least 35"):
        NCCConfig(acc_word=33, template_size=21)
    with pytest.raises(NCCError, match="exceeds the design's ncc.template_size 15"):
        ncc(np.zeros((1, 21, 21), np.uint8), np.zeros((1, 30, 30), np.uint8), cfg)
    with pytest.raises(ConfigError, match=r"needs .* bits, at most 63"):
        NCCConfig(template_size=128, window_size=200, acc_word=63, rsqrt=RsqrtConfig(frac=28))


@pytest.mark.parametrize("kw,msg", [
    ({"score_fmt": Format(16, 15)}, "2 integer bits"),
    ({"subpixel_fmt": Format(16, 12, False)}, "must be signed"),
    ({"window_size": 10}, "window_size"),
    ({"positions_per_clock": 0}, "positions_per_clock"),
])
def test_config_errors(kw, msg):
    with pytest.raises(ConfigError, match=msg):
        NCCConfig(**kw)


# -- the tuned kernel against the spec kernel (hdl_models/ncc_spec.py) ---------------------------


def _designs():
    yield NCCConfig()
    yield NCCConfig(subpixel=Subpixel.QUADRATIC, norm_rounding=Rounding.TRUNCATE, score_rounding=Rounding.HALF_UP)
    yield NCCConfig(rsqrt=RsqrtConfig(lut_bits=6, newton_steps=0, frac=12), score_fmt=Format(10, 8),
                    score_overflow=fp.Overflow.WRAP, subpixel_fmt=Format(8, 4), subpixel_rounding=Rounding.HALF_AWAY)
    yield NCCConfig(rsqrt=RsqrtConfig(algorithm=RsqrtAlgorithm.DIGIT_RECURRENCE))
    yield NCCConfig(rsqrt=RsqrtConfig(frac=13, algorithm=RsqrtAlgorithm.DIGIT_RECURRENCE), score_fmt=Format(10, 8))


@pytest.mark.parametrize("cfg", list(_designs()), ids=["default", "quadratic", "narrow_wrap", "digits", "digits_odd"])
def test_the_tuned_kernel_equals_the_spec_kernel_bit_for_bit(cfg):
    from hdl_models.ncc_spec import ncc_spec

    rng = np.random.default_rng(7)
    t, w, _ = warp_ncc_stats.ncc_cases(24, seed=23, template=11, window=26)
    # flat templates and windows, a saturating perfect match, and a constant strip
    t[0] = 90
    w[1] = 17
    w[2, 5:16, 7:18] = t[2]
    w[3, :, :4] = 0
    for tt, ww in ((t, w), (rng.integers(0, 256, (6, 9, 13), dtype=np.uint8),
                            rng.integers(0, 256, (6, 30, 21), dtype=np.uint8))):
        fast, spec = ncc(tt, ww, cfg, keep_sums=True), ncc_spec(tt, ww, cfg, keep_sums=True)
        assert np.array_equal(fast.score, spec.score)
        assert np.array_equal(fast.peak, spec.peak) and np.array_equal(fast.subpixel, spec.subpixel)
        assert fast.status == spec.status
        for name in fast.sums:
            assert np.array_equal(fast.sums[name], spec.sums[name]), name
