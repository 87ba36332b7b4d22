"""Vector sets for test benches: named ports with their formats, cases, DUT comparison, cocotb runs.

A test bench (cocotb, or any Python-driven simulation) loads a golden or emitted vector set with
:func:`load_vectors`, drives each case's inputs and compares the DUT's outputs word for word::

    vs = load_vectors("vectors/golden/requantize_half_even_wrap", stage="requantize")
    vs.require("x", word=len(dut.x))                  # the DUT is built for this set
    board = vs.scoreboard()
    for case in vs:
        for k, bits in enumerate(case.bits("x")):     # two's complement, what the port carries
            dut.x.value = int(bits)
            await Timer(1, "ns")
            board.check("y", case.index, case["y"][k], dut.y.value.to_unsigned(), index=k)
    board.assert_ok()                                 # AssertionError naming the first difference

Each port offers its words three ways: ``raw`` (the integer value, signed for ``s`` formats),
``bits`` (two's complement masked to ``word`` bits: what ``$signed()`` of the Verilog port reads
back as ``raw``) and ``values`` (float, raw * 2**-frac). A difference report names port, case,
index, expected and got, each in hex and as a value.

The second half drives the simulator: :data:`DUTS` knows, for each stage with reference RTL in
``hdl_models/rtl``, the top module, its sources and how the manifest's configuration becomes the
DUT's Verilog parameters (the same mapping as the ``$readmemh`` benches of
:mod:`vectors.rtl_replay`); :func:`run_cocotb` builds a DUT with cocotb's Python runner
(``cocotb_tools.runner``, Icarus Verilog) and runs a cocotb test module against it from pytest -
the DUT as top with the manifest's parameters, or one instance per parameter set in a generated
top (:func:`instance_top`) - passing a JSON request that the bench reads back with
:func:`bench_request` / :func:`bench_runs`; :func:`dut_handle` gives a run's DUT handle.

Bad input (a manifest that does not fit the DUT, a missing or corrupted port file, an unknown
port) raises :class:`vectors.format.VectorError`, the package's error; a DUT that gives other
bits than the set is an ``AssertionError`` (a test failure, not bad input).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator, Mapping

import numpy as np

from fixedpoint import Format

from .format import VectorError, VectorSet, read_vector_set

RTL_DIR = Path(__file__).resolve().parent.parent / "hdl_models" / "rtl"

#: environment variable that carries :func:`run_cocotb`'s request into the simulator
REQUEST_ENV = "VISINAV_BENCH_REQUEST"


# ------------------------------------------------------------------------------------------------
# ports and cases


def _describe(raw: int, fmt: Format) -> str:
    """``0x7ff (2047 = 127.9375, s12.4)``: the word in hex (as the .hex file has it) and value."""
    bits = int(raw) & ((1 << fmt.word) - 1)
    value = int(raw) * 2.0 ** -fmt.frac
    return f"0x{bits:0{fmt.hex_digits}x} ({int(raw)} = {value:.10g}, {fmt})"


@dataclass(frozen=True)
class TbPort:
    """One port of a loaded vector set.

    Attributes
    ----------
    name, dir : str
        Port name and direction (``"in"`` or ``"out"``) as in the manifest.
    fmt : fixedpoint.Format
        The port's fixed-point format (word, frac, signed).
    shape : tuple of int
        Full shape, first axis the case.
    raw : numpy.ndarray
        int64 raw values (signed integers for ``s`` formats), read-only.
    """

    name: str
    dir: str
    fmt: Format
    shape: tuple
    raw: np.ndarray = field(repr=False)

    @property
    def word(self) -> int:
        return self.fmt.word

    @property
    def frac(self) -> int:
        return self.fmt.frac

    @property
    def signed(self) -> bool:
        return self.fmt.signed

    @property
    def case_shape(self) -> tuple:
        """Shape of one case (the shape after the case axis; ``()`` for one word per case)."""
        return tuple(self.shape[1:])

    @property
    def mask(self) -> int:
        return (1 << self.fmt.word) - 1

    def _select(self, case):
        return self.raw if case is None else self.raw[case]

    def bits(self, case: int | None = None) -> np.ndarray:
        """Two's complement words masked to ``word`` bits (int64), of one case or all.

        These are the integers to assign to a DUT port (``dut.x.value = int(b)``); Verilog's
        ``$signed()`` of such a port gives back :attr:`raw`.
        """
        return self._select(case) & np.int64(self.mask)

    def values(self, case: int | None = None) -> np.ndarray:
        """Float64 values, raw * 2**-frac, of one case or all."""
        return self._select(case).astype(np.float64) * 2.0 ** -self.fmt.frac

    def from_bits(self, bits) -> np.ndarray:
        """Raw values (int64) of words read from a DUT port, given as its unsigned bit pattern.

        Raises
        ------
        VectorError
            if a word does not fit ``word`` bits (the DUT port is wider than the vector port).
        """
        u = np.asarray(bits, dtype=np.int64)
        if u.size and (int(u.min()) < 0 or int(u.max()) > self.mask):
            bad = int(u.reshape(-1)[np.argmax((u.reshape(-1) < 0) | (u.reshape(-1) > self.mask))])
            raise VectorError(f"port {self.name}: word {bad:#x} is not a {self.fmt.word}-bit pattern ({self.fmt})")
        if self.fmt.signed:
            u = u - (((u >> (self.fmt.word - 1)) & 1) << self.fmt.word)
        return u

    def normalize(self, got) -> np.ndarray:
        """Raw values of ``got``, given either as raw values or as unsigned bit patterns.

        A value in the format's raw range is taken as is; one in the upper half of the unsigned
        range of a signed port is a bit pattern and is sign-interpreted. Anything else does not
        fit the port and raises :class:`VectorError`.
        """
        g = np.asarray(got)
        if g.dtype.kind not in "iub":
            raise VectorError(f"port {self.name}: DUT values must be integers, got dtype {g.dtype}")
        g = g.astype(np.int64)
        lo = self.fmt.min_raw
        if g.size and (int(g.min()) < lo or int(g.max()) > self.mask):
            flat = g.reshape(-1)
            bad = int(flat[np.argmax((flat < lo) | (flat > self.mask))])
            raise VectorError(f"port {self.name}: DUT value {bad} does not fit a {self.fmt.word}-bit port ({self.fmt})")
        if self.fmt.signed:
            g = np.where(g > self.fmt.max_raw, g - (1 << self.fmt.word), g)
        return g

    def describe(self, raw: int) -> str:
        """One word of this port in hex and as a value, as the difference reports print it."""
        return _describe(raw, self.fmt)


@dataclass(frozen=True)
class Case:
    """One case of a vector set: ``case["x"]`` is the raw array of port ``x`` for this case."""

    index: int
    vectors: "TestVectors" = field(repr=False)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.vectors.port(name).raw[self.index]

    def raw(self, name: str) -> np.ndarray:
        """Raw values of port ``name`` in this case."""
        return self[name]

    def bits(self, name: str) -> np.ndarray:
        """Two's complement bit patterns of port ``name`` in this case (see :meth:`TbPort.bits`)."""
        return self.vectors.port(name).bits(self.index)

    def values(self, name: str) -> np.ndarray:
        """Float values of port ``name`` in this case."""
        return self.vectors.port(name).values(self.index)

    def inputs(self) -> dict:
        """Raw values of every in port for this case, by name."""
        return {n: p.raw[self.index] for n, p in self.vectors.inputs.items()}

    def outputs(self) -> dict:
        """Raw values of every out port for this case, by name."""
        return {n: p.raw[self.index] for n, p in self.vectors.outputs.items()}


