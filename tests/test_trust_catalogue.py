"""Issue 13's catalogue, case by case through the CLI: every bad input or fault gives one line on
stderr and exit 2 (1 for a failed check) and no traceback, or the correct result; no user file is
deleted; no file outside a vector set is opened; a re-run into an ``--out`` made with another
configuration never reuses its runs.

Fast cases call :func:`studies.cli.main` in this process; the signal cases run the CLI in a
subprocess; whole landings are marked slow.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

import fixedpoint as fp
from studies.cli import main

ROOT = Path(__file__).resolve().parents[1]


def cli(capsys, *argv):
    """(exit code, stdout, stderr) of one CLI call; the error output must be one line at most
    and never a traceback or an internal error."""
    rc = main([str(a) for a in argv])
    out = capsys.readouterr()
    err = out.err.strip()
    assert "Traceback" not in out.err and "internal error" not in out.err, out.err
    if rc == 2:
        lines = [ln for ln in err.splitlines() if ln.startswith("visinav: ")]
        assert len(lines) == 1 and err.splitlines()[-1] == lines[0], err
        err = lines[0]
    return rc, out.out, err


def refused(capsys, *argv, match: str):
    rc, _, err = cli(capsys, *argv)
    assert rc == 2, err
    assert match in err, err
    return err


# -- helpers -------------------------------------------------------------------------------------
@pytest.fixture
def vset(tmp_path, capsys):
    d = tmp_path / "set"
    assert cli(capsys, "vectors", "emit", "requantize", "--cases", 3, "--seed", 1, "--out", d)[0] == 0
    return d


def edit_manifest(d: Path, fn):
    p = d / "manifest.json"
    m = json.loads(p.read_text())
    fn(m)
    p.write_text(json.dumps(m))


def noise_model(tmp_path, **edit) -> Path:
    from frontend.noise_model import NoiseModel

    d = NoiseModel.constant(0.4).to_dict()
    for k, v in edit.items():
        kind, field = k.split("__")
        d[kind][field] = v
    p = tmp_path / "noise.json"
    # NaN/Infinity as Python's json writes them: what a careless tool would produce
    p.write_text(json.dumps(d, allow_nan=True))
    return p


def hidden(d: Path) -> list[str]:
    return sorted(e for e in os.listdir(d) if e.startswith("."))


# -- silent wrong results ------------------------------------------------------------------------
def test_monte_carlo_into_an_out_of_another_configuration_is_refused(tmp_path, capsys):
    """The run keys carry the configuration's hash, and one --out holds one configuration:
    ``--frontend none`` into an oracle Monte Carlo's directory is refused naming the change."""
    from fixedpoint.outdir import write_marker
    from studies.runner import claim_out

    d = tmp_path / "d"
    d.mkdir()
    write_marker(d, "descend-runs", grows=True)
    claim_out(d, "config.json", {"frontend": "oracle", "scenario": "short"}, "Monte Carlo")
    err = refused(capsys, "descend", "--scenario", "short", "--frontend", "none", "--runs", 2, "--workers", 1,
                  "--out", d, match="another configuration")
    assert "frontend: 'oracle' -> 'none'" in err
    assert list((d / "runs").glob("*")) == [] if (d / "runs").exists() else True


def test_run_keys_differ_by_configuration_and_file_content(tmp_path):
    from studies.runner import file_digest, run_key

    a = {"frontend": "oracle", "seed": 0, "config": {"x": 1}}
    assert run_key("seed0000", a) != run_key("seed0000", {**a, "frontend": "none"})
    assert run_key("seed0000", a) != run_key("seed0000", {**a, "config": {"x": 2}})
    assert run_key("seed0000", a) == run_key("seed0000", {**a, "key": "other", "root": "/elsewhere"})
    f = tmp_path / "n.json"
    f.write_text("1")
    k1 = run_key("s", {**a, "noise": file_digest(f)})
    f.write_text("2")
    assert run_key("s", {**a, "noise": file_digest(f)}) != k1


def test_a_record_of_another_task_under_the_same_key_is_not_reused(tmp_path):
    from studies.runner import run_tasks

    from tests.test_studies_runner import square

    run_tasks(square, [{"key": "a", "x": 2}], tmp_path, workers=1, progress=False)
    recs = run_tasks(square, [{"key": "a", "x": 3}], tmp_path, workers=1, progress=False)
    assert recs[0]["result"]["y"] == 9


