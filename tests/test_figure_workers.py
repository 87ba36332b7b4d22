"""Figures drawn by the worker processes (studies.figure_workers) are the in-process figures,
byte for byte, and a worker that fails leaves its figures to the parent (all files written)."""

import numpy as np

from studies import figure_workers
from studies.descend import TRAJECTORY_COLUMNS
from studies.plots import figure_names, write_descent_figures


def _inputs():
    t = np.linspace(0.0, 100.0, 400)
    tr = {c: np.sin(t / (7.0 + i)) * (1 + i) for i, c in enumerate(TRAJECTORY_COLUMNS)}
    tr["t"], tr["alt"] = t, np.linspace(1000.0, 0.0, t.size)
    for c in TRAJECTORY_COLUMNS:
        if c.startswith("sig3_"):
            tr[c] = np.abs(tr[c]) + 1.0
    phases = [{"name": "begin_of", "t": 40.0, "altitude": 600.0}]
    return tr, phases, [900.0, 700.0, 500.0], [30, 50, 20]


def test_worker_figures_are_the_in_process_bytes(tmp_path):
    tr, ph, alt, n = _inputs()
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    ref = write_descent_figures(a, tr, ph, alt, n)
    w = figure_workers.FigureWorkers()
    try:
        got = w.write(b, tr, ph, alt, n)
    finally:
        w.close()
    assert [p.name for p in got] == [p.name for p in ref] == figure_names(tr, n) and len(ref) == 5
    for p in ref:
        assert (b / p.name).read_bytes() == p.read_bytes(), p.name


def test_a_failing_worker_is_reported_and_its_figures_drawn_here(tmp_path, monkeypatch, capsys):
    tr, ph, alt, n = _inputs()
    monkeypatch.setattr(figure_workers.sys, "executable", "/bin/false")  # every worker exits at once
    w = figure_workers.FigureWorkers()
    try:
        got = w.write(tmp_path, tr, ph, alt, n)
    finally:
        w.close()
    assert all(p.exists() and p.stat().st_size > 10_000 for p in got) and len(got) == 5
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all("figure worker failed" in e for e in err)
