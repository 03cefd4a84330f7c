"""``cosim export-ssp``: the SSP 1.0 archive validates, loads in libcosim and fmpy.ssp, and runs
exactly like the same FMU set up directly (fmpy's FMU2Slave) with the scenario's parameters.

Oracles: the SSP 1.0 XML schemas shipped with fmpy (``fmpy/ssp/schema``); libcosim, which
reads the SSD, the SSV and the OSP step-size annotation itself; fmpy.ssp's reader and
simulator; and a direct fmpy run whose parameters come from the scenario, not from the SSV.
"""
from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from lxml import etree

from cosim.scenario import ScenarioError, load_scenario
from cosim.ssp import COMPONENT, NS, export_ssp
from robot_model.urdf import documented_q0, load_robot
from fmu_helpers import built_fmu, inputs_at

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = "paper-position-only"
OVERRIDES = {"controller.kI": 0.5, "controller.use_object_weight": False, "controller.kP": 0.3}
STEPS = 40
ATOL = 1e-12
SCHEMA_DIR = Path(__import__("fmpy.ssp", fromlist=["x"]).__file__).parent / "schema"


@pytest.fixture(scope="module")
def ssp(tmp_path_factory):
    d = tmp_path_factory.mktemp("ssp")
    path = export_ssp(SCENARIO, d, fmu=built_fmu("two_arm_humanoid", 2), overrides=OVERRIDES)
    assert path == d / f"{SCENARIO}.ssp"
    return path


def _parameters():
    sc = load_scenario(SCENARIO, OVERRIDES)
    return sc, sc.controller


def _direct(fmu: Path, params: dict, inputs: list[dict], h: float, outs: list[str], init_inputs: bool = True):
    """The FMU set up directly: parameters (and the first inputs) in initialization mode,
    then per step: inputs, doStep(t_k, h), outputs."""
    md = read_model_description(str(fmu))
    vars_ = {v.name: v for v in md.modelVariables}
    unzip = extract(str(fmu))
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="direct")

    def put(name, value):
        v = vars_[name]
        {"Real": s.setReal, "Integer": s.setInteger, "Boolean": s.setBoolean}[v.type]([v.valueReference], [value])

    s.instantiate()
    s.setupExperiment(startTime=0.0)
    for base, vals in params.items():
        for n, x in _expand(base, vals, vars_):
            put(n, x)
    s.enterInitializationMode()
    if init_inputs:
        for n, x in inputs[0].items():
            put(n, x)
    s.exitInitializationMode()
    rows = []
    for k in range(STEPS):
        for n, x in inputs[k].items():
            put(n, x)
        s.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
        rows.append(np.array(s.getReal([vars_[n].valueReference for n in outs])))
    s.terminate()
    s.freeInstance()
    return np.array(rows)


def _expand(base: str, vals, vars_) -> list[tuple[str, object]]:
    """FMI 2 scalar names of a parameter with its flat values (row-major, like the FMU)."""
    names = sorted((n for n in vars_ if n.startswith(base + "[")), key=lambda n: vars_[n].valueReference)
    if not names:
        return [(base, vals[0])]
    assert len(names) == len(vals)
    return list(zip(names, vals))


def _scalar_inputs(robot, k0: int = 0) -> list[dict]:
    q0 = documented_q0(robot)
    out = []
    for k in range(STEPS):
        u = inputs_at(k + k0, robot.nq, robot.nx, q0)
        row = {f"{b}[{i + 1}]": float(x) for b, arr in u.items() for i, x in enumerate(arr)}
        row["f_int_ref[1]"] = 20.0
        out.append(row)
    return out


def test_archive_layout_and_schema(ssp):
    with zipfile.ZipFile(ssp) as zf:
        names = set(zf.namelist())
        assert names == {"SystemStructure.ssd", "resources/two_arm_humanoid_fmi2.fmu", f"resources/{SCENARIO}.ssv"}
        ssd = etree.fromstring(zf.read("SystemStructure.ssd"))  # well-formed
        ssv = etree.fromstring(zf.read(f"resources/{SCENARIO}.ssv"))
        fmu_md = read_model_description(zf.open("resources/two_arm_humanoid_fmi2.fmu"))
    for root, xsd in ((ssd, "SystemStructureDescription.xsd"), (ssv, "SystemStructureParameterValues.xsd")):
        schema = etree.XMLSchema(file=str(SCHEMA_DIR / xsd))
        assert schema.validate(root), schema.error_log
    assert ssd.get("version") == "1.0"
    comp = ssd.find("ssd:System/ssd:Elements/ssd:Component", NS)
    assert comp.get("name") == COMPONENT and comp.get("source") == "resources/two_arm_humanoid_fmi2.fmu"
    binding = comp.find("ssd:ParameterBindings/ssd:ParameterBinding", NS)
    assert binding.get("source") == f"resources/{SCENARIO}.ssv"
    # the ports are exactly the FMU's inputs and outputs, by their FMI names
    conns = {c.get("name"): c.get("kind") for c in comp.findall("ssd:Connectors/ssd:Connector", NS)}
    ports = {v.name: v.causality for v in fmu_md.modelVariables if v.causality in ("input", "output")}
    assert conns == ports
    # the SSV holds the scenario's parameters, every one an FMU parameter
    sc, params = _parameters()
    caus = {v.name: v.causality for v in fmu_md.modelVariables}
    got = {}
    for p in ssv.findall("ssv:Parameters/ssv:Parameter", NS):
        assert caus[p.get("name")] == "parameter"
        got[p.get("name")] = p[0].get("value")
    assert got["task"] == "2" and got["Kj[1]"] == "600.0" and got["use_object_weight"] == "false"
    assert len(got) == sum(len(v) for v in params.values())
    de = ssd.find("ssd:DefaultExperiment", NS)
    assert float(de.get("stopTime")) == sc.t_end
    step = de.find("ssd:Annotations/ssc:Annotation/osp:Algorithm/osp:FixedStepAlgorithm", NS)
    assert float(step.get("baseStepSize")) == sc.macro_step


