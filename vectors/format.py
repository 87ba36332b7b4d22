"""The vector-set file format: ``manifest.json`` plus one ``<port>.hex`` per port.

Contract 2 of docs/architecture.md. A ``.hex`` file holds one element per line: the two's complement raw value
masked to ``word`` bits, lowercase hex, zero-padded to ceil(word/4) digits, elements in C order
over the port's ``shape`` (first axis: the case). That is what Verilog's ``$readmemh`` reads.

Writing is atomic: the set is assembled in a hidden temporary directory beside the target and
renamed into place, manifest last, so an interrupted write never leaves a directory that
:func:`read_vector_set` accepts. Reading verifies the schema, each port's format and shape, and
each file's sha256 before parsing, and names the file and line of any defect.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fixedpoint import Format
from fixedpoint.errors import FormatError, WorkbenchError
from fixedpoint.files import parse_json, read_plain, read_text
from fixedpoint.ops import as_raw

SCHEMA = "visinav-vectors/1"
_HEX = np.frombuffer(b"0123456789abcdef", dtype=np.uint8)
_LUT = np.full(256, 255, dtype=np.uint8)
for _i, _c in enumerate(b"0123456789abcdef"):
    _LUT[_c] = _i
for _i, _c in enumerate(b"ABCDEF"):
    _LUT[_c] = 10 + _i


class VectorError(WorkbenchError):
    """A vector set or file that is malformed, corrupted or inconsistent."""


@dataclass(frozen=True)
class Port:
    """One port of a stage: name, direction, fixed-point format and shape (first axis: case)."""

    name: str
    dir: str
    fmt: Format
    shape: tuple

    @property
    def file(self) -> str:
        return f"{self.name}.hex"

    def manifest_entry(self, sha256: str) -> dict:
        return {"name": self.name, "dir": self.dir, "file": self.file, "signed": self.fmt.signed,
                "word": self.fmt.word, "frac": self.fmt.frac, "format": str(self.fmt),
                "shape": list(self.shape), "sha256": sha256}


def port_from_array(name: str, direction: str, fmt: Format, array) -> tuple[Port, np.ndarray]:
    """A port description for ``array`` (raw integers within ``fmt``), checked."""
    if direction not in ("in", "out"):
        raise VectorError(f"port {name}: direction must be 'in' or 'out', got {direction!r}")
    a = as_raw(array, fmt, f"port {name}")
    if a.ndim < 1:
        raise VectorError(f"port {name}: needs at least one axis (the case)")
    return Port(name, direction, fmt, tuple(int(s) for s in a.shape)), a


@dataclass
class VectorSet:
    """A vector set read from disk: the manifest and every port's raw values (int64)."""

    path: Path
    manifest: dict
    ports: dict
    data: dict

    @property
    def stage(self) -> str:
        return self.manifest["stage"]

    def inputs(self) -> dict:
        return {n: self.data[n] for n, p in self.ports.items() if p.dir == "in"}

    def outputs(self) -> dict:
        return {n: self.data[n] for n, p in self.ports.items() if p.dir == "out"}


def encode_hex(raw: np.ndarray, fmt: Format) -> bytes:
    """The ``.hex`` text of raw values: masked two's complement, fixed width, one per line."""
    flat = np.ascontiguousarray(raw, dtype=np.int64).reshape(-1)
    nd = fmt.hex_digits
    u = (flat & np.int64((1 << fmt.word) - 1)).astype(np.uint64)
    chars = np.empty((flat.size, nd + 1), dtype=np.uint8)
    for k in range(nd):
        chars[:, nd - 1 - k] = _HEX[((u >> np.uint64(4 * k)) & np.uint64(15)).astype(np.intp)]
    chars[:, nd] = ord("\n")
    return chars.tobytes()


