"""What the FMU carries for its users: documentation/index.html, the licence, the URDF's names
in the variable descriptions, the header attributes and the default experiment.

Oracles: the URDF read here with ElementTree (not the project's loader), fmpy's parse of the
FMU's own modelDescription.xml, ``pyproject.toml``, the repository's ``LICENSE`` file, fmpy's
validator, and libcosim (for the decision to keep ``task``/``Mj_mode``/``E_method`` Integer in
FMI 2; FMI 3 declares them Enumerations).
"""
from __future__ import annotations

import re
import tomllib
import xml.etree.ElementTree as ET
import zipfile
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from fmu_controller.documentation import LICENSE_TEXT, documentation_files
from robot_model.urdf import load_robot, robot_urdf_path
from fmu_controller.variables import ENUMERATIONS, VARIABLES
from fmu_helpers import ROBOTS, built_fmu, start_pose

ROOT = Path(__file__).resolve().parents[1]
CASES = [(r, v) for r in ROBOTS for v in (2, 3)]
IDS = [f"{r}-fmi{v}" for r, v in CASES]


def _urdf_joints(robot: str) -> list[str]:
    """Movable joints of the URDF in file order (the order of q)."""
    root = ET.parse(robot_urdf_path(robot)).getroot()
    return [j.get("name") for j in root.iter("joint") if j.get("type") in ("revolute", "continuous", "prismatic")]


class _Tables(HTMLParser):
    """Rows of every <table> (cell text) and the tag balance of the page."""

    VOID = {"meta", "br", "img", "hr", "link", "input"}

    def __init__(self):
        super().__init__()
        self.rows: list[list[str]] = []
        self.stack: list[str] = []
        self.errors: list[str] = []
        self._cell: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        if tag not in self.VOID:
            self.stack.append(tag)
        if tag == "tr":
            self.rows.append([])
        if tag in ("td", "th"):
            self._cell = []

    def handle_endtag(self, tag):
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes {self.stack[-1] if self.stack else 'nothing'}")
        else:
            self.stack.pop()
        if tag in ("td", "th") and self._cell is not None:
            self.rows[-1].append("".join(self._cell).strip())
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def _zip(robot: str, v: int) -> zipfile.ZipFile:
    return zipfile.ZipFile(built_fmu(robot, v))


@pytest.mark.parametrize("robot,v", CASES, ids=IDS)
def test_fmu_validates_and_carries_documentation(robot, v):
    fmu = built_fmu(robot, v)
    assert validate_fmu(str(fmu)) == []
    with _zip(robot, v) as zf:
        page = zf.read("documentation/index.html").decode()
        licence = zf.read("documentation/licenses/license.txt").decode()
    assert licence == (ROOT / "LICENSE").read_text() == LICENSE_TEXT
    p = _Tables()
    p.feed(page)
    assert not p.errors and p.stack == [], (p.errors, p.stack)
    text = re.sub(r"<[^>]+>", " ", page)
    # the conventions are stated
    for phrase in ("doStep(t, h)", "on the object", "R = Rx(a) Ry(b) Rz(c)", "rotation vector", "MIT License"):
        assert phrase in page
    # joints in URDF order, with their index
    joints = _urdf_joints(robot)
    rows = {r[1]: r for r in p.rows if len(r) == 3 and r[0].isdigit()}
    assert [rows[j][0] for j in joints] == [str(i + 1) for i in range(len(joints))]
    # every port and parameter is documented, parameters with the default the FMU declares
    md = read_model_description(str(fmu))
    starts = {}
    for mv in md.modelVariables:
        base = re.sub(r"\[.*\]$", "", mv.name)
        starts.setdefault(base, []).extend(str(mv.start).split() if mv.start is not None else [])
    by_first = {re.sub(r"\s.*", "", r[0]): r for r in p.rows if r and r[0]}
    for var in VARIABLES:
        first = var.name if v == 3 else (var.name if not var.shape else f"{var.name}[1{',1' * (len(var.shape) - 1)}]")
        assert first in by_first, f"{var.name} missing from index.html"
        if var.causality != "parameter":
            continue
        row = by_first[first]
        default = row[3]
        declared = starts[var.name]
        if var.type == "Boolean":
            assert default.startswith(declared[0])
        else:
            shown = default if default.startswith("diag(") else default.split(" (")[0]
            nums = [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?", shown)]
            vals = np.array([float(x) for x in declared])
            if default.startswith("diag"):
                n = int(round(np.sqrt(vals.size)))
                np.testing.assert_allclose(nums, np.diag(vals.reshape(n, n)), rtol=1e-6, err_msg=var.name)
                assert np.count_nonzero(vals.reshape(n, n) - np.diag(np.diag(vals.reshape(n, n)))) == 0
            elif "every element" in default or vals.size == 1:
                assert np.all(vals == vals[0]) and nums[0] == pytest.approx(vals[0], rel=1e-6), var.name
            else:
                np.testing.assert_allclose(nums, vals, rtol=1e-6, err_msg=var.name)
        if var.name in ENUMERATIONS:
            assert row[1].startswith("Enumeration" if v == 3 else "Integer"), (var.name, row[1])
            for name, value in ENUMERATIONS[var.name].items():
                assert f"{value} = {name}" in row[-1]
    assert "Version " + _pyproject_version() in text


def _pyproject_version() -> str:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]


