"""vectors.testbench: the vector-set API for test benches (no simulator needed here)."""

import json
import shutil

import numpy as np
import pytest

from fixedpoint import Format, WorkbenchError
from vectors import VectorError
from vectors.emit import emit_vector_set
from vectors.golden import GOLDEN_DIR
from vectors.rtl_replay import BENCHES
from vectors.testbench import (
    REQUEST_ENV, DutSpec, Scoreboard, TbPort, bench_request, cocotb_missing, dut_for, load_vectors, register_dut,
)

BL = GOLDEN_DIR / "bilinear_rounded_weights"
RQ = GOLDEN_DIR / "requantize_half_even_saturate"


def test_ports_carry_formats_and_three_views():
    vs = load_vectors(RQ, stage="requantize")
    assert vs.stage == "requantize" and vs.cases == 4 and len(vs) == 4
    y = vs.port("y")
    assert (y.word, y.frac, y.signed, y.dir, y.shape, y.case_shape) == (16, 8, True, "out", (4, 256), (256,))
    assert set(vs.inputs) == {"x"} and set(vs.outputs) == {"y", "overflow"}
    raw = y.raw
    assert raw.min() < 0 < raw.max()  # signed words of both signs
    bits = y.bits()
    assert bits.min() >= 0 and bits.max() <= 0xFFFF
    assert np.array_equal(bits, raw & 0xFFFF)
    assert np.array_equal(y.from_bits(bits), raw)  # what $signed() of the port reads back
    assert np.array_equal(y.values(), raw / 256.0)
    neg = int(np.argmax(raw.reshape(-1) < 0))
    assert bits.reshape(-1)[neg] == raw.reshape(-1)[neg] + (1 << 16)
    with pytest.raises(ValueError):
        raw[0, 0] = 1  # the loaded arrays are read-only: a bench cannot edit its expectations


def test_cases_iterate_in_order_with_per_case_views():
    vs = load_vectors(BL)
    cases = list(vs)
    assert [c.index for c in cases] == list(range(512))
    c = vs.case(9)
    assert c["taps"].shape == (4,) and c["weights"].shape == (4,)
    assert np.array_equal(c.bits("weights"), vs.port("weights").raw[9])  # unsigned: bits == raw
    assert c.values("ax") == vs.port("ax").raw[9] / 256.0
    assert set(c.inputs()) == {"ax", "ay", "taps"} and set(c.outputs()) == {"weights", "dst"}
    with pytest.raises(VectorError, match="case 512 outside"):
        vs.case(512)
    with pytest.raises(VectorError, match="no port 'nope'"):
        vs.port("nope")


def test_exact_outputs_compare_clean():
    vs = load_vectors(BL)
    res = vs.compare({n: p.raw for n, p in vs.outputs.items()})
    assert res.ok and res.words == {"weights": 512 * 4, "dst": 512} and res.first is None
    res.assert_ok()


def test_corrupted_output_is_reported_with_port_case_index_hex_and_value():
    vs = load_vectors(BL)
    got = {n: p.raw.copy() for n, p in vs.outputs.items()}
    got["weights"][9, 2] ^= 1
    got["dst"][300] ^= 0x80
    res = vs.compare(got)
    assert not res.ok and res.mismatches == {"weights": 1, "dst": 1}
    f = res.first
    assert (f.port, f.case, f.index) == ("weights", 9, (2,))
    e = int(vs.port("weights").raw[9, 2])
    assert (f.expected, f.got) == (e, e ^ 1)
    text = str(f)
    # u13.12: 4 hex digits, and the value at 2**-12
    assert f"expected 0x{e:04x} ({e} = {e / 4096:.10g}, u13.12)" in text
    assert f"got 0x{e ^ 1:04x} ({e ^ 1} =" in text
    with pytest.raises(AssertionError, match=r"port weights case 9 index \(2,\)"):
        res.assert_ok("fp_bilinear")
    assert "1 differ" in res.report()