def decode_hex(data: bytes, fmt: Format, shape: tuple, file: str = "<hex>") -> np.ndarray:
    """Raw int64 values of ``.hex`` text for a port of format ``fmt`` and ``shape``.

    Raises :class:`VectorError` naming the file and line for a truncated file, a line of the
    wrong width, a character that is not a hex digit, or a word wider than the port.
    """
    n = int(np.prod(shape, dtype=np.int64))
    nd = fmt.hex_digits
    width = nd + 1
    if len(data) != n * width:
        lines = data.split(b"\n")
        if lines and lines[-1] == b"":
            lines = lines[:-1]
        for i, ln in enumerate(lines[:n]):
            if len(ln.strip()) != nd:
                raise VectorError(
                    f"{file}: line {i + 1} has {len(ln.strip())} hex digits, a {fmt.word}-bit port "
                    f"takes {nd}" + (" (a word wider than its port)" if len(ln.strip()) > nd else "")
                )
        if len(lines) < n:
            raise VectorError(f"{file}: truncated: {len(lines)} of {n} lines (shape {list(shape)})")
        raise VectorError(f"{file}: {len(lines)} lines, expected {n} for shape {list(shape)}")
    chars = np.frombuffer(data, dtype=np.uint8).reshape(n, width)
    if n and not np.all(chars[:, nd] == ord("\n")):
        i = int(np.argmax(chars[:, nd] != ord("\n")))
        raise VectorError(f"{file}: line {i + 1} is not {nd} hex digits and a newline")
    digits = _LUT[chars[:, :nd]]
    if n and np.any(digits == 255):
        i = int(np.argwhere(digits == 255)[0, 0])
        raise VectorError(f"{file}: line {i + 1} has a character that is not a hex digit")
    u = np.zeros(n, dtype=np.int64)
    for k in range(nd):
        u = (u << 4) | digits[:, k].astype(np.int64)
    over = u >> fmt.word
    if n and np.any(over != 0):
        i = int(np.argmax(over != 0))
        raise VectorError(
            f"{file}: line {i + 1} holds 0x{int(u[i]):x}, wider than the {fmt.word}-bit port ({fmt})"
        )
    if fmt.signed:
        neg = (u >> (fmt.word - 1)) & 1
        u = u - (neg << fmt.word)
    return u.reshape(shape)


def _git_commit() -> str | None:
    try:
        here = Path(__file__).resolve().parent
        out = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=5)
        return out.stdout.strip() or None if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("visinav-workbench")
    except PackageNotFoundError:  # pragma: no cover
        return "0+unknown"


def write_vector_set(out: str | Path, stage: str, ports: list[tuple[Port, np.ndarray]], *, seed,
                     config: dict, extra: dict | None = None) -> Path:
    """Write a vector set atomically into directory ``out``; returns its path.

    ``ports`` are (Port, raw array) pairs, e.g. from :func:`port_from_array`. Every port's first
    axis is the case and all ports agree on the case count. An existing ``out`` is replaced only
    when it is empty or itself a vector set (it holds a manifest.json), never another directory.
    """
    out = Path(out)
    if not ports:
        raise VectorError("a vector set needs at least one port")
    cases = {p.shape[0] for p, _ in ports}
    if len(cases) != 1:
        raise VectorError(f"ports disagree on the number of cases: {sorted(cases)}")
    names = [p.name for p, _ in ports]
    if len(set(names)) != len(names):
        raise VectorError(f"duplicate port names in {names}")
    from fixedpoint.outdir import OutputError, foreign_entries, staged_dir

    try:
        # the one output-directory helper: only a directory of the tool's own files is replaced,
        # the set is staged aside and renamed into place, and a signal removes the staging dir
        with staged_dir(out) as tmp:
            entries = []
            for port, raw in ports:
                if tuple(raw.shape) != tuple(port.shape):
                    raise VectorError(f"port {port.name}: array shape {raw.shape} != declared {port.shape}")
                as_raw(raw, port.fmt, f"port {port.name}")
                blob = encode_hex(raw, port.fmt)
                (tmp / port.file).write_bytes(blob)
                entries.append(port.manifest_entry(hashlib.sha256(blob).hexdigest()))
            manifest = {"schema": SCHEMA, "stage": stage, "cases": int(cases.pop()), "seed": seed,
                        "generator": {"version": _version(), "commit": _git_commit()},
                        "config": config, "ports": entries}
            if extra:
                manifest.update(extra)
            with open(tmp / "manifest.json", "w") as fh:
                json.dump(manifest, fh, indent=2, sort_keys=False)
                fh.write("\n")
                fh.flush()
                os.fsync(fh.fileno())
    except OutputError as exc:
        if out.is_dir() and not out.is_symlink():
            names = foreign_entries(out)
            raise VectorError(f"{out} exists and is not a vector set; refusing to replace it (it holds files "
                              f"visinav did not write: {', '.join(names[:5])}{' ...' if len(names) > 5 else ''})") from None
        raise VectorError(f"{out} exists and is not a vector set; refusing to replace it ({exc})") from None
    return out


