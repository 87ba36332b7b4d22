"""``visinav study``: configuration checks, sweep cells, verdict and Pareto, data-path presets, and
small end-to-end studies (local processes, resume after a failed run, a Dask LocalCluster)."""

import json

import numpy as np

import pytest

from fixedpoint import Format
from hdl_models.config import FrontendConfig
from hdl_models.fft_config import FFTScaling
from hdl_models.presets import with_datapath
from studies.cli import main
from studies.study import PAPER_RATE, cells, pareto, run_study, verdict
from studies.study_config import (CAMERA_HZ, DEFAULT_DESIGNS, StudyConfigError, load_study, rate_overrides,
                                  study_from_dict)


# -- presets ------------------------------------------------------------------------------------
@pytest.mark.parametrize("bits", [16, 12, 10])
def test_datapath_preset_sets_every_word(bits):
    d = with_datapath(FrontendConfig(), bits, "SCALED")
    for core in (d.fft, d.fft_match.fft):
        assert core.input == Format(bits, bits - 1) and core.twiddle_width == bits == core.transpose_width
        assert core.scaling is FFTScaling.SCALED
    assert d.fft_match.score == Format(bits, bits - 2) and d.ncc.score_fmt == Format(bits, bits - 2)
    assert d.warp.coord_frac == min(8, bits // 2) and d.warp.coef_bits == 2 * d.warp.coord_frac
    assert d.ncc.rsqrt.frac == bits + 4 and d.warp.recip.frac == bits + 8
    # what a data-path preset must not touch: exact sums, architecture, clocks
    base = FrontendConfig()
    assert d.ncc.acc_word == base.ncc.acc_word and d.platform == base.platform
    assert d.ncc.positions_per_clock == base.ncc.positions_per_clock and d.warp.h_fmt == base.warp.h_fmt


def test_scaling_only_design_keeps_the_base_words():
    from studies.study_config import DesignSpec

    d = DesignSpec("x", "fixed", fft_scaling="SCALED").build()
    base = FrontendConfig()
    assert d.fft.scaling is FFTScaling.SCALED and d.fft_match.fft.scaling is FFTScaling.SCALED
    assert d.fft.input == base.fft.input and d.ncc == base.ncc and d.warp == base.warp


def test_datapath_preset_refuses_what_no_block_can_take():
    with pytest.raises(Exception, match="datapath_bits must be an integer in 8..18"):
        with_datapath(FrontendConfig(), 24)
    with pytest.raises(Exception, match="fft scaling must be one of"):
        with_datapath(FrontendConfig(), 12, "HALF")


# -- configuration -------------------------------------------------------------------------------
def test_default_study_is_the_issues_sweep():
    cfg = load_study(None)
    assert [d.name for d in cfg.designs] == [d.name for d in DEFAULT_DESIGNS]
    assert {(d.datapath_bits, d.fft_scaling) for d in cfg.designs if d.frontend == "fixed"} == {
        (b, s) for b in (16, 12, 10) for s in ("BLOCK_FLOATING_POINT", "SCALED")}
    assert cfg.rates_hz == (1.0, 5.0, 20.0) and cfg.reference == "float"
    assert (cfg.seeds, cfg.sweep_seeds, cfg.condition_seeds) == (10, 1, 1)
    quick = load_study(None, quick=True)
    assert len(quick.designs) == 3 and quick.scenario == "short"
    full = load_study(None, full=True)
    assert full.rates_hz == (1.0, 3.0, 5.0, 10.0, 20.0) and (full.sweep_seeds, full.condition_seeds) == (3, 2)
    assert full.designs == cfg.designs and full.conditions == cfg.conditions
    with pytest.raises(StudyConfigError, match="exclude each other"):
        load_study(None, quick=True, full=True)


@pytest.mark.parametrize("data, match", [
    ({"study": {"rates_hz": []}}, "rates_hz is empty"),
    ({"study": {"latencies_s": []}}, "latencies_s is empty"),
    ({"design": []}, "no designs"),
    ({"study": {"rates": [1]}}, "unknown key"),
    ({"study": {"rates_hz": [7]}}, "not a whole fraction of the 60 Hz camera"),
    ({"study": {"rates_hz": [5, 5]}}, "repeated"),
    ({"study": {"scenario": "moon"}}, "unknown scenario 'moon'"),
    ({"study": {"seeds": 0}}, "seeds must be an integer in 1..10000"),
    ({"study": {"sweep": "random"}}, "sweep must be one of"),
    ({"study": {"reference": "nope"}}, "reference 'nope' is not one of the designs"),
    ({"design": [{"name": "a", "stages": {"fft": "fixed"}}]}, "unknown stage 'fft'"),
    ({"design": [{"name": "a", "stages": {"ncc": "half"}}]}, "stages.ncc must be one of"),
    ({"design": [{"name": "a", "frontend": "analog"}]}, "frontend must be one of"),
    ({"design": [{"name": "a"}, {"name": "a"}]}, "unique"),
    ({"design": [{"name": "a", "datapath_bits": 30}]}, "datapath_bits must be an integer in 8..18"),
    ({"design": [{"name": "a", "set": {"ncc.no_such": 1}}]}, "unknown configuration key"),
    ({"design": [{"name": "a", "set": {"ncc.positions_per_clock": 4096}}]}, "cannot be built"),
    ({"design": [{"name": "a", "base": "/no/such.toml"}]}, "design file not found"),
    ({"design": [{"name": "f", "frontend": "float", "datapath_bits": 12}]}, "a float design has no word lengths"),
    ({"designs": []}, "unknown table"),
])
def test_bad_study_configuration_is_refused_before_any_run(data, match):
    with pytest.raises(StudyConfigError, match=match):
        study_from_dict(data)


def test_cli_bad_study_one_line_exit_2(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text('[study]\nrates_hz = []\n')
    assert main(["study", "--config", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "rates_hz is empty" in err[0]
    assert not (tmp_path / "o").exists()  # nothing started


# -- sweep, verdict, Pareto --------------------------------------------------------------------------
def test_cells_axes_and_grid():
    base = study_from_dict({"study": {"rates_hz": [1, 20], "latencies_s": [0.0, 0.2, 0.4], "reference": "a"},
                            "design": [{"name": "a"}]})
    assert cells(base) == [(PAPER_RATE, 0.0), (1.0, 0.0), (20.0, 0.0), (PAPER_RATE, 0.2), (PAPER_RATE, 0.4)]
    import dataclasses

    grid = cells(dataclasses.replace(base, sweep="grid"))
    assert len(grid) == 9 and (20.0, 0.4) in grid


def test_rate_overrides_keep_every_cell_on_one_camera_clock():
    assert rate_overrides(None) == {"schedule__frame_rate_hz": CAMERA_HZ}
    o = rate_overrides(20.0)
    assert o["schedule__ml1_rate_hz"] == o["schedule__ml2_rate_hz"] == 20.0
    import sim

    w = sim.load_world("short", seed=0, **o)
    assert sum(1 for e in w.image_schedule if e.ml) > 10 * sum(
        1 for e in sim.load_world("short", seed=0, **rate_overrides(None)).image_schedule if e.ml)


def test_pareto_front():
    pts = [("a", 100, 1.0), ("b", 200, 0.5), ("c", 150, 1.2), ("d", 300, 0.5), ("e", 100, 1.0), ("x", None, 0.1)]
    assert pareto(pts) == ["a", "b", "e"]  # c dominated by a, d by b; ties both stay


def test_verdict_picks_the_cheapest_fixed_design_within_tolerance():
    def d(name, fe, dsp, bram, td):
        return {"name": name, "frontend": fe, "hardware": {"dsp": dsp, "bram18": bram, "frame_hz": 26.0},
                "cells": {"c": {"touchdown_pos_m": td}} if td is not None else {}}

    ds = [d("float", "float", 554, 435, 1.00), d("f16", "fixed", 554, 435, 1.01), d("f12", "fixed", 531, 420, 1.04),
          d("f10", "fixed", 531, 400, 1.30), d("lost", "fixed", 500, 300, None)]
    v = verdict(ds, "float", 0.05, "c")
    assert v["cheapest_within"] == "f12"
    assert [r["within"] for r in v["rows"]] == [True, True, True, False, False]
    assert verdict(ds, "float", 0.0, "c")["cheapest_within"] is None


def test_verdict_carries_paired_uncertainty_over_common_seeds():
    rng = np.random.default_rng(0)
    base = rng.lognormal(0.0, 0.4, 10)   # the seeds' own spread, shared by every design

    def d(name, fe, dsp, td):
        return {"name": name, "frontend": fe, "hardware": {"dsp": dsp, "bram18": 400, "frame_hz": 26.0},
                "cells": {"c": {"touchdown_pos_m": float(np.median(td)), "seeds": list(range(10)),
                                "touchdown_pos_each": list(td)}}}

    ds = [d("float", "float", 554, base), d("same", "fixed", 531, base * (1 + rng.normal(0, 0.003, 10))),
          d("noisy", "fixed", 500, base * (1 + rng.normal(0.0, 0.3, 10))), d("worse", "fixed", 400, base * 1.5)]
    v = verdict(ds, "float", 0.05, "c")
    rows = {r["name"]: r for r in v["rows"]}
    assert rows["same"]["paired"]["verdict"] == "within"
    assert rows["worse"]["paired"]["verdict"] == "beyond" and rows["worse"]["ratio_ci"]["lo"] > 1.3
    assert rows["noisy"]["paired"]["verdict"] == "cannot tell"
    assert v["cheapest_within_resolved"] == "same" and v["reference_ci"]["n"] == 10


# -- end to end -----------------------------------------------------------------------------------------
def _toml(v):
    if isinstance(v, dict):  # an inline table (json.dumps would write "k": v)
        return "{ " + ", ".join(f"{k} = {_toml(x)}" for k, x in v.items()) + " }"
    if isinstance(v, list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return json.dumps(v)


def tiny_study(tmp_path, **study):
    # one pristine condition, a frame per kind and one landing each: the conditions pass at its smallest
    s = {"scenario": "short", "seeds": 1, "sweep_seeds": 1, "closed_loop_seeds": 0, "rates_hz": [5], "latencies_s": [0.0],
         "stage_cases": 2, "conditions": [{"sun_elevation_deg": 55.0, "map_scale": 0.0}], "condition_frames": 1,
         "condition_coarse_frames": 1, "condition_seeds": 1, **study}
    f = tmp_path / "study.toml"
    lines = ["[study]"] + [f"{k} = {_toml(v)}" for k, v in s.items()]
    lines += ['[[design]]', 'name = "float"', 'frontend = "float"',
              '[[design]]', 'name = "fixed-12-bfp"', 'frontend = "fixed"', 'datapath_bits = 12',
              'fft_scaling = "BLOCK_FLOATING_POINT"']
    f.write_text("\n".join(lines) + "\n")
    return f


def test_failed_run_is_reported_with_design_and_seed_and_resume_retries_it(tmp_path, monkeypatch):
    import studies.study as st

    cfg = load_study(tiny_study(tmp_path))
    real = st.oracle_task

    def flaky(task):
        if task["design"] == "fixed-12-bfp" and task["rate"] == 5.0:
            raise RuntimeError("injected failure")
        return real(task)

    monkeypatch.setattr(st, "oracle_task", flaky)
    out = tmp_path / "out"
    res = run_study(cfg, out, workers=1, progress=False)
    assert [(f["design"], f["seed"]) for f in res["failed"]] == [("fixed-12-bfp", 0)]
    assert "injected failure" in res["failed"][0]["error"]
    (rec,) = (out / "runs").glob("mc-float-5Hz-0ms-s0000-*.json")  # the key carries the task's hash
    done = json.loads(rec.read_text())
    assert done["ok"]
    first_mtime = rec.stat().st_mtime_ns
    monkeypatch.setattr(st, "oracle_task", real)
    res2 = run_study(cfg, out, workers=1, progress=False)
    assert res2["failed"] == []
    assert rec.stat().st_mtime_ns == first_mtime  # not re-run
    assert json.loads((out / "results.json").read_text())["failed"] == []


def test_study_on_a_dask_local_cluster(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    cfg = load_study(tiny_study(tmp_path, rates_hz=[1, 5]))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        res = run_study(cfg, tmp_path / "out", scheduler=client, progress=False)
    assert res["failed"] == []
    assert {d["name"] for d in res["designs"]} == {"float", "fixed-12-bfp"}
    for d in res["designs"]:
        assert set(d["cells"]) == {"paper schedule, 0 ms", "1 Hz, 0 ms", "5 Hz, 0 ms"}
        assert all(c["runs"] == 1 and c["touchdown_pos_m"] > 0 for c in d["cells"].values())
    fixed = next(d for d in res["designs"] if d["name"] == "fixed-12-bfp")
    assert fixed["stage_stats"]["fft_sqnr_db"] > 30 and fixed["hardware"]["dsp"] > 0
    # no closed loop: nothing measured tells the designs apart, so no accuracy verdict
    assert res["verdict"]["cheapest_within"] is None and "closed_loop_seeds = 0" in res["verdict"]["note"]


@pytest.mark.slow
def test_study_end_to_end_with_closed_loop_report_and_figures(tmp_path):
    """A reduced study through the CLI: closed-loop landings measure each design's noise, the
    Monte Carlo draws it, and the report names the cheapest design within tolerance."""
    f = tiny_study(tmp_path, closed_loop_seeds=1, conditions=[{"sun_elevation_deg": 55.0, "map_scale": 0.0},
                                                         {"sun_elevation_deg": 15.0, "map_scale": 0.0}],
              condition_frames=2, condition_seeds=2)
    out = tmp_path / "out"
    assert main(["study", "--config", str(f), "--out", str(out), "--workers", "2"]) == 0
    res = json.loads((out / "results.json").read_text())
    # the conditions pass: both designs on the same frames of both conditions, easy (high sun) first
    cd = res["conditions"]
    assert cd["order"] == ["sun55-map0", "sun15-map0"] and cd["seeds"] == [0, 1]
    for name in ("float", "fixed-12-bfp"):
        for cn in cd["order"]:
            e = cd["designs"][name][cn]
            assert e["frames"] == 3 and not e["lost"], (name, cn, e)
            assert e["landings"] == 2 and e["stats"]["touchdown_pos_m"]["est"] < 5.0
            assert 0 < e["stats"]["ml_accept"]["est"] <= 1 and e["stats"]["ml_sigma_px"]["est"] > 0
            assert (out / e["noise_model"]).is_file()
    dep = cd["departures"]["fixed-12-bfp"]
    assert set(dep["by_condition"]) == set(cd["order"])
    st = dep["by_condition"]["sun55-map0"]["stats"]["touchdown_pos_m"]
    assert st["diff"]["n"] == 2 and st["verdict"] in ("within", "beyond", "cannot tell")
    for name in ("float", "fixed-12-bfp"):
        model = json.loads((out / "noise" / f"{name}.json").read_text())
        assert model["schema"] == "visinav-noise/1" and model["meta"]["design"] == name
        d = next(x for x in res["designs"] if x["name"] == name)
        assert d["closed_loop"]["runs"] == 1 and d["closed_loop"]["touchdown_pos_m"] < 5.0
        assert d["noise_model"].endswith(f"{name}.json")
    # the fixed design's errors are measured, not copied from float: same images, other arithmetic
    a = json.loads((out / "noise" / "float.json").read_text())["ml"]["sigma_px"]
    b = json.loads((out / "noise" / "fixed-12-bfp.json").read_text())["ml"]["sigma_px"]
    assert a != b
    md = (out / "report.md").read_text()
    assert "## Answer" in md and "Pareto front" in md and "| `fixed-12-bfp` |" in md
    assert "## Across conditions" in md and "| `fixed-12-bfp` | sun 15°, map ×0 |" in md
    for png in ("landing_error_vs_wordlength.png", "error_vs_rate.png", "pareto.png", "stage_stats.png", "nees.png",
                "conditions.png"):
        assert (out / png).stat().st_size > 10_000, png
        assert f"({png})" in md
    v = res["verdict"]
    assert v["reference"] == "float" and v["reference_touchdown_pos_m"] > 0
    # the 12-bit BFP front end matches like float on the same images (a noise model within a few %):
    # with common random numbers its landing stays within the 5 % tolerance
    assert v["cheapest_within"] == "fixed-12-bfp"
    row = next(r for r in v["rows"] if r["name"] == "fixed-12-bfp")
    assert 0.8 < row["ratio"] <= 1.05
    # one seed: the paired comparison has one pair, and the report says what the seeds can tell
    assert row["paired"]["diff"]["n"] == 1 and v["reference_ci"]["n"] == 1
    assert "Uncertainty (1 common seeds" in md


# -- common random numbers and shared worlds (what makes design comparisons cheap and fair) ----------
def _model(path, sigma, rate, corr):
    from frontend.noise_model import AltitudeTable, NoiseModel

    edges = (0.0, 1e6)
    ml = AltitudeTable(edges, (sigma,), ((0.0, 0.0),), (rate,), (100,))
    of = AltitudeTable(edges, (0.1,), ((0.0, 0.0),), (0.0,), (100,))
    meta = {"ml_bins": [{"alt_lo": 0.0, "alt_hi": 1e6, "correlated_px": corr, "per_image": 40,
                         "sigma_filter_px": (sigma ** 2 + 40 * corr ** 2) ** 0.5, "borrowed_from": None}]}
    path.write_text(json.dumps(NoiseModel(ml, of, 40.0, "test", meta).to_dict()))
    return str(path)


def test_oracle_draws_the_same_random_numbers_whatever_the_noise_model(tmp_path):
    import sim
    from frontend.oracle import OracleConfig, OracleFrontend

    world = sim.load_world("short", seed=3)
    ev = next(e for e in world.image_schedule if e.ml)
    a = _model(tmp_path / "a.json", 0.3, 0.02, 0.0)
    b = _model(tmp_path / "b.json", 0.6, 0.05, 0.1)
    ma = OracleFrontend(world, OracleConfig(noise_model=a), seed=5).ml(ev)
    mb = OracleFrontend(world, OracleConfig(noise_model=b), seed=5).ml(ev)
    assert len(ma.uv) > 20 and np.array_equal(ma.p_LinG, mb.p_LinG)   # same landmarks
    assert np.all(mb.outlier[ma.outlier])                                # a higher rate: a superset
    keep = ~mb.outlier
    za = (ma.uv - ma.uv_true)[keep] / 0.3
    zb = (mb.uv - mb.uv_true)[keep] / 0.6
    common = (zb - za).mean(axis=0) * 0.6                                # b's per-image common error
    assert np.allclose(zb - za, common / 0.6, atol=1e-9)
    assert 0 < np.abs(common).max() < 0.5
    assert mb.sigma_px == pytest.approx((0.36 + 40 * 0.01) ** 0.5) and ma.sigma_px == 0.3


def test_worlds_that_differ_in_rates_share_terrain_and_maps():
    import sim

    w = sim.load_world("short", seed=11, **rate_overrides(None))
    w20 = sim.load_world("short", seed=11, **rate_overrides(20.0))
    assert w20.fine_map is w.fine_map and w20.trajectory is w.trajectory
    assert w20.config.schedule.ml2_rate_hz == 20.0 and w.config.schedule.ml2_rate_hz == 1.0
    assert len(w20.image_schedule) > len(w.image_schedule)
    assert [e.t for e in w.image_schedule] == [e.t for e in sim.World(w.config, 11).image_schedule]


def test_the_longest_runs_start_first_and_equal_ones_keep_their_order():
    from studies.study import cost_order

    tasks = [{"kind": "stage", "i": 0}, {"kind": "oracle", "rate": 1.0, "i": 1}, {"kind": "oracle", "rate": PAPER_RATE, "i": 2},
             {"kind": "loop", "i": 3}, {"kind": "oracle", "rate": 20.0, "i": 4}, {"kind": "oracle", "rate": 20.0, "i": 5},
             {"kind": "cond_ref", "i": 6}, {"kind": "loop", "i": 7}]
    assert [t["i"] for t in sorted(tasks, key=cost_order)] == [3, 7, 4, 5, 2, 1, 0, 6]
