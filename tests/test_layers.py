"""The imports run one way: applications -> stages -> framework -> algorithms, mesh, files.

Every ``import`` and ``from ... import`` in meshseg's own modules, including
the ones inside functions, is read with :mod:`ast` and checked against the
layer table of the README's "How the code is laid out".
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

#: Layer of every top-level part of the package; a module may import its own layer or lower.
LAYERS = {
    "meshseg.cli": 3,
    "meshseg.cli_options": 3,
    "meshseg.api": 3,
    "meshseg.evaluation": 3,
    "meshseg.batch": 3,
    "meshseg.export": 3,
    "meshseg.render": 3,
    "meshseg.outputs": 3,
    "meshseg.testing": 3,
    "meshseg.viewer": 3,
    "meshseg.blender": 3,
    "meshseg.stages": 2,
    "meshseg.pipeline": 1,
    "meshseg.algorithms": 0,
    "meshseg.mesh": 0,
    "meshseg.io": 0,
    "meshseg.errors": 0,
    "meshseg.lazy": 0,
    "meshseg.labels": 0,
    "meshseg.parallel": 0,
    "meshseg.resources": 0,
    "meshseg.runtime": 0,
}

FOLDERS = {"pipeline": "meshseg.pipeline", "stages": "meshseg.stages", "meshseg": "meshseg"}


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    head = FOLDERS[parts[0]].split(".")
    name = ".".join(head + parts[1:])
    return name.removesuffix(".__init__")


def layer_of(module: str) -> int | None:
    best = None
    for prefix, layer in LAYERS.items():
        if module == prefix or module.startswith(prefix + "."):
            if best is None or len(prefix) > len(best[0]):
                best = (prefix, layer)
    return None if best is None else best[1]


def imported_modules(path: Path, name: str) -> list[str]:
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            found.append(module)
            found += [f"{module}.{alias.name}" for alias in node.names]
    return [m for m in found if m.startswith("meshseg")]


MODULES = sorted(
    p for folder in FOLDERS for p in (ROOT / folder).rglob("*.py") if "__pycache__" not in p.parts
)


def test_every_module_has_a_layer() -> None:
    missing = [module_name(p) for p in MODULES if layer_of(module_name(p)) is None]
    missing = [m for m in missing if m != "meshseg"]  # the package's front door re-exports
    assert not missing, f"modules outside the layer table: {missing}"


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_import_runs_upward(path: Path) -> None:
    name = module_name(path)
    own = layer_of(name)
    if own is None:
        return  # meshseg/__init__.py: the public API, above everything
    upward = [
        m for m in imported_modules(path, name) if (layer_of(m) or 0) > own and m != "meshseg"
    ]
    assert not upward, f"{name} (layer {own}) imports {upward}"


STAGE_MODULES = [p for p in MODULES if module_name(p).startswith("meshseg.stages.")]


@pytest.mark.parametrize("path", STAGE_MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_stage_module_imports_another(path: Path) -> None:
    """Stages share data through the framework (declared fields, the full-mesh memo,
    outputs) and code through the layers below, never through each other's modules."""
    name = module_name(path)
    others = sorted(
        {
            ".".join(m.split(".")[:3])
            for m in imported_modules(path, name)
            if m.startswith("meshseg.stages.") and not m.startswith(name)
        }
    )
    assert not others, f"{name} imports the stage module(s) {others}"
