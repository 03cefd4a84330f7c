"""FMU-level tests: packaging, validation by fmpy, simulation, FMI 2 vs FMI 3, rebuild from sources, CLI.

fmpy is the master and the oracle for the standard: its validator checks the
modelDescription (schema, ModelStructure, units, names, start values), its simulator and
low-level API run the binaries.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from fmu_controller.build import CFLAGS, fmi_include_dir
from fmu_controller.codegen import value_references
from fmu_controller.model_description import model_description, model_identifier
from fmu_controller.package import build_fmu, fmu_path, platform_folder
from robot_model.urdf import load_robot
from fmu_controller.variables import VARIABLES, resolve_shape
from fmu_helpers import ROBOTS, Driver, built_fmu, inputs_at, start_pose

REPO = Path(__file__).resolve().parents[1]
CASES = [(r, v) for r in ROBOTS for v in (2, 3)]


@pytest.mark.parametrize("robot,version", CASES)
def test_fmpy_validation_reports_no_problem(robot, version):
    assert validate_fmu(str(built_fmu(robot, version))) == []


@pytest.mark.parametrize("robot,version", CASES)
def test_archive_layout(robot, version):
    ident = model_identifier(robot, version)
    folder, ext = platform_folder(version)
    with zipfile.ZipFile(built_fmu(robot, version)) as zf:
        names = set(zf.namelist())
        md = zf.read("modelDescription.xml").decode()
    assert f"binaries/{folder}/{ident}{ext}" in names
    for f in ("model.c", "law.c", "rbd.c", "linalg.c", "robot_data.c", "model_vars.c", f"fmi{version}.c",
              "model.h", "model_vars.h", "robot_data.h", "fmu_info.h"):
        assert f"sources/{f}" in names
    other = 3 if version == 2 else 2
    assert f"sources/fmi{other}.c" not in names
    assert ("sources/buildDescription.xml" in names) == (version == 3)
    assert not any(n.endswith(("fmi2Functions.h", "fmi3Functions.h")) for n in names)  # headers come from the standard
    # the token in the archive is the one the generator derives from the description
    _, token = model_description(robot, version)
    assert token in md and re.fullmatch(r"\{[0-9a-f]{8}-([0-9a-f]{4}-){3}[0-9a-f]{12}\}", token)


@pytest.mark.parametrize("robot", ROBOTS)
def test_fmi2_scalar_names_and_value_references(robot):
    """Structured names, row-major 2-D arrays, consecutive VRs, outputs/initial unknowns complete."""
    md = read_model_description(str(built_fmu(robot, 2)))
    model = load_robot(robot)
    vrs = value_references(model)
    by_name = {v.name: v for v in md.modelVariables}
    assert md.variableNamingConvention == "structured"
    assert len(md.modelVariables) == sum(int(np.prod(resolve_shape(v, model))) for v in VARIABLES)
    assert by_name["Mo[2,3]"].valueReference == vrs["Mo"] + 1 * 6 + 2
    assert by_name["q[1]"].valueReference == vrs["q"] and by_name["q[1]"].causality == "input"
    assert by_name[f"tau[{model.nq}]"].valueReference == vrs["tau"] + model.nq - 1
    assert by_name["task"].start == "2" or int(by_name["task"].start) == 2
    outputs = {v.name for v in md.modelVariables if v.causality == "output"}
    assert {u.variable.name for u in md.outputs} == outputs
    assert {u.variable.name for u in md.initialUnknowns} == outputs
    cs = md.coSimulation
    assert cs.canHandleVariableCommunicationStepSize and cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    assert cs.providesDirectionalDerivative  # fmu_derivative.c
    root = ET.fromstring(zipfile.ZipFile(built_fmu(robot, 2)).read("modelDescription.xml"))
    assert [c.get("name") for c in root.find("LogCategories")] == \
        ["logStatusError", "logStatusWarning", "logEvents", "logAll"]


@pytest.mark.parametrize("robot", ROBOTS)
def test_fmi3_arrays_and_time(robot):
    md = read_model_description(str(built_fmu(robot, 3)))
    model = load_robot(robot)
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["time"].valueReference == 0 and by_name["time"].causality == "independent"
    assert [int(d.start) for d in by_name["Mo"].dimensions] == [6, 6]
    assert [int(d.start) for d in by_name["q"].dimensions] == [model.nq]
    assert by_name["task"].dimensions == []
    assert len(by_name["Mo"].start.split()) == 36
    vrs = value_references(model)
    assert all(by_name[v.name].valueReference == vrs[v.name] for v in VARIABLES)


@pytest.mark.parametrize("robot,version", CASES)
def test_simulate_fmu_runs(robot, version):
    nq = load_robot(robot).nq
    q0 = start_pose(robot, nq)
    if version == 2:
        start = {f"q[{i + 1}]": float(x) for i, x in enumerate(q0)}
        out = ["tau[1]", "jhat_rank"]
    else:
        start = {"q": list(q0)}
        out = ["tau", "jhat_rank"]
    res = simulate_fmu(str(built_fmu(robot, version)), stop_time=0.005, output=out, start_values=start)
    assert len(res) == 11
    tau = res["tau[1]"] if version == 2 else res["tau"]
    assert np.all(np.isfinite(tau)) and np.any(tau != 0.0)
    assert np.all(res["jhat_rank"] > 0)


@pytest.mark.parametrize("robot", ROBOTS)
def test_fmi2_and_fmi3_give_identical_outputs(robot):
    model = load_robot(robot)
    q0 = start_pose(robot, model.nq)
    drivers = [Driver(robot, 2), Driver(robot, 3)]
    params = {"kI": 0.05, "Kj": np.linspace(0.0, 50.0, model.nq), "f_int_ref": np.full(drivers[0].size("f_int_ref"), 20.0)}
    for d in drivers:
        d.init({"q": q0, **params})
    try:
        for k in range(40):
            h = 0.0005 if k % 3 else 0.00025  # variable communication step size
            for d in drivers:
                for n, x in inputs_at(k, model.nq, model.nx, q0).items():
                    d.set(n, x)
                d.step(h)
            o2, o3 = drivers[0].outputs(), drivers[1].outputs()
            assert o2.keys() == o3.keys()
            for n in o2:
                np.testing.assert_allclose(o2[n], o3[n], rtol=0, atol=1e-12, err_msg=f"{n} at step {k}")
        assert np.any(o2["tau"] != 0.0)
    finally:
        for d in drivers:
            d.free()


def _compile_from_sources(fmu: Path, version: int, work: Path) -> Path:
    """Unzip ``fmu``, rebuild its binary from sources/ with the FMI headers, return the unzip dir."""
    d = work / f"rebuild{version}"
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(d)
    md = read_model_description(str(d))
    ident = md.coSimulation.modelIdentifier
    src = d / "sources"
    if version == 2:
        root = ET.parse(d / "modelDescription.xml").getroot()
        files = [e.get("name") for e in root.find("CoSimulation").find("SourceFiles")]
    else:
        bd = ET.parse(src / "buildDescription.xml").getroot()
        files = [e.get("name") for e in bd.iter("SourceFile")]
        assert [e.get("name") for e in bd.iter("IncludeDirectory")] == ["."]
    assert sorted(files) == sorted(p.name for p in src.glob("*.c"))
    folder, ext = platform_folder(version)
    lib = d / "binaries" / folder / f"{ident}{ext}"
    lib.unlink()
    cc = os.environ.get("CC") or shutil.which("cc") or "gcc"
    cmd = [cc, *CFLAGS, "-shared", "-I", str(src), "-I", str(fmi_include_dir(version)), "-o", str(lib),
           *[str(src / f) for f in files], "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    return d


@pytest.mark.parametrize("version", [2, 3])
def test_sources_rebuild_on_their_own(version, tmp_path):
    robot = ROBOTS[0]
    model = load_robot(robot)
    q0 = start_pose(robot, model.nq)
    rebuilt = _compile_from_sources(built_fmu(robot, version), version, tmp_path)
    results = []
    for unzipdir in (str(rebuilt), None):
        d = Driver(robot, version, unzipdir=unzipdir)
        d.init({"q": q0})
        for n, x in inputs_at(1, model.nq, model.nx, q0).items():
            d.set(n, x)
        d.step(0.0005)
        results.append(d.get("tau"))
        d.free()
    assert np.all(np.isfinite(results[0])) and np.any(results[0] != 0)
    np.testing.assert_allclose(results[0], results[1], rtol=0, atol=1e-12)


def test_cli_builds_fmus_and_reports_bad_robot(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    robot = ROBOTS[0]
    res = subprocess.run([sys.executable, "-m", "fmu_controller", "build", "--out", str(tmp_path), "--robot", robot,
                          "--fmi", "3"], capture_output=True, text=True, env=env, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    paths = res.stdout.split()
    assert paths == [str(tmp_path / f"{robot}_fmi3.fmu")]
    assert all(Path(p).is_file() for p in paths)
    bad = subprocess.run([sys.executable, "-m", "fmu_controller", "build", "--out", str(tmp_path), "--robot", "no_such_robot"],
                         capture_output=True, text=True, env=env, cwd=tmp_path)
    assert bad.returncode == 2 and "no_such_robot" in bad.stderr and bad.stdout == ""
    missing = subprocess.run([sys.executable, "-m", "fmu_controller", "build", "--out", str(tmp_path), "--robot",
                              str(tmp_path / "missing.urdf")], capture_output=True, text=True, env=env, cwd=tmp_path)
    assert missing.returncode == 2 and "missing.urdf" in missing.stderr


def test_fmu_path_builds_once_into_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FMU_CONTROLLER_CACHE", str(tmp_path))
    monkeypatch.setattr("fmu_controller.package.FMUS_DIR", tmp_path / "no_prebuilt")
    robot = ROBOTS[0]
    p = fmu_path(robot, 3)
    assert p.is_file() and p.name == f"{robot}_fmi3.fmu" and tmp_path in p.parents
    mtime = p.stat().st_mtime_ns
    assert fmu_path(robot, 3) == p and p.stat().st_mtime_ns == mtime  # cached, not rebuilt
    assert validate_fmu(str(p)) == []
    with pytest.raises(ValueError, match="fmi_version"):
        fmu_path(robot, 4)


def test_fmu_path_prefers_current_prebuilt(tmp_path, monkeypatch):
    robot = ROBOTS[0]
    prebuilt = tmp_path / "fmus"
    prebuilt.mkdir()
    shutil.copy(built_fmu(robot, 2), prebuilt)  # built this session from the current (snapshot) sources
    monkeypatch.setattr("fmu_controller.package.FMUS_DIR", prebuilt)
    monkeypatch.setenv("FMU_CONTROLLER_CACHE", str(tmp_path / "cache"))
    builds = []
    monkeypatch.setattr("fmu_controller.package.build_fmu", lambda *a: builds.append(a) or tmp_path / "new.fmu")
    assert fmu_path(robot, 2) == prebuilt / f"{robot}_fmi2.fmu" and builds == []
    # a stale prebuilt FMU (built from other sources) is not used: a new one is built into the cache
    stale = prebuilt / f"{robot}_fmi2.fmu"
    good = tmp_path / "good.fmu"
    shutil.move(stale, good)
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(stale, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            dst.writestr(item, b"0" * 64 + b"\n" if item.filename == "resources/build_info.txt" else data)
    assert fmu_path(robot, 2) == tmp_path / "new.fmu"
    assert len(builds) == 1 and (tmp_path / "cache") in Path(builds[0][2]).parents


def test_concurrent_builds_of_the_same_fmu(tmp_path):
    """Several processes (e.g. Dask workers) building one FMU at once all get a valid file."""
    from concurrent.futures import ProcessPoolExecutor

    robot = ROBOTS[0]
    with ProcessPoolExecutor(max_workers=2) as ex:
        paths = list(ex.map(build_fmu, [robot] * 2, [2] * 2, [tmp_path] * 2))
    assert len(set(paths)) == 1 and validate_fmu(str(paths[0])) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"{robot}_fmi2.fmu"]


def test_cli_default_builds_every_shipped_robot_for_fmi2_and_fmi3(tmp_path, monkeypatch, capsys):
    import fmu_controller.__main__ as cli

    calls = []
    monkeypatch.setattr(cli, "build_fmu",
                        lambda r, v, out, platforms: calls.append((r, v)) or Path(out) / f"{r}_fmi{v}.fmu")
    assert cli.main(["build", "--out", str(tmp_path)]) == 0
    assert calls == [(r, v) for r in ROBOTS for v in (2, 3)]
    assert capsys.readouterr().out.split() == [str(tmp_path / f"{r}_fmi{v}.fmu") for r, v in calls]


@pytest.mark.skipif(shutil.which("cmake") is None, reason="fmpy's source build needs cmake")
def test_fmpy_builds_fmi3_binary_from_build_description(tmp_path):
    """fmpy's own source-FMU builder (cmake, reads buildDescription.xml) rebuilds a working binary."""
    from fmpy.build import build_platform_binary

    robot = ROBOTS[0]
    d = tmp_path / "fmu"
    with zipfile.ZipFile(built_fmu(robot, 3)) as zf:
        zf.extractall(d)
    folder, ext = platform_folder(3)
    lib = d / "binaries" / folder / f"{model_identifier(robot, 3)}{ext}"
    lib.unlink()
    (tmp_path / "build").mkdir()
    build_platform_binary(str(d), build_dir=str(tmp_path / "build"))
    assert lib.is_file()
    model = load_robot(robot)
    q0 = start_pose(robot, model.nq)
    drv = Driver(robot, 3, unzipdir=str(d))
    drv.init({"q": q0})
    drv.step(0.0005)
    assert np.all(np.isfinite(drv.get("tau"))) and np.any(drv.get("tau") != 0)
    drv.free()


