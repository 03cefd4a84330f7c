"""Every public function and class of the four packages has a docstring (the style rule).

Public: defined at module level in a module of ``robot_model``, ``fmu_controller``,
``plant_exudyn`` or ``cosim`` (sub-packages included), name without a leading underscore
(whether or not it is listed in ``__all__``), and the public methods and properties of such
classes (dunder methods excepted).  Read with :mod:`ast`, so nothing is imported or run.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("robot_model", "fmu_controller", "plant_exudyn", "cosim")
DEFS = (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)


def _public(name: str) -> bool:
    return not name.startswith("_")


def undocumented(source: str, module: str) -> list[str]:
    """Qualified names of the public functions, classes and methods without a docstring."""
    missing = []
    for node in ast.parse(source).body:
        if not isinstance(node, DEFS) or not _public(node.name):
            continue
        if ast.get_docstring(node) is None:
            missing.append(f"{module}.{node.name}")
        if isinstance(node, ast.ClassDef):
            for item in node.body:
                if isinstance(item, DEFS) and _public(item.name) and ast.get_docstring(item) is None:
                    missing.append(f"{module}.{node.name}.{item.name}")
    return missing


def modules() -> list[tuple[str, Path]]:
    """(dotted name, path) of every module of :data:`PACKAGES`."""
    out = []
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            if any(p.startswith("_") and p != "__init__" for p in parts):
                continue  # private modules (and __main__) are not API
            out.append((".".join(p for p in parts if p != "__init__"), path))
    return out




@pytest.mark.parametrize("module,path", modules(), ids=[m for m, _ in modules()])
def test_public_api_has_docstrings(module, path):
    missing = undocumented(path.read_text(), module)
    assert not missing, "public functions, classes or methods without a docstring (numpydoc): " + ", ".join(missing)


def test_the_check_can_fail():
    src = 'def f():\n    pass\n\n\nclass C:\n    """Doc."""\n\n    def m(self):\n        pass\n\n    def _p(self):\n        pass\n'
    assert undocumented(src, "m") == ["m.f", "m.C.m"]
    assert undocumented('def _hidden():\n    pass\n', "m") == []


def test_every_package_is_read():
    names = {m.split(".")[0] for m, _ in modules()}
    assert names == set(PACKAGES)
