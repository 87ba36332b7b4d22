"""Vector sets: round trip through emit and check, and every corruption caught with a clear error."""

import hashlib
import json
import subprocess
import sys

import numpy as np
import pytest

import vectors.format as vf
from fixedpoint import Format
from studies.cli import main
from vectors import VectorError, check_vector_set, read_vector_set
from vectors.emit import emit_vector_set
from hdl_models.config import FrontendConfig, RequantizerConfig, load_design


@pytest.fixture
def vset(tmp_path):
    path, _ = emit_vector_set("requantize", tmp_path / "rq", cases=8, seed=7)
    return path


def _rewrite(path, port, fn, fix_sha=True):
    """Apply fn to the bytes of a port file; optionally fix its sha256 in the manifest."""
    f = path / f"{port}.hex"
    blob = fn(f.read_bytes())
    f.write_bytes(blob)
    if fix_sha:
        m = json.loads((path / "manifest.json").read_text())
        for p in m["ports"]:
            if p["name"] == port:
                p["sha256"] = hashlib.sha256(blob).hexdigest()
        (path / "manifest.json").write_text(json.dumps(m))


def test_roundtrip_emit_check(vset):
    res = check_vector_set(vset)
    assert res.ok and res.words == {"y": 8 * 256, "overflow": 8}
    vs = read_vector_set(vset)
    assert vs.manifest["schema"] == "visinav-vectors/1" and vs.manifest["cases"] == 8
    assert vs.data["x"].shape == (8, 256) and vs.data["x"].dtype == np.int64
    # the files are what the contract says: lowercase, zero-padded, masked two's complement
    lines = (vset / "x.hex").read_text().splitlines()
    assert all(len(ln) == 6 and ln == ln.lower() for ln in lines)
    x = vs.data["x"].reshape(-1)
    assert [int(ln, 16) for ln in lines[:50]] == [int(v) & 0xFFFFFF for v in x[:50]]


def test_same_seed_same_bytes(tmp_path):
    a, _ = emit_vector_set("requantize", tmp_path / "a", cases=3, seed=11)
    b, _ = emit_vector_set("requantize", tmp_path / "b", cases=3, seed=11)
    for f in ("x.hex", "y.hex", "overflow.hex"):
        assert (a / f).read_bytes() == (b / f).read_bytes()


