"""The FFT butterfly and the bilinear pixel in Verilog, replayed against the models' golden vectors.

``hdl_models/rtl/fp_butterfly.v`` and ``fp_bilinear.v`` must give every bit of the golden sets
of the ``fft_butterfly`` and ``bilinear`` stages under Icarus Verilog; a one-bit change of a
golden word (sha256 fixed up, so that only the RTL can notice), of the mode the RTL is built
for, or of the stage model, must fail. Under CI a missing simulator is a failure, not a skip.
"""

import hashlib
import json
import shutil

import numpy as np
import pytest

from tests._tools import require_tool

from vectors.golden import GOLDEN_DIR, golden_specs, verify
from vectors.rtl_replay import have_iverilog, replay

require_tool(have_iverilog(), "iverilog", "apt-get install iverilog")

pytestmark = pytest.mark.rtl
SPECS = [s for s in golden_specs() if s.stage in ("fft_butterfly", "bilinear")]


def test_every_primitive_has_golden_sets():
    assert {s.stage for s in SPECS} == {"fft_butterfly", "bilinear"}
    assert len(SPECS) >= 8


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.name)
def test_primitive_golden_set_replays_bit_exact(spec):
    res = replay(GOLDEN_DIR / spec.name)
    assert res.errors == 0, res.mismatches[:5]
    cases = json.loads((GOLDEN_DIR / spec.name / "manifest.json").read_text())["cases"]
    assert res.words == cases * (6 if spec.stage == "fft_butterfly" else 5)


def _edit_word(d, port, line, bit=0):
    """Flip one bit of one word of ``port`` and fix its sha256 in the manifest."""
    m = json.loads((d / "manifest.json").read_text())
    entry = next(p for p in m["ports"] if p["name"] == port)
    lines = (d / entry["file"]).read_text().splitlines()
    lines[line] = format(int(lines[line], 16) ^ (1 << bit), f"0{(entry['word'] + 3) // 4}x")
    blob = ("\n".join(lines) + "\n").encode()
    (d / entry["file"]).write_bytes(blob)
    entry["sha256"] = hashlib.sha256(blob).hexdigest()
    (d / "manifest.json").write_text(json.dumps(m))


@pytest.mark.parametrize("name, port, line, expect", [
    ("fft_butterfly_default", "x_re", 5, "port x_re case 5 index 0"),
    ("fft_butterfly_scaled_wrap_truncate", "overflow", 7, "port overflow case 7"),
    ("fft_butterfly_unscaled_12", "mag_or", 3, "port mag_or case 3"),
    ("bilinear_default", "dst", 11, "port dst case 11 index 0"),
    ("bilinear_rounded_weights", "weights", 4 * 9 + 2, "port weights case 9 index 2"),
])
def test_one_changed_golden_word_is_caught_by_the_rtl(tmp_path, name, port, line, expect):
    d = tmp_path / name
    shutil.copytree(GOLDEN_DIR / name, d)
    _edit_word(d, port, line)
    res = replay(d)
    assert res.errors == 1 and any(expect in ln for ln in res.mismatches), res.mismatches


def test_one_changed_input_word_is_caught(tmp_path):
    """An input edited (b_im of case 2, LSB): the butterfly's outputs for it no longer match."""
    d = tmp_path / "bf"
    shutil.copytree(GOLDEN_DIR / "fft_butterfly_default", d)
    _edit_word(d, "b_im", 2, bit=12)
    res = replay(d)
    assert res.errors >= 1 and all("case 2 " in ln for ln in res.mismatches)


@pytest.mark.parametrize("name, key, value", [
    ("fft_butterfly_default", "rounding", "TRUNCATE"),
    ("fft_butterfly_scaled_wrap_truncate", "overflow", "SATURATE"),
    ("bilinear_rounded_weights", "weight_rounding", "TRUNCATE"),
    ("bilinear_opencv", "weight_table", "PRODUCT"),
])
def test_rtl_built_for_another_mode_fails(tmp_path, name, key, value):
    """The manifest's configuration drives the RTL's parameters: another mode, other bits."""
    d = tmp_path / name
    shutil.copytree(GOLDEN_DIR / name, d)
    m = json.loads((d / "manifest.json").read_text())
    m["config"][key] = value
    (d / "manifest.json").write_text(json.dumps(m))
    assert replay(d).errors > 0


@pytest.mark.parametrize("module, port, name", [
    ("vectors.stages.fft_butterfly", "y_im", "fft_butterfly_default"),
    ("vectors.stages.bilinear", "weights", "bilinear_default"),
])
def test_model_change_of_one_bit_fails_the_golden_check(monkeypatch, module, port, name):
    import importlib

    stage = importlib.import_module(module).STAGE
    real = type(stage).run

    def moved(self, cfg, inputs):
        out, status = real(self, cfg, inputs)
        out[port] = np.array(out[port], copy=True)
        out[port].reshape(-1)[9] ^= 1
        return out, status

    monkeypatch.setattr(type(stage), "run", moved)
    res = verify([name])
    assert res[name] is not None and f"port {port} case" in res[name]


def test_butterfly_vectors_cover_the_datapath():
    """The golden sets reach what the RTL must get right: overflows, the inverse, every shift,
    the saturated cos 0 twiddle, the weight residual correction."""
    from vectors.format import read_vector_set

    sc = read_vector_set(GOLDEN_DIR / "fft_butterfly_scaled_wrap_truncate").data
    assert (sc["overflow"] > 0).sum() >= 10 and set(np.unique(sc["shift"])) == {0, 1, 2, 3}
    assert 0 < sc["inverse"].sum() < len(sc["inverse"])
    df = read_vector_set(GOLDEN_DIR / "fft_butterfly_default").data
    assert ((df["w_re"] == (1 << 17) - 1) & (df["w_im"] == 0)).any()  # cos 0 saturated
    assert ((df["w_re"] == 0) & (df["w_im"] == -(1 << 17))).any()  # -j exact
    # TRUNCATE drops both halves of a complementary pair of products (q00 + q01 = by0 2**F): their
    # sum falls short and the residual goes to the largest weight
    bl = read_vector_set(GOLDEN_DIR / "bilinear_truncate")
    F, C = bl.manifest["config"]["coord_frac"], bl.manifest["config"]["coef_bits"]
    ax, ay, w = bl.data["ax"], bl.data["ay"], bl.data["weights"]
    one = 1 << F
    q = np.stack([(one - ay) * (one - ax), (one - ay) * ax, ay * (one - ax), ay * ax], 1)
    import fixedpoint as fp

    plain = fp.requantize(q, fp.Format.wide(2 * F + 1, 2 * F, False), fp.Format(C + 1, C, False), "TRUNCATE")
    assert (plain.sum(1) != (1 << C)).sum() >= 100  # cases the sum correction changes
    assert (w.sum(1) == (1 << C)).all()
    # HALF_UP rounds both halves of a tie up: the sum overshoots and the residual is negative
    hu = read_vector_set(GOLDEN_DIR / "bilinear_rounded_weights")
    F, C = hu.manifest["config"]["coord_frac"], hu.manifest["config"]["coef_bits"]
    ax, ay = hu.data["ax"], hu.data["ay"]
    q = np.stack([((1 << F) - ay) * ((1 << F) - ax), ((1 << F) - ay) * ax, ay * ((1 << F) - ax), ay * ax], 1)
    plain = fp.requantize(q, fp.Format.wide(2 * F + 1, 2 * F, False), fp.Format(C + 1, C, False), "HALF_UP")
    assert (plain.sum(1) > (1 << C)).sum() >= 20 and (hu.data["weights"].sum(1) == (1 << C)).all()
