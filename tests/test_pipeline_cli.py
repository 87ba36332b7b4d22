"""``visinav descend --frontend float|fixed``: the contract files plus the front-end statistics,
``--characterize`` / ``--noise-model``, and one-line errors on bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest

from frontend.noise_model import NoiseModel
from studies.descend import TRAJECTORY_COLUMNS
from studies.io import read_csv


def _cli(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "studies.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def tail_files(tmp_path_factory):
    """The last ~30 s of the descent (ML phase 2 below 310 m, then OFs), started from a small
    initial error so that a short flight converges."""
    d = tmp_path_factory.mktemp("tail")
    (d / "scenario.toml").write_text('base = "short"\nsim_start = 775.0\n')
    (d / "descend.toml").write_text("[descend]\ninit_sigma_p_m = 3.0\ninit_sigma_v = 0.1\n"
                                    "init_sigma_theta_deg = 0.02\n")
    return d


@pytest.fixture(scope="module")
def fixed_run(tail_files):
    out = tail_files / "fixed"
    r = _cli("descend", "--scenario", str(tail_files / "scenario.toml"), "--config", str(tail_files / "descend.toml"),
             "--frontend", "fixed", "--seed", "1", "--out", str(out), "--characterize", str(out / "noise.json"))
    assert r.returncode == 0, r.stderr
    return out, r.stdout


def test_fixed_descent_writes_the_contract_files_and_frontend_stats(fixed_run):
    out, stdout = fixed_run
    res = json.loads((out / "results.json").read_text())
    assert res["frontend"] == "fixed" and {"phases", "nees", "counts"} <= set(res)
    assert list(read_csv(out / "trajectory.csv")) == TRAJECTORY_COLUMNS
    f = res["frontend_stats"]
    assert f["kind"] == "fixed" and f["stages"] == {"fft_match": "fixed", "warp": "fixed", "ncc": "fixed",
                                                    "harris": "float", "prefilter": "float"}
    assert f["ml_images"] >= 5 and f["ml_accepted"] > 100 and f["of_observations"] > 500
    assert set(f["ml_rejected"]) >= {"weak", "ambiguous", "edge", "consensus"}
    assert 0 < f["ml_errors"]["std"] < 1.0 and 0 < f["of_errors"]["std"] < 0.5
    assert f["frame_seconds"]["median"] > 0 and f["stage_seconds"]["ncc"] > 0
    assert res["counts"]["ml_used"] > 0 and res["counts"]["of_used"] > 0
    td = next(p for p in res["phases"] if p["name"] == "touchdown")
    assert td["pos_err"] < 6.4 and td["vel_err"] < 0.16
    rows = (out / "frontend_images.csv").read_text().splitlines()
    assert rows[0].startswith("t,alt,phase,fe_seconds") and len(rows) - 1 == f["images"]
    with np.load(out / "frontend_errors.npz") as z:
        assert z["ml"].shape == (f["ml_accepted"], 5) and z["of"].shape[1] == 5
    assert "ML templates accepted" in stdout and "noise model" in stdout


def test_characterize_writes_a_model_the_oracle_uses(fixed_run, tmp_path):
    out, _ = fixed_run
    model = NoiseModel.load(out / "noise.json")
    assert model.meta["frontend"] == "fixed" and model.meta["ml_count"] > 100
    assert 0.05 < model.ml.at(280.0)[0] < 1.5 and 0.01 < model.of.at(100.0)[0] < 0.5
    r = _cli("descend", "--scenario", "short", "--frontend", "oracle", "--seed", "2", "--noise-model",
             str(out / "noise.json"), "--out", str(tmp_path / "o"))
    assert r.returncode == 0, r.stderr
    res = json.loads((tmp_path / "o" / "results.json").read_text())
    assert res["config"]["oracle"]["noise_model"] == str(out / "noise.json")


@pytest.mark.parametrize("args,msg", [
    (["--frontend", "oracle", "--design", "d.toml"], "--design needs an image front end"),
    (["--frontend", "oracle", "--characterize", "n.json"], "--characterize needs an image front end"),
    (["--frontend", "none", "--noise-model", "n.json"], "--noise-model needs a front end that measures"),
    (["--frontend", "oracle", "--noise-model", "/nonexistent/n.json"], "noise model file not found"),
    (["--frontend", "fixed", "--design", "/nonexistent/d.toml"], "configuration file not found"),
])
def test_cli_bad_input(tmp_path, args, msg):
    r = _cli("descend", "--scenario", "short", *args, "--out", str(tmp_path / "o"), timeout=120)
    assert r.returncode == 2 and msg in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_cli_bad_pipeline_file(tmp_path):
    (tmp_path / "p.toml").write_text("[of]\ntrack_lenght = 5\n")
    r = _cli("descend", "--frontend", "float", "--pipeline", str(tmp_path / "p.toml"), "--out", str(tmp_path / "o"),
             timeout=120)
    assert r.returncode == 2 and "unknown configuration key pipeline.of.track_lenght" in r.stderr