# ------------------------------------------------------------------------------------------------
# comparison


@dataclass(frozen=True)
class Difference:
    """The first differing word: port, case, index within the case, expected and got (raw)."""

    port: str
    case: int
    index: tuple
    expected: int
    got: int
    fmt: Format

    def __str__(self) -> str:
        return (f"port {self.port} case {self.case} index {self.index}: expected "
                f"{_describe(self.expected, self.fmt)}, got {_describe(self.got, self.fmt)}")


@dataclass
class Comparison:
    """Outcome of comparing a DUT's outputs with a vector set (or a live model).

    ``words`` and ``mismatches`` count compared and differing words per port; ``first`` is the
    first difference (in the order words were checked), or None.
    """

    words: dict = field(default_factory=dict)
    mismatches: dict = field(default_factory=dict)
    first: Difference | None = None

    @property
    def ok(self) -> bool:
        return not self.mismatches and sum(self.words.values()) > 0

    def report(self) -> str:
        lines = []
        for port, n in self.words.items():
            bad = self.mismatches.get(port, 0)
            lines.append(f"  {'ok  ' if not bad else 'FAIL'} {port:<12} {n:>8} words" + (f"  {bad} differ" if bad else ""))
        if self.first is not None:
            lines.append(f"first difference: {self.first}")
        if not sum(self.words.values()):
            lines.append("no word compared")
        return "\n".join(lines)

    def assert_ok(self, what: str = "DUT") -> None:
        """Raise ``AssertionError`` with :meth:`report` unless every word matched."""
        if not self.ok:
            raise AssertionError(f"{what} differs from the expected words:\n{self.report()}")


