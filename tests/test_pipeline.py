"""The image pipeline: stage switch, geometry, ML matching, coarse alignment, OF tracking, noise
characterization and bad input (frontend.stages, frontend.pipeline, frontend.characterize)."""

import json

import numpy as np
import pytest

import sim
from fixedpoint.errors import ConfigError, WorkbenchError
from frontend import geometry as G
from frontend.characterize import filter_sigma_table, load_error_tables, noise_model_from_errors, write_noise_model
from frontend.ml_matcher import CoarseConfig, height_hypotheses, peak_ratio, pyramid_level
from frontend.noise_model import NoiseModel, NoiseModelError
from frontend.oracle import OracleConfig, OracleFrontend
from frontend.pipeline import PipelineConfig, PipelineError, TruthView, load_pipeline_config, make_frontend
from frontend.stages import StageSelection, Stages
from hdl_models.config import FrontendConfig
from hdl_models.ncc import NCCConfig
from studies.descend import PoseEstimate


@pytest.fixture(scope="module")
def world():
    return sim.load_world("short", seed=1)


def _true_estimate(world, ev, cid=0, sig_p=0.1, sig_th=1e-5, dp=(0.0, 0.0, 0.0)):
    st = world.trajectory.state(ev.t)
    R, p = world.camera.pose(st.q_GtoB, st.p_BinG)
    P = np.diag([sig_th ** 2] * 3 + [sig_p ** 2] * 3)
    return PoseEstimate(ev.t, cid, None, R, p + np.asarray(dp, float), P)


# -- stage switch ------------------------------------------------------------------------------


def test_stage_selection_per_stage_and_all():
    s = StageSelection(all="float", ncc="fixed")
    # the registry's later stages (harris, prefilter) do not follow ``all``: float unless named
    assert s.describe() == {"fft_match": "float", "warp": "float", "ncc": "fixed", "harris": "float",
                            "prefilter": "float"}
    assert StageSelection(all="fixed").describe() == {"fft_match": "fixed", "warp": "fixed", "ncc": "fixed",
                                                      "harris": "float", "prefilter": "float"}
    with pytest.raises(ConfigError, match="stages.warp must be one of float, fixed"):
        StageSelection(warp="double")
    with pytest.raises(ConfigError, match="unknown stage"):
        s.kind("fft")


def test_stages_call_the_selected_implementation_with_identical_arguments():
    rng = np.random.default_rng(0)
    src = rng.integers(0, 256, (64, 64)).astype(np.uint8)
    H = np.array([[0.9, 0.1, 12.0], [-0.1, 0.95, 10.0], [1e-4, 0.0, 1.0]])
    t = rng.integers(0, 256, (3, 21, 21)).astype(np.uint8)
    w = rng.integers(0, 256, (3, 41, 41)).astype(np.uint8)
    w[:, 10:31, 5:26] = t  # the templates are in the windows at (10, 5)
    design = FrontendConfig()
    fixed = Stages(StageSelection("fixed"), design)
    flt = Stages(StageSelection("float"), design)
    mixed = Stages(StageSelection("float", ncc="fixed"), design)
    a, b = fixed.warp(src, H, (21, 21)), flt.warp(src, H, (21, 21))
    assert a.is_fixed and not b.is_fixed
    assert np.max(np.abs(a.dst_value - b.dst)) <= 1.0
    na, nb, nm = fixed.ncc(t, w), flt.ncc(t, w), mixed.ncc(t, w)
    assert na.is_fixed and not nb.is_fixed and nm.is_fixed
    assert np.array_equal(na.peak, nb.peak) and (na.peak == [10, 5]).all()
    assert np.array_equal(na.score, nm.score)  # same model, same bits
    assert fixed.calls["ncc"] == 1 and fixed.timing["ncc"] > 0


def test_fft_config_resizes_only_the_sizes():
    st = Stages(StageSelection("fixed"), FrontendConfig())
    c = st.fft_config(64, 256)
    assert c.template_size == 64 and c.fft.size == 256
    assert c.fft.input == st.fft_match_cfg.fft.input and c.score == st.fft_match_cfg.score


