"""Replay the golden vectors through the reference RTL with Icarus Verilog, word for word.

Runs wherever iverilog is installed (``.ci/run`` installs it); under CI a missing simulator is a
failure, not a skip.
"""

import json
import shutil

import pytest

from tests._tools import require_tool

from vectors.golden import GOLDEN_DIR, golden_specs
from vectors.rtl_replay import RtlError, have_iverilog, replay, replayable, rtl_gap

require_tool(have_iverilog(), "iverilog", "apt-get install iverilog")

pytestmark = pytest.mark.rtl


def _gap(spec):
    import json

    return rtl_gap(json.loads((GOLDEN_DIR / spec.name / "manifest.json").read_text()))


_REPLAYABLE = [s for s in golden_specs() if s.stage in replayable()]
SPECS = [s for s in _REPLAYABLE if _gap(s) is None]
NO_RTL = [s for s in _REPLAYABLE if _gap(s) is not None]


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.name)
def test_golden_set_replays_through_rtl(spec):
    res = replay(GOLDEN_DIR / spec.name)
    assert res.ok, res.mismatches[:5]
    assert res.words > 0


@pytest.mark.parametrize("spec", NO_RTL, ids=lambda s: s.name)
def test_a_set_without_rtl_is_refused_naming_why(spec):
    assert "has no RTL" in _gap(spec)
    with pytest.raises(RtlError, match="has no RTL to replay"):
        replay(GOLDEN_DIR / spec.name)


def test_one_changed_word_fails_the_replay(tmp_path):
    """A golden output edited consistently (sha256 fixed too) is caught by the RTL itself."""
    import hashlib

    spec = SPECS[0]
    d = tmp_path / spec.name
    shutil.copytree(GOLDEN_DIR / spec.name, d)
    m = json.loads((d / "manifest.json").read_text())
    out = next(p for p in m["ports"] if p["dir"] == "out")
    lines = (d / out["file"]).read_text().splitlines()
    w = out["word"]
    lines[3] = format(int(lines[3], 16) ^ 1, f"0{(w + 3) // 4}x")
    blob = ("\n".join(lines) + "\n").encode()
    (d / out["file"]).write_bytes(blob)
    out["sha256"] = hashlib.sha256(blob).hexdigest()
    (d / "manifest.json").write_text(json.dumps(m))
    res = replay(d)
    assert not res.ok and res.errors >= 1
    assert any("case 0 index 3" in ln for ln in res.mismatches)


def test_a_parameter_the_replay_does_not_give_fails_the_compile(tmp_path):
    """The benches declare no parameters of their own: all come in tb_params.vh
    (write_tb_params), so one that a BENCHES entry leaves out stops the compile instead of
    taking a default."""
    import subprocess

    from vectors.format import read_vector_set
    from vectors.rtl_replay import BENCHES, RTL_DIR, set_memories, write_tb_params

    spec = next(s for s in SPECS if s.stage == "requantize")
    vs = read_vector_set(GOLDEN_DIR / spec.name)
    top, files, params = BENCHES["requantize"](vs)
    mems = set_memories(vs.manifest)
    include = write_tb_params(tmp_path, {**params, "LUT": '"a.hex"'}, mems)
    text = (tmp_path / "tb_params.vh").read_text().splitlines()
    assert text[1:] == [f"parameter integer {k} = {int(v)};" for k, v in params.items()] + ['parameter LUT = "a.hex";']
    assert include[:2] == ["-I", str(tmp_path)]
    del params["SHIFT"]
    cmd = ["iverilog", "-g2012", "-s", top, "-o", str(tmp_path / "tb.vvp"), *write_tb_params(tmp_path, params, mems),
           *[str(RTL_DIR / f) for f in files]]
    comp = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert comp.returncode != 0 and "SHIFT" in comp.stderr, comp.stderr
