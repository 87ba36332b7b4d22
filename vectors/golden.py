"""The committed golden regression sets under ``vectors/golden/``.

Each :class:`GoldenSpec` names a stage, its cases, its seed and the design it runs (the default
design with a few fields overridden). :func:`verify` first checks each committed set against its
own manifest (sha256: a file edited by hand is caught before any comparison), then regenerates it
in a temporary directory and demands byte-identical port files and an identical manifest (but for
the generator's version and commit), naming the stage, port, case and index of the first
difference. :func:`regenerate` rewrites them on purpose::

    visinav vectors golden --regenerate      # or: make golden
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from fixedpoint.settings import from_dict
from hdl_models.config import FrontendConfig, design_to_dict

from .emit import emit_vector_set
from .format import VectorError, read_vector_set

GOLDEN_DIR = Path(__file__).resolve().parent / "golden"


@dataclass(frozen=True)
class GoldenSpec:
    name: str
    stage: str
    cases: int
    seed: int
    overrides: dict = field(default_factory=dict, hash=False)  # {"section": {"field": value}}
    root: Path | None = None  # where the set lives: the adapter's GOLDEN_DIR, else vectors/golden

    @property
    def directory(self) -> Path:
        """Where the committed set is."""
        return (self.root or GOLDEN_DIR) / self.name

    def design(self) -> FrontendConfig:
        d = design_to_dict(FrontendConfig())
        for section, values in self.overrides.items():
            d[section] = {**d[section], **values}
        return from_dict(FrontendConfig, d)


def golden_specs() -> list[GoldenSpec]:
    """Every golden set of the stages present in this installation."""
    import importlib

    from .stages import STAGE_MODULES, available

    specs = []
    for name in available():
        mod = importlib.import_module(STAGE_MODULES[name])
        root = getattr(mod, "GOLDEN_DIR", None)   # a stage folder keeps its sets beside its code
        for g in getattr(mod, "GOLDEN", []):
            specs.append(GoldenSpec(g["name"], name, g["cases"], g["seed"], g.get("overrides", {}),
                                    None if root is None else Path(root)))
    return specs


def _path(spec: GoldenSpec, root: Path | None) -> Path:
    """The set's directory: its stage's (``spec.directory``), or under ``root`` when given."""
    return spec.directory if root is None else Path(root) / spec.name


def _select(names):
    specs = golden_specs()
    if names:
        known = {s.name for s in specs}
        bad = [n for n in names if n not in known]
        if bad:
            raise VectorError(f"unknown golden set(s) {', '.join(bad)} (known: {', '.join(sorted(known))})")
        specs = [s for s in specs if s.name in names]
    return specs


def regenerate(names=None, root: Path | None = None) -> list[Path]:
    """Rewrite the golden sets (all, or those named) from the current models, each in its stage's
    golden directory (``root`` instead, when given)."""
    out = []
    for s in _select(names):
        path, _ = emit_vector_set(s.stage, _path(s, root), cases=s.cases, seed=s.seed, design=s.design())
        out.append(path)
    return out


def _stable_manifest(path: Path) -> dict:
    m = json.loads((path / "manifest.json").read_text())
    m.pop("generator", None)
    return m


def diff_sets(golden: Path, fresh: Path) -> str | None:
    """None if the two sets are identical (but for the generator), else the first difference."""
    g = read_vector_set(golden)
    f = read_vector_set(fresh)
    for name, port in g.ports.items():
        if name not in f.ports:
            return f"port {name} no longer produced"
        a = (golden / port.file).read_bytes()
        b = (fresh / port.file).read_bytes()
        if a != b:
            ga, fa = g.data[name], f.data[name]
            if ga.shape != fa.shape:
                return f"port {name}: shape {list(ga.shape)} -> {list(fa.shape)}"
            import numpy as np

            idx = np.argwhere(ga != fa)[0]
            return (f"port {name} case {int(idx[0])} index {tuple(int(i) for i in idx[1:])}: golden "
                    f"{int(ga[tuple(idx)])}, model now {int(fa[tuple(idx)])}")
    ma, mb = _stable_manifest(golden), _stable_manifest(fresh)
    if ma != mb:
        keys = sorted(k for k in set(ma) | set(mb) if ma.get(k) != mb.get(k))
        return f"manifest differs in {', '.join(keys)}"
    return None


def verify(names=None, root: Path | None = None) -> dict:
    """{set name: None or the first difference}; a missing or hand-edited set raises VectorError.
    Each set is read from its stage's golden directory (``root`` instead, when given)."""
    results = {}
    for s in _select(names):
        path = _path(s, root)
        if not (path / "manifest.json").exists():
            raise VectorError(f"golden set {s.name} missing at {path} (run: visinav vectors golden --regenerate)")
        read_vector_set(path)  # sha256 of every file against its manifest, before comparing
        with tempfile.TemporaryDirectory() as tmp:
            fresh, _ = emit_vector_set(s.stage, Path(tmp) / s.name, cases=s.cases, seed=s.seed, design=s.design())
            d = diff_sets(path, fresh)
        results[s.name] = None if d is None else f"stage {s.stage}: {d}"
    return results
