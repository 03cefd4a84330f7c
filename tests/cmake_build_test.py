"""The CMake build of the C code (``fmu_controller/c/CMakeLists.txt``) without Python.

* Its source lists are those of ``fmu_controller/build.py``.
* From a freshly generated source directory (``GENERATED_DIR`` with ``fmi2/`` and
  ``fmi3/`` for the two ``fmu_info.h``) it builds the core static library and both FMI
  libraries; each, dropped into the Python-built FMU in place of its binary, gives the
  same doStep outputs bit for bit (the golden sequence of ``golden_dostep_test.py``).
* An FMU's own ``sources/`` folder (which ships the CMakeLists.txt) builds with the
  defaults.
* In the repository (``-S fmu_controller/c -DROBOT_MODEL_C_DIR=robot_model/c``) it builds the
  same FMI 3 library (same doStep outputs); without ``ROBOT_MODEL_C_DIR`` the configure step
  fails naming the option.

Needs ``cmake`` and a C compiler on the PATH (a missing one fails, it does not skip).
"""
from __future__ import annotations

import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from fmu_controller.build import (C_DIR, CMAKE_FILE, CORE_SOURCES, ROBOT_C_DIR, fmi_include_dir, fmi_wrapper_sources,
                                  generate_sources)
from fmu_controller.package import platform_folder
from fmu_helpers import C_SNAPSHOT, built_fmu
from golden_dostep_test import run_case

ROBOT = "two_arm_humanoid"
GENERATED = ("robot_data.c", "robot_data.h", "model_vars.c", "model_vars.h")


def _cmake_list(name: str) -> list[str]:
    text = (C_DIR / CMAKE_FILE).read_text()
    m = re.search(rf"set\({name}\s+([^)]*)\)", text)
    assert m, f"set({name} ...) not found in {CMAKE_FILE}"
    return m.group(1).split()


def test_cmake_source_lists_match_build_py():
    assert tuple(_cmake_list("CORE_SOURCES")) == CORE_SOURCES
    for v in (2, 3):
        assert [*_cmake_list("WRAPPER_SOURCES_COMMON"), f"fmi{v}.c"] == fmi_wrapper_sources(v)


def _cmake_build(src: Path, build: Path, **defs: str) -> Path:
    cmake = shutil.which("cmake")
    assert cmake, "cmake is needed for this test (apt-get install cmake)"
    args = [f"-D{k}={v}" for k, v in defs.items()]
    for cmd in ([cmake, "-S", str(src), "-B", str(build), *args], [cmake, "--build", str(build)]):
        res = subprocess.run(cmd, capture_output=True, text=True)
        assert res.returncode == 0, f"{' '.join(cmd)}:\n{res.stdout}\n{res.stderr}"
    return build


def _swap_binary(fmu: Path, lib: Path, version: int, work: Path) -> str:
    """Extract ``fmu`` into ``work`` and replace its binary by ``lib``; return the dir."""
    d = work / f"x{version}"
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(d)
    ident = read_model_description(str(d)).coSimulation.modelIdentifier
    folder, ext = platform_folder(version)
    target = d / "binaries" / folder / f"{ident}{ext}"
    assert target.is_file() and lib.name == target.name
    shutil.copyfile(lib, target)
    return str(d)


@pytest.fixture(scope="module")
def fresh_build(tmp_path_factory) -> Path:
    """CMake build of the session's C snapshot with a freshly generated GENERATED_DIR."""
    work = tmp_path_factory.mktemp("cmake")
    gen = work / "gen"
    for v in (2, 3):
        tmp = work / f"g{v}"
        generate_sources(ROBOT, tmp, v, c_dir=C_SNAPSHOT)
        (gen / f"fmi{v}").mkdir(parents=True)
        shutil.copyfile(tmp / "fmu_info.h", gen / f"fmi{v}" / "fmu_info.h")
    for f in GENERATED:
        shutil.copyfile(work / "g2" / f, gen / f)
    return _cmake_build(C_SNAPSHOT, work / "build", GENERATED_DIR=str(gen), FMI_HEADERS=str(fmi_include_dir(3)))


@pytest.mark.parametrize("version", [2, 3])
def test_cmake_libraries_give_the_python_build_outputs(fresh_build, version, tmp_path):
    assert (fresh_build / "libfmu_controller_core.a").is_file()
    _, ext = platform_folder(version)
    lib = fresh_build / f"{ROBOT}_fmi{version}{ext}"
    unzipdir = _swap_binary(built_fmu(ROBOT, version), lib, version, tmp_path)
    for case in ("default", "full"):
        assert run_case(ROBOT, version, case, unzipdir) == run_case(ROBOT, version, case)


def test_in_tree_build_takes_the_robot_model_from_robot_model_c(fresh_build, tmp_path):
    # docs/architecture.md: cmake -S fmu_controller/c ... -DROBOT_MODEL_C_DIR=robot_model/c
    gen = fresh_build.parent / "gen"
    build = _cmake_build(C_DIR, tmp_path / "build", GENERATED_DIR=str(gen), ROBOT_MODEL_C_DIR=str(ROBOT_C_DIR),
                         FMI_HEADERS=str(fmi_include_dir(3)), FMI_VERSIONS="3")
    _, ext = platform_folder(3)
    unzipdir = _swap_binary(built_fmu(ROBOT, 3), build / f"{ROBOT}_fmi3{ext}", 3, tmp_path / "swap")
    assert run_case(ROBOT, 3, "default", unzipdir) == run_case(ROBOT, 3, "default")


def test_in_tree_build_without_robot_model_c_dir_names_the_option(fresh_build, tmp_path):
    res = subprocess.run([shutil.which("cmake") or "cmake", "-S", str(C_DIR), "-B", str(tmp_path / "b"),
                          f"-DGENERATED_DIR={fresh_build.parent / 'gen'}"], capture_output=True, text=True)
    assert res.returncode != 0
    assert "ROBOT_MODEL_C_DIR" in res.stderr and "has no mat3.c" in res.stderr


def test_fmu_sources_build_with_the_shipped_cmake_file(tmp_path):
    version = 3
    fmu = built_fmu(ROBOT, version)
    with zipfile.ZipFile(fmu) as zf:
        assert f"sources/{CMAKE_FILE}" in zf.namelist()
        zf.extractall(tmp_path / "fmu")
    build = _cmake_build(tmp_path / "fmu" / "sources", tmp_path / "build", FMI_HEADERS=str(fmi_include_dir(3)))
    _, ext = platform_folder(version)
    lib = build / f"{ROBOT}_fmi{version}{ext}"
    assert not (build / f"{ROBOT}_fmi2{ext}").exists()  # sources/ has the fmu_info.h of FMI 3 only
    unzipdir = _swap_binary(fmu, lib, version, tmp_path / "swap")
    assert run_case(ROBOT, version, "default", unzipdir) == run_case(ROBOT, version, "default")
