"""Files of ``visinav descend``: results.json, trajectory.csv, images.csv and the figures."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fixedpoint.settings import from_dict, load_toml

from .descend import TRAJECTORY_COLUMNS, DescendConfig, run_descent
from .io import write_csv_atomic, write_json_atomic

IMAGE_COLUMNS = ["t", "alt", "ml_measured", "ml_used", "ml_rejected", "ml_outliers", "of_ended", "of_used",
                 "of_rejected"]


def load_descend_config(path_or_dict) -> DescendConfig:
    """A :class:`DescendConfig` from a TOML file (table ``[descend]`` or the top level) or dict."""
    if path_or_dict is None:
        return DescendConfig()
    data = load_toml(path_or_dict) if not isinstance(path_or_dict, dict) else path_or_dict
    data = data.get("descend", data)
    return from_dict(DescendConfig, data, "descend")


def write_descent(out, scenario="paper", frontend="oracle", seed=0, config=None, figures=True,
                  image_frontend=None, progress=None, figure_workers: bool = False) -> dict:
    """Run one descent and write its files into ``out``; returns the results dict.

    ``figure_workers``: draw the figures in two processes started now, which import matplotlib
    while the landing flies (:mod:`studies.figure_workers`; the same files): for a single
    landing from the command line, not for runs that already fill the cores."""
    out = Path(out)
    cfg = config if isinstance(config, DescendConfig) else load_descend_config(config)
    workers = None
    if figures and figure_workers:
        from .figure_workers import FigureWorkers

        workers = FigureWorkers()
    try:
        run = run_descent(scenario, frontend, seed, cfg, image_frontend=image_frontend, progress=progress)
        res = run["results"]
        write_csv_atomic(out / "trajectory.csv", TRAJECTORY_COLUMNS, run["trajectory"])
        imgs = run["images"]
        if imgs:
            write_csv_atomic(out / "images.csv", IMAGE_COLUMNS, np.array([[i[c] for c in IMAGE_COLUMNS] for i in imgs]))
        if figures:
            tr = {c: run["trajectory"][:, i] for i, c in enumerate(TRAJECTORY_COLUMNS)}
            ml = [(i["alt"], i["ml_used"]) for i in imgs if i["ml_measured"] or i["ml_used"]]
            if workers is not None:
                paths = workers.write(out, tr, res["phases"], [a for a, _ in ml], [n for _, n in ml])
            else:
                from .plots import write_descent_figures  # matplotlib only when figures are written

                paths = write_descent_figures(out, tr, res["phases"], [a for a, _ in ml], [n for _, n in ml])
            res["figures"] = [p.name for p in paths]
    finally:
        if workers is not None:
            workers.close()
    write_json_atomic(out / "results.json", res)
    return res