def test_hex_encoding_edges():
    for fmt in [Format(1, 0), Format(5, 2, False), Format(48, 0), Format(48, 10, False), Format(13, -3)]:
        raw = np.array([fmt.min_raw, fmt.max_raw, 0, fmt.max_raw // 3], dtype=np.int64)
        blob = vf.encode_hex(raw, fmt)
        assert blob.decode().splitlines()[1] == format(fmt.max_raw & ((1 << fmt.word) - 1), f"0{fmt.hex_digits}x")
        assert vf.decode_hex(blob, fmt, (4,)).tolist() == raw.tolist()


def test_wrong_sha256_is_caught(vset):
    _rewrite(vset, "y", lambda b: (b"1" if b[:1] == b"0" else b"0") + b[1:], fix_sha=False)
    with pytest.raises(VectorError, match=r"y.hex: sha256 .* does not match"):
        read_vector_set(vset)


def test_missing_port_file(vset):
    (vset / "overflow.hex").unlink()
    with pytest.raises(VectorError, match="overflow.hex: port file not found"):
        check_vector_set(vset)


def test_truncated_hex_file(vset):
    _rewrite(vset, "x", lambda b: b[: len(b) // 2 - (len(b) // 2) % 7])
    with pytest.raises(VectorError, match=r"x.hex: truncated: 1024 of 2048 lines"):
        read_vector_set(vset)


def test_hex_word_wider_than_port(vset):
    # one more digit on line 3
    _rewrite(vset, "y", lambda b: b"\n".join(l + (b"0" if i == 2 else b"") for i, l in enumerate(b.split(b"\n"))))
    with pytest.raises(VectorError, match=r"y.hex: line 3 has 5 hex digits.*wider than its port"):
        read_vector_set(vset)


def test_hex_value_beyond_word_bits(tmp_path):
    path, _ = emit_vector_set("requantize", tmp_path / "u", cases=2, seed=1,
                              design=FrontendConfig(RequantizerConfig(src=Format(10, 2, False), dst=Format(7, 0, False))))
    # a 7-bit port is written with 2 digits; 0xff does not fit 7 bits
    _rewrite(path, "y", lambda b: b"ff" + b[2:])
    with pytest.raises(VectorError, match=r"line 1 holds 0xff, wider than the 7-bit port"):
        read_vector_set(path)


def test_not_hex_digit(vset):
    _rewrite(vset, "y", lambda b: b"zz" + b[2:])
    with pytest.raises(VectorError, match="line 1 has a character that is not a hex digit"):
        read_vector_set(vset)


def test_manifest_tampering(vset):
    m = json.loads((vset / "manifest.json").read_text())
    m["ports"][1]["shape"] = [8, 255]
    (vset / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(VectorError, match="y.hex"):
        read_vector_set(vset)
    m["schema"] = "other/2"
    (vset / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(VectorError, match="schema"):
        read_vector_set(vset)


def test_check_reports_first_differing_bit(vset, monkeypatch):
    """A model that moves one bit fails check, naming port, case and index."""
    from vectors.stages.requantize import STAGE

    real = type(STAGE).run

    def flipped(self, cfg, inputs):
        out, status = real(self, cfg, inputs)
        out["y"] = out["y"].copy()
        out["y"][5, 17] ^= 1
        return out, status

    monkeypatch.setattr(type(STAGE), "run", flipped)
    res = check_vector_set(vset)
    assert not res.ok and res.mismatches == {"y": 1}
    assert res.first["port"] == "y" and res.first["case"] == 5 and res.first["index"] == [17]
    assert "first difference: port y case 5 index (17,)" in res.summary()


def test_interrupted_emit_leaves_nothing_check_accepts(tmp_path, monkeypatch):
    calls = {"n": 0}
    real = vf.encode_hex

    def dies(raw, fmt):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(raw, fmt)

    monkeypatch.setattr(vf, "encode_hex", dies)
    with pytest.raises(KeyboardInterrupt):
        emit_vector_set("requantize", tmp_path / "set", cases=2, seed=3)
    assert not (tmp_path / "set").exists()
    assert list(tmp_path.iterdir()) == []  # the temporary directory is gone too


def test_emit_replaces_a_vector_set_but_not_other_directories(tmp_path):
    emit_vector_set("requantize", tmp_path / "s", cases=2, seed=3)
    emit_vector_set("requantize", tmp_path / "s", cases=3, seed=4)
    assert read_vector_set(tmp_path / "s").manifest["cases"] == 3
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("keep me")
    with pytest.raises(VectorError, match="not a vector set; refusing"):
        emit_vector_set("requantize", tmp_path / "other", cases=2, seed=3)


def test_emit_from_user_inputs(tmp_path):
    x = np.arange(-20000, -20000 + 37 * 1024, 37, dtype=np.int64).reshape(4, 256)
    np.savez(tmp_path / "in.npz", x=x)
    rc = main(["vectors", "emit", "requantize", "--inputs", str(tmp_path / "in.npz"), "--out", str(tmp_path / "u")])
    assert rc == 0
    vs = read_vector_set(tmp_path / "u")
    assert vs.manifest["inputs"] == "user" and np.array_equal(vs.data["x"], x)
    assert check_vector_set(tmp_path / "u").ok


@pytest.mark.parametrize("arrays,msg", [
    ({"x": np.zeros((2, 4))}, "must hold raw integers, got dtype float64"),
    ({"y": np.zeros((2, 4), dtype=np.int64)}, "lack port"),
    ({"x": np.full((2, 4), 1 << 30)}, "do not fit format s24.12"),
])
def test_bad_user_inputs(tmp_path, arrays, msg):
    np.savez(tmp_path / "in.npz", **arrays)
    with pytest.raises(VectorError, match=msg):
        emit_vector_set("requantize", tmp_path / "o", inputs=dict(np.load(tmp_path / "in.npz")))
    assert not (tmp_path / "o").exists()


def test_design_config_file(tmp_path):
    cfg = tmp_path / "d.toml"
    cfg.write_text('[requantizer]\nsrc = "s20.10"\ndst = "u8.2"\nrounding = "truncate"\noverflow = "WRAP"\n')
    d = load_design(cfg)
    assert str(d.requantizer.dst) == "u8.2" and d.requantizer.rounding.name == "TRUNCATE"
    path, _ = emit_vector_set("requantize", tmp_path / "s", cases=2, seed=5, design=d)
    assert check_vector_set(path).ok
    assert read_vector_set(path).ports["y"].fmt == Format(8, 2, False)


@pytest.mark.parametrize("toml,msg", [
    ('[requantizer]\nsrcc = "s20.10"\n', "unknown configuration key requantizer.srcc"),
    ('[requantizer]\nsrc = "s60.10"\n', "requantizer.src: format word length 60"),
    ('[requantizer]\nrounding = "nearest"\n', "requantizer.rounding: 'nearest' is not one of"),
    ('[requantizer]\nlength = 0\n', "requantizer.length must be"),
    ('[requantizer\n', "not valid TOML"),
])
def test_bad_design_files(tmp_path, toml, msg):
    cfg = tmp_path / "d.toml"
    cfg.write_text(toml)
    with pytest.raises(Exception, match=msg):
        load_design(cfg)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "studies.cli", *args], capture_output=True, text=True)


@pytest.mark.parametrize("args,msg", [
    (["vectors", "emit", "nope", "--cases", "2", "--seed", "1", "--out", "X"], "unknown stage 'nope'"),
    (["vectors", "emit", "requantize", "--cases", "0", "--seed", "1", "--out", "X"], "--cases must be"),
    (["vectors", "emit", "requantize", "--out", "X"], "needs --cases N and --seed S"),
    (["vectors", "check", "/nonexistent/dir"], "not a directory"),
    (["vectors", "emit", "requantize", "--cases", "2", "--seed", "1", "--config", "/no.toml", "--out", "X"],
     "configuration file not found"),
    (["vectors", "frobnicate"], "invalid choice"),
])
def test_cli_bad_input_one_line_exit_2(tmp_path, args, msg):
    args = [a.replace("X", str(tmp_path / "o")) for a in args]
    r = _cli(*args)
    assert r.returncode == 2, r.stderr
    assert msg in r.stderr and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


def test_cli_check_corrupted_set_exit_2_and_changed_model_exit_1(vset):
    r = _cli("vectors", "check", str(vset))
    assert r.returncode == 0 and r.stdout.strip().endswith("PASS")
    _rewrite(vset, "y", lambda b: (b"%04x" % (int(b[:4], 16) ^ 1)) + b[4:], fix_sha=True)
    r = _cli("vectors", "check", str(vset))
    assert r.returncode == 1 and "first difference: port y case 0 index (0,)" in r.stdout
    _rewrite(vset, "y", lambda b: b[:-5], fix_sha=False)
    r = _cli("vectors", "check", str(vset))
    assert r.returncode == 2 and "sha256" in r.stderr and len(r.stderr.strip().splitlines()) == 1