def test_scoreboard_per_word_accepts_bit_patterns_of_signed_ports():
    vs = load_vectors(RQ)
    y = vs.port("y")
    board = vs.scoreboard(["y"])
    for case in vs:
        for k in range(4):
            board.check("y", case.index, case["y"][k], int(case.bits("y")[k]), index=k)  # DUT gives bit patterns
            board.check("y", case.index, case["y"][k], int(case["y"][k]), index=k)  # or raw values
    assert board.ok and board.words == {"y": 32}
    neg = [(c, k) for c in range(4) for k in range(256) if y.raw[c, k] < 0][0]
    c, k = neg
    assert not board.check("y", c, y.raw[c, k], int(y.bits(c)[k]) ^ 0x8000, index=k)
    f = board.first
    assert (f.port, f.case, f.index, f.expected) == ("y", c, (k,), int(y.raw[c, k]))
    assert f.got == int(y.raw[c, k]) + (1 << 15)  # the sign bit cleared: a positive raw value
    assert "s16.8" in str(f) and not board.ok


def test_scoreboard_refuses_values_wider_than_the_port():
    board = Scoreboard({"dst": Format(8, 0, False), "y": Format(16, 8)})
    with pytest.raises(VectorError, match="does not fit a 8-bit port"):
        board.check("dst", 0, 3, 256)
    with pytest.raises(VectorError, match="does not fit a 16-bit port"):
        board.check("y", 0, np.array([1, 2]), np.array([1, 1 << 16]))
    with pytest.raises(VectorError, match="unknown port"):
        board.check("z", 0, 1, 1)
    p = TbPort("y", "out", Format(16, 8), (1,), np.zeros(1, np.int64))
    with pytest.raises(VectorError, match="not a 16-bit pattern"):
        p.from_bits([-1])


def test_require_names_the_field_that_does_not_fit_the_dut():
    vs = load_vectors(BL)
    vs.require("weights", word=13, frac=12, signed=False, shape=(4,), dir="out")
    with pytest.raises(VectorError, match=r"port weights has word 13 in the manifest .*the DUT has word 17"):
        vs.require("weights", word=17)
    with pytest.raises(VectorError, match="port ax has frac 8"):
        vs.require("ax", frac=5)
    with pytest.raises(VectorError, match=r"port taps has shape \(4,\)"):
        vs.require("taps", shape=())
    with pytest.raises(VectorError, match="port dst has word 8"):
        load_vectors(BL, expect={"dst": {"word": 9}})


def test_dut_parameters_come_from_the_manifest_as_the_readmemh_benches_pass_them():
    for name, extra in (("requantize_left_shift", {"LENGTH"}), ("fft_butterfly_unscaled_12", set()),
                        ("bilinear_opencv", set())):
        vs = load_vectors(GOLDEN_DIR / name)
        _, _, tb = BENCHES[vs.stage](vs.set)
        assert vs.dut_parameters() == {k: v for k, v in tb.items() if k not in {"CASES"} | extra}
    vs = load_vectors(GOLDEN_DIR / "requantize_left_shift")
    assert vs.dut_parameters()["SHIFT"] == -4 and vs.dut().toplevel == "fp_requant"
    assert load_vectors(BL).dut_parameters() == {"F": 8, "C": 12, "TABLE": 1, "WROUND": 1, "OROUND": 2}


def test_check_parameters_refuses_a_dut_built_for_another_set():
    vs = load_vectors(BL)
    good = vs.dut_parameters()
    vs.check_parameters(good)
    with pytest.raises(VectorError, match="needs fp_bilinear parameter C=12, the DUT is built with C=16"):
        vs.check_parameters({**good, "C": 16})
    with pytest.raises(VectorError, match="has no parameter WROUND"):
        vs.check_parameters({k: v for k, v in good.items() if k != "WROUND"})