# -- geometry ----------------------------------------------------------------------------------


def test_map_to_image_homography_agrees_with_the_camera(world):
    m = world.fine_map
    ev = world.image_schedule[10]
    st = world.trajectory.state(ev.t)
    R, p = world.camera.pose(st.q_GtoB, st.p_BinG)
    h = 1234.5
    H = G.map_to_image(G.Plane.of_map(m, h), world.camera.K, R, p)
    rc = np.array([[900.0, 1000.0], [950.5, 1100.25]])
    ned = np.stack([m.north0 - rc[:, 0] * m.m_per_px, m.east0 + rc[:, 1] * m.m_per_px, np.full(2, -h)], axis=1)
    uv_cam = world.camera.world_to_pixel(R, p, m.local.from_ned(ned))
    uv_h = G.apply(H, rc[:, ::-1])
    assert np.allclose(uv_cam, uv_h, atol=1e-7)


def test_map_point_sigma_scales_with_the_covariance(world):
    m = world.fine_map
    ev = world.image_schedule[0]
    st = world.trajectory.state(ev.t)
    R, p = world.camera.pose(st.q_GtoB, st.p_BinG)
    pl = G.Plane.of_map(m, float(np.mean(m.dem)))
    xy = np.array([[383.5, 241.5]])
    P = np.diag([0.0] * 3 + [4.0, 4.0, 0.0])  # 2 m per horizontal axis, nothing else
    r3 = G.map_point_sigma3(pl, world.camera.K, R, p, P, xy)[0]
    assert r3 == pytest.approx(3 * 2.0 / m.m_per_px, rel=0.02)
    assert G.map_point_sigma3(pl, world.camera.K, R, p, 4 * P, xy)[0] == pytest.approx(2 * r3, rel=1e-6)


def test_small_helpers():
    assert pyramid_level(1.2, 1.5) == 0 and pyramid_level(2.9, 1.5) == 1 and pyramid_level(5.0, 1.5) == 2
    hs = height_hypotheses(3800.0, 1570.0, CoarseConfig())
    assert 3800.0 in hs and hs.min() >= 0.25 * 3800 - 1e-9 and len(hs) <= CoarseConfig().max_hypotheses
    assert list(height_hypotheses(1000.0, 5.0, CoarseConfig())) == [1000.0]
    s = np.zeros((2, 9, 9))
    s[0, 4, 4], s[0, 0, 8] = 1.0, 0.5   # a competitor at half the peak
    s[1, 4, 4], s[1, 4, 5] = 1.0, 0.99  # only the peak's own lobe
    r = peak_ratio(s, np.array([[4, 4], [4, 4]]), 2)
    assert r[0] == pytest.approx(0.5) and r[1] == 0.0


def test_a_broad_lobe_is_not_its_own_competitor():
    # an 11 x 11 search (the window after a coarse alignment) over one wide lobe: every position
    # 4 px from the top is still > 0.9 of it, but no other peak exists
    y, x = np.mgrid[0:11, 0:11]
    lobe = np.exp(-((y - 5.0) ** 2 + (x - 4.0) ** 2) / (2 * 10.0 ** 2))
    assert lobe[5, 8] > 0.9 * lobe[5, 4]
    s = np.stack([lobe, lobe + 0.8 * np.exp(-((y - 1.0) ** 2 + (x - 10.0) ** 2) / 2.0)])
    r = peak_ratio(s, np.array([[5, 4], [5, 4]]), 3)
    assert r[0] == 0.0
    # a real second peak is found, at its own height, not at the lobe's shoulder
    assert r[1] == pytest.approx(s[1, 1, 10] / s[1, 5, 4])


# -- ML matching -------------------------------------------------------------------------------