class Scoreboard(Comparison):
    """A :class:`Comparison` filled word by word, e.g. on every clock of a simulation.

    Parameters
    ----------
    formats : mapping of port name to Format
        The format of every port that will be checked.
    """

    def __init__(self, formats: Mapping[str, Format]):
        super().__init__()
        self.formats = dict(formats)

    def check(self, port: str, case: int, expected, got, index=()) -> bool:
        """Compare one word (or one case's array) of ``port``; True if equal.

        ``expected`` is raw; ``got`` is raw or the DUT port's unsigned bit pattern (see
        :meth:`TbPort.normalize`). ``index`` is the position within the case of a single word.
        """
        if port not in self.formats:
            raise VectorError(f"scoreboard: unknown port {port!r} (have: {', '.join(self.formats)})")
        fmt = self.formats[port]
        if isinstance(got, (int, np.integer)) and np.ndim(expected) == 0:
            # one word per clock: the common case of a live bench, kept free of array overhead
            g, e = int(got), int(expected)
            if not fmt.min_raw <= g <= (1 << fmt.word) - 1:
                raise VectorError(f"port {port}: DUT value {g} does not fit a {fmt.word}-bit port ({fmt})")
            if fmt.signed and g > fmt.max_raw:
                g -= 1 << fmt.word
            self.words[port] = self.words.get(port, 0) + 1
            if e == g:
                return True
            self.mismatches[port] = self.mismatches.get(port, 0) + 1
            if self.first is None:
                pos = tuple(index) if isinstance(index, tuple) else (int(index),)
                self.first = Difference(port, int(case), pos, e, g, fmt)
            return False
        probe = TbPort(port, "out", fmt, (1,), np.zeros(1, np.int64))
        e = np.asarray(expected, dtype=np.int64)
        g = probe.normalize(got)
        if e.shape != g.shape:
            raise VectorError(f"scoreboard: port {port} case {case}: expected shape {list(e.shape)}, got {list(g.shape)}")
        self.words[port] = self.words.get(port, 0) + int(e.size)
        diff = e != g
        n = int(np.count_nonzero(diff))
        if not n:
            return True
        self.mismatches[port] = self.mismatches.get(port, 0) + n
        if self.first is None:
            if e.ndim:
                at = tuple(int(i) for i in np.argwhere(diff)[0])
                pos = tuple(index) + at if isinstance(index, tuple) else (index, *at)
                self.first = Difference(port, int(case), pos, int(e[at]), int(g[at]), fmt)
            else:
                pos = tuple(index) if isinstance(index, tuple) else (int(index),)
                self.first = Difference(port, int(case), pos, int(e), int(g), fmt)
        return False


# ------------------------------------------------------------------------------------------------
# the loaded set