def test_bad_sets_are_vector_errors(tmp_path):
    assert issubclass(VectorError, WorkbenchError)
    d = tmp_path / "bl"
    shutil.copytree(BL, d)
    (d / "dst.hex").unlink()
    with pytest.raises(VectorError, match="dst.hex"):
        load_vectors(d)
    with pytest.raises(VectorError, match="no manifest.json"):
        load_vectors(tmp_path)
    with pytest.raises(VectorError, match="not a directory"):
        load_vectors(tmp_path / "absent")
    with pytest.raises(VectorError, match="stage 'bilinear', the bench is for 'requantize'"):
        load_vectors(BL, stage="requantize")
    # a manifest edited consistently to another width: the stage's configuration says otherwise
    e = tmp_path / "rq"
    path, _ = emit_vector_set("requantize", e, cases=2, seed=3)
    m = json.loads((e / "manifest.json").read_text())
    m["config"]["dst"] = "s12.8"
    (e / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(VectorError, match="port y is out s16.8 in the manifest but out s12.8"):
        load_vectors(e)
    assert load_vectors(e, validate=False).port("y").word == 16


def test_dut_registry_and_request(monkeypatch):
    assert dut_for("fft_butterfly").source_paths()[-1].name == "fp_butterfly.v"
    assert all(p.exists() for s in ("requantize", "fft_butterfly", "bilinear") for p in dut_for(s).source_paths())
    # a stage no bench registers (tests/cocotb_ncc registers "ncc" in the same process)
    with pytest.raises(VectorError, match="no DUT registered for stage 'my_stage'"):
        dut_for("my_stage")
    spec = DutSpec("my_engine", ("my_engine.v",), lambda vs: {"N": vs.manifest["cases"]})
    monkeypatch.setitem(__import__("vectors.testbench", fromlist=["DUTS"]).DUTS, "my_stage", spec)
    register_dut("my_stage", spec)
    assert dut_for("my_stage") is spec
    with pytest.raises(VectorError, match="expected a DutSpec"):
        register_dut("my_stage", object())
    monkeypatch.setenv(REQUEST_ENV, json.dumps({"sets": ["a"], "seed": 3}))
    assert bench_request() == {"sets": ["a"], "seed": 3}
    monkeypatch.setenv(REQUEST_ENV, "{")
    with pytest.raises(VectorError, match="not JSON"):
        bench_request()
    monkeypatch.delenv(REQUEST_ENV)
    assert bench_request() == {}
    assert cocotb_missing() is None or "install" in cocotb_missing()


def test_instance_top_drives_every_input_from_a_register():
    from vectors.testbench import instance_top

    dut = dut_for("requantize")
    params = {"IN_W": 12, "IN_SIGNED": 0, "OUT_W": 8, "OUT_SIGNED": 0, "SHIFT": 3, "ROUNDING": 2, "OVERFLOW": 1}
    top, text = instance_top(dut, {"u_a": params, "u_b": {**params, "IN_W": 24}})
    assert top == "tb_fp_requant_sets" and f"module {top};" in text
    assert "reg  [11:0] u_a__x;" in text and "wire [7:0] u_a__y;" in text and "wire [0:0] u_a__ovf;" in text
    assert "reg  [23:0] u_b__x;" in text
    assert "fp_requant #(.IN_W(12), .IN_SIGNED(0)" in text and ") u_a (.x(u_a__x), .y(u_a__y), .ovf(u_a__ovf));" in text
    with pytest.raises(VectorError, match="not a Verilog identifier"):
        instance_top(dut, {"u-a": params})
    with pytest.raises(VectorError, match="lists no ports"):
        instance_top(DutSpec("x", ("x.v",), lambda vs: {}), {"u": {}})
    # the port lists agree with the RTL's widths under a golden set's parameters
    bf = dict((n, w) for n, _, w in dut_for("fft_butterfly").ports(load_vectors(GOLDEN_DIR / "fft_butterfly_unscaled_12").dut_parameters()))
    assert (bf["a_re"], bf["w_re"], bf["x_re"], bf["mag_or"], bf["ovf_count"]) == (12, 10, 14, 13, 3)