@pytest.mark.parametrize("index", [0, 60])
def test_ml_matches_are_accurate_with_the_true_pose(world, index):
    ev = [e for e in world.image_schedule if e.ml][index]
    fe = make_frontend("fixed")
    fe.start(world, 1)
    m = fe.ml(ev, _true_estimate(world, ev))
    row = fe.image_stats[-1]
    assert len(m.uv) >= 25 and row["ml_corners"] <= 80 and m.p_LinG.shape == (len(m.uv), 3)
    # the landmark projected with the true pose lands on the measured pixel
    e = m.uv - TruthView(world, ev.t).project(m.p_LinG)
    assert np.sqrt(np.mean(e ** 2)) < 0.6 and np.max(np.abs(e)) < 3.0
    assert np.allclose(m.uv_true, m.uv - e)
    assert 0.05 < m.sigma_px < 1.5 and row["ml_err_rms"] == pytest.approx(np.sqrt(np.mean(e ** 2)))


def test_fixed_and_float_stages_give_nearly_the_same_matches(world):
    ev = [e for e in world.image_schedule if e.ml][30]
    est = _true_estimate(world, ev)
    res = {}
    for kind in ("float", "fixed"):
        fe = make_frontend(kind)
        fe.start(world, 1)
        res[kind] = fe.ml(ev, est)
    a, b = res["float"], res["fixed"]
    common = [i for i, u in enumerate(a.uv) if (np.abs(b.uv - u).sum(axis=1) < 1e-9).any()]
    assert len(common) >= 0.9 * min(len(a.uv), len(b.uv))
    j = [int(np.argmin(np.abs(b.uv - a.uv[i]).sum(axis=1))) for i in common]
    assert np.max(np.abs(a.p_LinG[common] - b.p_LinG[j])) < 0.05  # metres on a 1 m/px map


def test_coarse_alignment_recovers_a_large_position_error(world):
    ev = [e for e in world.image_schedule if e.ml][5]
    dp = world.local.vec_from_ned(np.array([[150.0, -120.0, 0.0]]))[0]
    est = _true_estimate(world, ev, sig_p=80.0, dp=dp)
    fe = make_frontend("float")
    fe.start(world, 1)
    m = fe.ml(ev, est)
    row = fe.image_stats[-1]
    assert row["coarse_used"] == 1 and row["coarse_ok"] == 1
    assert row["coarse_shift_n"] == pytest.approx(-150.0, abs=4.0)
    assert row["coarse_shift_e"] == pytest.approx(120.0, abs=4.0)
    e = m.uv - TruthView(world, ev.t).project(m.p_LinG)
    assert len(m.uv) >= 20 and np.sqrt(np.mean(e ** 2)) < 0.6


def test_coarse_step_aligns_on_a_decimated_map_and_narrows_the_windows(world):
    """80 m (1σ) of horizontal error on the 1 m/px map needs a 1024 window there; the step
    aligns in a 512 window of the 2x decimated map instead (a quarter of the FFT work), and the
    ML windows after it hold the alignment's error, not the prior's. With decimation off it
    takes the 1024 window of the full map; both recover the offset."""
    ev = [e for e in world.image_schedule if e.ml][5]
    dp = world.local.vec_from_ned(np.array([[150.0, -120.0, 0.0]]))[0]
    est = _true_estimate(world, ev, sig_p=80.0, dp=dp)
    Rn = world.local.R_GtoN
    est.P[3:, 3:] = Rn.T @ np.diag([80.0 ** 2, 80.0 ** 2, 1.0]) @ Rn  # the height known to 1 m
    rows = {}
    for dec in (2, 0):
        fe = make_frontend("fixed", config={"coarse": {"decimations": dec}})
        fe.start(world, 1)
        m = fe.ml(ev, est)
        rows[dec] = fe.image_stats[-1]
        e = m.uv - TruthView(world, ev.t).project(m.p_LinG)
        assert len(m.uv) >= 20 and np.sqrt(np.mean(e ** 2)) < 0.6
    a, b = rows[2], rows[0]
    assert (a["coarse_map"], a["coarse_map_px"]) == ("fine/2", 512)
    assert (b["coarse_map"], b["coarse_map_px"]) == ("fine", 1024)
    for r in (a, b):
        assert r["coarse_ok"] == 1
        assert r["coarse_shift_n"] == pytest.approx(-150.0, abs=4.0)
        assert r["coarse_shift_e"] == pytest.approx(120.0, abs=4.0)
        # 1 px of a 2 m/px alignment, 3σ and the template: far inside the 100 x 100 design window
        assert r["ml_window_px"] <= 41


