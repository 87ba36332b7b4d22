"""The ``visinav`` command line (contract 3 of docs/design.md).

Subcommands live in :mod:`studies.commands`, one module each, discovered at start-up. Bad input and faults
the user can act on (a full disk, a file that cannot be read) are answered with one line on
stderr and exit code 2, never a traceback; an unexpected internal error
gives one line and exit code 1 (set ``VISINAV_DEBUG=1`` to see the traceback).
"""

from __future__ import annotations

import argparse
import atexit
import gc
import importlib
import os
import pkgutil
import sys

# One BLAS thread per process (before numpy loads; ``VISINAV_BLAS_THREADS`` or the library's own
# variable overrides). The filter's matrices are small (≲ 1000 rows) and a study runs one
# landing per core: a threaded BLAS gains nothing there, and on a loaded 2-core machine its
# spinning threads made a 160 × 160 solve 178 ms instead of 0.56 ms. Workers inherit it.
for _var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, os.environ.get("VISINAV_BLAS_THREADS", "1"))

from fixedpoint.errors import WorkbenchError  # noqa: E402 - after the BLAS setting
from studies.allocator import steady_allocator  # noqa: E402

PROG = "visinav"


class CliError(WorkbenchError):
    """A command-line usage error."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (argparse prints the usage block and exits by default)."""

    def error(self, message):  # noqa: D401 - argparse API
        raise CliError(f"{self.prog}: {message}")


def _commands():
    import studies.commands as pkg

    mods = []
    for info in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        mod = importlib.import_module(f"studies.commands.{info.name}")
        if hasattr(mod, "NAME") and hasattr(mod, "run"):
            mods.append(mod)
    order = ["vectors", "rate", "simulate", "descend", "study"]
    mods.sort(key=lambda m: (order.index(m.NAME) if m.NAME in order else len(order), m.NAME))
    return mods


def build_parser() -> argparse.ArgumentParser:
    from importlib.metadata import PackageNotFoundError, version

    try:
        ver = version("visinav-workbench")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        ver = "unknown"
    parser = _Parser(
        prog=PROG,
        description="VISINAV co-design workbench: bit-accurate FPGA front-end models, HDL test "
        "vectors, and the vision-aided inertial navigation EKF of Mourikis et al. (RSS 2007).",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {ver}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for mod in _commands():
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP))
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def _own_process() -> None:
    """The process runs this one command and ends: keep the garbage collector off what lives
    until then. What exists now (the modules, numba's and numpy's objects) is frozen, so no
    collection walks it again; and at exit everything is frozen before the interpreter's last
    full collection, which walked numba's typing registries for ~0.25 s of a 10 s landing after
    the results were written (every file is written and closed before: nothing that matters
    waits for that collection)."""
    gc.freeze()
    atexit.unregister(gc.freeze)  # (registered once, however often main() runs in a process)
    atexit.register(gc.freeze)
    # ... and its memory steady: buffers reused from the heap, not mapped and faulted in afresh
    # on every call (studies.allocator)
    steady_allocator()


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code.

    ``argv`` None: the process's own command line (the console script), whose end is the
    process's (:func:`_own_process`); a list: a call from a program that goes on (the tests)."""
    own = argv is None
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if not getattr(args, "_run", None):
            parser.print_help()
            return 2 if not argv else 0
        if own:
            _own_process()
        return int(args._run(args) or 0)
    except WorkbenchError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:
        # a fault the user can act on (full disk, permissions, a file vanished): the file and the
        # reason in one line, exit 2, like bad input; never "internal error"
        if os.environ.get("VISINAV_DEBUG"):
            raise
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        print(f"{PROG}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help / --version
        return int(exc.code or 0) if isinstance(exc.code, int) else 0
    except Exception as exc:  # noqa: BLE001 - the CLI never shows a traceback by default
        if os.environ.get("VISINAV_DEBUG"):
            raise
        print(f"{PROG}: internal error: {type(exc).__name__}: {exc} (set VISINAV_DEBUG=1 for the traceback)",
              file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