class TestVectors:
    """A vector set loaded for a test bench: ports by name with their formats, and its cases.

    Use :func:`load_vectors` to make one. Iterating gives the :class:`Case` objects in order.
    """

    __test__ = False  # not a pytest test class despite its name

    def __init__(self, vs: VectorSet):
        self.set = vs
        self.path = Path(vs.path)
        self.manifest = vs.manifest
        self.ports = {n: TbPort(n, p.dir, p.fmt, tuple(p.shape), _readonly(vs.data[n])) for n, p in vs.ports.items()}

    @property
    def stage(self) -> str:
        return self.manifest["stage"]

    @property
    def config(self) -> dict:
        """The stage configuration the set was made under (the manifest's ``config``)."""
        return self.manifest["config"]

    @property
    def cases(self) -> int:
        return int(self.manifest["cases"])

    @property
    def inputs(self) -> dict:
        return {n: p for n, p in self.ports.items() if p.dir == "in"}

    @property
    def outputs(self) -> dict:
        return {n: p for n, p in self.ports.items() if p.dir == "out"}

    def port(self, name: str) -> TbPort:
        """The port ``name``; an unknown name raises :class:`VectorError` listing the ports."""
        try:
            return self.ports[name]
        except KeyError:
            raise VectorError(f"{self.path}: no port {name!r} (ports: {', '.join(self.ports)})") from None

    def __len__(self) -> int:
        return self.cases

    def __iter__(self) -> Iterator[Case]:
        return (Case(i, self) for i in range(self.cases))

    def case(self, i: int) -> Case:
        if not 0 <= int(i) < self.cases:
            raise VectorError(f"{self.path}: case {i} outside 0..{self.cases - 1}")
        return Case(int(i), self)

    def require(self, name: str, *, word: int | None = None, frac: int | None = None,
                signed: bool | None = None, shape: tuple | None = None, dir: str | None = None) -> TbPort:
        """Check that port ``name`` fits the DUT: its word, frac, signedness, per-case shape, direction.

        Give only what the DUT fixes (``word=len(dut.x)`` from the built DUT, for instance).
        ``shape`` is the shape of one case (``()`` for one word per case).

        Raises
        ------
        VectorError
            naming the set, the port, the field, the manifest's value and the DUT's.
        """
        p = self.port(name)
        checks = [("word", word, p.fmt.word), ("frac", frac, p.fmt.frac), ("signed", signed, p.fmt.signed),
                  ("shape", None if shape is None else tuple(shape), p.case_shape), ("dir", dir, p.dir)]
        for what, want, have in checks:
            if want is not None and want != have:
                raise VectorError(f"{self.path}: port {name} has {what} {have!r} in the manifest ({p.fmt}, case "
                                  f"shape {list(p.case_shape)}), the DUT has {what} {want!r}")
        return p

    def scoreboard(self, ports: list[str] | None = None) -> Scoreboard:
        """An empty :class:`Scoreboard` for the out ports (or the ports named)."""
        names = list(self.outputs) if ports is None else ports
        return Scoreboard({n: self.port(n).fmt for n in names})

    def compare(self, got: Mapping[str, object], ports: list[str] | None = None) -> Comparison:
        """Compare whole output arrays (first axis the case) with the set's out ports.

        ``got`` maps port names to arrays of raw values or unsigned bit patterns, each of the
        port's full shape. A port left out of ``got`` raises :class:`VectorError`.
        """
        names = list(self.outputs) if ports is None else ports
        board = self.scoreboard(names)
        for n in names:
            if n not in got:
                raise VectorError(f"{self.path}: no DUT values for port {n}")
            p = self.port(n)
            g = np.asarray(got[n])
            if g.shape != p.raw.shape:
                raise VectorError(f"{self.path}: port {n}: DUT values of shape {list(g.shape)}, the set has "
                                  f"{list(p.raw.shape)}")
            for c in range(self.cases):
                board.check(n, c, p.raw[c], g[c])
        return board

    # -- the DUT -------------------------------------------------------------------------------
    def dut(self) -> "DutSpec":
        """The registered DUT of this set's stage (see :data:`DUTS`)."""
        return dut_for(self.stage)

    def dut_parameters(self) -> dict:
        """The Verilog parameters of the DUT for this set, from its manifest."""
        return self.dut().parameters(self.set)

    def check_parameters(self, built: Mapping[str, int]) -> None:
        """Check that a DUT built with parameters ``built`` is the one this set needs.

        Every parameter the manifest determines must be present and equal (read them from the
        simulated DUT, e.g. ``{k: dut.<k>.value.to_signed()}``, to catch a build for another set).

        Raises
        ------
        VectorError
            naming the first parameter that differs, with both values.
        """
        want = self.dut_parameters()
        for k, v in want.items():
            if k not in built:
                raise VectorError(f"{self.path}: the DUT {self.dut().toplevel} has no parameter {k} (the manifest "
                                  f"needs {k}={v})")
            if int(built[k]) != int(v):
                raise VectorError(f"{self.path}: the manifest (stage {self.stage}, ports "
                                  f"{', '.join(f'{n} {p.fmt}' for n, p in self.ports.items())[:200]}) needs "
                                  f"{self.dut().toplevel} parameter {k}={v}, the DUT is built with {k}={int(built[k])}")


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=np.int64)
    a.setflags(write=False)
    return a


