"""Replay vector sets through the reference RTL in ``hdl_models/rtl`` with Icarus Verilog.

Each replayable stage has a testbench that reads the set's ``.hex`` files with ``$readmemh`` and
compares every output word; its parameters come from the manifest (formats, modes, sizes), in a
``tb_params.vh``, and its port memories with their loader task ``tb_load`` in a ``tb_ports.vh``,
both written for the run by :func:`write_tb_params` and included by the bench. The testbench prints ``MISMATCH ...`` lines and one ``RESULT errors=E words=W`` line, which
:func:`replay` parses. Needs ``iverilog`` and ``vvp`` on PATH (Debian package ``iverilog``).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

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
    #: clocks per case when the bench reports them (ncc: ``CYCLES ... per_case=``), else None
    cycles_per_case: int | None = None

    @property
    def ok(self) -> bool:
        return self.errors == 0 and self.words > 0


def tb_include_args() -> list[str]:
    """iverilog's include path for the benches' shared tb/tb_common.vh."""
    return ["-I", str(RTL_DIR / "tb")]


#: the file every bench ``include``s for its parameters, written per run by :func:`write_tb_params`
TB_PARAMS = "tb_params.vh"
#: the file every bench ``include``s (after tb_common.vh) for its port memories and ``tb_load``
TB_PORTS = "tb_ports.vh"


def set_memories(manifest: dict) -> list[tuple[str, str, int, int]]:
    """``(port, file, word, depth)`` of every port of a vector set: one bench memory each, as
    wide as the port's word (``$readmemh`` silently drops the bits of a word wider than its
    memory) and one word a line deep (a port of shape (N, k) is k consecutive lines a case)."""
    return [(p["name"], p["file"], int(p["word"]), int(np.prod(p["shape"]))) for p in manifest["ports"]]


def write_tb_params(folder: str | Path, params: dict, memories) -> list[str]:
    """Write a bench's parameters as ``folder/tb_params.vh`` and its port memories as
    ``folder/tb_ports.vh``; return iverilog's include path for them and for the shared
    tb/tb_common.vh.

    The benches declare no parameters and no port memories of their own: each includes these
    files, so that a bench runs with exactly the parameters its :data:`BENCHES` entry gives (a
    name the entry lacks fails the compile instead of taking a default the bench would have to
    repeat) and reads every port into a memory of the port's own word. An integer value is an
    ``integer`` parameter; a ``str`` is written as it is (a quoted Verilog string, e.g.
    ``LUT_FILE``).

    Parameters
    ----------
    folder : path
        Where the two files go (the run's work folder).
    params : dict
        Parameter name -> int or Verilog string literal.
    memories : iterable of (port, file, word, depth)
        One memory ``<port>_m [0:depth-1]`` of ``word`` bits each, filled from ``+dir=/file``
        by the task ``tb_load`` (which reads ``+dir=`` first, ``tb_open`` of tb_common.vh, which
        tb_ports.vh includes); :func:`set_memories` gives them for a vector set.
    """
    head = "// written by vectors.rtl_replay.write_tb_params from the vector set's manifest"
    lines = [head]
    for name, v in params.items():
        lines.append(f"parameter {name} = {v};" if isinstance(v, str) else f"parameter integer {name} = {int(v)};")
    mems = list(memories)
    ports = [head, '`include "tb_common.vh"']
    ports += [f"reg [{word - 1}:0] {port}_m [0:{depth - 1}];" for port, _, word, depth in mems]
    ports += ["task tb_load;", "    begin", "        tb_open;"]
    ports += [f'        $readmemh({{dir, "/{file}"}}, {port}_m);' for port, file, _, _ in mems]
    ports += ["    end", "endtask"]
    folder = Path(folder)
    (folder / TB_PARAMS).write_text("\n".join(lines) + "\n")
    (folder / TB_PORTS).write_text("\n".join(ports) + "\n")
    return ["-I", str(folder), *tb_include_args()]


def have_iverilog() -> bool:
    return shutil.which("iverilog") is not None and shutil.which("vvp") is not None


def _requantize_bench(vs, work=None):
    cfg = vs.manifest["config"]
    src, dst = Format.parse(cfg["src"]), Format.parse(cfg["dst"])
    shape = vs.ports["x"].shape
    params = {"CASES": shape[0], "LENGTH": shape[1], "IN_W": src.word, "IN_SIGNED": int(src.signed),
              "OUT_W": dst.word, "OUT_SIGNED": int(dst.signed), "SHIFT": src.frac - dst.frac,
              "ROUNDING": int(Rounding[cfg["rounding"]]), "OVERFLOW": int(Overflow[cfg["overflow"]])}
    return "tb_requant", ["fp_requant.v", "tb/tb_requant.v"], params


def _butterfly_bench(vs, work=None):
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


def _bilinear_bench(vs, work=None):
    cfg = vs.manifest["config"]
    params = {"CASES": vs.manifest["cases"], "F": int(cfg["coord_frac"]), "C": int(cfg["coef_bits"]),
              "TABLE": 0 if cfg["weight_table"] == "OPENCV" else 1,
              "WROUND": int(Rounding[cfg["weight_rounding"]]), "OROUND": int(Rounding[cfg["out_rounding"]])}
    return "tb_bilinear", ["fp_requant.v", "fp_bilinear.v", "tb/tb_bilinear.v"], params


def write_lut(path: Path, lut_bits: int, frac: int) -> Path:
    """The seed ROM of hdl_models.units.rsqrt as a $readmemh file
    (:func:`hdl_models.units.rsqrt.rsqrt_lut_text`)."""
    from hdl_models.units.rsqrt import rsqrt_lut_text

    path = Path(path)
    path.write_text(rsqrt_lut_text(lut_bits, frac))
    return path


def rtl_gap(manifest: dict) -> str | None:
    """Why a set of a replayable stage has no RTL to replay through (None: it has one).

    The reference RTL's rsqrt unit (``ncc_rsqrt.v``, inside ``ncc_engine.v`` too) is the NEWTON
    algorithm; a set made with ``ncc.rsqrt.algorithm = DIGIT_RECURRENCE`` has none.
    """
    rs = (manifest.get("config") or {}).get("rsqrt")
    if isinstance(rs, dict) and rs.get("algorithm", "NEWTON") != "NEWTON":  # (recorded only when not the default)
        return (f"ncc_rsqrt.v is the NEWTON algorithm; a set of ncc.rsqrt.algorithm = {rs['algorithm']} "
                f"has no RTL to replay")
    return None


def ncc_bench_params(manifest: dict, lut_file: Path, stall: bool = False) -> dict:
    """tb_ncc_engine parameters from an ncc set's manifest (sizes from the port shapes)."""
    from hdl_models.ncc import exact_bits

    cfg = manifest["config"]
    rs = cfg["rsqrt"]
    gap = rtl_gap(manifest)
    if gap:
        raise RtlError(gap)
    ports = {p["name"]: p for p in manifest["ports"]}
    t = ports["template"]["shape"][1]
    w = ports["window"]["shape"][1]
    # The engine is built for one template and window size and derives its port widths from T
    # (exact_bits(T*T), as the stage does from template_size): $readmemh would silently drop
    # bits of a wider word, so the set's sizes and words must be exactly those.
    if (t, w) != (cfg["template_size"], cfg["window_size"]):
        raise RtlError(f"ncc cases {t}/{w} are not the design's sizes {cfg['template_size']}/{cfg['window_size']}")
    b = exact_bits(t * t)
    want = {"sum_t": b["sum"], "sum_w": b["sum"], "sum_tt": b["sum_sq"], "sum_ww": b["sum_sq"],
            "sum_tw": b["sum_sq"], "den_t": b["den"], "den_w": b["den"], "num": b["num"]}
    for name, (signed, bits) in want.items():
        if (ports[name]["signed"], ports[name]["word"]) != (signed, bits):
            raise RtlError(f"ncc port {name} is not {bits} bits (signed {signed}) as the engine derives it")
    if ports["peak"]["word"] != max(1, (w - 1).bit_length()):
        raise RtlError("ncc port peak is not the engine's PEAK_W")
    sf = Format.parse(cfg["score_fmt"])
    return {"CASES": manifest["cases"], "T": t, "W": w, "RS_L": rs["lut_bits"], "RS_STEPS": rs["newton_steps"],
            "RS_F": rs["frac"], "RS_ROUND": int(Rounding[rs["rounding"]]),
            "NORM_ROUND": int(Rounding[cfg["norm_rounding"]]), "SCORE_W": sf.word, "SCORE_FRAC": sf.frac,
            "SCORE_ROUND": int(Rounding[cfg["score_rounding"]]),
            "SCORE_OVF": int(Overflow[cfg["score_overflow"]]), "LUT_FILE": f'"{lut_file}"', "STALL": int(stall),
            # the bench's registers at the set's words (checked above); _ncc_check holds the engine to them
            "SUM_W": b["sum"][1], "SQ_W": b["sum_sq"][1], "DEN_W": b["den"][1], "NUM_W": b["num"][1],
            "PEAK_W": ports["peak"]["word"]}


def ncc_expected_words(manifest: dict) -> int:
    """Words tb_ncc_engine must compare: 8 per position, 19 per case (see tb_ncc_engine.v)."""
    ports = {p["name"]: p for p in manifest["ports"]}
    n, r = ports["score"]["shape"][0], ports["score"]["shape"][1]
    return n * (8 * r * r + 19)


def ncc_cycles_formula(t: int, w: int, steps: int) -> int:
    """Cycles per case of ncc_engine's header comment (in_valid and pos_ready held high)."""
    rs = 2 + 4 * steps
    r = w - t + 1
    return t * t + 1 + (rs + 2) + w * w + r * r * (t + 1 + 1 + (rs + 2) + 4) + 10 + 1


def _ncc_bench(vs, work, stall: bool = False):
    rs = vs.manifest["config"]["rsqrt"]
    lut = write_lut(Path(work) / f"rsqrt_lut_{rs['lut_bits']}_{rs['frac']}.hex", rs["lut_bits"], rs["frac"])
    params = ncc_bench_params(vs.manifest, lut, stall)
    return "tb_ncc_engine", ["fp_requant.v", "ncc_rsqrt.v", "ncc_engine.v", "tb/tb_ncc_engine.v"], params


def _ncc_check(vs, log: str, res: "ReplayResult", stall: bool) -> None:
    """What the word comparison cannot see: the widths the engine derived from T must be the
    set's words (the bench's own copies of them could agree with a wrong engine and truncate both
    sides alike), every word was compared, and, unstalled, the documented cycle count."""
    wid = re.search(r"WIDTHS sum=(\d+) sq=(\d+) den=(\d+) num=(\d+) peak=(\d+)", log)
    if not wid:
        raise RtlError(f"{vs.path}: tb_ncc_engine printed no WIDTHS line: {log.strip()[-300:]}")
    ports = {p["name"]: p["word"] for p in vs.manifest["ports"]}
    want = (ports["sum_t"], ports["sum_tt"], ports["den_t"], ports["num"], ports["peak"])
    if tuple(int(v) for v in wid.groups()) != want:
        raise RtlError(f"{vs.path}: engine widths {wid.group(0)} are not the set's {want}")
    if "timeout" in log:
        raise RtlError(f"{vs.path}: tb_ncc_engine timed out: {log.strip()[-300:]}")
    cyc = re.search(r"CYCLES total=(\d+) per_case=(\d+)", log)
    res.cycles_per_case = int(cyc.group(2)) if cyc else None
    if res.errors == 0 and res.words != ncc_expected_words(vs.manifest):
        raise RtlError(f"{vs.path}: {res.words} words compared, {ncc_expected_words(vs.manifest)} expected")
    cfg = vs.manifest["config"]
    doc = ncc_cycles_formula(cfg["template_size"], cfg["window_size"], cfg["rsqrt"]["newton_steps"])
    if not stall and res.cycles_per_case != doc:
        raise RtlError(f"{vs.path}: {res.cycles_per_case} clocks per case, ncc_engine.v documents {doc}")


def _rsqrt_bench(vs, work):
    """tb_ncc_rsqrt over the set's x, y, k (every case's values in one stream)."""
    rs = vs.manifest["config"]["rsqrt"]
    gap = rtl_gap(vs.manifest)
    if gap:
        raise RtlError(gap)
    lut = write_lut(Path(work) / "rsqrt_lut.hex", rs["lut_bits"], rs["frac"])
    params = {"COUNT": int(np.prod(vs.ports["x"].shape)), "XW": vs.ports["x"].fmt.word, "L": rs["lut_bits"],
              "STEPS": rs["newton_steps"], "F": rs["frac"], "ROUND": int(Rounding[rs["rounding"]]),
              "LUT_FILE": f'"{lut}"'}
    return "tb_ncc_rsqrt", ["fp_requant.v", "ncc_rsqrt.v", "tb/tb_ncc_rsqrt.v"], params


def _rsqrt_check(vs, log: str, res: "ReplayResult", stall: bool) -> None:
    """Every y and k compared (two words a value)."""
    want = 2 * int(np.prod(vs.ports["x"].shape))
    if res.errors == 0 and res.words != want:
        raise RtlError(f"{vs.path}: {res.words} words compared, {want} expected")


#: stage name -> function(vector set, work folder) -> (top module, RTL files relative to RTL_DIR,
#: parameters); the work folder holds data files a bench writes (the ncc seed ROM; the others
#: write none and vectors.testbench calls them with the set alone)
BENCHES = {"requantize": _requantize_bench, "fft_butterfly": _butterfly_bench, "bilinear": _bilinear_bench,
           "ncc": _ncc_bench, "rsqrt": _rsqrt_bench}
#: stage name -> function(vector set, log, ReplayResult, stall): checks beyond the word comparison
_CHECKS = {"ncc": _ncc_check, "rsqrt": _rsqrt_check}
#: stages whose bench takes STALL (seeded in_valid gaps and output back-pressure)
_STALLABLE = {"ncc"}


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


def replay(path: str | Path, timeout: float = 300.0, *, stall: bool = False) -> ReplayResult:
    """Compile the stage's testbench with the set's parameters, run it, return the comparison.

    ``stall``: handshake stalls in the bench (stages in ``_STALLABLE`` only); the words must not change.
    """
    vs = read_vector_set(path)  # verifies sha256 and formats before any simulation
    if vs.stage not in BENCHES:
        raise RtlError(f"no RTL testbench for stage {vs.stage!r} (have: {', '.join(replayable())})")
    if stall and vs.stage not in _STALLABLE:
        raise RtlError(f"the {vs.stage} testbench has no stall mode")
    _validate_for_replay(vs)  # a set the stage does not allow is refused, simulator or not
    if not have_iverilog():
        raise RtlError("iverilog/vvp not found on PATH (install the Debian package iverilog)")
    with tempfile.TemporaryDirectory() as tmp:
        bench = BENCHES[vs.stage]
        top, files, params = bench(vs, tmp, stall) if stall else bench(vs, tmp)
        exe = Path(tmp) / "sim.vvp"
        cmd = ["iverilog", "-g2012", "-s", top, "-o", str(exe),
               *write_tb_params(tmp, params, set_memories(vs.manifest))]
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
    res = ReplayResult(vs.stage, int(m.group(1)), int(m.group(2)), mism, log)
    if vs.stage in _CHECKS:
        _CHECKS[vs.stage](vs, log, res, stall)
    return res
