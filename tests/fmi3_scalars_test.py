"""The FMI 3 FMU with scalar variables (``python -m fmu_controller build --fmi3-scalars``).

Oracles: the FMI 2 FMU's own model description (the scalar names, value references,
start values, units and dependency indices the scalar FMI 3 FMU must repeat), fmpy's
validation (schema and model-description checks), the FMI 3 array FMU (same outputs, to
round-off, when fmpy replays a ``cosim run --fmu-io`` recording through both), and the
modelDescription read as plain XML for what OMSimulator 3.0 assumes: every value
reference is the variable's 1-based position, so ``dependencies`` read as positions name
the same variables.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi3 import FMU3Slave
from fmpy.util import read_csv, read_ref_opt_file
from fmpy.validation import validate_fmu

from cosim.master import run_scenario
from fmu_controller.model_description import model_identifier, scalar_names
from fmu_controller.package import build_fmu, fmu_path
from fmu_controller.variables import VARIABLES
from fmu_helpers import C_SNAPSHOT, ROBOTS, _TMP, built_fmu, replay_fmi3
from robot_model.urdf import load_robot

ROOT = Path(__file__).resolve().parents[1]
ROBOT = "two_arm_humanoid"
ATOL = 1e-12
T_END = 0.02  # 160 macro steps of the paper's H = 0.125 ms
_FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}


@lru_cache(maxsize=None)
def scalar_fmu(robot: str) -> Path:
    """The scalar FMI 3 FMU of ``robot``, built once per session from the session's C snapshot."""
    return build_fmu(robot, 3, _TMP / "built_scalars", c_dir=C_SNAPSHOT, scalars=True)


def _variables(fmu: Path) -> list[ET.Element]:
    with zipfile.ZipFile(fmu) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    return list(root.find("ModelVariables")), root


@pytest.mark.parametrize("robot", ROBOTS)
def test_fmpy_validation_reports_no_problem(robot):
    fmu = scalar_fmu(robot)
    assert fmu.name == f"{model_identifier(load_robot(robot), 3)[:-len('_fmi3')]}_scalars_fmi3.fmu"
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu), validate=True)
    assert md.fmiVersion == "3.0" and md.coSimulation.modelIdentifier == fmu.stem
    assert all(not v.dimensions for v in md.modelVariables)


@pytest.mark.parametrize("robot", ROBOTS)
def test_names_and_value_references_are_those_of_fmi2(robot):
    """Every FMI 2 scalar is an FMI 3 scalar of the same name, value reference, causality,
    variability, start and unit; time comes last; value reference = 1-based position."""
    vars3, root3 = _variables(scalar_fmu(robot))
    vars2, root2 = _variables(built_fmu(robot, 2))
    assert [int(v.get("valueReference")) for v in vars3] == list(range(1, len(vars3) + 1))
    assert len(vars3) == len(vars2) + 1
    time = vars3[-1]
    assert (time.tag, time.get("name"), time.get("causality")) == ("Float64", "time", "independent")
    for v3, v2 in zip(vars3, vars2):
        typed = v2[0]  # <Real .../> etc.
        assert v3.get("name") == v2.get("name")
        assert v3.get("valueReference") == v2.get("valueReference")
        for attr in ("causality", "variability", "initial", "description"):
            assert v3.get(attr) == v2.get(attr), (v3.get("name"), attr)
        for attr in ("start", "unit"):
            assert v3.get(attr) == typed.get(attr), (v3.get("name"), attr)
        if v3.tag == "Enumeration":  # the named-value parameters: Int64 API, items as the FMI 2 range
            assert typed.tag == "Integer" and v3.get("declaredType")
        else:
            assert v3.tag == _FMI3_TYPE[typed.tag]
            for attr in ("min", "max"):
                assert v3.get(attr) == typed.get(attr)
        assert not list(v3)  # no <Dimension>
    # dependencies: FMI 2 names variables by 1-based index, the scalar FMI 3 FMU by value
    # reference; both spell the same numbers, and read as positions they are inputs
    out2 = root2.find("ModelStructure/Outputs")
    out3 = root3.find("ModelStructure").findall("Output")
    assert [u.get("index") for u in out2] == [o.get("valueReference") for o in out3]
    assert [u.get("dependencies") for u in out2] == [o.get("dependencies") for o in out3]
    for o in out3:
        assert vars3[int(o.get("valueReference")) - 1].get("causality") == "output"
        for dep in (o.get("dependencies") or "").split():
            assert vars3[int(dep) - 1].get("causality") == "input"
    assert [o.get("valueReference") for o in out3] == \
        [u.get("valueReference") for u in root3.find("ModelStructure").findall("InitialUnknown")]


