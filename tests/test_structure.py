"""The import rules of docs/architecture.md, checked on the source (every module's AST).

1. Layers: a package imports only the packages below it (``LAYERS``).
2. No module imports a private name (``_x``) of another module, nor uses one through a module it
   imported (``mod._x``); a private *module* (``pkg/_tools.py``) serves its own package only.
3. A float reference (``frontend/*_ref.py``) imports from ``hdl_models`` only the stage contracts
   (``hdl_models.contracts``): its numbers come from its own float code.
4. Library code never imports the command layer (``studies/commands/``); ``studies/cli.py`` does.

Function-local imports count as much as those at the top of a file.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("fixedpoint", "sim", "estimator", "hdl_models", "vectors", "frontend", "studies")
SCANNED = PACKAGES + ("tests", "benchmarks")

#: What each package may import of the others (docs/architecture.md, "Layers"); tests/ and
#: benchmarks/ may import any of them.
LAYERS = {
    "fixedpoint": set(),
    "sim": {"fixedpoint"},
    "estimator": {"fixedpoint", "sim"},
    "hdl_models": {"fixedpoint"},
    "vectors": {"fixedpoint", "hdl_models"},
    "frontend": {"fixedpoint", "sim", "estimator", "hdl_models", "vectors"},
    "studies": {"fixedpoint", "sim", "estimator", "hdl_models", "vectors", "frontend"},
}

#: A stage that lives in one folder (``hdl_models/stages/<name>/``, docs/architecture.md) keeps each
#: role in its own file, and each file is of its role's layer; every other file of the folder is
#: ``hdl_models``. The float reference (``reference.py``) is checked as the float references are.
ROLE_LAYERS = {"reference": "frontend", "stats": "frontend", "bench": "frontend", "vectors": "vectors"}


def layer_of(module: str) -> str:
    """The layer of a dotted module name: its top package, or its role's in a stage folder."""
    parts = module.split(".")
    if len(parts) >= 4 and parts[:2] == ["hdl_models", "stages"] and parts[3] in ROLE_LAYERS:
        return ROLE_LAYERS[parts[3]]
    return parts[0]


#: PENDING: modules whose private names (imported by them, or from them) are still allowed.
#: Empty: nothing may be added here.
PENDING = ()


def _modules():
    for top in SCANNED:
        for path in sorted((ROOT / top).rglob("*.py")):
            rel = path.relative_to(ROOT)
            parts = list(rel.with_suffix("").parts)
            is_pkg = parts[-1] == "__init__"
            if is_pkg:
                parts = parts[:-1]
            yield path, ".".join(parts), is_pkg


def _is_module(dotted: str) -> bool:
    p = ROOT.joinpath(*dotted.split("."))
    return p.with_suffix(".py").is_file() or (p / "__init__.py").is_file()


def _private(part: str) -> bool:
    return part.startswith("_") and not (part.startswith("__") and part.endswith("__"))


def _pending(module: str) -> bool:
    return any(module == p or module.startswith(p + ".") for p in PENDING)


def imports(tree: ast.AST, module: str, is_pkg: bool):
    """(line, imported dotted name) of every import in ``tree``: ``a.b`` for ``import a.b`` and
    ``a.b.c`` for ``from a.b import c`` (relative imports resolved against ``module``)."""
    package = module.split(".") if is_pkg else module.split(".")[:-1]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name
        elif isinstance(node, ast.ImportFrom):
            base = package[:len(package) - node.level + 1] if node.level else []
            target = ".".join(base + ([node.module] if node.module else []))
            for a in node.names:
                if a.name != "*":
                    yield node.lineno, f"{target}.{a.name}"


def private_uses(tree: ast.AST, module: str, is_pkg: bool) -> list[tuple[int, str]]:
    """Private names of other modules that ``module`` imports or reads (``mod._x``)."""
    out = []
    bound = {}  # local name -> dotted name of one of our modules
    for line, name in imports(tree, module, is_pkg):
        parts = name.split(".")
        if parts[0] not in SCANNED:
            continue
        for i, part in enumerate(parts):
            if not _private(part):
                continue
            owner = ".".join(parts[:i])  # the module (or package) that holds the private name
            if i < len(parts) - 1 or _is_module(name):  # a private module: its own package may use it
                if module == owner or module.startswith(owner + "."):
                    continue
            if not (_pending(module) or _pending(owner)):
                out.append((line, name))
            break
    for node in ast.walk(tree):  # names an import binds to one of our modules
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            pairs = list(imports(ast.Module(body=[node], type_ignores=[]), module, is_pkg))
            for a, (_, name) in zip(node.names, pairs):
                local = a.asname or (a.name.split(".")[0] if isinstance(node, ast.Import) else a.name)
                target = name if isinstance(node, ast.ImportFrom) or a.asname else local
                if target.split(".")[0] in SCANNED and _is_module(target):
                    bound[local] = target
    for node in ast.walk(tree):
        if not (isinstance(node, ast.Attribute) and _private(node.attr)):
            continue
        chain, v = [], node.value  # mod.sub._x: the dotted name the attribute is read from
        while isinstance(v, ast.Attribute):
            chain.insert(0, v.attr)
            v = v.value
        if not (isinstance(v, ast.Name) and v.id in bound):
            continue
        owner = ".".join([bound[v.id]] + chain)
        if _is_module(owner) and owner != module and not (_pending(module) or _pending(owner)):
            out.append((node.lineno, f"{owner}.{node.attr}"))
    return out


