"""The study across conditions (studies.conditions): the conditions axis of the study file, the
frame plan, the departure rule, the report's table and figure."""

import numpy as np
import pytest

from studies.cli import main
from studies.conditions import (STATISTICS, condition_label, condition_name, condition_overrides, departures,
                                difficulty_order, frame_arrays, frame_plan, lost_phases, prior_draw,
                                summarize_condition)
from studies.study_config import DEFAULT_CONDITIONS, StudyConfigError, load_study, study_from_dict


# -- configuration ---------------------------------------------------------------------------------
def test_default_and_quick_conditions():
    cfg = load_study(None)
    assert cfg.conditions == DEFAULT_CONDITIONS
    assert {c[0] for c in cfg.conditions} == {15.0, 30.0, 55.0} and {c[1] for c in cfg.conditions} == {0.0, 1.0}
    assert cfg.sun_azimuth_offset_deg == 60.0
    quick = load_study(None, quick=True)
    assert 0 < len(quick.conditions) < len(cfg.conditions)


def _c(e, s):
    return {"sun_elevation_deg": e, "map_scale": s}


@pytest.mark.parametrize("conds, match", [
    ([], r"study.conditions is empty"),
    ([_c(0, 0)], r"conditions\[0\].sun_elevation_deg must be within \(0, 90\]"),
    ([_c(-5, 0)], r"sun_elevation_deg must be within"),
    ([_c(90.5, 0)], r"sun_elevation_deg must be within"),
    ([_c(float("nan"), 0)], r"sun_elevation_deg must be a finite number"),
    ([_c(30, float("nan"))], r"map_scale must be a finite number"),
    ([_c(30, -0.5)], r"conditions\[0\].map_scale must be >= 0"),
    ([_c(30, 0), _c(30.0, 0.0)], r"repeated condition: sun_elevation_deg = 30, map_scale = 0"),
    ([_c(30, 1e6)], r"conditions\[0\] .*map_product.scale"),
    ([{"sun_elevation_deg": 30}], r"missing map_scale"),
    ([{"sun_elevation_deg": 30, "map_scale": 0, "moon": 1}], r"unknown key\(s\) moon"),
    ("sunny", r"must be a list of tables"),
    ([[30, 0]], r"conditions\[0\] must be a table"),
    ([_c(True, 0)], r"finite number"),
])
def test_bad_conditions_are_refused_naming_the_key(conds, match):
    with pytest.raises(StudyConfigError, match=match):
        study_from_dict({"study": {"conditions": conds}})


@pytest.mark.parametrize("study, match", [
    ({"sun_azimuth_offset_deg": float("inf")}, "sun_azimuth_offset_deg"),
    ({"condition_seeds": -1}, "condition_seeds must be an integer"),
    ({"condition_frames": 0, "condition_coarse_frames": 0}, "would measure no frame"),
])
def test_bad_condition_settings(study, match):
    with pytest.raises(StudyConfigError, match=match):
        study_from_dict({"study": study})


