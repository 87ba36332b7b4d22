"""Replay vector sets through the reference RTL in ``hdl_models/rtl`` with Icarus Verilog.

Each replayable stage has a testbench that reads the set's ``.hex`` files with ``$readmemh`` and
compares every output word; its parameters come from the manifest (formats, modes, sizes). The
testbench prints ``MISMATCH ...`` lines and one ``RESULT errors=E words=W`` line, which
:func:`replay` parses. Needs ``iverilog`` and ``vvp`` on PATH (Debian package ``iverilog``).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from fixedpoint import Format, Overflow, Rounding

from .format import VectorError, read_vector_set

RTL_DIR = Path(__file__).resolve().parent.parent / "hdl_models" / "rtl"


class RtlError(VectorError):
    """The RTL simulation could not run (no simulator, compile error, no result line)."""


@dataclass
class ReplayResult:
    stage: str
    errors: int
    words: int
    mismatches: list = field(default_factory=list)
    log: str = ""

    @property
    def ok(self) -> bool:
        return self.errors == 0 and self.words > 0


def have_iverilog() -> bool:
    return shutil.which("iverilog") is not None and shutil.which("vvp") is not None


def _requantize_bench(vs):
    cfg = vs.manifest["config"]
    src, dst = Format.parse(cfg["src"]), Format.parse(cfg["dst"])
    shape = vs.ports["x"].shape
    params = {"CASES": shape[0], "LENGTH": shape[1], "IN_W": src.word, "IN_SIGNED": int(src.signed),
              "OUT_W": dst.word, "OUT_SIGNED": int(dst.signed), "SHIFT": src.frac - dst.frac,
              "ROUNDING": int(Rounding[cfg["rounding"]]), "OVERFLOW": int(Overflow[cfg["overflow"]])}
    return "tb_requant", ["fp_requant.v", "tb/tb_requant.v"], params


def _butterfly_bench(vs):
    from hdl_models.fft_config import FFTScaling

    cfg = vs.manifest["config"]
    w_in = vs.ports["a_re"].fmt.word
    w_out = vs.ports["x_re"].fmt.word
    t = vs.ports["w_re"].fmt.word
    if FFTScaling[cfg["scaling"]] is not FFTScaling.UNSCALED and w_out != w_in:
        raise RtlError(f"{vs.path}: butterfly output word {w_out} != input word {w_in} under {cfg['scaling']}")
    params = {"CASES": vs.manifest["cases"], "W_IN": w_in, "T": t, "W_OUT": w_out,
              "ROUNDING": int(Rounding[cfg["rounding"]]), "OVERFLOW": int(Overflow[cfg["overflow"]])}
    return "tb_butterfly", ["fp_requant.v", "fp_butterfly.v", "tb/tb_butterfly.v"], params


def _bilinear_bench(vs):
    cfg = vs.manifest["config"]
    params = {"CASES": vs.manifest["cases"], "F": int(cfg["coord_frac"]), "C": int(cfg["coef_bits"]),
              "TABLE": 0 if cfg["weight_table"] == "OPENCV" else 1,
              "WROUND": int(Rounding[cfg["weight_rounding"]]), "OROUND": int(Rounding[cfg["out_rounding"]])}
    return "tb_bilinear", ["fp_requant.v", "fp_bilinear.v", "tb/tb_bilinear.v"], params


#: stage name -> function(vector set) -> (top module, RTL files relative to RTL_DIR, parameters)
BENCHES = {"requantize": _requantize_bench, "fft_butterfly": _butterfly_bench, "bilinear": _bilinear_bench}


def _validate_for_replay(vs) -> None:
    """The set's configuration and shapes as ``check`` would accept them: a testbench sized from a
    manifest that its stage does not allow would compare some words and pass the rest unseen."""
    from .stages import get_stage

    stage = get_stage(vs.stage)
    cfg = stage.config_from_dict(vs.manifest["config"])
    for spec in stage.port_specs(cfg):
        p = vs.ports.get(spec.name)
        if p is None or p.fmt != spec.fmt or p.dir != spec.dir:
            raise RtlError(f"{vs.path}: port {spec.name} is not {spec.dir} {spec.fmt} as stage {vs.stage} "
                           f"has it under the set's configuration")
    stage.validate_inputs(cfg, vs.inputs())


def replayable() -> list[str]:
    return sorted(BENCHES)


def replay(path: str | Path, timeout: float = 300.0) -> ReplayResult:
    """Compile the stage's testbench with the set's parameters, run it, return the comparison."""
    vs = read_vector_set(path)  # verifies sha256 and formats before any simulation
    if vs.stage not in BENCHES:
        raise RtlError(f"no RTL testbench for stage {vs.stage!r} (have: {', '.join(replayable())})")
    _validate_for_replay(vs)  # a set the stage does not allow is refused, simulator or not
    if not have_iverilog():
        raise RtlError("iverilog/vvp not found on PATH (install the Debian package iverilog)")
    top, files, params = BENCHES[vs.stage](vs)
    with tempfile.TemporaryDirectory() as tmp:
        exe = Path(tmp) / "sim.vvp"
        cmd = ["iverilog", "-g2012", "-s", top, "-o", str(exe)]
        cmd += [f"-P{top}.{k}={v}" for k, v in params.items()]
        cmd += [str(RTL_DIR / f) for f in files]
        comp = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
        if comp.returncode != 0:
            raise RtlError(f"iverilog failed for {vs.stage}: {comp.stderr.strip().splitlines()[:3]}")
        run = subprocess.run(["vvp", "-n", str(exe), f"+dir={Path(path).resolve()}"], capture_output=True,
                             text=True, timeout=timeout)
    log = run.stdout + run.stderr
    m = re.search(r"RESULT errors=(\d+) words=(\d+)", log)
    if not m:
        raise RtlError(f"RTL simulation of {path} printed no RESULT line: {log.strip()[-300:]}")
    mism = [ln for ln in log.splitlines() if ln.startswith("MISMATCH")]
    return ReplayResult(vs.stage, int(m.group(1)), int(m.group(2)), mism, log)