def test_coarse_aligner_candidates_and_config_errors(world):
    from frontend.ml_matcher import CoarseAligner

    al = CoarseAligner(None, CoarseConfig(decimations=2))
    cands = al.candidates([("fine", world.fine_map), ("coarse", world.terrain)])
    assert [c[0] for c in cands] == ["fine", "fine/2", "fine/4", "coarse", "coarse/2", "coarse/4"]
    assert [c[2] for c in cands] == [True, False, False, True, False, False]
    assert al.candidates([("fine", world.fine_map)])[1][1] is cands[1][1]  # decimated once, kept
    for bad, msg in (({"preferred_map_px": 384}, "preferred_map_px: must be a power of two"),
                     ({"preferred_map_px": 2048}, "preferred_map_px"),
                     ({"decimations": 5}, "decimations: must be an integer in 0..4"),
                     ({"aligned_sigma_px": 0.0}, "aligned_sigma_px: must be > 0")):
        with pytest.raises(ConfigError, match=msg):
            CoarseConfig(**bad)


def test_coarse_alignment_is_given_up_after_repeated_failures_in_a_phase(world):
    """A front end whose coarse step never succeeds stops paying for it after
    ``coarse.max_failed_images`` images of a phase (each try costs up to max_hypotheses FFT matches)."""
    from frontend.ml_matcher import CoarseResult

    evs = [e for e in world.image_schedule if e.ml][:12]
    dp = world.local.vec_from_ned(np.array([[150.0, -120.0, 0.0]]))[0]
    fe = make_frontend("fixed", config={"coarse": {"max_failed_images": 3}})
    fe.start(world, 1)
    calls = []
    fe.aligner.align = lambda *a, **k: calls.append(1) or CoarseResult(False, reason="no_peak")
    for ev in evs:
        m = fe.ml(ev, _true_estimate(world, ev, sig_p=80.0, dp=dp))
        assert len(m.uv) == 0
    phases = {e.phase for e in evs}
    assert len(calls) == 3 * len(phases)
    rows = fe.image_stats[-len(evs):]
    assert sum(r.get("coarse_abandoned", 0) for r in rows) == len(evs) - len(calls)
    assert fe.summary()["ml_rejected"]["coarse_failed"] == len(evs)
    with pytest.raises(ConfigError, match="max_failed_images"):
        CoarseConfig(max_failed_images=-1)


def test_coarse_step_is_skipped_when_the_pose_is_known(world):
    ev = [e for e in world.image_schedule if e.ml][5]
    fe = make_frontend("fixed")
    fe.start(world, 1)
    fe.ml(ev, _true_estimate(world, ev))
    assert "coarse_used" not in fe.image_stats[-1] and fe.stages.calls["fft_match"] == 0


def test_disabled_coarse_step_with_a_wrong_prior_finds_no_consistent_matches(world):
    ev = [e for e in world.image_schedule if e.ml][5]
    dp = world.local.vec_from_ned(np.array([[150.0, -120.0, 0.0]]))[0]
    cfg = PipelineConfig(coarse=CoarseConfig(enabled=False))
    fe = make_frontend("fixed", config=cfg)
    fe.start(world, 1)
    m = fe.ml(ev, _true_estimate(world, ev, sig_p=80.0, dp=dp))
    e = m.uv - TruthView(world, ev.t).project(m.p_LinG)
    # whatever survives is not a set of good matches: the windows could not hold the truth
    assert len(m.uv) < 10 or np.median(np.abs(e)) > 5.0


# -- OF tracking -------------------------------------------------------------------------------