def test_study_into_an_out_of_another_study_is_refused(tmp_path, capsys):
    from tests.test_study import tiny_study

    d = tmp_path / "out"
    d.mkdir()
    from fixedpoint.outdir import write_marker
    from studies.runner import claim_out

    write_marker(d, "study", grows=True)
    claim_out(d, "identity.json", {"scenario": "paper"}, "study")
    err = refused(capsys, "study", "--config", tiny_study(tmp_path), "--workers", 1, "--out", d,
                  match="holds a study of another configuration")
    assert "scenario: 'paper' -> 'short'" in err


def test_requantize_inputs_of_an_undocumented_shape_are_refused(tmp_path, capsys):
    np.savez(tmp_path / "in.npz", x=np.zeros((2, 4, 4), np.int64))
    refused(capsys, "vectors", "emit", "requantize", "--inputs", tmp_path / "in.npz", "--out", tmp_path / "o",
            match="input x must be [N, L], got shape [2, 4, 4]")
    assert not (tmp_path / "o").exists()


def test_replay_and_check_refuse_a_set_of_an_undocumented_shape(tmp_path, capsys):
    """A set written with x of shape [2, 4, 4] (by another tool: emit refuses it) is refused by
    check and replay alike, instead of a testbench comparing some of its words."""
    from hdl_models.config import FrontendConfig
    from vectors.format import write_vector_set
    from vectors.stages import get_stage

    stage = get_stage("requantize")
    cfg = stage.config(FrontendConfig())
    x = np.zeros((2, 4, 4), np.int64)
    outs, _ = stage.run(cfg, {"x": x})
    write_vector_set(tmp_path / "s", "requantize", stage.ports(cfg, {"x": x, **outs}), seed=None,
                     config=stage.config_to_dict(cfg))
    for action in ("check", "replay"):
        refused(capsys, "vectors", action, tmp_path / "s", match="input x must be [N, L], got shape [2, 4, 4]")


def test_seed_with_inputs_is_said_to_be_ignored(tmp_path, capsys):
    np.savez(tmp_path / "in.npz", x=np.arange(8, dtype=np.int64).reshape(2, 4))
    rc, _, err = cli(capsys, "vectors", "emit", "requantize", "--inputs", tmp_path / "in.npz", "--seed", 5,
                     "--out", tmp_path / "o")
    assert rc == 0 and "--seed 5 is ignored with --inputs" in err


@pytest.mark.parametrize("clock", ["5e-324", "1e-320"])
@pytest.mark.parametrize("js", [False, True])
def test_rate_with_a_degenerate_clock_refuses_instead_of_inf(tmp_path, capsys, clock, js):
    f = tmp_path / "d.toml"
    f.write_text(f"[platform]\nclock_mhz = {clock}\n")
    rc, out, err = cli(capsys, "rate", "--config", f, *(["--json"] if js else []))
    assert rc == 2 and "non-finite" in err and out == ""


def _q(*a):
    return int(np.asarray(fp.quantize(*a)).reshape(-1)[0])


def test_quantize_floor_of_a_very_negative_fraction_exponent():
    assert _q(-0.5, "s16.-1100", fp.Rounding.TRUNCATE, fp.Overflow.SATURATE) == -1
    assert _q(0.5, "s16.-1100", "TRUNCATE", "SATURATE") == 0
    assert _q(-5e-324, "s16.1", "TRUNCATE", "SATURATE") == -1  # a subnormal product
    assert _q(1e300, "s16.4000", "TRUNCATE", "WRAP") == 0  # low bits of a huge integer


def _exact_quantize(x, f: fp.Format, rounding: str, overflow: str) -> int:
    v = Fraction(x) * Fraction(2) ** f.frac
    fl = v.numerator // v.denominator
    r = v - fl
    half = Fraction(1, 2)
    if rounding == "HALF_UP":
        fl += r >= half
    elif rounding == "HALF_EVEN":
        fl += r > half or (r == half and fl % 2 == 1)
    elif rounding == "HALF_AWAY":
        fl += r > half or (r == half and v > 0)
    lo, hi = f.min_raw, f.max_raw
    if lo <= fl <= hi:
        return int(fl)
    if overflow == "SATURATE":
        return lo if fl < lo else hi
    m = fl % (1 << f.word)
    return int(m - (1 << f.word) if f.signed and m >= 1 << (f.word - 1) else m)


