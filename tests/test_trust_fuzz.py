"""Fuzzing the readers of issue 13 with Hypothesis: random bytes, random JSON, random structures
and random edits of valid files. Each reader either returns a valid object or raises the package's
error for that file kind; never another exception (an "internal error" of the CLI), never a hang
(every example runs under an alarm), and the vector-set reader never opens a file outside its set.
"""

from __future__ import annotations

import builtins
import contextlib
import io
import json
import math
import os
import signal
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

SETTINGS = settings(max_examples=120, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

# JSON values (and the NaN/inf that Python's json module writes), nested a few levels
json_scalars = st.none() | st.booleans() | st.integers(-2 ** 70, 2 ** 70) | st.floats() | st.text(max_size=20)
json_values = st.recursive(json_scalars, lambda kids: st.lists(kids, max_size=5)
                           | st.dictionaries(st.text(max_size=10), kids, max_size=5), max_leaves=25)


@contextlib.contextmanager
def no_hang(seconds: float = 30.0):
    """Fail, instead of hanging the suite, when the block takes longer than ``seconds``."""
    def alarm(signum, frame):
        raise TimeoutError(f"reader took more than {seconds} s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


@contextlib.contextmanager
def opened_files():
    """Record every path opened (``open``, ``io.open``, ``os.open``) within the block."""
    seen = []
    real_open, real_os_open = builtins.open, os.open

    def rec_open(file, *a, **k):
        if isinstance(file, (str, bytes, os.PathLike)):
            seen.append(os.path.abspath(os.fsdecode(file)))
        return real_open(file, *a, **k)

    def rec_os_open(path, *a, **k):
        seen.append(os.path.abspath(os.fsdecode(path)))
        return real_os_open(path, *a, **k)

    builtins.open, io.open, os.open = rec_open, rec_open, rec_os_open
    try:
        yield seen
    finally:
        builtins.open, io.open, os.open = real_open, real_open, real_os_open


# -- the vector-set manifest -------------------------------------------------------------------
@pytest.fixture(scope="module")
def good_set(tmp_path_factory):
    from vectors.emit import emit_vector_set

    d = tmp_path_factory.mktemp("fuzz") / "set"
    emit_vector_set("requantize", d, cases=2, seed=1)
    # a file outside the set that a malicious manifest might point at
    (d.parent / "secret.hex").write_text("0000\n" * 512)
    return d


def _check_set(d: Path):
    """read and check the set at ``d``: VectorError (or a ConfigError of its configuration) only,
    and no file opened outside ``d``."""
    from fixedpoint.errors import WorkbenchError
    from vectors.check import check_vector_set

    with no_hang(), opened_files() as seen:
        try:
            check_vector_set(d)
        except WorkbenchError:
            pass
    inside = os.path.abspath(d) + os.sep
    outside = [p for p in seen if not p.startswith(inside) and "__pycache__" not in p and "site-packages" not in p
               and not p.endswith((".py", ".so"))]
    assert not outside, outside


@SETTINGS
@given(st.binary(max_size=2000))
def test_manifest_of_random_bytes(good_set, blob):
    with tempfile.TemporaryDirectory() as t:
        d = Path(t) / "set"
        d.mkdir()
        (d / "manifest.json").write_bytes(blob)
        _check_set(d)


@SETTINGS
@given(json_values)
def test_manifest_of_random_json(good_set, value):
    with tempfile.TemporaryDirectory() as t:
        d = Path(t) / "set"
        d.mkdir()
        (d / "manifest.json").write_text(json.dumps(value))
        _check_set(d)


_PORT_FIELDS = ["name", "dir", "file", "signed", "word", "frac", "format", "shape", "sha256"]
_TOP_FIELDS = ["schema", "stage", "cases", "seed", "config", "ports"]
_EVIL = st.sampled_from(["../secret.hex", "../../secret.hex", "/etc/passwd", "x/../../secret.hex", "..", ".",
                         "../secret", "/", "x.hex\x00", "y.hex"])


@SETTINGS
@given(st.lists(st.tuples(st.sampled_from(["top", "port"]), st.integers(0, 5),
                          st.sampled_from(_TOP_FIELDS + _PORT_FIELDS), json_values | _EVIL), min_size=1, max_size=4))
def test_manifest_with_random_edits(good_set, edits):
    import shutil

    m = json.loads((good_set / "manifest.json").read_text())
    for where, i, field, value in edits:
        if where == "top":
            m[field if field in _TOP_FIELDS else "ports"] = value
        elif isinstance(m.get("ports"), list) and m["ports"]:
            p = m["ports"][i % len(m["ports"])]
            if isinstance(p, dict):
                p[field] = value
                if field == "name" and isinstance(value, str):
                    p["file"] = f"{value}.hex"  # the evil name with its matching file
    with tempfile.TemporaryDirectory() as t:
        d = Path(t) / "set"
        shutil.copytree(good_set, d)
        (Path(t) / "secret.hex").write_text("0000\n" * 512)
        (d / "manifest.json").write_text(json.dumps(m))
        _check_set(d)


@SETTINGS
@given(st.integers(0, 2), _EVIL | st.text(max_size=12), st.sampled_from(["matching", "evil", "kept"]), _EVIL)
def test_manifest_port_names_and_files_never_leave_the_set(good_set, i, name, policy, evil):
    """The escape attempts themselves, drawn often: a port's name and file set to paths that
    leave the set (a reader that built its path from either would open ``secret.hex``)."""
    import shutil

    m = json.loads((good_set / "manifest.json").read_text())
    p = m["ports"][i % len(m["ports"])]
    p["name"] = name
    p["file"] = {"matching": f"{name}.hex", "evil": evil, "kept": p["file"]}[policy]
    with tempfile.TemporaryDirectory() as t:
        d = Path(t) / "set"
        shutil.copytree(good_set, d)
        (Path(t) / "secret.hex").write_text("0000\n" * 512)
        (d / "manifest.json").write_text(json.dumps(m))
        _check_set(d)


# -- npz inputs --------------------------------------------------------------------------------
def _load_and_validate(path):
    from vectors.emit import load_inputs_npz
    from vectors.format import VectorError
    from vectors.stages import get_stage

    with no_hang():
        try:
            inputs = load_inputs_npz(path)
        except VectorError:
            return
        stage = get_stage("requantize")
        from hdl_models.config import FrontendConfig

        try:
            stage.validate_inputs(stage.config(FrontendConfig()), inputs)
        except VectorError:
            pass


@SETTINGS
@given(st.binary(max_size=3000), st.sampled_from([b"", b"PK\x03\x04", b"\x93NUMPY", b"PK\x05\x06"]))
def test_npz_of_random_bytes(blob, head):
    with tempfile.TemporaryDirectory() as t:
        p = Path(t) / "in.npz"
        p.write_bytes(head + blob)
        _load_and_validate(p)


_DTYPES = st.sampled_from(["int8", "int16", "int32", "int64", "uint8", "uint64", "float64", "bool", "complex64",
                           "U3", "S2"])


@SETTINGS
@given(st.dictionaries(st.sampled_from(["x", "y", "in_re", "zz"]),
                       st.tuples(_DTYPES, st.lists(st.integers(0, 5), max_size=4)), max_size=3),
       st.integers(0, 10 ** 6), st.integers(0, 200))
def test_npz_of_random_arrays_and_truncations(arrays, seed, cut):
    rng = np.random.default_rng(seed)
    with tempfile.TemporaryDirectory() as t:
        p = Path(t) / "in.npz"
        data = {}
        for name, (dt, shape) in arrays.items():
            a = rng.integers(-2 ** 40, 2 ** 40, size=shape)
            data[name] = a.astype(dt) if dt not in ("U3", "S2") else a.astype(str).astype(dt)
        np.savez(p, **data)
        _load_and_validate(p)
        blob = p.read_bytes()
        p.write_bytes(blob[: max(0, len(blob) - 1 - cut)])
        _load_and_validate(p)


# -- TOML (design, study, descend) ------------------------------------------------------------------
def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v) if not isinstance(v, float) or math.isfinite(v) else ("nan" if v != v else
                                                                            ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return json.dumps(v)
    return json.dumps(str(v))


toml_keys = st.sampled_from(["fft", "ncc", "warp", "platform", "requantizer", "study", "descend", "fft_match",
                             "oracle", "filter", "coarse", "clock_mhz", "size", "seeds", "rates_hz", "src",
                             "scaling", "rounding", "template_size", "scenario", "latencies_s", "name", "x"])
toml_scalars = (st.booleans() | st.integers(-2 ** 40, 2 ** 40) | st.floats() | st.text(max_size=8)
                | st.sampled_from(["s16.15", "u8.0", "HALF_EVEN", "SATURATE", "paper", "BLOCK_FLOATING_POINT"]))


@st.composite
def toml_docs(draw):
    lines = []
    for table in draw(st.lists(toml_keys, max_size=3, unique=True)):
        lines.append(f"[{table}]")
        for key, v in draw(st.dictionaries(toml_keys, toml_scalars | st.lists(toml_scalars, max_size=3),
                                           max_size=4)).items():
            val = "[" + ", ".join(_toml_value(x) for x in v) + "]" if isinstance(v, list) else _toml_value(v)
            lines.append(f"{key} = {val}")
    return "\n".join(lines) + "\n"


def _load_all_kinds(path):
    from fixedpoint.errors import WorkbenchError
    from hdl_models.config import load_design
    from studies.landing import load_descend_config
    from studies.study_config import load_study

    for loader in (load_design, load_descend_config, lambda p: load_study(p)):
        with no_hang(60):
            try:
                loader(path)
            except WorkbenchError:
                pass


@SETTINGS
@given(st.binary(max_size=500))
def test_toml_of_random_bytes(blob):
    from fixedpoint.errors import ConfigError
    from fixedpoint.settings import load_toml

    with tempfile.TemporaryDirectory() as t:
        p = Path(t) / "c.toml"
        p.write_bytes(blob)
        with no_hang():
            try:
                assert isinstance(load_toml(p), dict)
            except ConfigError:
                pass


@settings(max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(toml_docs())
def test_toml_of_random_structures_for_every_configuration_kind(doc):
    with tempfile.TemporaryDirectory() as t:
        p = Path(t) / "c.toml"
        p.write_text(doc)
        _load_all_kinds(p)


# -- noise models ----------------------------------------------------------------------------------
def _load_noise(path):
    from frontend.noise_model import NoiseModel, NoiseModelError

    with no_hang():
        try:
            m = NoiseModel.load(path)
        except NoiseModelError:
            return
    # what was accepted is usable: every number finite, every lookup answers
    for kind in ("ml", "of"):
        tab = m.table(kind)
        assert all(math.isfinite(e) for e in tab.edges)
        for alt in (-1.0, 0.0, 500.0, 1e7):
            s, b, r = tab.at(alt)
            assert math.isfinite(s) and s > 0 and np.all(np.isfinite(b)) and 0 <= r < 1
            c, f = m.common_at(kind, alt)
            assert math.isfinite(c) and math.isfinite(f)


@SETTINGS
@given(st.binary(max_size=1000) | json_values.map(lambda v: json.dumps(v).encode()))
def test_noise_model_of_random_bytes_and_json(blob):
    with tempfile.TemporaryDirectory() as t:
        p = Path(t) / "n.json"
        p.write_bytes(blob)
        _load_noise(p)


_NOISE_FIELDS = ["edges", "sigma_px", "bias_px", "outlier_rate", "count"]


@SETTINGS
@given(st.lists(st.tuples(st.sampled_from(["ml", "of", "top", "meta"]), st.sampled_from(_NOISE_FIELDS + [
    "outlier_px", "schema", "ml_bins"]), json_values | st.lists(st.floats(), min_size=1, max_size=3)),
    min_size=1, max_size=3))
def test_noise_model_with_random_edits(edits):
    from frontend.noise_model import NoiseModel

    d = NoiseModel.constant(0.4).to_dict()
    d["meta"] = {"ml_bins": [{"correlated_px": 0.1, "sigma_filter_px": 0.5}]}
    for where, field, value in edits:
        if where == "top":
            d[field] = value
        elif where == "meta":
            d["meta"][field] = value
        else:
            d[where][field] = value
    with tempfile.TemporaryDirectory() as t:
        p = Path(t) / "n.json"
        p.write_text(json.dumps(d, allow_nan=True))
        _load_noise(p)


# -- run records -----------------------------------------------------------------------------------
@SETTINGS
@given(st.binary(max_size=500) | json_values.map(lambda v: json.dumps(v).encode())
       | st.fixed_dictionaries({"key": st.just("a") | st.text(max_size=3), "ok": json_values,
                                "task": json_values, "result": json_values, "error": json_values}
                               ).map(lambda v: json.dumps(v).encode()))
def test_run_records_of_random_content(blob):
    from studies.runner import RunnerError, run_tasks

    from tests.test_studies_runner import square

    with tempfile.TemporaryDirectory() as t:
        (Path(t) / "runs").mkdir()
        (Path(t) / "runs" / "a.json").write_bytes(blob)
        with no_hang():
            try:
                recs = run_tasks(square, [{"key": "a", "x": 3}], t, workers=1, progress=False)
            except RunnerError:
                return
        # a record that was accepted and reused is of this very task; otherwise the task ran
        assert recs[0]["task"]["x"] == 3 and recs[0]["result"] is not None