#: a port name is an identifier: its file ``<name>.hex`` then cannot leave the set's directory
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}\Z")
_SHA = re.compile(r"[0-9a-f]{64}\Z")
#: a manifest is a small file; anything larger is not one (and is not read into memory)
MAX_MANIFEST_BYTES = 16 << 20
#: words per set that the reader accepts (about 4 GiB of .hex lines at 48 bits)
MAX_WORDS = 1 << 28


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _port_from_manifest(entry, where: str, index: int) -> Port:
    """One port entry of a manifest, every field checked for type and range."""
    if not isinstance(entry, dict):
        raise VectorError(f"{where}: ports[{index}] is a JSON {type(entry).__name__}, expected an object")
    for key in ("name", "dir", "file", "signed", "word", "frac", "shape", "sha256"):
        if key not in entry:
            raise VectorError(f"{where}: ports[{index}] lacks {key!r}")
    name = entry["name"]
    if not isinstance(name, str) or not _NAME.match(name):
        raise VectorError(f"{where}: ports[{index}]: name {name!r} is not an identifier (letters, digits, _)")
    direction, file = entry["dir"], entry["file"]
    if direction not in ("in", "out"):
        raise VectorError(f"{where}: port {name}: dir must be 'in' or 'out', got {direction!r}")
    # containment: the file is the port's own name in the set's directory, nothing else
    if file != f"{name}.hex":
        raise VectorError(f"{where}: port {name}: file must be {name}.hex, got {file!r}")
    if not _is_int(entry["word"]) or not _is_int(entry["frac"]) or not isinstance(entry["signed"], bool):
        raise VectorError(f"{where}: port {name}: word and frac must be integers and signed true/false, got "
                          f"{entry['word']!r}, {entry['frac']!r}, {entry['signed']!r}")
    try:
        fmt = Format(entry["word"], entry["frac"], entry["signed"])
    except FormatError as exc:
        raise VectorError(f"{where}: port {name}: {exc}") from None
    shape = entry["shape"]
    if (not isinstance(shape, list) or not 1 <= len(shape) <= 8
            or not all(_is_int(x) and 0 <= x <= MAX_WORDS for x in shape)):
        raise VectorError(f"{where}: port {name}: shape must be a list of 1..8 integers in 0..{MAX_WORDS}, "
                          f"got {str(shape)[:80]}")
    n = 1
    for x in shape:
        n *= x
    if n > MAX_WORDS:
        raise VectorError(f"{where}: port {name}: shape {shape} holds {n} words, more than the {MAX_WORDS} a set may")
    if not isinstance(entry["sha256"], str) or not _SHA.match(entry["sha256"]):
        raise VectorError(f"{where}: port {name}: sha256 must be 64 lowercase hex digits")
    if "format" in entry and entry["format"] != str(fmt):
        raise VectorError(f"{where}: port {name}: format {str(entry['format'])[:40]} disagrees with "
                          f"word/frac/signed {fmt}")
    return Port(name, direction, fmt, tuple(shape))