def test_identifier_file_and_build_hash_differ_from_the_array_fmu(tmp_path, monkeypatch):
    """Both FMI 3 FMUs live side by side, in one directory and in the cache, with their own hashes."""
    a, s = (Path(shutil.copy(f, tmp_path)) for f in (built_fmu(ROBOT, 3), scalar_fmu(ROBOT)))
    assert (a.name, s.name) == (f"{ROBOT}_fmi3.fmu", f"{ROBOT}_scalars_fmi3.fmu")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([a.name, s.name])
    info = {}
    for f in (a, s):
        with zipfile.ZipFile(f) as zf:
            info[f.name] = zf.read("resources/build_info.txt")
            names = zf.namelist()
            assert f"binaries/x86_64-linux/{f.stem}.so" in names
            assert zf.read("sources/fmu_info.h").count(b"FMU_FMI3_SCALARS") == (f is s)
            assert f.stem.encode() in zf.read("documentation/index.html")
    assert info[a.name] != info[s.name]
    monkeypatch.setenv("FMU_CONTROLLER_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr("fmu_controller.package.FMUS_DIR", tmp_path / "no_prebuilt")
    p = fmu_path(ROBOT, 3, scalars=True)
    assert p.name == s.name and (tmp_path / "cache") in p.parents
    assert fmu_path(ROBOT, 3, scalars=True) == p  # cached
    with pytest.raises(ValueError, match="fmi_version must be 3"):
        fmu_path(ROBOT, 2, scalars=True)


def test_cli_builds_the_scalar_fmu(tmp_path):
    r = subprocess.run([sys.executable, "-m", "fmu_controller", "build", "--out", str(tmp_path), "--robot", ROBOT,
                        "--fmi", "3", "--fmi3-scalars", "--platforms", "native"],
                       capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == [str(tmp_path / f"{ROBOT}_scalars_fmi3.fmu")]
    assert validate_fmu(r.stdout.split()[0]) == []
    bad = subprocess.run([sys.executable, "-m", "fmu_controller", "build", "--out", str(tmp_path), "--robot", ROBOT,
                          "--fmi", "2", "--fmi3-scalars"], capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert bad.returncode == 2 and "--fmi3-scalars" in bad.stderr and bad.stdout == ""


def _slave(fmu: Path, name: str):
    md = read_model_description(str(fmu))
    s = FMU3Slave(guid=md.guid, unzipDirectory=extract(str(fmu)), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=name)
    return md, {v.name: v for v in md.modelVariables}, s


def test_time_value_reference_and_scalar_conventions():
    """time is read at its own (last) value reference and cannot be set; value reference 0 is
    no variable; nValues counts scalars; Enumerations take Int64; derivatives per element
    equal the array FMU's."""
    from fmpy.fmi1 import FMICallException

    robot = load_robot(ROBOT)
    md, var, s = _slave(scalar_fmu(ROBOT), "conv")
    t_vr = var["time"].valueReference
    assert t_vr == len(md.modelVariables)
    s.instantiate()
    s.enterInitializationMode(startTime=0.25)
    q = np.linspace(-0.3, 0.4, robot.nq)
    qvr = [var[n].valueReference for n in scalar_names(next(v for v in VARIABLES if v.name == "q"), robot)]
    s.setFloat64(qvr, list(q))
    s.setFloat64([var["f_int_ref[1]"].valueReference], [20.0])
    assert s.getInt64([var["task"].valueReference]) == [2]
    s.setInt64([var["task"].valueReference], [1])
    s.exitInitializationMode()
    s.doStep(currentCommunicationPoint=0.25, communicationStepSize=0.5)
    assert s.getFloat64([t_vr]) == [0.75]
    assert s.getFloat64([qvr[3], t_vr, qvr[0]]) == [q[3], 0.75, q[0]]
    tau_vr = var["tau[1]"].valueReference
    d_scalar = s.getDirectionalDerivative([tau_vr, tau_vr + 1], [qvr[0], qvr[2]], [1.0, 0.5])
    s.freeInstance()
    for bad in ("set_time", "vr0", "nvalues"):
        md, var, s = _slave(scalar_fmu(ROBOT), bad)
        s.instantiate()
        s.enterInitializationMode()
        with pytest.raises(FMICallException):
            if bad == "set_time":
                s.setFloat64([t_vr], [1.0])
            elif bad == "vr0":
                s.getFloat64([0])
            else:
                s.getFloat64(qvr[:2], 3)
        s.freeInstance()
    # the array FMU's derivative of tau[1:2] with respect to q[1], q[3] (seeds 1, 0.5)
    md3, var3, a = _slave(built_fmu(ROBOT, 3), "arrays")
    a.instantiate()
    a.enterInitializationMode(startTime=0.25)
    a.setFloat64([var3["q"].valueReference], list(q))
    a.setFloat64([var3["f_int_ref"].valueReference], [20.0])
    a.setInt64([var3["task"].valueReference], [1])
    a.exitInitializationMode()
    a.doStep(currentCommunicationPoint=0.25, communicationStepSize=0.5)
    seed = np.zeros(robot.nq)
    seed[0], seed[2] = 1.0, 0.5
    d_array = a.getDirectionalDerivative([var3["tau"].valueReference], [var3["q"].valueReference], list(seed),
                                         robot.nq)
    a.freeInstance()
    assert np.any(np.asarray(d_scalar) != 0)
    np.testing.assert_allclose(d_scalar, d_array[:2], rtol=0, atol=1e-12)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A short run of the array FMI 3 FMU with ``--fmu-io`` (the servo integral matters: kI)."""
    d = tmp_path_factory.mktemp("fmu_io_fmi3")
    res = run_scenario("paper-position-only", None, fmi_version=3, t_end=T_END, plots=False, fmu_io=d,
                       fmu=built_fmu(ROBOT, 3), overrides={"controller.kI": 0.5})
    assert res.ok, res.summary["failure"]
    return d, f"{ROBOT}_fmi3"


def _scalar_columns(table: np.ndarray, robot) -> np.ndarray:
    """A recording with FMI 3 array columns as a table of the scalar names (``q`` -> ``q[1]`` ...)."""
    by_name = {v.name: v for v in VARIABLES}
    names, cols = ["time"], [table["time"]]
    for c in table.dtype.names[1:]:
        vals = np.asarray(table[c], dtype=float).reshape(len(table), -1)
        for k, n in enumerate(scalar_names(by_name[c], robot)):
            names.append(n)
            cols.append(vals[:, k])
    return np.rec.fromarrays(cols, names=names)


def test_scalar_fmu_replays_the_array_fmus_recording(recording):
    """fmpy's own simulate_fmu drives the scalar FMU (all inputs scalar Float64) with the
    recording's inputs and parameters; its outputs equal the recorded ones of the array FMU
    and a row-by-row replay of the array FMU, to round-off."""
    d, model = recording
    robot = load_robot(ROBOT)
    by_name = {v.name: v for v in VARIABLES}
    ref = read_csv(d / f"{model}_ref.csv")
    cols = [n for n in ref.dtype.names if n != "time"]
    opt = read_ref_opt_file(str(d / f"{model}_ref.opt"))
    start3 = json.loads((d / f"{model}_start.json").read_text())
    start = {}
    for name, value in start3.items():
        for n, x in zip(scalar_names(by_name[name], robot), np.atleast_1d(value).tolist()):
            start[n] = x
    assert {"task", "kI", "Kj[1]"} <= set(start) and start["kI"] == 0.5
    inp = _scalar_columns(read_csv(d / f"{model}_in.csv"), robot)
    out_names = [n for c in cols for n in scalar_names(by_name[c], robot)]
    res = simulate_fmu(str(scalar_fmu(ROBOT)), start_time=opt["StartTime"], stop_time=opt["StopTime"],
                       step_size=opt["StepSize"], output_interval=opt["StepSize"], input=inp, start_values=start,
                       output=out_names)
    got = res[1:]  # fmpy also samples after initialization (t0), which _ref.csv leaves out
    assert len(got) == len(ref) == int(round(T_END / opt["StepSize"])) + 1 == 161
    np.testing.assert_allclose(got["time"], ref["time"], rtol=0, atol=1e-12)
    arrays = replay_fmi3(d, model, cols)  # row by row: simulate_fmu cannot take its array inputs
    worst = 0.0
    for c in cols:
        scalars = np.column_stack([got[n] for n in scalar_names(by_name[c], robot)])
        recorded = np.asarray(ref[c], dtype=float).reshape(len(ref), -1)
        np.testing.assert_allclose(scalars, recorded, rtol=0, atol=ATOL, err_msg=c)
        np.testing.assert_allclose(scalars, arrays[c], rtol=0, atol=ATOL, err_msg=c)
        worst = max(worst, float(np.max(np.abs(scalars - arrays[c]))))
    print(f"scalar vs array FMI 3 FMU: {len(ref)} steps, {len(out_names)} outputs, max |difference| = {worst:.3e}")
    tau = np.column_stack([got[n] for n in scalar_names(by_name["tau"], robot)])
    assert np.ptp(tau) > 1.0  # not vacuous: the outputs move
    # and the parameters matter: without them the scalar FMU gives other outputs
    bare = simulate_fmu(str(scalar_fmu(ROBOT)), start_time=opt["StartTime"], stop_time=opt["StopTime"],
                        step_size=opt["StepSize"], output_interval=opt["StepSize"], input=inp, output=out_names)[1:]
    assert float(np.max(np.abs(np.column_stack([bare[n] for n in out_names]) -
                               np.column_stack([got[n] for n in out_names])))) > 1e-6
