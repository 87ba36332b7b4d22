"""Atomic output files: a result appears whole or not at all (write to a temporary, then rename).

Output *directories* (creation, replacement of what the tool wrote only, cleanup on a signal)
are owned by :mod:`fixedpoint.outdir` (on the ground floor so that :mod:`vectors` can use it
too); its functions are re-exported here for the commands.
"""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np

# re-exported: the one output-directory helper, imported on first use (``fixedpoint`` pulls in
# numba, ~1 s, which the figure workers of studies.figure_workers have no use for)
_OUTDIR = ("MARKER", "OutputError", "Terminated", "check_replaceable", "open_run_dir", "signals_as_exceptions",
           "staged_dir")


def __getattr__(name):
    if name in _OUTDIR:
        import fixedpoint.outdir

        return getattr(fixedpoint.outdir, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def _default(o):
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serializable: {type(o).__name__}")


def write_json_atomic(path: str | Path, obj) -> Path:
    """JSON with NaN refused (a NaN in a result is a bug to surface, not to write)."""
    text = json.dumps(obj, indent=2, default=_default, allow_nan=False)
    return write_bytes_atomic(path, (text + "\n").encode())


def write_csv_atomic(path: str | Path, header: list[str], rows: np.ndarray, fmt: str = "%.9g") -> Path:
    """A numeric table with a header row."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    rows = np.asarray(rows, dtype=float)
    for r in rows:
        w.writerow([fmt % v for v in r])
    return write_bytes_atomic(path, buf.getvalue().encode())


def read_csv(path: str | Path) -> dict:
    """Columns of a numeric CSV with a header row, as float arrays by name."""
    with open(path) as fh:
        header = fh.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {h: data[:, i] for i, h in enumerate(header)}


def savefig_atomic(fig, path: str | Path, dpi: int = 120, tight: bool = True) -> Path:
    """``fig`` as a PNG file, written atomically. ``tight``: crop to what is drawn
    (``bbox_inches="tight"``, one more layout pass); a figure laid out by fixed margins needs none."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight" if tight else None)
    return write_bytes_atomic(path, buf.getvalue())
