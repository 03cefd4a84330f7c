"""Tests of ``fmu_controller/sources.py`` and of the import structure it exists for.

Oracles: the files on disk in ``fmu_controller/c`` and the import statements of the modules
(read with :mod:`ast`, including imports inside functions, which hide cycles from a plain
``import``).
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

from fmu_controller.build import C_DIR
from fmu_controller.sources import CORE_SOURCES, GENERATED_SOURCES, fmi_wrapper_sources, source_files

ROOT = Path(__file__).resolve().parents[1]


def module_imports(package: str) -> dict[str, set[str]]:
    """Every module of ``package`` (but ``__init__``) -> the modules it imports anywhere in its code."""
    graph: dict[str, set[str]] = {}
    for path in sorted((ROOT / package).glob("*.py")):
        if path.stem == "__init__":
            continue
        name = f"{package}.{path.stem}"
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                deps.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    base = package + ("." + base if base else "")
                deps.add(base)
                deps.update(f"{base}.{a.name}" for a in node.names)
        graph[name] = {d for d in deps if d != name}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """A cycle of the directed graph restricted to its own nodes, or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph[n] & graph.keys()):
            if state.get(m) == 1:
                return stack[stack.index(m):] + [m]
            if m not in state and (c := visit(m)):
                return c
        state[n] = 2
        stack.pop()
        return None

    for n in sorted(graph):
        if n not in state and (c := visit(n)):
            return c
    return None


@pytest.mark.parametrize("package", ["robot_model", "fmu_controller", "plant_exudyn", "cosim"])
def test_no_import_cycle_inside_a_package(package):
    assert find_cycle(module_imports(package)) is None


def test_cycle_finder_can_fail():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_build_and_model_description_depend_one_way():
    g = module_imports("fmu_controller")
    assert "fmu_controller.model_description" in g["fmu_controller.build"]
    assert not any(d.startswith("fmu_controller.build") for d in g["fmu_controller.model_description"])
    assert not any(d.startswith("fmu_controller.") for d in g["fmu_controller.sources"])


@pytest.mark.parametrize("fmi_version", [2, 3])
def test_source_files_exist_and_are_all_compiled(fmi_version):
    names = source_files(fmi_version)
    assert len(names) == len(set(names))
    hand_written = [n for n in names if n not in GENERATED_SOURCES]
    assert all((C_DIR / n).is_file() for n in hand_written), hand_written
    assert set(CORE_SOURCES) | set(fmi_wrapper_sources(fmi_version)) == set(hand_written)
    other = 5 - fmi_version
    assert f"fmi{other}.c" not in names


def test_fmi_wrapper_sources_rejects_other_versions():
    with pytest.raises(ValueError, match="2 or 3"):
        fmi_wrapper_sources(1)