def load_vectors(path: str | Path, *, stage: str | None = None,
                 expect: Mapping[str, Mapping[str, object]] | None = None, validate: bool = True) -> TestVectors:
    """Load the vector set at ``path`` (golden or emitted) for a test bench.

    Parameters
    ----------
    path : str or Path
        The set's directory (``manifest.json`` and one ``<port>.hex`` per port).
    stage : str, optional
        The stage the bench is for; a set of another stage raises.
    expect : mapping, optional
        ``{port: {"word": .., "frac": .., "signed": .., "shape": .., "dir": ..}}``, checked with
        :meth:`TestVectors.require`.
    validate : bool
        Check the manifest's formats against the stage's ports under its configuration (a set
        whose manifest was edited to other widths is refused before any simulation).

    Returns
    -------
    TestVectors

    Raises
    ------
    VectorError
        for a missing directory, manifest or port file, a file whose sha256 differs from the
        manifest, a set of another stage, or a port that does not match ``expect``.
    """
    vs = read_vector_set(path)
    if stage is not None and vs.stage != stage:
        raise VectorError(f"{path}: a vector set of stage {vs.stage!r}, the bench is for {stage!r}")
    if validate:
        _validate(vs)
    tv = TestVectors(vs)
    for name, fields in (expect or {}).items():
        tv.require(name, **dict(fields))
    return tv


def _validate(vs: VectorSet) -> None:
    """The manifest's ports as its stage has them under the recorded configuration."""
    from .stages import get_stage

    stage = get_stage(vs.stage)
    cfg = stage.config_from_dict(vs.manifest["config"])
    for spec in stage.port_specs(cfg):
        p = vs.ports.get(spec.name)
        if p is None:
            raise VectorError(f"{vs.path}: stage {vs.stage} port {spec.name} missing from the manifest")
        if p.fmt != spec.fmt or p.dir != spec.dir:
            raise VectorError(f"{vs.path}: port {spec.name} is {p.dir} {p.fmt} in the manifest but {spec.dir} "
                              f"{spec.fmt} under its configuration")


# ------------------------------------------------------------------------------------------------
# DUTs: top module, sources, parameters from a manifest


@dataclass(frozen=True)
class DutSpec:
    """A reference RTL block: its top module, its sources and its parameters from a vector set.

    Attributes
    ----------
    toplevel : str
        The Verilog module name.
    sources : tuple of str
        Files relative to ``rtl_dir``, dependencies first.
    parameters : callable
        ``parameters(vector_set) -> {NAME: int}``, the DUT's Verilog parameters for the set
        (a :class:`vectors.format.VectorSet`; its manifest's ``config`` and port formats).
    ports : callable, optional
        ``ports(parameters) -> [(name, "in" | "out", width), ...]``, the DUT's ports under
        those parameters; needed only for a generated top of several instances
        (:func:`instance_top`).
    rtl_dir : Path
        Where the sources are (default ``hdl_models/rtl``).
    """

    toplevel: str
    sources: tuple
    parameters: Callable[[VectorSet], dict]
    ports: Callable[[Mapping[str, int]], list] | None = None
    rtl_dir: Path = RTL_DIR

    def source_paths(self) -> list[Path]:
        return [Path(self.rtl_dir) / s for s in self.sources]


def _from_replay_bench(stage: str, names: tuple) -> Callable[[VectorSet], dict]:
    """The DUT's parameters as the ``$readmemh`` bench of :mod:`vectors.rtl_replay` passes them
    (one mapping from manifest to RTL for both benches; the benches' own CASES/LENGTH dropped)."""

    def params(vs: VectorSet) -> dict:
        from .rtl_replay import BENCHES

        _, _, p = BENCHES[stage](vs)
        return {k: int(p[k]) for k in names}

    return params


def _requant_ports(p):
    return [("x", "in", p["IN_W"]), ("y", "out", p["OUT_W"]), ("ovf", "out", 1)]


def _butterfly_ports(p):
    return ([(n, "in", p["W_IN"]) for n in ("a_re", "a_im", "b_re", "b_im")]
            + [("w_re", "in", p["T"]), ("w_im", "in", p["T"]), ("inverse", "in", 1), ("shift", "in", 2)]
            + [(n, "out", p["W_OUT"]) for n in ("x_re", "x_im", "y_re", "y_im")]
            + [("ovf_count", "out", 3), ("mag_or", "out", p["W_OUT"] - 1)])