def test_libcosim_loads_and_runs_like_direct_setup(ssp):
    from second_master_test import CosimExecution, CosimManipulator, CosimObserver, get_last_error_message

    sc, params = _parameters()
    robot = load_robot(sc.robot)
    h_ns = int(round(sc.macro_step * 1e9))
    execution = CosimExecution.from_ssp_file(str(ssp))  # the step size from the OSP annotation
    assert execution.num_slaves() == 1
    index = execution.slave_index_from_instance_name(COMPONENT)
    assert index is not None, get_last_error_message()
    info = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
    manipulator = CosimManipulator.create_override()
    observer = CosimObserver.create_last_value()
    assert execution.add_manipulator(manipulator) and execution.add_observer(observer)
    inputs = _scalar_inputs(robot)
    names = list(inputs[0])
    for n in names:  # inputs at initialization, as the direct setup gives them
        assert execution.real_initial_value(index, info[n], inputs[0][n])
    fmu_md = read_model_description(str(built_fmu("two_arm_humanoid", 2)))
    outs = [v.name for v in fmu_md.modelVariables if v.causality == "output" and v.type == "Real"]
    got = []
    for k in range(STEPS):
        assert manipulator.slave_real_values(index, [info[n] for n in names], [inputs[k][n] for n in names])
        assert execution.step(1), get_last_error_message()
        got.append(np.array(observer.last_real_values(index, [info[n] for n in outs])))
    assert execution.status().current_time == STEPS * h_ns  # the SSD's step size was used
    # the parameters of the SSV reached the FMU (libcosim only warns when it cannot apply one)
    kj = observer.last_real_values(index, [info[f"Kj[{i}]"] for i in (1, 2, 9)])
    assert kj == [600.0, 0.0, 600.0]
    assert observer.last_real_values(index, [info["kI"], info["kP"]]) == [0.5, 0.3]
    assert observer.last_integer_values(index, [info["task"]]) == [2]
    assert observer.last_boolean_values(index, [info["use_object_weight"]]) == [False]
    del execution, manipulator, observer
    want = _direct(built_fmu("two_arm_humanoid", 2), params, inputs, sc.macro_step, outs)
    got = np.array(got)
    np.testing.assert_allclose(got, want, rtol=0, atol=ATOL)
    print(f"libcosim SSP vs direct: {STEPS} steps, max |difference| = {np.max(np.abs(got - want)):.3e}")
    # not vacuous: the default parameters give other outputs
    default = _direct(built_fmu("two_arm_humanoid", 2), {}, inputs, sc.macro_step, outs)
    assert np.max(np.abs(default - want)) > 1e-3


def _wired_copy(ssp: Path, out: Path) -> Path:
    """The archive with the component's ports wired to system connectors of the same names.

    fmpy.ssp's simulate_ssp requires every component input to be connected, while libcosim
    0.0.6 cannot read connections to system connectors (it requires ``startElement``), so
    the exported archive leaves the ports open, for the user to wire to their plant; this
    copy does the wiring as a user embedding it would."""
    with zipfile.ZipFile(ssp) as zf:
        files = {n: zf.read(n) for n in zf.namelist()}
    root = etree.fromstring(files["SystemStructure.ssd"])
    system = root.find("ssd:System", NS)
    comp = system.find("ssd:Elements/ssd:Component", NS)
    sys_conns = etree.Element(f"{{{NS['ssd']}}}Connectors")
    connections = etree.Element(f"{{{NS['ssd']}}}Connections")
    for c in comp.findall("ssd:Connectors/ssd:Connector", NS):
        sc = etree.SubElement(sys_conns, f"{{{NS['ssd']}}}Connector", name=c.get("name"), kind=c.get("kind"))
        etree.SubElement(sc, c[0].tag)
        if c.get("kind") == "input":
            a = {"startConnector": c.get("name"), "endElement": COMPONENT, "endConnector": c.get("name")}
        else:
            a = {"startElement": COMPONENT, "startConnector": c.get("name"), "endConnector": c.get("name")}
        etree.SubElement(connections, f"{{{NS['ssd']}}}Connection", a)
    system.insert(0, sys_conns)
    system.find("ssd:Elements", NS).addnext(connections)
    files["SystemStructure.ssd"] = etree.tostring(root, xml_declaration=True, encoding="UTF-8")
    target = out / "wired.ssp"
    with zipfile.ZipFile(target, "w") as zf:
        for n, data in files.items():
            zf.writestr(n, data)
    return target


