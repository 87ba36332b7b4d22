"""One landing's files and the one task function that flies a landing and keeps its files.

The engine is :func:`studies.descend.run_descent` (no files). Here:

- :func:`write_descent`: fly one landing and write results.json, trajectory.csv, images.csv, the
  figures and, with an image front end, frontend_images.csv and frontend_errors.npz
  (:func:`write_frontend_files`);
- :func:`write_descent_dir`: the same for one landing of ``visinav descend``, put in place whole;
- :func:`landing_task`: the task function of every run that lands and keeps its files (the
  Monte Carlo of ``visinav descend`` and the study's closed loop): a task dict in, its directory
  (:func:`studies.montecarlo.task_dir`) filled, its record out;
- :func:`calibrate_with_runs` and :func:`write_characterization`: a noise model from the
  front-end files of finished runs;
- :func:`load_descend_config`, :func:`pipeline_config`, :func:`make_image_frontend` and
  :func:`descend_identity`: the settings and the front end of a landing, and what defines one.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fixedpoint.settings import from_dict, load_toml

from .descend import TRAJECTORY_COLUMNS, DescendConfig, run_descent
from .io import write_bytes_atomic, write_csv_atomic, write_json_atomic
from .montecarlo import task_dir

IMAGE_COLUMNS = ["t", "alt", "ml_measured", "ml_used", "ml_rejected", "ml_outliers", "of_ended", "of_used",
                 "of_rejected"]

#: Columns of ``frontend_images.csv`` first (any other per-image statistic follows, sorted).
FRONTEND_COLUMNS = ["t", "alt", "phase", "fe_seconds", "render_seconds", "ml_map", "ml_level", "ml_scale",
                    "ml_sigma3_px", "ml_search_px", "ml_window_px", "ml_corners", "ml_matched", "ml_accepted",
                    "ml_sigma_px", "ml_err_std", "ml_err_rms", "ml_err_max", "ml_outliers", "of_tracked",
                    "of_started", "of_ended", "of_live", "of_sigma_px", "of_err_std", "of_err_rms", "of_err_max"]

IMAGE_FRONTENDS = ("float", "fixed")


# -- settings and the front end --------------------------------------------------------------------
def load_descend_config(path_or_dict) -> DescendConfig:
    """A :class:`DescendConfig` from a TOML file (table ``[descend]`` or the top level) or dict."""
    if path_or_dict is None:
        return DescendConfig()
    data = load_toml(path_or_dict) if not isinstance(path_or_dict, dict) else path_or_dict
    data = data.get("descend", data)
    return from_dict(DescendConfig, data, "descend")


def pipeline_config(path_or_dict=None, noise_model=None):
    """The image pipeline's settings (:func:`frontend.pipeline.load_pipeline_config`) with the
    measured noise model ``noise_model`` (a file; its absolute path is kept) applied."""
    import dataclasses

    from frontend.pipeline import load_pipeline_config

    pc = load_pipeline_config(path_or_dict)
    if noise_model:
        pc = dataclasses.replace(pc, noise=dataclasses.replace(pc.noise, noise_model=str(Path(noise_model).resolve())))
    return pc


def make_image_frontend(frontend: str, design=None, config=None):
    """The image front end ``frontend`` (``float`` or ``fixed``) of a hardware design (a file or a
    :class:`~hdl_models.config.FrontendConfig`, for ``fixed``) and pipeline settings."""
    from frontend.pipeline import make_frontend

    return make_frontend(frontend, design=design, config=config)


def task_frontend(task: dict):
    """(front-end name, image front end or None) of a landing task: a study design (``spec``:
    its front end and stages) or ``frontend`` with, for an image front end, ``design`` and
    ``pipeline``."""
    if "spec" in task:
        from .study_config import design_spec

        spec = design_spec(task["spec"])
        design = spec.build() if spec.frontend == "fixed" else None
        return spec.frontend, make_image_frontend(spec.frontend, design=design, config={"stages": dict(spec.stages)})
    name = task["frontend"]
    if name not in IMAGE_FRONTENDS:
        return name, None
    return name, make_image_frontend(name, design=task.get("design"), config=task.get("pipeline"))


def descend_identity(scenario, frontend: str, cfg: DescendConfig, *, noise_model=None, design=None,
                     pipeline=None) -> dict:
    """Everything but the seed that defines one run of ``descend``: scenario, front end, the
    descend settings as used, and for every file a run reads its absolute path and sha256 (the
    content, not the name, is what the run depends on)."""
    from fixedpoint.settings import to_dict

    from .runner import file_digest

    def f(path):
        return None if not path else {"path": str(Path(path).resolve()), "sha256": file_digest(path)}

    ident = {"scenario": f(scenario) if str(scenario).endswith(".toml") else scenario, "frontend": frontend,
             "config": to_dict(cfg), "noise_model": f(noise_model),
             "oracle_noise_model": f(cfg.oracle.noise_model) if frontend == "oracle" else None}
    if frontend in IMAGE_FRONTENDS:
        pc = pipeline_config(pipeline, noise_model)
        ident.update(design=f(design), pipeline=to_dict(pc), pipeline_file=f(pipeline),
                     pipeline_noise_model=f(pc.noise.noise_model))
    return ident


# -- one landing's files ----------------------------------------------------------------------------
def write_descent(out, scenario="paper", frontend="oracle", seed=0, config=None, figures=True,
                  image_frontend=None, progress=None, figure_workers: bool = False,
                  scenario_overrides=None) -> dict:
    """Run one descent and write its files into ``out``; returns the results dict.

    With an image front end, its files too (:func:`write_frontend_files`).
    ``figure_workers``: draw the figures in two processes started now, which import matplotlib
    while the landing flies (:mod:`studies.figure_workers`; the same files): for a single
    landing from the command line, not for runs that already fill the cores.
    ``scenario_overrides`` go to :func:`sim.load_world`."""
    out = Path(out)
    cfg = config if isinstance(config, DescendConfig) else load_descend_config(config)
    workers = None
    if figures and figure_workers:
        from .figure_workers import FigureWorkers

        workers = FigureWorkers()
    try:
        run = run_descent(scenario, frontend, seed, cfg, image_frontend=image_frontend, progress=progress,
                          scenario_overrides=scenario_overrides)
        res = run["results"]
        imgs = run["images"]
        if figures:
            tr = {c: run["trajectory"][:, i] for i, c in enumerate(TRAJECTORY_COLUMNS)}
            ml = [(i["alt"], i["ml_used"]) for i in imgs if i["ml_measured"] or i["ml_used"]]
            if workers is not None:   # they draw while the tables below are written
                workers.send(out, tr, res["phases"], [a for a, _ in ml], [n for _, n in ml])
        write_csv_atomic(out / "trajectory.csv", TRAJECTORY_COLUMNS, run["trajectory"])
        if imgs:
            write_csv_atomic(out / "images.csv", IMAGE_COLUMNS, np.array([[i[c] for c in IMAGE_COLUMNS] for i in imgs]))
        if figures:
            if workers is not None:
                paths = workers.collect()
            else:
                from .plots import write_descent_figures  # matplotlib only when figures are written

                paths = write_descent_figures(out, tr, res["phases"], [a for a, _ in ml], [n for _, n in ml])
            res["figures"] = [p.name for p in paths]
    finally:
        if workers is not None:
            workers.close()
    write_json_atomic(out / "results.json", res)
    if image_frontend is not None:
        write_frontend_files(out, image_frontend)
    return res


def write_descent_dir(out, scenario, frontend, seed, config=None, *, image_frontend=None, progress=None) -> dict:
    """One landing of ``visinav descend`` into the directory ``out``, assembled aside and put in
    place whole at the end (:func:`studies.io.staged_dir`): a signal or an error never leaves one
    seed's trajectory beside another's results, nor a hidden directory. The figures are drawn by
    :mod:`studies.figure_workers` while it flies. Returns the results dict."""
    from .io import staged_dir

    with staged_dir(out, "descend") as tmp:
        return write_descent(tmp, scenario, frontend, seed, config, image_frontend=image_frontend,
                             progress=progress, figure_workers=True)


def write_frontend_files(out, fe) -> list:
    """``frontend_images.csv`` (one row per image: counts, rejections by reason, errors against the
    truth, times) and ``frontend_errors.npz`` (the raw error rows :mod:`frontend.characterize`
    reads) of an image front end after a run."""
    import csv
    import io
    import math

    out = Path(out)
    rows = list(fe.image_stats)
    keys = [c for c in FRONTEND_COLUMNS if any(c in r for r in rows)]
    keys += sorted({k for r in rows for k in r} - set(keys))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(keys)
    for r in rows:
        vals = []
        for k in keys:
            v = r.get(k, "")
            if isinstance(v, float):
                v = "" if not math.isfinite(v) else f"{v:.9g}"
            vals.append(v)
        w.writerow(vals)
    paths = [write_bytes_atomic(out / "frontend_images.csv", buf.getvalue().encode())]
    tab = fe.error_table()
    b = io.BytesIO()
    np.savez_compressed(b, ml=tab["ml"], of=tab["of"])
    paths.append(write_bytes_atomic(out / "frontend_errors.npz", b.getvalue()))
    return paths


def landing_task(task: dict) -> dict:
    """One landing of a task dict, its files in the task's directory (module level: picklable for
    the process pool and Dask): the task function of every run that lands and keeps its files.

    Keys: ``scenario``, ``seed``, the front end (``frontend``, with ``design`` and ``pipeline``
    for an image front end, or a study design ``spec``; :func:`task_frontend`), and optionally
    ``config`` (the :class:`DescendConfig` as a dict; the oracle's noise model is its
    ``oracle.noise_model``), ``overrides`` (scenario overrides), ``figures`` (default False) and
    where the files go (``dir`` under ``root``, or ``out``). Returns ``{"results": results dict,
    "trajectory": trajectory.csv relative to the output directory}``."""
    out, rel = task_dir(task)
    frontend, fe = task_frontend(task)
    r = write_descent(out, task["scenario"], frontend, int(task["seed"]), task.get("config"),
                      figures=task.get("figures", False), image_frontend=fe,
                      scenario_overrides=task.get("overrides"))
    return {"results": r, "trajectory": str(Path(rel) / "trajectory.csv")}


# -- noise models from the runs' files --------------------------------------------------------------
def calibrate_with_runs(model, trajectories):
    """The model with its filter σ calibrated by the NEES of the runs that measured it
    (:func:`frontend.characterize.calibrate_filter_sigma`; ``trajectory.csv`` files, with the
    ``frontend_images.csv`` beside them for the σ each run told its filter)."""
    from frontend.characterize import calibrate_filter_sigma

    from .io import read_csv

    rows, told = [], []
    for f in trajectories:
        t = read_csv(f)
        rows.append(np.column_stack([t["alt"], t["nees_p"], t["nees_v"], t["nees_att"]]))
        img = Path(f).parent / "frontend_images.csv"
        if img.exists():  # the σ the run told the filter, per image (alt estimated by the front end)
            told.extend(_told_rows(img))
    return calibrate_filter_sigma(model, np.vstack(rows), np.array(told).reshape(-1, 2)) if rows else model


def _told_rows(path):
    import csv

    out = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            try:
                out.append((float(r["alt"]), float(r["ml_sigma_px"])))
            except (KeyError, ValueError):
                continue
    return out


def write_characterization(path, error_files, frontend, scenario, seeds, meta_extra=None) -> dict:
    """Write the noise model measured by the runs whose ``frontend_errors.npz`` are
    ``error_files``, calibrated by their NEES (:func:`calibrate_with_runs`), to ``path``.

    Returns ``{"model": the model, "ml_errors": n, "of_errors": n}``."""
    from frontend.characterize import load_error_tables, noise_model_from_errors, write_noise_model

    tab = load_error_tables(error_files)
    meta = {"frontend": frontend, "scenario": str(scenario), "seeds": list(seeds), **(meta_extra or {})}
    model = noise_model_from_errors(tab["ml"], tab["of"], meta=meta,
                                    source=f"{frontend} front end, {scenario}, {len(seeds)} run(s)")
    model = calibrate_with_runs(model, [Path(f).parent / "trajectory.csv" for f in error_files])
    write_noise_model(model, path)
    return {"model": model, "ml_errors": len(tab["ml"]), "of_errors": len(tab["of"])}