def _bilinear_ports(p):
    return ([("ax", "in", p["F"]), ("ay", "in", p["F"])] + [(f"p{k}", "in", 8) for k in ("00", "01", "10", "11")]
            + [(f"w{k}", "out", p["C"] + 1) for k in ("00", "01", "10", "11")] + [("dst", "out", 8)])


#: stage name -> DutSpec; :func:`register_dut` adds more (e.g. a new engine's RTL)
DUTS: dict[str, DutSpec] = {
    "requantize": DutSpec("fp_requant", ("fp_requant.v",), _from_replay_bench(
        "requantize", ("IN_W", "IN_SIGNED", "OUT_W", "OUT_SIGNED", "SHIFT", "ROUNDING", "OVERFLOW")), _requant_ports),
    "fft_butterfly": DutSpec("fp_butterfly", ("fp_requant.v", "fp_butterfly.v"), _from_replay_bench(
        "fft_butterfly", ("W_IN", "T", "W_OUT", "ROUNDING", "OVERFLOW")), _butterfly_ports),
    "bilinear": DutSpec("fp_bilinear", ("fp_requant.v", "fp_bilinear.v"), _from_replay_bench(
        "bilinear", ("F", "C", "TABLE", "WROUND", "OROUND")), _bilinear_ports),
}


def register_dut(stage: str, spec: DutSpec) -> None:
    """Register (or replace) the DUT of ``stage``."""
    if not isinstance(spec, DutSpec):
        raise VectorError(f"register_dut: expected a DutSpec, got {type(spec).__name__}")
    DUTS[stage] = spec


def dut_for(stage: str) -> DutSpec:
    """The registered DUT of ``stage``; an unknown stage raises :class:`VectorError`."""
    try:
        return DUTS[stage]
    except KeyError:
        raise VectorError(f"no DUT registered for stage {stage!r} (have: {', '.join(sorted(DUTS))})") from None


# ------------------------------------------------------------------------------------------------
# cocotb: build and run a DUT from pytest


def cocotb_missing() -> str | None:
    """None when cocotb (with its Python runner) and Icarus Verilog are usable, else why not."""
    if shutil.which("iverilog") is None or shutil.which("vvp") is None:
        return "Icarus Verilog (iverilog, vvp) not on PATH: apt-get install iverilog"
    try:
        import cocotb_tools.runner  # noqa: F401
    except ImportError:
        return "cocotb not installed: pip install 'cocotb>=2.0' (the test extras)"
    return None


@dataclass
class BenchResult:
    """What one cocotb simulation reported: tests run, failures (name -> message), its files."""

    tests: int
    failures: dict
    results_xml: Path
    log: Path

    @property
    def ok(self) -> bool:
        return self.tests > 0 and not self.failures


def _read_results(xml: Path) -> tuple[int, dict]:
    tests, failures = 0, {}
    root = ET.parse(xml).getroot()
    for tc in root.iter("testcase"):
        tests += 1
        for tag in ("failure", "error"):
            for f in tc.iter(tag):
                failures[tc.get("name")] = (f.get("message") or f.text or tag).strip()
    return tests, failures


_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def instance_top(dut: DutSpec, instances: Mapping[str, Mapping[str, int]], name: str | None = None) -> tuple[str, str]:
    """Verilog of a top module holding one instance of ``dut`` per parameter set.

    ``instances`` maps instance names (Verilog identifiers) to parameter dicts. Each instance
    input ``x`` of instance ``u`` is driven by a top-level register ``u__x``, each output is
    read on the instance's port (``dut.u.y``); :func:`dut_handle` hides the difference. (Left
    unconnected, an input port is a net that Icarus does not always propagate a deposited value
    from.) One build and one simulator start then serve every parameter set of a block.
    Returns (module name, text).
    """
    if dut.ports is None:
        raise VectorError(f"DutSpec {dut.toplevel} lists no ports: it can only be the top itself")
    if not instances:
        raise VectorError("instance_top needs at least one instance")
    top = name or f"tb_{dut.toplevel}_sets"
    lines = ["`timescale 1ns/1ps", f"// generated by vectors.testbench.instance_top: one {dut.toplevel} per parameter set",
             f"module {top};"]
    for inst, params in instances.items():
        if not _IDENT.match(inst) or not all(_IDENT.match(k) for k in params):
            raise VectorError(f"instance {inst!r} or one of its parameter names is not a Verilog identifier")
        conns = []
        for pname, direction, width in dut.ports(params):
            kind = "reg " if direction == "in" else "wire"
            lines.append(f"    {kind} [{int(width) - 1}:0] {inst}__{pname};")
            conns.append(f".{pname}({inst}__{pname})")
        plist = ", ".join(f".{k}({int(v)})" for k, v in params.items())
        lines.append(f"    {dut.toplevel} #({plist}) {inst} ({', '.join(conns)});")
    lines.append("endmodule")
    return top, "\n".join(lines) + "\n"