def test_fmpy_ssp_reads_and_runs_like_direct_setup(ssp, tmp_path):
    """fmpy.ssp reads (and schema-validates) the SSD and the bound SSV.  Its simulate_ssp
    does not apply component parameter bindings itself, so the bound set is passed as
    ``parameter_set`` with the component path prefixed; it sets inputs only before each
    doStep (they are at their start values, 0, during initialization), and it propagates
    the connections after the steps, so the component sees the system inputs one macro
    step late (zeros at the first step): the direct run is given the same sequence."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd

    sc, params = _parameters()
    robot = load_robot(sc.robot)
    ssd = read_ssd(str(ssp))
    comp = ssd.system.elements[0]
    assert comp.name == COMPONENT
    bound = comp.parameterBindings[0].parameterValues[0]
    assert {p.name for p in bound.parameters} >= {"task", "Kj[1]", "kI", "use_object_weight"}
    prefixed = ParameterSet(name=bound.name)
    for p in bound.parameters:
        value = p.value
        if p.type == "Boolean":  # fmpy.ssp sets Booleans as value != 0.0 (its TODO: literals)
            value = 1.0 if value == "true" else 0.0
        prefixed.parameters.append(Parameter(name=f"{COMPONENT}.{p.name}", type=p.type, value=value))
    h = sc.macro_step
    inputs = _scalar_inputs(robot)
    drive = {n: (lambda t, n=n: inputs[int(round(t / h))][n]) for n in inputs[0]}
    wired = _wired_copy(ssp, tmp_path)
    read_ssd(str(wired))  # the wired copy is valid SSP 1.0 too
    res = simulate_ssp(str(wired), stop_time=(STEPS - 0.5) * h, step_size=h, parameter_set=prefixed, input=drive)
    fmu_md = read_model_description(str(built_fmu("two_arm_humanoid", 2)))
    outs = [v.name for v in fmu_md.modelVariables if v.causality == "output" and v.type == "Real"]
    got = np.column_stack([res[f"{COMPONENT}.{n}"] for n in outs])
    late = [{n: 0.0 for n in inputs[0]}] + inputs[:-1]
    want = _direct(built_fmu("two_arm_humanoid", 2), params, late, h, outs, init_inputs=False)
    assert got.shape == want.shape
    np.testing.assert_allclose(got, want, rtol=0, atol=ATOL)
    print(f"fmpy.ssp vs direct: {STEPS} steps, max |difference| = {np.max(np.abs(got - want)):.3e}")
    default = _direct(built_fmu("two_arm_humanoid", 2), {}, late, h, outs, init_inputs=False)
    assert np.max(np.abs(default[1:] - want[1:])) > 1e-3  # row 0: zero inputs


def test_cli_export_ssp(tmp_path):
    env = dict(os.environ)
    r = subprocess.run([sys.executable, "-m", "cosim", "export-ssp", SCENARIO, "--out", str(tmp_path),
                        "--fmu", str(built_fmu("two_arm_humanoid", 2)), "--set", "controller.kP=0.25"],
                       capture_output=True, text=True, timeout=300, cwd=ROOT, env=env)
    assert r.returncode == 0, r.stderr
    with zipfile.ZipFile(tmp_path / f"{SCENARIO}.ssp") as zf:
        assert b'name="kP">\n      <ssv:Real value="0.25"' in zf.read(f"resources/{SCENARIO}.ssv")
    bad = subprocess.run([sys.executable, "-m", "cosim", "export-ssp", SCENARIO, "--out", str(tmp_path),
                          "--set", "controller.kPP=1"], capture_output=True, text=True, timeout=300, cwd=ROOT, env=env)
    assert bad.returncode == 1 and "controller.kPP" in bad.stderr and "Traceback" not in bad.stderr


def test_fmi3_is_refused_with_a_reason(tmp_path):
    with pytest.raises(ScenarioError, match="FMI 2"):
        export_ssp(SCENARIO, tmp_path, fmu=built_fmu("two_arm_humanoid", 2), fmi_version=3)
    with pytest.raises(ScenarioError, match="FMI 3.0"):
        export_ssp(SCENARIO, tmp_path, fmu=built_fmu("two_arm_humanoid", 3))
    assert not list(tmp_path.iterdir())
