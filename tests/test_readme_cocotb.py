"""The README's cocotb example for an FPGA engineer's own DUT, run literally: its two code blocks
(``# my_bench.py`` and ``# test_my_bench.py``) are copied out of README.md as they stand and run
with pytest from the repository root, as the README says; then once more with the DUT built one
wrong (truncating where the set rounds half to even), whose first differing word the example's
scoreboard must name.
"""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests._tools import require_tool
from vectors.rtl_replay import have_iverilog

pytest.importorskip("cocotb", reason="cocotb is not installed (pip install cocotb)")
require_tool(have_iverilog(), "iverilog", "apt-get install iverilog")

pytestmark = pytest.mark.rtl

ROOT = Path(__file__).resolve().parent.parent


def readme_block(first_line: str) -> str:
    """The ```python block of README.md whose first line is ``first_line``."""
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    hits = [b for b in blocks if b.splitlines()[0].strip() == first_line]
    assert len(hits) == 1, f"README.md has {len(hits)} python blocks starting {first_line!r}"
    return hits[0]


def run_example(tmp_path, edit=lambda name, text: text):
    tmp_path.mkdir(parents=True, exist_ok=True)
    for name in ("my_bench.py", "test_my_bench.py"):
        (tmp_path / name).write_text(edit(name, readme_block(f"# {name}: " + {
            "my_bench.py": "replay a vector set through my DUT, the set as scoreboard",
            "test_my_bench.py": "run with pytest from the repository root"}[name])))
    path = [str(ROOT)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(path)}
    # -c: the example's own pytest run, not this project's configuration (testpaths, markers)
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-c", os.devnull,
                           "--rootdir", str(tmp_path), "--basetemp", str(tmp_path / "pt"),
                           str(tmp_path / "test_my_bench.py")],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)


def test_readme_cocotb_example_runs_as_written(tmp_path):
    out = run_example(tmp_path)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    assert "1 passed" in out.stdout, out.stdout[-2000:]


RIGHT, WRONG = '"ROUNDING": int(Rounding[c["rounding"]])', '"ROUNDING": int(Rounding["TRUNCATE"])'


def test_readme_cocotb_example_reports_a_wrong_dut(tmp_path):
    # the DUT built truncating instead of the set's HALF_EVEN, and the bench told so (the request
    # carries the build's parameters): the words differ, the scoreboard names the first
    out = run_example(tmp_path, lambda name, text: text.replace(RIGHT, WRONG) if name == "test_my_bench.py" else text)
    assert out.returncode != 0 and "my DUT differs from the expected words" in out.stdout, out.stdout[-3000:]
    assert "first difference: port y case 0 index (" in out.stdout, out.stdout[-3000:]