class _InstancePorts:
    """A DUT instance of a generated top seen as the DUT: inputs are the driving registers."""

    def __init__(self, top, inst: str, inputs):
        self._top, self._name, self._inputs = top, inst, set(inputs)
        self._inst = getattr(top, inst)
        self._log = top._log

    def __getattr__(self, name):
        if name in self._inputs:
            return getattr(self._top, f"{self._name}__{name}")
        return getattr(self._inst, name)


def run_cocotb(*, test_module: str, module_dir: str | Path, build_dir: str | Path,
               dut: DutSpec | None = None, toplevel: str | None = None, sources=None,
               parameters: Mapping[str, int] | None = None, instances: Mapping[str, Mapping[str, int]] | None = None,
               request: Mapping | None = None, testcase: str | None = None, test_filter: str | None = None,
               seed: int | None = None,
               extra_env: Mapping[str, str] | None = None, check: bool = True) -> BenchResult:
    """Build a DUT with cocotb's Python runner (Icarus Verilog) and run a cocotb test module on it.

    Either the DUT is the top, built with ``parameters``, or, with ``instances``, a generated
    top (:func:`instance_top`) holds one DUT per parameter set; the bench reaches instance ``u``
    with :func:`dut_handle` (a run ``{"instance": "u", "inputs": [...]}``). The second is one build and one simulator start for all of a block's
    parameter sets, which is what keeps a bench of many modes fast (the Python start-up of a
    simulation, numpy, numba and the models, costs more than a thousand simulated cases).

    Parameters
    ----------
    test_module : str
        Module name of the cocotb tests (a file ``<test_module>.py`` in ``module_dir``).
    module_dir : path
        Directory of the test module; put on the simulator's Python path.
    build_dir : path
        The build's own directory (simulation, ``sim.log``, ``results.xml``). The DUT is always
        rebuilt: cocotb's runner otherwise rebuilds only when a source file changes, and would
        reuse a DUT built with other parameters.
    dut : DutSpec, optional
        Gives ``toplevel`` and ``sources`` (else pass those two).
    parameters : mapping, optional
        The DUT's Verilog parameters (e.g. :meth:`TestVectors.dut_parameters`), DUT as top.
    instances : mapping, optional
        ``{instance name: parameters}``: a generated top with one DUT per parameter set.
    request : mapping, optional
        JSON-serializable data for the bench (vector-set paths, seeds, counts); the bench reads
        it with :func:`bench_request`.
    testcase, test_filter, seed, extra_env
        Passed to the runner: test names, a regular expression over test names (parametrized
        tests are ``name/run=...``), ``COCOTB_RANDOM_SEED``, environment.
    check : bool
        Raise ``AssertionError`` naming each failed cocotb test and its message (default);
        else return the result.

    Returns
    -------
    BenchResult
    """
    reason = cocotb_missing()
    if reason:
        raise VectorError(reason)
    import sys

    from cocotb_tools.runner import get_runner

    if dut is not None:
        toplevel, sources = dut.toplevel, dut.source_paths()
    if not toplevel or not sources:
        raise VectorError("run_cocotb needs a dut, or a toplevel and its sources")
    if parameters and instances:
        raise VectorError("run_cocotb takes parameters (the DUT as top) or instances, not both")
    build_dir = Path(build_dir).resolve()
    build_dir.mkdir(parents=True, exist_ok=True)
    sources = [str(x) for x in sources]
    if instances:
        if dut is None:
            raise VectorError("run_cocotb: instances need a dut (a DutSpec with its ports)")
        toplevel, text = instance_top(dut, instances)
        (build_dir / f"{toplevel}.v").write_text(text)
        sources.append(str(build_dir / f"{toplevel}.v"))
        parameters = {}
    module_dir = str(Path(module_dir).resolve())
    # the runner hands the simulator this process's sys.path as PYTHONPATH
    if module_dir not in sys.path:
        sys.path.insert(0, module_dir)
    env = {
        # cocotb rewrites the asserts of every module imported in the simulator unless told which:
        # rewriting numba and numpy costs seconds per simulation
        "COCOTB_REWRITE_ASSERTION_FILES": f"{test_module}.py",
        # the models' numba kernels are parallel; one simulation drives them one word at a time, where
        # a thread pool only adds milliseconds of synchronisation per call
        "NUMBA_NUM_THREADS": "1",
        REQUEST_ENV: json.dumps(dict(request or {})),
    }
    env.update(extra_env or {})
    runner = get_runner("icarus")
    log = build_dir / "sim.log"
    results = build_dir / "results.xml"
    saved = {k: os.environ.get(k) for k in env}
    # the runner copies os.environ over its extra_env, so the request must be in os.environ itself
    os.environ.update(env)
    try:
        runner.build(sources=sources, hdl_toplevel=toplevel, parameters=dict(parameters or {}),
                     build_dir=build_dir, always=True, timescale=("1ns", "1ps"), log_file=build_dir / "build.log")
        try:
            runner.test(test_module=test_module, hdl_toplevel=toplevel, build_dir=build_dir, test_dir=build_dir,
                        results_xml=str(results), testcase=testcase, test_filter=test_filter, seed=seed, log_file=log)
        except SystemExit:
            # under pytest the runner exits on a failed cocotb test; the results file says which
            pass
    except RuntimeError as exc:  # a failed iverilog command
        text = (build_dir / "build.log").read_text(errors="replace") if (build_dir / "build.log").exists() else ""
        raise VectorError(f"cocotb build of {toplevel} failed: {exc}; {text.strip()[-600:]}") from None
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    if not results.exists():
        tail = log.read_text(errors="replace")[-1500:] if log.exists() else ""
        raise AssertionError(f"cocotb simulation of {toplevel} wrote no results ({results}); log tail:\n{tail}")
    tests, failures = _read_results(results)
    res = BenchResult(tests, failures, results, log)
    if check and not res.ok:
        msg = "; ".join(f"{k}: {v}" for k, v in failures.items()) or "no cocotb test ran"
        raise AssertionError(f"{toplevel} {dict(parameters or {})}: {msg} (log: {log})")
    return res


