"""Descent figures drawn by worker processes, off a single landing's critical path.

``visinav descend`` (one run) spends ~1.2 s importing matplotlib and ~1 s drawing its five
figures after the landing, on one core. :class:`FigureWorkers` starts two processes when the
landing starts: they import matplotlib (and warm its fonts) while the landing flies, then each
draws its share of the figures with :func:`studies.plots.write_descent_figures`, the same code as
in-process, so the PNG files are the same bytes. A worker that fails is reported in one line and
its figures are drawn in-process: the files are there either way.
"""

from __future__ import annotations

import contextlib
import gc
import os
import pickle
import subprocess
import sys
from pathlib import Path

__all__ = ["FigureWorkers"]

# the figures by cost: each worker gets about half (the full-descent error figures are the heavy ones)
_SHARES = ({"fig5_velocity_error.png", "fig8_position_error_final300m.png", "fig4_mls_per_image.png"},
           {"fig7_position_error.png", "fig6_velocity_error_final300m.png"})


def _serve() -> None:
    """The worker: import matplotlib now, then draw what the parent sends (one pickled job on
    stdin: ``(out, tr, phases, image_alt, ml_counts, only)``) and print the names written.

    The workers import one after the other (:func:`_turn`): together they would take a core
    from the landing, which is starting too, on a machine of two."""
    with _turn():
        from studies import plots

        plt = plots.pyplot()
        fig = plt.figure(figsize=(1, 1))
        fig.text(0.5, 0.5, "±3σ (m/s)")   # load the fonts and glyphs before the job arrives
        fig.canvas.draw()
        plt.close(fig)
    # matplotlib's objects live until the process ends: out of the collector's way (a full
    # collection walks them all; measured below), for the drawing and for the exit
    gc.freeze()
    job = pickle.load(sys.stdin.buffer)
    out, tr, phases, image_alt, ml_counts, only = job
    paths = plots.write_descent_figures(out, tr, phases, image_alt, ml_counts, only=only)
    sys.stdout.write("\n".join(p.name for p in paths) + "\n")
    sys.stdout.flush()
    # the parent waits for this process to end (communicate()), and the interpreter's last
    # collection over everything the figures left took ~0.1 s of it: the files are written
    # (atomically, closed), so nothing is left for it to collect that matters
    gc.freeze()


@contextlib.contextmanager
def _turn():
    """Hold an advisory lock on this module's file (``flock``: the kernel drops it if the
    process dies): the workers' imports take turns. ~0.7 CPU-s each, they are ready seconds
    before a landing ends either way. Without ``fcntl`` (not POSIX) or the file: no turns."""
    try:
        import fcntl

        fh = open(__file__, "rb")
    except (ImportError, OSError):
        yield
        return
    with fh:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        except OSError:
            pass
        yield   # closing the file releases the lock


class FigureWorkers:
    """Two figure processes, started now (see the module docstring). Use :meth:`write` once,
    or :meth:`close` to stop them unused (also on errors: they never outlive the landing)."""

    def __init__(self):
        root = str(Path(__file__).resolve().parent.parent)   # the workers import this very package
        env = dict(os.environ)
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        env["MPLBACKEND"] = "Agg"
        self._procs = []
        self._job = None
        try:
            for _ in _SHARES:
                self._procs.append(subprocess.Popen(
                    [sys.executable, "-c", "from studies.figure_workers import _serve; _serve()"],
                    stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env))
        except OSError:
            self.close()  # no processes: write() draws in-process

    def write(self, out, tr: dict, phases, image_alt, ml_counts) -> list[Path]:
        """The figures of :func:`studies.plots.write_descent_figures`, in its order: :meth:`send`
        then :meth:`collect`."""
        self.send(out, tr, phases, image_alt, ml_counts)
        return self.collect()

    def send(self, out, tr: dict, phases, image_alt, ml_counts) -> None:
        """Hand the workers their figures and return at once: the caller writes its other files
        while they draw (:meth:`collect` waits for them)."""
        from studies.plots import figure_names

        out = Path(out)
        names = figure_names(tr, ml_counts)
        jobs = []
        for proc, share in zip(self._procs, _SHARES):
            only = sorted(share & set(names))
            try:
                # (communicate() in collect() closes stdin; the worker reads one pickle, not to EOF)
                proc.stdin.write(pickle.dumps((str(out), tr, phases, image_alt, ml_counts, only)))
                proc.stdin.flush()
            except OSError:
                pass   # it died early: communicate() tells why, its share is drawn here
            jobs.append((proc, only))
        self._job = (out, tr, phases, image_alt, ml_counts, names, jobs)

    def collect(self) -> list[Path]:
        """Wait for the figures of :meth:`send`; a worker's that failed are drawn here. Their paths,
        in :func:`studies.plots.write_descent_figures`' order."""
        out, tr, phases, image_alt, ml_counts, names, jobs = self._job
        self._job = None
        left = set(names)
        for proc, only in jobs:
            stdout, stderr = proc.communicate()
            done = set(stdout.decode(errors="replace").split()) if proc.returncode == 0 else set()
            if proc.returncode != 0 or not set(only) <= done:
                why = stderr.decode(errors="replace").strip().splitlines()
                print(f"visinav: figure worker failed ({why[-1] if why else f'exit {proc.returncode}'}); "
                      f"drawing its figures here", file=sys.stderr)
            left -= done & set(only)
        self._procs = []
        if left:
            from studies.plots import write_descent_figures

            write_descent_figures(out, tr, phases, image_alt, ml_counts, only=left)
        return [out / n for n in names]

    def close(self) -> None:
        for proc in self._procs:
            if proc.poll() is None:
                proc.kill()
            proc.wait()
            for f in (proc.stdin, proc.stdout, proc.stderr):
                if f is not None and not f.closed:
                    f.close()
        self._procs = []