def _parse(path: Path) -> ast.AST:
    return ast.parse(path.read_text(encoding="utf-8"), str(path))


def test_no_module_uses_a_private_name_of_another():
    bad = []
    for path, module, is_pkg in _modules():
        for line, name in private_uses(_parse(path), module, is_pkg):
            bad.append(f"{path.relative_to(ROOT)}:{line}: {name}")
    assert not bad, ("private names used across modules (make the name public where it is shared "
                     "API, or move it):\n" + "\n".join(bad))


def test_imports_point_down_the_layers():
    bad = []
    for path, module, is_pkg in _modules():
        top = layer_of(module)
        if top not in LAYERS:
            continue
        for line, name in imports(_parse(path), module, is_pkg):
            other = layer_of(name)
            if other in LAYERS and other != top and other not in LAYERS[top]:
                bad.append(f"{path.relative_to(ROOT)}:{line}: {top} imports {name}")
    assert not bad, "imports against the layers of docs/architecture.md:\n" + "\n".join(bad)


def _reference_modules():
    """Every float reference: ``frontend/*_ref.py`` and each one the stage registry names."""
    from hdl_models import stages

    refs = {f"frontend.{p.stem}": p for p in (ROOT / "frontend").glob("*_ref.py")}
    for spec in stages.specs():
        if spec.reference:
            p = ROOT.joinpath(*spec.reference.split("."))
            refs[spec.reference] = p.with_suffix(".py") if p.with_suffix(".py").is_file() else p / "__init__.py"
    return sorted(refs.items())


def _contract_import(module: str, name: str) -> bool:
    """A float reference may import the stage contracts, and in a stage folder its own ``contract``."""
    if name.startswith("hdl_models.contracts."):
        return True
    folder = module.rsplit(".", 1)[0]
    return module.startswith("hdl_models.stages.") and name.startswith(folder + ".contract")


def test_nothing_imports_the_command_layer():
    """``studies/commands/*`` only parse, validate, call library code and print: library code
    never imports them back; only the entry point (``studies/cli.py``) finds them."""
    bad = []
    for path, module, is_pkg in _modules():
        if module.split(".")[0] not in PACKAGES or module == "studies.cli" or module.startswith("studies.commands"):
            continue
        for line, name in imports(_parse(path), module, is_pkg):
            if name == "studies.commands" or name.startswith("studies.commands."):
                bad.append(f"{path.relative_to(ROOT)}:{line}: {name}")
    assert not bad, "imports of the command layer (move what they use into a library module):\n" + "\n".join(bad)


def test_float_references_import_only_the_stage_contracts():
    refs = _reference_modules()
    assert len(refs) >= 4  # fft, fft_match, warp, ncc
    bad = []
    for module, path in refs:
        for line, name in imports(_parse(path), module, False):
            if name.split(".")[0] == "hdl_models" and not _contract_import(module, name):
                bad.append(f"{path.relative_to(ROOT)}:{line}: {name}")
    assert not bad, ("a float reference imports from hdl_models more than the stage contracts "
                     "(hdl_models.contracts):\n" + "\n".join(bad))


@pytest.mark.parametrize("module,layer", [
    ("hdl_models.stages.harris.model", "hdl_models"), ("hdl_models.stages.harris.reference", "frontend"),
    ("hdl_models.stages.harris.vectors", "vectors"), ("hdl_models.stages.harris.stats", "frontend"),
    ("hdl_models.stages.ncc", "hdl_models"), ("frontend.ncc_ref", "frontend"),
])
def test_a_stage_folder_file_is_of_its_role_layer(module, layer):
    assert layer_of(module) == layer


@pytest.mark.parametrize("source,module,found", [
    ("from hdl_models.fft import _tables", "vectors.x", ["hdl_models.fft._tables"]),
    ("def f():\n    from .kernels import (a,\n        _b)\n", "sim.surface", ["sim.kernels._b"]),
    ("from . import fft_kernels as K\nK._mag(1)", "hdl_models.fft_match", ["hdl_models.fft_kernels._mag"]),
    ("import studies.plots\nstudies.plots._plt()", "studies.x", ["studies.plots._plt"]),
    ("from tests._tools import require_tool", "tests.test_rtl", []),  # a private module, its own package
    ("from estimator.blas import single_threaded_blas", "benchmarks.bench_estimator", []),
    ("from .propagation import _cov_kernel", "estimator.ekf", ["estimator.propagation._cov_kernel"]),
    ("from __future__ import annotations\nfrom fixedpoint import Format", "sim.x", []),
])
def test_the_private_name_check_itself(source, module, found):
    assert [name for _, name in private_uses(ast.parse(source), module, False)] == found