def read_parameters(dut, names) -> dict:
    """In the simulator: the values of the Verilog parameters ``names`` of a cocotb DUT handle
    (Icarus exposes parameters as constant signals), for :meth:`TestVectors.check_parameters`.

    Raises
    ------
    VectorError
        if the DUT has no parameter of one of the names.
    """
    out = {}
    for n in names:
        try:
            out[n] = int(getattr(dut, n).value.to_signed())
        except AttributeError:
            raise VectorError(f"DUT {getattr(dut, '_name', dut)} has no parameter {n}") from None
    return out


def bench_runs() -> list:
    """In the simulator: the request's ``runs`` (see :func:`run_cocotb`), each a dict with at
    least ``name`` and, for a generated top, ``instance``; empty outside a simulation."""
    runs = bench_request().get("runs", [])
    if not isinstance(runs, list) or not all(isinstance(r, dict) and "name" in r for r in runs):
        raise VectorError(f"{REQUEST_ENV}: runs must be a list of objects with a name")
    return runs


def dut_handle(dut, run: Mapping):
    """The handle of a run's DUT: instance ``run["instance"]`` of a generated top (its inputs the
    top's driving registers, listed in ``run["inputs"]``), else ``dut`` itself."""
    inst = run.get("instance")
    return _InstancePorts(dut, inst, run.get("inputs", ())) if inst else dut


def bench_request() -> dict:
    """In the simulator: the ``request`` that :func:`run_cocotb` passed (empty if none)."""
    text = os.environ.get(REQUEST_ENV, "")
    if not text:
        return {}
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise VectorError(f"{REQUEST_ENV} is not JSON: {exc}") from None
