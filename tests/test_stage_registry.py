"""The stage registry (hdl_models.stages): every consumer reads it, and a stage added as one folder
plus one registry line reaches all of them — the design's sections, TOML, the data-path preset, the
frame timing, the vector tools and golden sets, the pipeline switch and the study's statistics."""

from __future__ import annotations

import dataclasses
import importlib
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from hdl_models import stages

ROOT = Path(__file__).resolve().parents[1]


def test_every_declared_module_exists_and_keeps_its_promises():
    from vectors.stages import STAGE_MODULES

    for spec in stages.specs():
        model = importlib.import_module(spec.model)
        if spec.reference:
            ref = importlib.import_module(spec.reference)
        for fn in spec.pipeline:
            assert callable(getattr(model, fn)), (spec.name, fn)
            assert callable(getattr(ref, fn)), (spec.name, fn)
        if spec.vectors:
            adapter = importlib.import_module(spec.vectors).STAGE
            assert adapter.name == spec.name
            assert adapter.section == spec.cfg_section
            assert STAGE_MODULES[spec.name] == spec.vectors
        for path in (spec.stats, spec.timing, spec.bench):
            if path:
                assert callable(stages.resolve(path))
        if spec.bench:
            for case in stages.resolve(spec.bench)(True):
                assert {"name", "ours", "peer", "peer_fn", "target", "note"} <= set(case), spec.name
                assert callable(case["ours"]) and callable(case["peer_fn"]) and case["peer"]


def test_the_consumers_list_exactly_the_registry():
    from frontend.pipeline import StageOverrides
    from frontend.stages import STAGES, StageSelection
    from hdl_models.config import FrontendConfig
    from vectors.stages import STAGE_MODULES

    sections = [f.name for f in dataclasses.fields(FrontendConfig)]
    assert sections == [s for s, _ in stages.sections()] + ["platform"]
    assert STAGES == stages.pipeline_stages()
    assert [f.name for f in dataclasses.fields(StageSelection)] == ["all", *STAGES]
    assert [f.name for f in dataclasses.fields(StageOverrides)] == list(STAGES)
    assert set(STAGE_MODULES) == {s.name for s in stages.specs() if s.vectors}


def test_an_unknown_stage_is_refused_naming_the_known_ones():
    from fixedpoint.errors import ConfigError

    with pytest.raises(ConfigError, match="unknown stage 'nope' .known: requantize"):
        stages.get("nope")


# a whole stage in one folder: contract, model, reference, vectors, timing, statistics
_TOY = {
    "__init__.py": '''
        from hdl_models.stages import StageSpec
        from .contract import ToyConfig, toy_datapath

        STAGE = StageSpec(
            name="toy", description="doubles its input", model="hdl_models.stages.toy.model",
            section="toy", config=ToyConfig, reference="hdl_models.stages.toy.reference",
            vectors="hdl_models.stages.toy.vectors", pipeline=("double",), follows_all=False,
            datapath=toy_datapath, describe=lambda c: {"toy.bits": c.bits},
            stats="hdl_models.stages.toy.stats:stats", timing="hdl_models.stages.toy.timing:timing")
        ''',
    "contract.py": '''
        import dataclasses
        from dataclasses import dataclass

        from fixedpoint.errors import ConfigError

        @dataclass(frozen=True)
        class ToyConfig:
            bits: int = 8

            def __post_init__(self):
                if self.bits < 2:
                    raise ConfigError(f"toy.bits must be >= 2, got {self.bits}")

        def toy_datapath(cfg, bits, fft_scaling):
            return dataclasses.replace(cfg, bits=bits + 1)
        ''',
    "model.py": '''
        import numpy as np

        def double(x, cfg):
            return ("fixed", np.asarray(x, dtype=np.int64) * 2)
        ''',
    "reference.py": '''
        import numpy as np

        def double(x, cfg):
            return ("float", np.asarray(x, dtype=np.float64) * 2.0)
        ''',
    "vectors.py": '''
        import numpy as np
        from fixedpoint import Format
        from vectors.stages.base import PortSpec, Stage

        class ToyStage(Stage):
            name = "toy"
            section = "toy"
            description = "doubles its input"

            def port_specs(self, cfg):
                return [PortSpec("x", "in", Format(cfg.bits, 0)), PortSpec("y", "out", Format(cfg.bits + 1, 0))]

            def random_inputs(self, cfg, cases, rng):
                return {"x": rng.integers(-4, 4, size=(cases, 8), dtype=np.int64)}

            def run(self, cfg, inputs):
                return {"y": inputs["x"] * 2}, {}

        STAGE = ToyStage()
        GOLDEN = [{"name": "toy_default", "cases": 2, "seed": 1}]
        ''',
    "timing.py": '''
        from hdl_models.resources import Resources
        from hdl_models.stages import StageTiming
        from hdl_models.timing import BlockRow

        def timing(design):
            row = BlockRow("toy engine", "toy", 100.0, "platform.clock_mhz", 1000, 1000, 1)
            return StageTiming([row], Resources(), 1.0, before="of")   # 1 s: it must bound the frame
        ''',
    "stats.py": '''
        def stats(design, seed, cases):
            return {"toy_bits": design.toy.bits}
        ''',
}

