"""Output directories: created, replaced and cleaned up in one place.

Every command that writes a directory (``vectors emit``, ``simulate``, ``descend``, ``study``)
goes through this module, which lives on the ground floor so that :mod:`vectors` and
:mod:`studies` can both use it. Its rules:

- **Only what the tool wrote is ever replaced.** An existing ``--out`` is replaced when it is
  empty, or when every entry in it is a file the tool records having written: the names listed
  in its marker file (:data:`MARKER`), in a vector set's ``manifest.json`` or in a simulation's
  ``scenario.json``. Anything else is refused with one line naming the foreign entries.
- **A directory appears whole or not at all.** It is assembled in a hidden staging directory
  beside the target and renamed into place; the old one is renamed away first and removed last.
- **No hidden directory survives a signal.** SIGTERM is turned into an exception for the time a
  directory is staged (SIGINT already is one), so the staging directory is removed on Ctrl-C,
  ``kill`` and any error alike.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import stat
import tempfile
import threading
from pathlib import Path

from .errors import WorkbenchError

#: the file that records which entries of an output directory the tool wrote
MARKER = ".visinav-out.json"
MARKER_SCHEMA = "visinav-out/1"


class OutputError(WorkbenchError):
    """An output directory that cannot be created or replaced without losing someone's files."""


class Terminated(KeyboardInterrupt):
    """SIGTERM while a command was writing: handled like Ctrl-C (cleanup runs, the CLI exits 130)."""


def raise_terminated(signum, frame):
    """The SIGTERM handler of the workbench: raise :class:`Terminated`."""
    raise Terminated()


@contextlib.contextmanager
def signals_as_exceptions():
    """Within the block, SIGTERM raises :class:`Terminated` in the main thread (the default
    action would end the process without running any cleanup). Elsewhere a no-op."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGTERM, raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _json(path: Path):
    """A small JSON record of the tool's, or None when it is not a readable plain file."""
    try:
        st = os.lstat(path)
        if not stat.S_ISREG(st.st_mode) or st.st_size > 64 << 20:
            return None
        return json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return None


def _names(values) -> set:
    """The plain names (no directory part) among ``values``."""
    out = set()
    for v in values if isinstance(values, (list, tuple)) else ():
        if isinstance(v, str) and v and "/" not in v and "\\" not in v and v not in (".", ".."):
            out.add(v)
    return out


def owned_names(path) -> set | None:
    """Names of the entries of directory ``path`` that the tool records having written, or
    None when the directory holds no record of the tool's at all."""
    path = Path(path)
    owned, found = set(), False
    marker = _json(path / MARKER)
    if isinstance(marker, dict) and marker.get("schema") == MARKER_SCHEMA:
        found = True
        if marker.get("files") is None:  # a directory of runs: all of it is the tool's
            return set(os.listdir(path))
        owned |= {MARKER} | _names(marker.get("files"))
    man = _json(path / "manifest.json")
    if isinstance(man, dict) and str(man.get("schema", "")).startswith("visinav-vectors/"):
        found = True
        owned |= {"manifest.json"} | _names([p.get("file") for p in man.get("ports", []) if isinstance(p, dict)]
                                            if isinstance(man.get("ports"), list) else [])
    scen = _json(path / "scenario.json")
    if isinstance(scen, dict) and isinstance(scen.get("files"), dict):
        found = True
        f = scen["files"]
        owned |= {"scenario.json", "frames.csv"} | _names([f.get(k) for k in ("truth", "imu", "map")])
        owned |= _names(f.get("frames"))
    res = _json(path / "results.json")
    if isinstance(res, dict) and {"scenario", "frontend", "seed", "phases"} <= set(res):
        # a landing written before the marker existed: its results list its figures
        found = True
        owned |= set(DESCEND_FILES) | _names(res.get("figures"))
    return owned if found else None


#: the files one ``visinav descend`` writes (beside the figures its results.json lists)
DESCEND_FILES = ("results.json", "trajectory.csv", "images.csv", "frontend_images.csv", "frontend_errors.npz")


