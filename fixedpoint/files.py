"""Reading the files a user hands the workbench: plain files only, bounded, decoded with one clear
error naming the file.

Every reader of the package (TOML configurations, noise models, vector manifests, ``.npz`` inputs)
goes through these, so "a directory where a file was expected", "a FIFO that would hang the read",
"not UTF-8" and "not valid JSON" are refused the same way everywhere, as the caller's own error
class (each package keeps its exception type).
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

__all__ = ["plain_file", "read_plain", "read_text", "parse_json"]


def _kind(mode: int) -> str:
    return ("a symbolic link" if stat.S_ISLNK(mode) else "a directory" if stat.S_ISDIR(mode)
            else "a FIFO" if stat.S_ISFIFO(mode) else "not a plain file")


def plain_file(path, what: str, error: type, limit: int | None = None, follow_links: bool = True) -> os.stat_result:
    """``stat`` of ``path`` if it is a plain file (of at most ``limit`` bytes); else ``error``.

    ``follow_links=False`` refuses a symbolic link instead of following it (a vector set's port
    files must be the set's own).
    """
    p = Path(path)
    try:
        st = os.stat(p) if follow_links else os.lstat(p)
    except FileNotFoundError:
        raise error(f"{p}: {what} not found") from None
    except OSError as exc:
        raise error(f"{p}: cannot read the {what}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{p}: the {what} is {_kind(st.st_mode)}, not a plain file")
    if limit is not None and st.st_size > limit:
        raise error(f"{p}: {st.st_size} bytes, more than a {what} can have ({limit})")
    return st


def read_plain(path, what: str, error: type, limit: int, follow_links: bool = True) -> bytes:
    """The bytes of plain file ``path`` (at most ``limit``), see :func:`plain_file`. Opened with
    ``O_NONBLOCK`` (and ``O_NOFOLLOW`` unless links are followed) and checked again on the
    descriptor, so a FIFO swapped in between is refused, never read."""
    plain_file(path, what, error, limit, follow_links)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | (0 if follow_links else getattr(os, "O_NOFOLLOW", 0))
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise error(f"{path}: cannot open the {what}: {exc.strerror or exc}") from None
    with os.fdopen(fd, "rb") as fh:
        if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
            raise error(f"{path}: the {what} is not a plain file")
        try:
            return fh.read(limit + 1)
        except OSError as exc:
            raise error(f"{path}: cannot read the {what}: {exc.strerror or exc}") from None


def read_text(path, what: str, error: type, limit: int, follow_links: bool = True) -> str:
    """:func:`read_plain` decoded as UTF-8 (``error`` naming the first bad byte otherwise)."""
    blob = read_plain(path, what, error, limit, follow_links)
    try:
        return blob.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text (byte {exc.start}); a {what} is UTF-8") from None


def parse_json(text: str, path, what: str, error: type, parse_constant=None):
    """``json.loads(text)`` with ``error`` naming the file on invalid or absurdly nested JSON."""
    try:
        return json.loads(text, parse_constant=parse_constant) if parse_constant else json.loads(text)
    except RecursionError:
        raise error(f"{path}: nested too deeply to be a {what}") from None
    except ValueError as exc:  # JSONDecodeError included
        raise error(f"{path}: not valid JSON: {str(exc).splitlines()[0][:120]}") from None