def test_of_tracks_are_accurate_and_bounded(world):
    evs = [e for e in world.image_schedule if e.of][:12]
    fe = make_frontend("fixed")
    fe.start(world, 1)
    ended_all = []
    for k, ev in enumerate(evs):
        tracks, sigma = fe.of(ev, k, _true_estimate(world, ev, cid=k))
        ended_all += tracks
        assert sigma == pytest.approx(fe.noise.table("of").at(ev.alt)[0])
    L = fe.config.of.track_length
    assert ended_all and all(2 <= len(t) <= L for t in ended_all)
    assert any(len(t) == L for t in ended_all)  # ended by reaching the length
    for t in ended_all:
        ids = [c for c, _ in t]
        assert ids == sorted(set(ids))  # one observation per clone, in order
    e = np.asarray(fe.of_errors)[:, 1:3]
    assert len(e) > 100 and np.sqrt(np.mean(e ** 2)) < 0.2
    live = [c for tr in fe.tracker.tracks for c, _ in tr.obs]
    old = min(live)
    ending = fe.end_tracks_with(old)
    assert ending and all(any(c == old for c, _ in t) for t in ending)
    assert not any(c == old for tr in fe.tracker.tracks for c, _ in tr.obs)


# -- noise characterization --------------------------------------------------------------------


def _synthetic_rows(rng, n, alt_lo, alt_hi, sigma, bias=(0.0, 0.0), outliers=0.0):
    alt = rng.uniform(alt_lo, alt_hi, n).round(0)  # a few distinct "images"
    e = rng.normal(bias, sigma, (n, 2))
    k = rng.random(n) < outliers
    e[k] = rng.uniform(-30, 30, (int(k.sum()), 2))
    return np.column_stack([alt, e, rng.uniform(0, 767, n), rng.uniform(0, 483, n)])


def test_noise_model_from_errors_measures_sigma_bias_and_outliers(tmp_path):
    rng = np.random.default_rng(4)
    ml = np.vstack([_synthetic_rows(rng, 3000, 400, 450, 0.3, (0.1, -0.05), outliers=0.04),
                    _synthetic_rows(rng, 3000, 900, 1000, 0.12)])
    of = _synthetic_rows(rng, 2000, 100, 300, 0.06)
    model = noise_model_from_errors(ml, of, source="synthetic")
    s, b, r = model.ml.at(420.0)
    assert s == pytest.approx(0.3, rel=0.06) and b == pytest.approx([0.1, -0.05], abs=0.03)
    assert r == pytest.approx(0.04, abs=0.012)
    assert model.ml.at(950.0)[0] == pytest.approx(0.12, rel=0.06)
    assert model.ml.at(2500.0)[0] == pytest.approx(0.12, rel=0.06)  # an empty bin borrows its neighbour
    assert model.of.at(200.0)[0] == pytest.approx(0.06, rel=0.06)
    path = write_noise_model(model, tmp_path / "n.json")
    assert json.loads(path.read_text())["schema"] == "visinav-noise/1"
    assert NoiseModel.load(path).ml.sigma_px == model.ml.sigma_px
    w = sim.load_world("short", seed=0)
    oracle = OracleFrontend(w, OracleConfig(noise_model=str(path)), seed=0)
    assert oracle.noise.ml.at(420.0)[0] == pytest.approx(s)
    np.savez(tmp_path / "e.npz", ml=ml, of=of)
    assert load_error_tables([tmp_path / "e.npz"])["ml"].shape == ml.shape


def test_a_bin_of_few_scattered_rows_borrows_instead_of_failing_the_table():
    # OF bin 0-25 m holds 6 rows of which 3 lie within the outlier threshold (a closed loop of the
    # 12-bit design, paper, seed 0): fewer than 5 inliers is an unmeasured bin, not a lost design
    rng = np.random.default_rng(3)
    few = np.array([[10.0, 0, 0, 0, 0], [11.0, 0, 0, 0, 0], [12.0, 0, 0, 0, 0],
                    [13.0, 10, 10, 0, 0], [14.0, 20, -20, 0, 0], [15.0, 30, 5, 0, 0]])
    of = np.vstack([few, _synthetic_rows(rng, 500, 100, 300, 0.06)])
    model = noise_model_from_errors(_synthetic_rows(rng, 500, 400, 450, 0.3), of)
    b = model.meta["of_bins"][0]
    assert b["count"] == 6 and b["borrowed_from"] is not None
    assert model.of.at(12.0)[0] == pytest.approx(model.of.at(200.0)[0], rel=0.2)