def foreign_entries(path) -> list[str]:
    """Entries of existing directory ``path`` that the tool did not write (sorted)."""
    path = Path(path)
    entries = sorted(os.listdir(path))
    if not entries:
        return []
    owned = owned_names(path) or set()
    return [e for e in entries if e not in owned]


def _describe(names: list[str], limit: int = 5) -> str:
    shown = ", ".join(names[:limit])
    return shown + (f" and {len(names) - limit} more" if len(names) > limit else "")


def check_replaceable(out) -> bool:
    """True when ``out`` exists (and may be replaced), False when it does not.

    Raises
    ------
    OutputError
        when ``out`` is not a directory, or holds entries the tool did not write (named).
    """
    out = Path(out)
    if not os.path.lexists(out):
        return False
    if out.is_symlink() or not out.is_dir():
        raise OutputError(f"--out {out} exists and is not a directory; refusing to replace it")
    foreign = foreign_entries(out)
    if foreign:
        raise OutputError(f"--out {out} holds files visinav did not write ({_describe(foreign)}); "
                          f"refusing to replace it: choose another --out or move them")
    return True


def write_marker(path, kind: str, grows: bool = False) -> None:
    """Record in directory ``path`` that the tool wrote it and which files it holds (``grows``: a
    directory of runs that the tool fills over time, whose every entry is the tool's)."""
    path = Path(path)
    files = None if grows else sorted(e for e in os.listdir(path) if e != MARKER)
    data = json.dumps({"schema": MARKER_SCHEMA, "kind": kind, "files": files}, indent=1) + "\n"
    fd, tmp = tempfile.mkstemp(prefix=f".{MARKER}.", dir=path)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(data)
        os.replace(tmp, path / MARKER)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def staged_dir(out, kind: str | None = None):
    """Assemble a directory and put it in place of ``out`` whole.

    Yields the staging directory (hidden, beside ``out``); when the block ends normally, a
    marker of kind ``kind`` listing its files is written (``kind`` None: none, for directories
    whose own record lists their files), and the staging directory replaces ``out``. On any
    exception, Ctrl-C or SIGTERM the staging directory is removed and ``out`` is left as it was.

    Raises
    ------
    OutputError
        before anything is written, if ``out`` holds files the tool did not write.
    """
    out = Path(out)
    check_replaceable(out)
    parent = out.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create the parent directory of --out {out}: {exc.strerror or exc}") from None
    with signals_as_exceptions():
        try:
            tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=parent))
        except OSError as exc:
            raise OutputError(f"cannot write in {parent}: {exc.strerror or exc}") from None
        try:
            yield tmp
            if kind is not None:
                write_marker(tmp, kind)
            _swap(tmp, out)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise


def _swap(tmp: Path, out: Path) -> None:
    # checked again right before the swap: the target may have changed while the set was built
    if check_replaceable(out):
        old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
        try:
            os.rename(out, old / "d")
            os.rename(tmp, out)
        finally:
            shutil.rmtree(old, ignore_errors=True)
    else:
        os.rename(tmp, out)


def open_run_dir(out, kind: str) -> Path:
    """Create (or reopen, to resume) a directory of runs that the tool fills over time.

    A new or empty directory gets a marker of ``kind``; an existing one must carry the tool's
    marker of the same kind. A directory with other files is refused, naming them.
    """
    out = Path(out)
    if os.path.lexists(out):
        if out.is_symlink() or not out.is_dir():
            raise OutputError(f"--out {out} exists and is not a directory")
        marker = _json(out / MARKER)
        entries = os.listdir(out)
        if isinstance(marker, dict) and marker.get("schema") == MARKER_SCHEMA:
            if marker.get("kind") != kind:
                raise OutputError(f"--out {out} holds a visinav {marker.get('kind')} output, not a {kind}; "
                                  f"choose another --out")
            return out
        if entries:
            raise OutputError(f"--out {out} holds files visinav did not write ({_describe(sorted(entries))}); "
                              f"refusing to write into it: choose another --out")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create --out {out}: {exc.strerror or exc}") from None
    write_marker(out, kind, grows=True)
    return out