def test_quantize_matches_exact_rationals_over_random_extreme_exponents():
    """Random values over the whole float64 range against Python's fractions, with fraction
    exponents where the float64 scaling under- or overflows (the ~3 % of the issue)."""
    import random

    rng = random.Random(13)
    for _ in range(3000):
        f = fp.Format(rng.randint(1, 48), rng.choice([rng.randint(-4096, 4096), rng.randint(-1200, -900),
                                                        rng.randint(-40, 60), rng.randint(900, 1200)]),
                      rng.random() < 0.7)
        x = rng.choice([math_ldexp(rng.uniform(-1, 1), rng.randint(-1074, 1023)), rng.uniform(-4, 4),
                        -0.5, 5e-324, -5e-324])
        rnd = rng.choice(["TRUNCATE", "HALF_UP", "HALF_EVEN", "HALF_AWAY"])
        ovf = rng.choice(["SATURATE", "WRAP"])
        got = int(fp.quantize(np.array([x]), f, rnd, ovf)[0])
        assert got == _exact_quantize(x, f, rnd, ovf), (x, str(f), rnd, ovf)


def math_ldexp(m, e):
    import math

    return math.ldexp(m, e)


@pytest.mark.parametrize("edit, match", [
    ({"ml__bias_px": [[float("nan"), 0.0]]}, "bias_px rows must be two finite numbers"),
    ({"ml__bias_px": [[float("inf"), 0.0]]}, "bias_px rows must be two finite numbers"),
    ({"ml__edges": [0.0, 0.0]}, "strictly increasing"),
    ({"of__edges": [5.0, 1.0]}, "strictly increasing"),
    ({"ml__sigma_px": [float("nan")]}, "sigma_px must be finite"),
    ({"ml__edges": "ab"}, "edges must be a list"),
])
def test_noise_model_with_non_finite_or_degenerate_values_is_refused(tmp_path, capsys, edit, match):
    refused(capsys, "descend", "--scenario", "short", "--noise-model", noise_model(tmp_path, **edit),
            "--out", tmp_path / "d", match=match)
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize("study, match", [
    ({"latencies_s": [1e9]}, "beyond 10 s"),
    ({"rates_hz": [1e-300]}, "below 0.05 Hz"),
    ({"seeds": 10 ** 9}, "seeds must be an integer in 1..10000"),
])
def test_study_axes_with_absurd_values_are_refused(tmp_path, capsys, study, match):
    f = tmp_path / "s.toml"
    f.write_text("[study]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in study.items()))
    refused(capsys, "study", "--config", f, "--out", tmp_path / "o", match=match)


# -- data loss and escape ----------------------------------------------------------------------
def test_emit_into_a_directory_with_a_manifest_and_user_files_keeps_them(tmp_path, capsys, vset):
    (vset / "my_notes.txt").write_text("mine")
    err = refused(capsys, "vectors", "emit", "requantize", "--cases", 2, "--seed", 2, "--out", vset,
                  match="refusing to replace it")
    assert "my_notes.txt" in err and (vset / "my_notes.txt").read_text() == "mine"
    # a set of the tool's own files alone is replaced
    (vset / "my_notes.txt").unlink()
    assert cli(capsys, "vectors", "emit", "requantize", "--cases", 2, "--seed", 2, "--out", vset)[0] == 0
    assert hidden(vset.parent) == []


def test_simulate_into_a_directory_with_a_scenario_and_user_files_keeps_them(tmp_path, capsys):
    d = tmp_path / "sim"
    d.mkdir()
    (d / "scenario.json").write_text(json.dumps({"files": {"truth": "truth.csv"}}))
    (d / "thesis.tex").write_text("mine")
    err = refused(capsys, "simulate", "--scenario", "short", "--out", d, match="visinav did not write")
    assert "thesis.tex" in err and (d / "thesis.tex").read_text() == "mine"


def test_descend_into_a_directory_of_user_files_is_refused(tmp_path, capsys):
    d = tmp_path / "d"
    d.mkdir()
    (d / "results.json").write_text("{}")
    (d / "data.csv").write_text("mine")
    refused(capsys, "descend", "--scenario", "short", "--runs", 2, "--out", d, match="visinav did not write")
    refused(capsys, "descend", "--scenario", "short", "--out", d, match="visinav did not write")
    assert (d / "data.csv").read_text() == "mine"


@pytest.mark.parametrize("file", ["../../x.hex", "/etc/passwd", "x/../../y.hex", "sub/x.hex"])
def test_manifest_port_files_outside_the_set_are_refused(vset, capsys, file):
    edit_manifest(vset, lambda m: m["ports"][0].update(file=file))
    refused(capsys, "vectors", "check", vset, match="file must be x.hex")


def test_manifest_port_names_that_leave_the_set_are_refused(vset, capsys):
    edit_manifest(vset, lambda m: m["ports"][0].update(name="../../x", file="../../x.hex"))
    refused(capsys, "vectors", "check", vset, match="is not an identifier")


def test_fifo_port_file_is_refused_without_hanging(vset, capsys):
    (vset / "x.hex").unlink()
    os.mkfifo(vset / "x.hex")
    t0 = time.monotonic()
    refused(capsys, "vectors", "check", vset, match="x.hex: the port file is a FIFO")
    assert time.monotonic() - t0 < 10


def test_symlinked_port_file_is_refused_not_followed(vset, capsys, tmp_path):
    outside = tmp_path / "outside.hex"
    (vset / "x.hex").rename(outside)
    (vset / "x.hex").symlink_to(outside)
    refused(capsys, "vectors", "check", vset, match="x.hex: the port file is a symbolic link")


def test_directory_as_port_file_and_as_manifest(vset, capsys):
    (vset / "y.hex").unlink()
    (vset / "y.hex").mkdir()
    refused(capsys, "vectors", "check", vset, match="y.hex: the port file is a directory")
    (vset / "manifest.json").unlink()
    (vset / "manifest.json").mkdir()
    refused(capsys, "vectors", "check", vset, match="manifest.json: the manifest is a directory")


def test_duplicated_ports_and_empty_sets_are_refused(vset, capsys):
    edit_manifest(vset, lambda m: m["ports"].append(dict(m["ports"][0])))
    refused(capsys, "vectors", "check", vset, match="port x is listed twice")
    edit_manifest(vset, lambda m: (m["ports"].pop(), m.update(cases=0)))
    refused(capsys, "vectors", "check", vset, match="cases must be an integer >= 1")


def test_a_failed_check_still_exits_1(vset, capsys):
    from vectors.format import encode_hex, read_vector_set

    vs = read_vector_set(vset)
    y = vs.data["y"].copy()
    y[0, 0] ^= 1
    blob = encode_hex(y, vs.ports["y"].fmt)
    (vset / "y.hex").write_bytes(blob)
    import hashlib

    edit_manifest(vset, lambda m: [p.update(sha256=hashlib.sha256(blob).hexdigest()) for p in m["ports"]
                                   if p["name"] == "y"])
    rc, out, _ = cli(capsys, "vectors", "check", vset)
    assert rc == 1 and "FAIL" in out


def test_design_named_dotdot_is_refused(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text('[[design]]\nname = ".."\nfrontend = "float"\n')
    refused(capsys, "study", "--config", f, "--out", tmp_path / "o", match="design[0].name must be a name")


@pytest.mark.parametrize("cmd", [["descend", "--scenario", "short", "--runs", "2"], ["study", "--quick"]])
def test_workers_zero_is_refused(tmp_path, capsys, cmd):
    refused(capsys, *cmd, "--workers", 0, "--out", tmp_path / "o", match="--workers must be >= 1")


# -- size limits ---------------------------------------------------------------------------------
def test_fft2_cases_are_limited_by_the_bytes_a_case_allocates(tmp_path, capsys):
    refused(capsys, "vectors", "emit", "fft2", "--cases", 1048576, "--seed", 1, "--out", tmp_path / "f",
            match="would allocate about")


def test_simulate_frames_are_limited_by_bytes(tmp_path, capsys):
    refused(capsys, "simulate", "--scenario", "short", "--frames", 1000000000, "--out", tmp_path / "s",
            match="--frames 1000000000 would allocate about")
    assert not (tmp_path / "s").exists() and hidden(tmp_path) == []


# -- wrong class of error ------------------------------------------------------------------------
def test_non_utf8_toml(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_bytes(b"[platform]\nclock_mhz = 1\n# \xff\xfe\n")
    refused(capsys, "rate", "--config", f, match="not UTF-8 text")


@pytest.mark.parametrize("content, match", [
    (b"", "empty file"),
    (b"PK\x03\x04garbage", "truncated or corrupt"),
    (None, "a single .npy array"),
    (b"not a zip at all", "no zip signature"),
])
def test_bad_npz_inputs(tmp_path, capsys, content, match):
    f = tmp_path / "in.npz"
    if content is None:
        np.save(tmp_path / "a.npy", np.zeros((2, 4), np.int64))
        (tmp_path / "a.npy").rename(f)
    else:
        f.write_bytes(content)
    refused(capsys, "vectors", "emit", "requantize", "--inputs", f, "--out", tmp_path / "o", match=match)


def test_truncated_npz(tmp_path, capsys):
    np.savez(tmp_path / "full.npz", x=np.zeros((2, 256), np.int64))
    data = (tmp_path / "full.npz").read_bytes()
    (tmp_path / "t.npz").write_bytes(data[: len(data) // 2])
    refused(capsys, "vectors", "emit", "requantize", "--inputs", tmp_path / "t.npz", "--out", tmp_path / "o",
            match="t.npz")


@pytest.mark.parametrize("edit, match", [
    (lambda m: m.update(cases="3"), "cases must be an integer"),
    (lambda m: m.update(ports={"x": 1}), "ports must be a non-empty list"),
    (lambda m: m["ports"][0].update(shape=[3, "256"]), "shape must be a list"),
    (lambda m: m["ports"][0].update(word=16.0), "word and frac must be integers"),
    (lambda m: m["ports"][0].update(signed="yes"), "signed true/false"),
    (lambda m: m.update(config=[]), "config must be an object"),
    (lambda m: m["ports"].__setitem__(0, "x"), "ports[0] is a JSON str"),
    (lambda m: m.update(stage=7), "stage must be a string"),
])
def test_manifest_with_wrong_json_types(vset, capsys, edit, match):
    edit_manifest(vset, edit)
    refused(capsys, "vectors", "check", vset, match=match)


def test_manifest_with_absurd_nesting(vset, capsys):
    (vset / "manifest.json").write_text("[" * 200_000 + "]" * 200_000)
    refused(capsys, "vectors", "check", vset, match="nested too deeply")


@pytest.mark.parametrize("opt", ["--config", "--noise-model"])
def test_a_directory_where_a_file_is_expected(tmp_path, capsys, opt):
    d = tmp_path / "dir"
    d.mkdir()
    refused(capsys, "descend", "--scenario", "short", opt, d, "--out", tmp_path / "o", match="directory")


def test_inputs_directory(tmp_path, capsys):
    refused(capsys, "vectors", "emit", "requantize", "--inputs", tmp_path, "--out", tmp_path / "o",
            match="inputs file (.npz) is a directory")


@pytest.mark.parametrize("content", [b"{not json", b"\xff\xfe", b"[]", b'{"key": "a", "ok": "yes"}',
                                     b'{"key": "a", "ok": true, "task": {}, "result": NaN}'])
def test_corrupt_run_record(tmp_path, content):
    from studies.runner import RunnerError, run_tasks

    from tests.test_studies_runner import square

    (tmp_path / "runs").mkdir()
    (tmp_path / "runs" / "a.json").write_bytes(content)
    with pytest.raises(RunnerError, match=r"runs/a.json: (not valid JSON|not UTF-8|nested too deeply|not a run record|the run record is)"):
        run_tasks(square, [{"key": "a", "x": 1}], tmp_path, workers=1, progress=False)


def test_full_disk_is_one_line_exit_2(tmp_path, capsys, monkeypatch):
    import errno

    import vectors.format as vf

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "s" / "x.hex"))

    monkeypatch.setattr(vf, "encode_hex", full)
    refused(capsys, "vectors", "emit", "requantize", "--cases", 2, "--seed", 1, "--out", tmp_path / "s",
            match="No space left on device")
    assert os.listdir(tmp_path) == []


def _die(task):
    if task["x"] == 1:
        os.kill(os.getpid(), signal.SIGKILL)
    return {"y": task["x"]}


def test_killed_worker_is_a_failed_run_and_the_others_are_kept(tmp_path):
    from studies.runner import run_tasks

    recs = run_tasks(_die, [{"key": "a", "x": 0}, {"key": "b", "x": 1}], tmp_path, workers=2, progress=False)
    by = {r["key"]: r for r in recs}
    assert not by["b"]["ok"] and "worker process died" in by["b"]["error"]
    assert (tmp_path / "runs" / "b.json").exists()


def test_progress_lines_without_a_terminal(monkeypatch, capsys):
    from studies.runner import progress_bar

    monkeypatch.setenv("VISINAV_PROGRESS_S", "0.05")
    monkeypatch.delenv("VISINAV_PROGRESS", raising=False)
    bar = progress_bar(4, "Monte Carlo", True)
    bar.update(1)
    time.sleep(0.2)
    bar.update(1)
    bar.close()
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("Monte Carlo: ")]
    assert len(lines) >= 2 and lines[-1].startswith("Monte Carlo: 2/4 runs")


# -- faults: relative paths, signals -------------------------------------------------------------
def _writes(task):
    d = Path(task["root"]) / task["dir"]
    d.mkdir(parents=True, exist_ok=True)
    (d / "f.txt").write_text(str(task["x"]))
    return {"file": f"{task['dir']}/f.txt"}


def test_results_are_relative_to_out_so_a_resume_from_elsewhere_finds_them(tmp_path, monkeypatch):
    from studies.montecarlo import result_path
    from studies.runner import run_tasks

    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    monkeypatch.chdir(a)
    tasks = [{"key": "k", "dir": "k", "x": 5}]
    run_tasks(_writes, tasks, "out", workers=1, progress=False)
    monkeypatch.chdir(b)
    recs = run_tasks(_writes, tasks + [{"key": "m", "dir": "m", "x": 6}], a / "out", workers=1, progress=False)
    assert [result_path(a / "out", r["result"]["file"]).read_text() for r in recs] == ["5", "6"]
    assert not Path(json.loads((a / "out" / "runs" / "k.json").read_text())["result"]["file"]).is_absolute()


def _term_after(argv, wait_for, cwd, timeout=120):
    """Run the CLI, SIGTERM it once ``wait_for()`` holds (or after the timeout), return the code."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.Popen([sys.executable, "-m", "studies.cli", *map(str, argv)], cwd=cwd, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    t0 = time.monotonic()
    while not wait_for() and time.monotonic() - t0 < timeout and p.poll() is None:
        time.sleep(0.05)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    return p.returncode, err.decode()


def test_sigterm_while_a_set_is_staged_removes_it(tmp_path, capsys, monkeypatch):
    """SIGTERM arriving while the staging directory exists (sent by the process to itself, in the
    middle of writing the port files): the CLI exits 130, nothing hidden is left."""
    import vectors.format as vf

    real, calls = vf.encode_hex, []

    def term(raw, fmt):
        calls.append(1)
        if len(calls) == 2:
            assert hidden(tmp_path)  # the staging directory is there now
            os.kill(os.getpid(), signal.SIGTERM)
        return real(raw, fmt)

    monkeypatch.setattr(vf, "encode_hex", term)
    rc = main(["vectors", "emit", "requantize", "--cases", "2", "--seed", "1", "--out", str(tmp_path / "s")])
    assert rc == 130 and os.listdir(tmp_path) == []
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # the handler is the command's only


@pytest.mark.slow
def test_sigterm_during_emit_leaves_no_hidden_directory(tmp_path):
    rc, err = _term_after(["vectors", "emit", "ncc", "--cases", 4000, "--seed", 1, "--out", tmp_path / "set"],
                          lambda: bool(hidden(tmp_path)), tmp_path)
    assert rc == 130 and "Traceback" not in err, err
    assert hidden(tmp_path) == [] and not (tmp_path / "set").exists()


@pytest.mark.slow
@pytest.mark.parametrize("argv", [["simulate", "--scenario", "short", "--frames", 30],
                                  ["descend", "--scenario", "short", "--frontend", "oracle"]])
def test_sigterm_during_simulate_or_descend_leaves_no_hidden_directory(tmp_path, argv):
    rc, err = _term_after([*argv, "--out", tmp_path / "o"], lambda: bool(hidden(tmp_path)), tmp_path)
    assert rc == 130 and "Traceback" not in err, err
    assert hidden(tmp_path) == [] and not (tmp_path / "o").exists()


@pytest.mark.slow
def test_monte_carlo_rerun_with_another_front_end_never_reuses_runs(tmp_path, capsys):
    """The issue's own case, end to end: oracle into d, then none into d is refused; the same
    oracle command from another working directory resumes (reuses both runs)."""
    d = tmp_path / "d"
    base = ["descend", "--scenario", "short", "--runs", 2, "--workers", 1, "--out", d]
    assert cli(capsys, *base, "--frontend", "oracle")[0] == 0
    refused(capsys, *base, "--frontend", "none", match="frontend: 'oracle' -> 'none'")
    before = {p: p.stat().st_mtime_ns for p in (d / "runs").glob("*.json")}
    os.chdir(tmp_path)
    try:
        assert cli(capsys, *base, "--frontend", "oracle")[0] == 0
    finally:
        os.chdir(ROOT)
    assert {p: p.stat().st_mtime_ns for p in (d / "runs").glob("*.json")} == before
