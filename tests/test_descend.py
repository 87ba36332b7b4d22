"""visinav descend: outputs per contract 3, accuracy and consistency with the oracle, bad input."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from frontend.oracle import OracleConfig
from studies.descend import TRAJECTORY_COLUMNS, DescendConfig, run_descent
from studies.io import read_csv


@pytest.fixture(scope="module")
def short_run():
    return run_descent("short", "oracle", seed=3)


def _phase(res, name):
    return next(p for p in res["phases"] if p["name"] == name)


def test_short_oracle_descent_lands_accurately_and_consistently(short_run):
    res = short_run["results"]
    td = _phase(res, "touchdown")
    assert td["pos_err"] < 6.4 and td["vel_err"] < 0.16
    for k in ("position", "velocity", "attitude"):
        assert 0.3 < res["nees"][k] < 10.0, res["nees"]
    c = res["counts"]
    assert c["ml_updates"] > 50 and c["of_updates"] > 10 and c["ml_used"] > 1000


def test_trajectory_columns_and_3sigma(short_run):
    tr = short_run["trajectory"]
    assert tr.shape[1] == len(TRAJECTORY_COLUMNS) and np.all(np.isfinite(tr))
    col = {c: i for i, c in enumerate(TRAJECTORY_COLUMNS)}
    err = tr[:, col["est_pn"]] - tr[:, col["true_pn"]]
    # after convergence, the north error stays inside its 3σ bound almost all the time
    late = tr[:, col["t"]] > tr[0, col["t"]] + 20
    assert np.mean(np.abs(err[late]) <= tr[late, col["sig3_pn"]]) > 0.95


def test_same_seed_same_result():
    a = run_descent("short", "oracle", seed=5)["results"]
    b = run_descent("short", "oracle", seed=5)["results"]
    assert _phase(a, "touchdown") == _phase(b, "touchdown")


def test_outliers_are_gated(tmp_path):
    cfg = DescendConfig(oracle=OracleConfig(outlier_fraction=0.1))
    res = run_descent("short", "oracle", seed=4, cfg=cfg)["results"]
    c = res["counts"]
    assert c["ml_outliers_injected"] > 100
    assert c["ml_rejected"] >= 0.8 * c["ml_outliers_injected"]
    td = _phase(res, "touchdown")
    assert td["pos_err"] < 6.4 and res["nees"]["position"] < 10


def test_records_fall_on_their_samples_whatever_the_spacing(short_run):
    # run_descent propagates the samples between images, delayed updates and records in one call:
    # a record spacing that does not divide the flight must still give every k % 7 == 0 sample and
    # the last one, and the same flight
    r = run_descent("short", "oracle", seed=3, cfg=DescendConfig(record_every=7))
    t = r["trajectory"][:, TRAJECTORY_COLUMNS.index("t")]
    t5 = short_run["trajectory"][:, TRAJECTORY_COLUMNS.index("t")]
    dt = t5[1] - t5[0]                                   # 5 samples
    K = int(round((t5[-1] - t5[0]) / dt * 5)) + 1       # samples in the flight
    assert (K - 1) % 7 != 0
    assert len(t) == (K - 1) // 7 + 2 and t[-1] == t5[-1]
    np.testing.assert_allclose(np.diff(t[:-1]), 7 * dt / 5, rtol=1e-9)
    assert r["results"]["phases"] == short_run["results"]["phases"]


def test_delayed_updates(tmp_path):
    res = run_descent("short", "oracle", seed=3, cfg=DescendConfig(delay_steps=5))["results"]
    td = _phase(res, "touchdown")
    assert td["pos_err"] < 6.4 and td["vel_err"] < 0.16 and res["nees"]["position"] < 10


def test_imu_only_ends_kilometres_off():
    res = run_descent("paper", "none", seed=1)["results"]
    td = _phase(res, "touchdown")
    assert td["pos_err"] > 1000.0 and res["counts"]["ml_updates"] == 0


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "studies.cli", *args], capture_output=True, text=True,
                          timeout=600)


def test_cli_writes_the_contract_files(tmp_path):
    r = _cli("descend", "--scenario", "short", "--frontend", "oracle", "--seed", "2", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    res = json.loads((tmp_path / "results.json").read_text())
    assert {"scenario", "frontend", "seed", "phases", "nees", "counts"} <= set(res)
    assert {"ml_updates", "of_updates", "ml_rejected"} <= set(res["counts"])
    assert {p["name"] for p in res["phases"]} >= {"begin_ml2", "end_ml2", "begin_of", "touchdown"}
    tr = read_csv(tmp_path / "trajectory.csv")
    assert list(tr) == TRAJECTORY_COLUMNS
    for f in ("fig5_velocity_error.png", "fig7_position_error.png", "fig8_position_error_final300m.png",
              "fig4_mls_per_image.png"):
        assert (tmp_path / f).stat().st_size > 10_000


@pytest.mark.parametrize("args,msg", [
    (["--scenario", "venus"], "unknown scenario 'venus'"),
    (["--seed", "-1"], "--seed must be >= 0"),
    (["--runs", "0"], "--runs must be >= 1"),
    (["--frontend", "magic"], "invalid choice"),
])
def test_cli_bad_input(tmp_path, args, msg):
    r = _cli("descend", *args, "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and msg in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_cli_bad_config_file(tmp_path):
    (tmp_path / "c.toml").write_text("[descend]\ndelay_stepz = 3\n")
    r = _cli("descend", "--config", str(tmp_path / "c.toml"), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "unknown configuration key descend.delay_stepz" in r.stderr


def test_monte_carlo_writes_table_band_and_figure(tmp_path):
    r = _cli("descend", "--scenario", "short", "--runs", "3", "--seed", "10", "--workers", "2",
             "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["ok"] == 3 and s["nees_band"][0] < 3 < s["nees_band"][1]
    assert (tmp_path / "runs.csv").exists() and (tmp_path / "nees.png").stat().st_size > 10_000
    assert len(list((tmp_path / "runs").glob("*.json"))) == 3


@pytest.mark.slow
def test_pristine_monte_carlo_meets_table_ii(tmp_path):
    """Issue 7's acceptance run: R seeds of the paper's descent with the oracle front end, in the
    pristine world (the map is the truth: the regression world; ``paper`` has map errors).

    CI runs R = 6 (VISINAV_MC_RUNS sets R; the full check is R = 20)."""
    from studies.landing import landing_task
    from studies.montecarlo import summarize
    from studies.runner import run_tasks

    R = int(os.environ.get("VISINAV_MC_RUNS", "6"))
    tasks = [{"key": f"s{s}", "scenario": "pristine", "frontend": "oracle", "seed": s, "config": None,
              "out": str(tmp_path / f"s{s}")} for s in range(R)]
    mc = summarize(run_tasks(landing_task, tasks, tmp_path, workers=2, progress=False))
    s = mc["summary"]
    assert s["ok"] == R
    assert s["median_touchdown_pos"] <= 6.4 and s["median_touchdown_vel"] <= 0.16
    assert s["median_begin_ml1_pos"] > 500          # the large initial error of Table II
    assert s["median_begin_ml2_pos"] > s["median_end_ml2_pos"]
    lo, hi = s["nees_band"]
    for k in ("position", "velocity", "attitude"):
        assert lo <= s[f"avg_nees_{k}"] <= hi, (k, s[f"avg_nees_{k}"], (lo, hi))


def test_map_registration_bias_shows_up_at_touchdown():
    """A mis-registered map (paper: USGS orthoimage on SRTM) moves the landing by its bias,
    which no filter can see: the error is metres, as in Table II, and the NEES says so."""
    clean = run_descent("short", "oracle", seed=3)["results"]
    biased = run_descent("short", "oracle", seed=3, cfg=DescendConfig(oracle=OracleConfig(map_bias_m=4.0)))["results"]
    assert _phase(biased, "touchdown")["pos_err"] > 1.0 > _phase(clean, "touchdown")["pos_err"]
    assert biased["nees"]["position"] > 10 * clean["nees"]["position"]


def test_recorder_table_equals_the_row_by_row_form_bit_for_bit():
    """The trajectory rows computed at once (``TrajectoryRecorder.table``) are the bits of the row-by-row
    form (``TrajectoryRecorder.errors`` and ``LocalFrame.to_ned`` per row, as before), on random states."""
    from types import SimpleNamespace

    from sim import quaternion as Q
    from sim.frames import LocalFrame
    from sim.planet import EARTH
    from studies.descend import TrajectoryRecorder

    rng = np.random.default_rng(7)
    local = LocalFrame.at(EARTH, 0.3, -1.1)
    world = SimpleNamespace(local=local)
    K, n = 40, 27
    t = 100.0 + 0.02 * np.arange(K)
    truth = SimpleNamespace(q_GtoB=Q.normalize(rng.standard_normal((K, 4))),
                            v_BinG=rng.standard_normal((K, 3)) * 20,
                            p_BinG=local.p_origin_inG + rng.standard_normal((K, 3)) * 3000,
                            alt=rng.uniform(0, 4000, K))
    rec, expect = TrajectoryRecorder(world), []
    for k in range(0, K, 3):
        x = np.concatenate([Q.normalize(rng.standard_normal(4)), rng.standard_normal(12)])
        A = rng.standard_normal((n, n))
        ekf = SimpleNamespace(state=SimpleNamespace(x=x, P=A @ A.T + n * np.eye(n)))
        ekf.P = ekf.state.P
        rec.record(ekf, k)
        st = SimpleNamespace(t=t[k], q_GtoB=truth.q_GtoB[k], v_BinG=truth.v_BinG[k], p_BinG=truth.p_BinG[k],
                             alt=truth.alt[k])
        e = rec.errors(ekf, st)
        true_p = local.to_ned(np.asarray(st.p_BinG)[None, :])[0]
        true_v = local.R_GtoN @ np.asarray(st.v_BinG)
        expect.append(np.concatenate([[float(st.t), float(st.alt)], true_p, true_p + e["p"], true_v, true_v + e["v"],
                                      e["sig3_p"], e["sig3_v"], np.degrees(e["att"]), np.degrees(e["sig3_att"]),
                                      e["nees"]]))
    got = rec.table(truth, t)
    assert got.shape == (len(expect), len(TRAJECTORY_COLUMNS))
    assert np.array_equal(got.view(np.uint64), np.array(expect).view(np.uint64))