def test_correlated_errors_raise_the_sigma_told_to_the_filter(tmp_path):
    """40 measurements per image share a common error of 0.2 px beside their own 0.3 px: a filter
    told 0.3 px would think it knows the common part to 0.3 / sqrt(40) = 0.05 px."""
    rng = np.random.default_rng(7)
    rows = []
    for k in range(150):
        alt = 400.0 + 0.3 * k
        e = rng.normal(0, 0.3, (40, 2)) + rng.normal(0, 0.2, 2)
        rows.append(np.column_stack([np.full(40, alt), e, np.zeros((40, 2))]))
    ml = np.vstack(rows)
    model = noise_model_from_errors(ml, _synthetic_rows(rng, 500, 100, 300, 0.06))
    b = next(x for x in model.meta["ml_bins"] if x["alt_lo"] <= 420 < x["alt_hi"])
    assert b["correlated_px"] == pytest.approx(0.2, rel=0.2) and b["per_image"] == 40
    path = write_noise_model(model, tmp_path / "c.json")
    told = filter_sigma_table(path, "ml").at(420.0)[0]
    assert told == pytest.approx(np.sqrt(0.36 ** 2 + 40 * 0.2 ** 2), rel=0.2)  # σ here includes the common part
    assert told > 3 * model.ml.at(420.0)[0]
    uncorrelated = filter_sigma_table(path, "of").at(200.0)[0]
    assert uncorrelated == pytest.approx(model.of.at(200.0)[0], rel=0.15)


def test_nees_calibration_raises_the_told_sigma_where_the_filter_was_overconfident(tmp_path):
    from frontend.characterize import calibrate_filter_sigma, consistency_factors

    rng = np.random.default_rng(3)
    ml = _synthetic_rows(rng, 4000, 100, 3000, 0.3)
    model = noise_model_from_errors(ml, _synthetic_rows(rng, 500, 100, 300, 0.06))
    edges = model.ml.edges
    # NEES rows: 4x too large (position) below 1100 m, consistent above
    alt = np.linspace(50, 2900, 500)
    nees = np.column_stack([alt, np.where(alt < 1100, 12.0, 3.0), np.full(500, 3.0), np.full(500, 2.0)])
    f = consistency_factors(nees, edges)
    lo_bin = int(np.searchsorted(edges, 500.0, side="right") - 1)
    hi_bin = int(np.searchsorted(edges, 2000.0, side="right") - 1)
    assert f[lo_bin][0] == pytest.approx(2.0) and f[lo_bin][1] == pytest.approx(4.0)
    assert f[hi_bin][0] == 1.0
    told = np.column_stack([alt, np.full(500, 0.25)])
    cal = calibrate_filter_sigma(model, nees, told)
    path = write_noise_model(cal, tmp_path / "cal.json")
    tab = filter_sigma_table(path, "ml")
    assert tab.at(500.0)[0] == pytest.approx(max(model.common_at("ml", 500.0)[1], 0.5), rel=1e-9)
    assert tab.at(2000.0)[0] == pytest.approx(max(model.common_at("ml", 2000.0)[1], 0.25), rel=1e-9)
    # what the oracle tells (its draws do not repeat between images) stays the uncalibrated σ
    assert NoiseModel.load(path).common_at("ml", 500.0)[1] == pytest.approx(model.common_at("ml", 500.0)[1])
    with pytest.raises(NoiseModelError, match="NEES rows must be"):
        consistency_factors(np.zeros((3, 2)), edges)


def test_noise_model_refuses_too_few_measurements(tmp_path):
    with pytest.raises(NoiseModelError, match="ML: no altitude bin has 5 or more"):
        noise_model_from_errors(np.zeros((3, 5)), np.zeros((10, 5)))
    with pytest.raises(NoiseModelError, match="rows"):
        noise_model_from_errors(np.zeros((10, 2)), np.zeros((10, 5)))
    with pytest.raises(NoiseModelError, match="not found"):
        load_error_tables([tmp_path / "missing.npz"])