@pytest.mark.parametrize("robot", ["two_arm_humanoid", "three_finger_hand"])
def test_value_reference_table_inverts_the_declared_value_references(robot, tmp_path):
    """The generated direct table of model_var_lookup maps every element's value reference to its
    variable, and nothing else (value reference 0, the FMI 3 time, is no variable)."""
    import re

    from fmu_controller.codegen import value_references, write_model_vars
    from fmu_controller.variables import VARIABLES, resolve_shape
    from robot_model.urdf import load_robot

    model = load_robot(robot)
    write_model_vars(model, tmp_path)
    c = (tmp_path / "model_vars.c").read_text()
    body = re.search(r"entry_of_vr\[VR_COUNT\] = \{([^}]*)\}", c).group(1)
    table = [int(x) for x in body.replace("\n", " ").split(",")]
    vrs = value_references(model)
    expected = {0: 0}
    for j, var in enumerate(VARIABLES):
        size = int(np.prod(resolve_shape(var, model))) if var.shape else 1
        expected.update({vrs[var.name] + k: j + 1 for k in range(size)})
    assert table == [expected[vr] for vr in range(len(expected))]
    count = int(re.search(r"VR_COUNT = (\d+)", (tmp_path / "model_vars.h").read_text()).group(1))
    assert count == len(table)