_PROBE = '''
import dataclasses, json, sys
import hdl_models.stages as S
S.__path__.append(sys.argv[1])          # the new folder ...
S.REGISTRY = S.REGISTRY + ("toy",)      # ... and the one registry line
from hdl_models.config import FrontendConfig, load_design
from hdl_models.presets import describe_datapath, with_datapath
from hdl_models.timing import frontend_timing
from vectors.stages import STAGE_MODULES, get_stage
from vectors.golden import golden_specs
from vectors.emit import emit_vector_set
from frontend.pipeline import load_pipeline_config
from frontend.stages import StageSelection, Stages

out = {}
d = FrontendConfig()
out["sections"] = [f.name for f in dataclasses.fields(d)]
out["toml_bits"] = load_design(sys.argv[2]).toy.bits
try:
    load_design(sys.argv[3])
except Exception as e:
    out["bad_toml"] = f"{type(e).__name__}: {e}"
out["preset_bits"] = with_datapath(d, 12).toy.bits
out["describe"] = describe_datapath(d).get("toy.bits")
rep = frontend_timing(d, check_fit=False)
out["rows"] = [r.name for r in rep.rows][-1]
out["frame_hz"] = rep.frame_hz
out["vectors"] = STAGE_MODULES.get("toy")
out["golden"] = [g.name for g in golden_specs() if g.stage == "toy"]
path, _ = emit_vector_set("toy", sys.argv[4], cases=2, seed=1, design=d)
out["emitted"] = sorted(p.name for p in path.iterdir())
sel = StageSelection(all="fixed")
out["default_kind"] = sel.kind("toy")
out["fixed_kind"] = StageSelection(all="float", toy="fixed").kind("toy")
st = Stages(StageSelection(all="fixed", toy="fixed"), d)
out["run_fixed"] = st.run("toy", "double", [1, 2])[0]
out["run_float"] = Stages(sel, d).run("toy", "double", [1, 2])[0]
out["pipeline_override"] = load_pipeline_config({"stages": {"toy": "fixed"}}).stages.toy
out["stats"] = {k: v for s in S.specs() if s.name == "toy" for k, v in S.resolve(s.stats)(d, 0, 1).items()}
print(json.dumps(out))
'''


def test_a_stage_added_as_one_folder_and_one_registry_line_reaches_every_consumer(tmp_path):
    pkg = tmp_path / "ext" / "toy"
    pkg.mkdir(parents=True)
    for name, text in _TOY.items():
        (pkg / name).write_text(textwrap.dedent(text))
    good = tmp_path / "good.toml"
    good.write_text("[toy]\nbits = 5\n")
    bad = tmp_path / "bad.toml"
    bad.write_text("[toy]\nbits = 1\n")
    probe = tmp_path / "probe.py"
    probe.write_text(_PROBE)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, str(probe), str(tmp_path / "ext"), str(good), str(bad),
                        str(tmp_path / "vec")], capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["sections"][-2:] == ["toy", "platform"]
    assert out["toml_bits"] == 5
    assert "toy.bits must be >= 2, got 1" in out["bad_toml"]
    assert out["preset_bits"] == 13 and out["describe"] == 8
    assert out["rows"] == "toy engine"
    assert out["frame_hz"] < 1.0        # the OF work waited 1 s for it
    assert out["vectors"] == "hdl_models.stages.toy.vectors"
    assert out["golden"] == ["toy_default"]
    assert "manifest.json" in out["emitted"]
    assert out["default_kind"] == "float" and out["fixed_kind"] == "fixed"   # follows_all = False
    assert out["run_fixed"] == "fixed" and out["run_float"] == "float"
    assert out["pipeline_override"] == "fixed"
    assert out["stats"] == {"toy_bits": 8}


LANE = {"before": "of"}


def one_second_engine(design):
    """A registry engine for the lane test: 1 s of work before ``LANE["before"]``."""
    from hdl_models.resources import Resources

    return stages.StageTiming([], Resources(), 1.0, before=LANE["before"])


@pytest.mark.parametrize("before", ["of", "ml", "fft", "none"])
def test_an_engine_delays_the_work_that_waits_for_it(before, monkeypatch):
    from hdl_models.config import FrontendConfig
    from hdl_models.platform import Schedule
    from hdl_models.timing import frontend_timing

    base = FrontendConfig()
    seq = dataclasses.replace(base, platform=dataclasses.replace(base.platform, schedule=Schedule.SEQUENTIAL))
    plain = {d: frontend_timing(d).frame_s for d in (base, seq)}
    fake = stages.StageSpec(name="slow", description="", model="hdl_models.fft",
                            timing="tests.test_stage_registry:one_second_engine")
    monkeypatch.setattr(stages, "specs", lambda real=stages.specs(): real + (fake,))
    monkeypatch.setitem(LANE, "before", before)
    # pipelined: what waits for it starts after its 1 s (the frame is ~38 ms without it); beside
    # everything ("none") it only bounds the frame ...
    f = frontend_timing(base).frame_s
    assert (f == 1.0) if before == "none" else (1.0 < f <= 1.0 + plain[base] + 1e-12)
    if before == "fft":                         # the whole frame waits for the FFT engine
        assert f == pytest.approx(1.0 + plain[base], abs=1e-12)
    # ... sequential: one block at a time, exactly 1 s more
    assert frontend_timing(seq).frame_s == pytest.approx(plain[seq] + 1.0, abs=1e-12)
    with pytest.raises(Exception, match="StageTiming.before must be of, ml, fft or none"):
        stages.StageTiming([], None, 1.0, before="later")