def _read_plain(path: Path, limit: int, what: str) -> bytes:
    """The bytes of ``path`` if it is a plain file of at most ``limit`` bytes: a symlink is
    refused, not followed; a FIFO or device is never opened for a blocking read
    (:func:`fixedpoint.files.read_plain`)."""
    return read_plain(path, what, VectorError, limit, follow_links=False)


def _no_constant(name):
    raise ValueError(f"{name} is not valid JSON")


def read_manifest(path: str | Path) -> tuple[dict, list[Port]]:
    """The validated ``manifest.json`` of the set at ``path``: (manifest, ports).

    Checks the JSON types and ranges of every field, that ports are unique and agree on the
    case count (at least one case), and that each port's file is its name in the set's directory.

    Raises
    ------
    VectorError
        naming the manifest and the defect.
    """
    path = Path(path)
    mpath = path / "manifest.json"
    try:
        if not path.is_dir():
            raise VectorError(f"{path}: not a directory")
    except OSError as exc:
        raise VectorError(f"{path}: {exc.strerror or exc}") from None
    if not os.path.lexists(mpath):
        raise VectorError(f"{path}: no manifest.json (not a vector set, or an interrupted write)")
    text = read_text(mpath, "manifest", VectorError, MAX_MANIFEST_BYTES, follow_links=False)
    manifest = parse_json(text, mpath, "manifest", VectorError, parse_constant=_no_constant)
    if not isinstance(manifest, dict) or manifest.get("schema") != SCHEMA:
        got = manifest.get("schema") if isinstance(manifest, dict) else f"a JSON {type(manifest).__name__}"
        raise VectorError(f"{mpath}: schema is {str(got)[:60]!r}, expected {SCHEMA!r}")
    for key in ("stage", "cases", "ports", "config"):
        if key not in manifest:
            raise VectorError(f"{mpath}: missing {key!r}")
    if not isinstance(manifest["stage"], str):
        raise VectorError(f"{mpath}: stage must be a string, got {type(manifest['stage']).__name__}")
    cases = manifest["cases"]
    if not _is_int(cases) or cases < 1:
        raise VectorError(f"{mpath}: cases must be an integer >= 1 (an empty set checks nothing), got {cases!r}")
    if not isinstance(manifest["config"], dict):
        raise VectorError(f"{mpath}: config must be an object, got {type(manifest['config']).__name__}")
    if not isinstance(manifest["ports"], list) or not manifest["ports"]:
        raise VectorError(f"{mpath}: ports must be a non-empty list")
    ports, seen = [], set()
    for i, entry in enumerate(manifest["ports"]):
        port = _port_from_manifest(entry, str(mpath), i)
        if port.name in seen:
            raise VectorError(f"{mpath}: port {port.name} is listed twice")
        seen.add(port.name)
        if port.shape[0] != cases:
            raise VectorError(f"{mpath}: port {port.name} has {port.shape[0]} cases, manifest says {cases}")
        ports.append(port)
    return manifest, ports


def read_vector_set(path: str | Path) -> VectorSet:
    """Read and verify a vector set; raises :class:`VectorError` naming the defective file.

    Only plain files inside the set's directory are opened (see :func:`read_manifest`), each
    no larger than its port's shape allows, and each is verified against its sha256 first.
    """
    path = Path(path)
    manifest, plist = read_manifest(path)
    ports, data = {}, {}
    sums = {e["name"]: e["sha256"] for e in manifest["ports"]}
    for port in plist:
        fpath = path / port.file
        n = 1
        for x in port.shape:
            n *= x
        expected = n * (port.fmt.hex_digits + 1)
        # a little slack so that a file with a stray line is reported by line, not by size
        blob = _read_plain(fpath, expected + 4096 + expected // 8, "port file")
        digest = hashlib.sha256(blob).hexdigest()
        if digest != sums[port.name]:
            raise VectorError(f"{fpath}: sha256 {digest[:12]}... does not match the manifest's "
                              f"{sums[port.name][:12]}... (file modified or corrupted)")
        ports[port.name] = port
        data[port.name] = decode_hex(blob, port.fmt, port.shape, str(fpath))
    return VectorSet(path, manifest, ports, data)