@pytest.mark.parametrize("robot,v", CASES, ids=IDS)
def test_header_default_experiment_and_joint_names(robot, v):
    md = read_model_description(str(built_fmu(robot, v)))
    assert md.version == _pyproject_version()
    assert md.author and md.copyright and "MIT" in md.license and "MIT" in md.copyright + LICENSE_TEXT
    de = md.defaultExperiment
    assert float(de.startTime) == 0.0 and float(de.stopTime) > 0.0 and float(de.stepSize) > 0.0
    joints = _urdf_joints(robot)
    var = {mv.name: mv for mv in md.modelVariables}
    if v == 2:
        for i, j in enumerate(joints):
            for base in ("q", "qd", "q_ref", "tau", "Kj", "tau_max"):
                assert var[f"{base}[{i + 1}]"].description.startswith(f"joint {j}: "), (base, i)
        contact = ET.parse(robot_urdf_path(robot)).getroot()
        frames = [lk.get("name") for lk in contact.iter("link") if re.match(r"(rigid|point)_contact_", lk.get("name"))]
        assert var["f[1]"].description.startswith(f"contact {frames[0]} f_x: ")
        n_f = sum(1 for n in var if n.startswith("f["))
        assert var[f"f[{n_f}]"].description.startswith(f"contact {frames[-1]} ")
    else:
        assert ", ".join(f"joint {j}" for j in joints) in var["q"].description


def test_documentation_is_part_of_the_build_hash(tmp_path):
    """A change of the documentation alone makes fmu_path rebuild (the hash covers it)."""
    from fmu_controller.package import _build_hash

    src = tmp_path
    (src / "a.c").write_text("int x;\n")
    docs = documentation_files("two_arm_humanoid", 2)
    h1 = _build_hash("<xml/>", src, ["a.c"], docs)
    h2 = _build_hash("<xml/>", src, ["a.c"], {**docs, "documentation/index.html": b"changed"})
    assert h1 != h2


def test_compiler_flags_are_part_of_the_build_hash(tmp_path, monkeypatch):
    """A change of robot_model.cbuild.CFLAGS alone makes fmu_path rebuild (the hash covers them)."""
    import fmu_controller.package as package

    (tmp_path / "a.c").write_text("int x;\n")
    h1 = package._build_hash("<xml/>", tmp_path, ["a.c"], {})
    assert "-O3" in package.CFLAGS
    monkeypatch.setattr(package, "CFLAGS", tuple("-O2" if f == "-O3" else f for f in package.CFLAGS))
    assert package._build_hash("<xml/>", tmp_path, ["a.c"], {}) != h1