def test_image_frontend_tells_the_loaded_noise_model(world, tmp_path):
    rng = np.random.default_rng(1)
    model = noise_model_from_errors(_synthetic_rows(rng, 500, 0, 5000, 0.77), _synthetic_rows(rng, 500, 0, 400, 0.11))
    path = write_noise_model(model, tmp_path / "n.json")
    fe = make_frontend("fixed", config={"noise": {"noise_model": str(path)}})
    fe.start(world, 1)
    ev = [e for e in world.image_schedule if e.ml][0]
    m = fe.ml(ev, _true_estimate(world, ev))
    told = filter_sigma_table(path, "ml")
    assert m.sigma_px == pytest.approx(told.at(fe.image_stats[-1]["alt_est"])[0])  # at the estimated altitude
    assert fe.noise.of.sigma_px == filter_sigma_table(path, "of").sigma_px
    white = make_frontend("fixed", config={"noise": {"noise_model": str(path), "use_filter_sigma": False}})
    assert white.noise.ml.sigma_px == model.ml.sigma_px


# -- configuration and bad input ---------------------------------------------------------------


def test_pipeline_config_from_toml_names_bad_fields(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("[ml]\nmax_mls = 40\n[of]\ntrack_length = 5\n[stages]\nncc = 'float'\n")
    cfg = load_pipeline_config(f)
    assert cfg.ml.max_mls == 40 and cfg.of.track_length == 5
    assert make_frontend("fixed", config=cfg).selection.describe()["ncc"] == "float"
    f.write_text("[ml]\nmax_mlz = 40\n")
    with pytest.raises(ConfigError, match="unknown configuration key pipeline.ml.max_mlz"):
        load_pipeline_config(f)
    f.write_text("[coarse]\nmax_map_px = 1000\n")
    with pytest.raises(ConfigError, match="coarse.max_map_px: must be a power of two"):
        load_pipeline_config(f)
    with pytest.raises(ConfigError, match="ml.template_px: must be odd"):
        load_pipeline_config({"ml": {"template_px": 20}})


def test_make_frontend_bad_input(world):
    with pytest.raises(PipelineError, match="kind must be one of float, fixed"):
        make_frontend("oracle")
    with pytest.raises(PipelineError, match="design must be a path or a FrontendConfig"):
        make_frontend("fixed", design=42)
    small = FrontendConfig(ncc=NCCConfig(template_size=15, window_size=40))
    with pytest.raises(PipelineError, match="exceeds the design's ncc.template_size 15"):
        make_frontend("fixed", design=small)
    with pytest.raises(ConfigError, match="configuration file not found"):
        make_frontend("fixed", config="/nonexistent/pipeline.toml")
    fe = make_frontend("fixed")
    ev = world.image_schedule[0]
    with pytest.raises(PipelineError, match="not been started"):
        fe.ml(ev, _true_estimate(world, ev))
    assert isinstance(PipelineError("x"), WorkbenchError)


def test_error_table_measures_the_matching_not_the_map():
    # with a map product the point a template shows is not the landmark the map gives; the
    # characterisation's ML rows are the matching's own error (the map's is the filter's consider
    # blocks'), which against the landmark would carry the map's metres into the front end's σ
    w = sim.load_world("short", seed=1, map_product__scale=1.0)
    ev = [e for e in w.image_schedule if e.ml][60]
    fe = make_frontend("float")
    fe.start(w, 1)
    m = fe.ml(ev, _true_estimate(w, ev, sig_p=15.0))  # a prior as wide as the map's error
    assert len(m.uv) >= 10
    mp = w.terrain if ev.phase == "ml1" else w.fine_map
    tv = TruthView(w, ev.t)
    rows = fe.error_table()["ml"]
    assert rows.shape == (len(m.uv), 5)
    np.testing.assert_allclose(rows[:, 1:3], m.uv - tv.project(mp.true_G_of(m.p_LinG)))
    np.testing.assert_array_equal(rows[:, 3:5], m.uv)
    e_match = np.sqrt(np.mean(rows[:, 1:3] ** 2))
    e_map = np.sqrt(np.mean((m.uv - tv.project(m.p_LinG)) ** 2))
    assert e_match < 1.5 and e_map > 2 * e_match, (e_match, e_map)