def test_cli_bad_condition_one_line_exit_2(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text("[study]\nconditions = [{ sun_elevation_deg = 0.0, map_scale = 0 }]\n")
    assert main(["study", "--config", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "study.conditions[0].sun_elevation_deg" in err[0]
    assert not (tmp_path / "o").exists()


def test_condition_sets_sun_and_map_explicitly_whatever_the_preset():
    from sim.config import apply_overrides, scenario_config

    for preset in ("paper", "pristine", "realistic", "mars"):
        base = scenario_config(preset)
        cfg = apply_overrides(base, condition_overrides(base, (15.0, 1.0), 60.0))
        assert cfg.camera.sun_elevation_deg == 15.0 and cfg.map_product.scale == 1.0
        # 60 deg from the map's own sun, whatever that preset's map sun is
        d = (cfg.camera.sun_azimuth_deg - cfg.terrain.sun_azimuth_deg) % 360.0
        assert d == pytest.approx(60.0)
        assert cfg.terrain == base.terrain  # the map's sun is the scenario's
    assert condition_name((55.0, 0.0)) == "sun55-map0" and condition_label((15.0, 1.0)) == "sun 15°, map ×1"


def test_conditions_ordered_easy_to_hard():
    assert difficulty_order(DEFAULT_CONDITIONS) == [(55.0, 0.0), (30.0, 0.0), (15.0, 0.0), (55.0, 1.0), (30.0, 1.0),
                                                   (15.0, 1.0)]


# -- frame plan --------------------------------------------------------------------------------------
def test_frame_plan_is_seeded_and_covers_both_phases_with_coarse_frames_first():
    import sim

    w = sim.load_world("paper", seed=0)
    plan = frame_plan(w, 4, 2, seed=0)
    assert plan == frame_plan(w, 4, 2, seed=0) and plan != frame_plan(w, 4, 2, seed=1)
    assert [f["i"] for f in plan] == list(range(len(plan))) and len(plan) == 12
    for ph in ("ml1", "ml2"):
        fs = [f for f in plan if f["phase"] == ph]
        coarse = [f for f in fs if f["kind"] == "coarse"]
        track = [f for f in fs if f["kind"] == "track"]
        assert len(coarse) == 2 and len(track) == 4
        # the coarse frames are the phase's first images and carry its first (wide) prior
        assert all(f["prior_t"] == coarse[0]["t"] for f in coarse) and coarse[0]["t"] < min(f["t"] for f in track)
        assert all(f["prior_t"] == f["t"] for f in track)
    assert np.array_equal(prior_draw(0, 3), prior_draw(0, 3)) and not np.array_equal(prior_draw(0, 3), prior_draw(0, 4))


# -- departures --------------------------------------------------------------------------------------
def _arrays(n_frames, n_seeds, rng, accept=0.6, sigma=0.3, td=1.0, coarse=1.0):
    a = {"ml_accept": np.clip(accept + rng.normal(0, 0.02, n_frames), 0, 1),
         "ml_outlier_rate": np.abs(rng.normal(0.01, 0.005, n_frames)),
         "coarse_success": np.full(n_frames, coarse),
         "ml_sigma_px": sigma * (1 + rng.normal(0, 0.02, n_frames)),
         "ml_common_px": np.abs(rng.normal(0.5, 0.1, n_frames)),
         "touchdown_pos_m": td * (1 + rng.normal(0, 0.01, n_seeds)),
         "touchdown_vel_mps": np.full(n_seeds, 0.01),
         "nees_position": np.full(n_seeds, 3.0), "nees_velocity": np.full(n_seeds, 3.0),
         "nees_attitude": np.full(n_seeds, 3.0)}
    return a


def test_departure_rule_names_the_first_condition_and_statistic():
    conds = [(55.0, 0.0), (15.0, 0.0), (55.0, 1.0)]
    names = [condition_name(c) for c in conds]
    rng = np.random.default_rng(0)
    ref = {n: {"arrays": _arrays(30, 8, np.random.default_rng(k)), "lost": False} for k, n in enumerate(names)}
    same = {n: {"arrays": {k: v.copy() for k, v in ref[n]["arrays"].items()}, "lost": False} for n in names}
    for v in same.values():  # seed-noise-sized changes only
        v["arrays"]["ml_sigma_px"] = v["arrays"]["ml_sigma_px"] * (1 + rng.normal(0, 0.005, 30))
    worse = {n: {"arrays": {k: v.copy() for k, v in ref[n]["arrays"].items()}, "lost": False} for n in names}
    worse[names[1]]["arrays"]["ml_sigma_px"] *= 1.4             # 40 % worse matching at low sun
    worse[names[2]]["arrays"]["ml_accept"] -= 0.3
    lost = {n: {"arrays": {k: v.copy() for k, v in ref[n]["arrays"].items()}, "lost": n == names[2]} for n in names}
    lost[names[2]]["arrays"]["coarse_success"][:] = 0.0
    lost[names[2]]["arrays"]["touchdown_pos_m"][:] = np.nan
    d = departures({"float": ref, "same": same, "worse": worse, "lost": lost}, "float", conds, 0.05, seed=0)
    assert set(d) == {"same", "worse", "lost"}
    assert d["same"]["first"] is None
    assert d["worse"]["first"]["condition"] == names[1] and d["worse"]["first"]["statistics"] == ["ml_sigma_px"]
    assert "ml_accept" in d["worse"]["by_condition"][names[2]]["departs"]
    s = d["worse"]["by_condition"][names[1]]["stats"]["ml_sigma_px"]
    assert s["diff"]["lo"] > 0.3 and s["verdict"] == "beyond"
    assert d["lost"]["first"]["condition"] == names[2]
    assert d["lost"]["first"]["statistics"][:2] == ["lost", "coarse_success"]
    # a smaller shift hidden in pair noise: not called a departure
    noisy = {n: {"arrays": {k: v.copy() for k, v in ref[n]["arrays"].items()}, "lost": False} for n in names}
    noisy[names[0]]["arrays"]["touchdown_pos_m"] *= 1 + np.random.default_rng(5).normal(0.06, 0.5, 8)
    dn = departures({"float": ref, "noisy": noisy}, "float", conds, 0.05, seed=0)
    assert "touchdown_pos_m" not in dn["noisy"]["by_condition"][names[0]]["departs"]


def test_frame_arrays_count_failed_alignments_and_lost_phases():
    frames = [{"i": 0, "kind": "coarse", "phase": "ml1", "success": 0},
              {"i": 1, "kind": "coarse", "phase": "ml2", "success": 1},
              {"i": 2, "kind": "track", "phase": "ml2", "accept": 0.0, "outlier_rate": None},
              {"i": 3, "kind": "track", "phase": "ml2", "accept": 0.5, "outlier_rate": 0.1, "sigma_px": 0.2,
               "common_px": 0.4},
              {"i": 4, "kind": "track", "phase": "ml1", "missing": True}]
    a = frame_arrays(frames, 5)
    assert np.array_equal(a["coarse_success"][:2], [0.0, 1.0]) and np.isnan(a["coarse_success"][2:]).all()
    assert a["ml_accept"][2] == 0.0 and a["ml_accept"][3] == 0.5 and np.isnan(a["ml_accept"][4])
    assert lost_phases(frames) == ["ml1"]
    s = summarize_condition(a, 0)
    assert set(s) == set(a) and s["coarse_success"]["est"] == 0.5 and s["ml_sigma_px"]["n"] == 1
    # no data is a result, not NaN
    empty = summarize_condition(frame_arrays([], 3), 0)
    assert all(v["est"] is None for v in empty.values())


# -- report ------------------------------------------------------------------------------------------
def _cond_results():
    conds = [(55.0, 0.0), (15.0, 1.0)]
    names = [condition_name(c) for c in conds]
    per, table = {}, {}
    for d, scale in (("float", 1.0), ("fixed-12", 1.0), ("fixed-10-scaled", 0.0)):
        per[d], table[d] = {}, {}
        for k, cn in enumerate(names):
            a = _arrays(20, 4, np.random.default_rng(k), sigma=0.3 * (1.5 if (d == "fixed-12" and k) else 1.0),
                        coarse=scale)
            lost = scale == 0.0
            if lost:
                a["touchdown_pos_m"][:] = np.nan
            per[d][cn] = {"arrays": a, "lost": lost}
            table[d][cn] = {"stats": summarize_condition(a, 0), "lost": lost, "lost_phases": ["ml1"] if lost else [],
                            "error": "coarse alignment failed on every trial of ml1" if lost else None,
                            "noise_model": None, "landings": 0 if lost else 4, "frames": 20,
                            "coarse_reasons": ["weak"] if lost else []}
    return {"order": names, "labels": {condition_name(c): condition_label(c) for c in conds},
            "conditions": [list(c) for c in conds], "sun_azimuth_offset_deg": 60.0,
            "plan": {"ml1 coarse": 2, "ml1 track": 8}, "seeds": [0, 1, 2, 3], "reference": "float", "tolerance": 0.05,
            "designs": table, "departures": departures(per, "float", conds, 0.05, 0)}


def test_conditions_report_section_and_figure(tmp_path):
    from studies.report import answer_conditions, conditions_section, fig_conditions

    cd = _cond_results()
    # a design the closed loop lost flies the easiest condition only: the harder ones are "not run"
    cd["designs"]["fixed-10-scaled"][cd["order"][1]] = {"stats": None, "lost": False, "not_run": True,
                                                         "lost_phases": [], "error": "not run", "noise_model": None,
                                                         "landings": 0, "frames": 0, "coarse_reasons": []}
    res = {"conditions": cd}
    assert cd["departures"]["fixed-12"]["first"]["label"] == "sun 15°, map ×1"
    assert cd["departures"]["fixed-10-scaled"]["first"]["label"] == "sun 55°, map ×0"
    md = "\n".join(answer_conditions(res) + conditions_section(res))
    assert "`fixed-12`: **sun 15°, map ×1**, by ML σ" in md
    assert "`fixed-10-scaled`: **sun 55°, map ×0**, by lost" in md
    assert "| `fixed-10-scaled` | sun 55°, map ×0 |" in md and "**lost**" in md
    assert "| `fixed-10-scaled` | sun 15°, map ×1 | not run |" in md
    assert "nan" not in md.lower()
    assert "[" in md  # values carry their CIs
    p = fig_conditions(res, tmp_path)
    assert p.name == "conditions.png" and p.stat().st_size > 20_000


def test_statistics_table_is_consistent():
    keys = [s[0] for s in STATISTICS]
    assert len(set(keys)) == len(keys)
    assert {"ml_accept", "ml_outlier_rate", "coarse_success", "ml_sigma_px", "ml_common_px", "touchdown_pos_m",
            "nees_position", "nees_velocity", "nees_attitude"} <= set(keys)