def test_libcosim_hides_enumeration_variables_so_they_stay_integer(tmp_path):
    """The decision to keep task / Mj_mode / E_method FMI Integer: the FMI 2 FMU rewritten with
    ``task`` as an Enumeration (declared type with the TASKS items) is valid for fmpy, but
    libcosim 0.0.6 leaves the variable out of the slave's variables, so neither an SSP
    parameter set nor an initial value could reach it.  If this test fails, libcosim now
    lists enumerations: switch the three FMI 2 parameters to enumerations too (FMI 3 has them)."""
    from second_master_test import CosimExecution, CosimLocalSlave

    fmu = built_fmu("two_arm_humanoid", 2)
    with zipfile.ZipFile(fmu) as zf:
        files = {n: zf.read(n) for n in zf.namelist()}
    xml = files["modelDescription.xml"].decode()
    integer = re.search(r'(<ScalarVariable name="task" [^>]*>\s*)<Integer ([^/]*)/>', xml)
    assert integer, "task is no longer an FMI 2 Integer"
    items = "".join(f'<Item name="{k}" value="{val}"/>' for k, val in ENUMERATIONS["task"].items())
    xml = xml.replace(integer.group(0), integer.group(1) + '<Enumeration declaredType="Task" start="2"/>')
    xml = xml.replace("<LogCategories>", f'<TypeDefinitions><SimpleType name="Task"><Enumeration>{items}'
                                         f"</Enumeration></SimpleType></TypeDefinitions><LogCategories>", 1)
    files["modelDescription.xml"] = xml.encode()
    enum_fmu = tmp_path / "enum.fmu"
    with zipfile.ZipFile(enum_fmu, "w") as zf:
        for n, data in files.items():
            zf.writestr(n, data)
    md = read_model_description(str(enum_fmu))
    assert {mv.name: mv.type for mv in md.modelVariables}["task"] == "Enumeration"
    assert validate_fmu(str(enum_fmu)) == []
    execution = CosimExecution.from_step_size(500_000)
    slave = CosimLocalSlave(fmu_path=str(enum_fmu), instance_name="enum")
    assert slave.ptr()
    index = execution.add_local_slave(slave)
    names = {x.name.decode() for x in execution.slave_variables(index)}
    assert "task_mask[1]" in names and "Mj_mode" in names  # the others are there
    assert "task" not in names, "libcosim now lists enumeration variables: make task/Mj_mode/E_method FMI 2 enumerations"
    del execution, slave


def _model_description_xml(fmu: Path) -> ET.Element:
    with zipfile.ZipFile(fmu) as zf:
        return ET.fromstring(zf.read("modelDescription.xml"))


@pytest.mark.parametrize("robot", ROBOTS)
def test_fmi3_declares_task_mj_mode_e_method_as_enumerations(robot):
    """FMI 3: an EnumerationType per parameter with the ENUMERATIONS items, the variables
    Enumerations of those types (read with ElementTree and with fmpy); FMI 2: Integer."""
    root = _model_description_xml(built_fmu(robot, 3))
    types = {t.get("name"): {i.get("name"): int(i.get("value")) for i in t.findall("Item")}
             for t in root.findall("TypeDefinitions/EnumerationType")}
    var = {el.get("name"): el for el in root.find("ModelVariables")}
    assert len(types) == len(ENUMERATIONS)
    md = {mv.name: mv for mv in read_model_description(str(built_fmu(robot, 3))).modelVariables}
    for name, items in ENUMERATIONS.items():
        el = var[name]
        assert el.tag == "Enumeration", (name, el.tag)
        assert types[el.get("declaredType")] == items, name
        assert int(el.get("start")) in items.values()
        assert md[name].type == "Enumeration"
        assert {i.name: int(i.value) for i in md[name].declaredType.items} == items
    assert [el.tag for el in var.values()].count("Enumeration") == len(ENUMERATIONS)
    root2 = _model_description_xml(built_fmu(robot, 2))
    assert root2.find("TypeDefinitions") is None
    for sv in root2.find("ModelVariables"):
        if sv.get("name") in ENUMERATIONS:
            assert sv.find("Integer") is not None, sv.get("name")


def test_fmpy_simulate_fmu_sets_the_fmi3_enumeration():
    """fmpy.simulate_fmu with start_values={"task": ...} on the FMI 3 FMU (fmpy sets an
    Enumeration with fmi3SetInt64) gives the FMI 2 FMU's torques with the same Integer task,
    and the tasks differ from each other."""
    robot = ROBOTS[0]
    nq = load_robot(robot).nq
    q0 = [float(x) for x in start_pose(robot, nq)]
    taus = {}
    for task in ENUMERATIONS["task"].values():
        r3 = simulate_fmu(str(built_fmu(robot, 3)), start_values={"task": task, "q": q0}, stop_time=0.01,
                          output_interval=0.0005, output=["tau"])
        r2 = simulate_fmu(str(built_fmu(robot, 2)), start_values={"task": task, **{f"q[{i + 1}]": x for i, x in
                                                                                     enumerate(q0)}},
                          stop_time=0.01, output_interval=0.0005, output=[f"tau[{i + 1}]" for i in range(nq)])
        tau2 = np.column_stack([r2[f"tau[{i + 1}]"] for i in range(nq)])
        np.testing.assert_allclose(np.array(r3["tau"]), tau2, rtol=0, atol=1e-12, err_msg=f"task = {task}")
        taus[task] = tau2
    t = ENUMERATIONS["task"]
    for a, b in ((t["full_pose"], t["position_only"]), (t["position_only"], t["orientation_only"]),
                 (t["full_pose"], t["orientation_only"])):
        assert np.max(np.abs(taus[a] - taus[b])) > 1e-6, (a, b)
