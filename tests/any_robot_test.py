"""Any robot (issue 10 item 5): a scenario whose ``robot`` is a URDF path, stock URDFs with
``contact_frames``, the one-line errors, effort limits as the default ``tau_max``, the joint table.

The stock URDF is generated from the shipped two-arm humanoid by renaming its contact links
``rigid_contact_right``/``rigid_contact_left`` to ``tool0``/``tool1`` (the names of a stock
industrial arm, no contact naming) and the robot to ``stock_arms``.  Oracles: the shipped robot
loaded through its ``rigid_contact_*`` names (the same contact frames, the same co-simulation),
and the URDF text parsed again here with ElementTree (joint order, effort limits).
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from cosim.scenario import ScenarioError, load_scenario
from fmu_controller.variables import VARIABLES, start_values
from robot_model.urdf import ROBOTS_DIR, load_robot

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROBOTS_DIR / "two_arm_humanoid.urdf"
T_END = 0.2  # s of co-simulation: the grasp settles, the object must stay held


def stock_urdf(path: Path) -> Path:
    """Write the shipped two-arm robot as a stock URDF: contact links ``tool0``/``tool1``."""
    text = SHIPPED.read_text().replace("rigid_contact_right", "tool0").replace("rigid_contact_left", "tool1")
    root = ET.fromstring(text.encode())
    text = text.replace(f'<robot name="{root.get("name")}"', '<robot name="stock_arms"', 1)
    links = [l.get("name") for l in ET.fromstring(text.encode()).findall("link")]
    assert "tool0" in links and not any(n.startswith(("rigid_contact_", "point_contact_")) for n in links)
    path.write_text(text)
    return path


def tiny_urdf(path: Path, joint2: str = 'type="revolute"', extra: str = "", effort2: str = ' effort="7"') -> Path:
    """A two-joint arm ending in ``tool0``; ``joint2``/``extra`` alter its second joint."""
    path.write_text(f"""<?xml version="1.0"?>
<robot name="tiny">
  <link name="base"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="3" velocity="1"/></joint>
  <link name="a"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <joint name="j2" {joint2}><parent link="a"/><child link="b"/><origin xyz="0 0 0.3"/><axis xyz="0 1 0"/>
    {extra}<limit lower="-2" upper="2"{effort2} velocity="1"/></joint>
  <link name="b"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <joint name="tool" type="fixed"><parent link="b"/><child link="tool0"/><origin xyz="0 0 0.2"/></joint>
  <link name="tool0"/>
</robot>
""")
    return path


def scenario_file(path: Path, robot: str, frames: list[str] | None = ("tool0", "tool1"), extra: str = "") -> Path:
    """The paper-full-pose scenario for ``T_END`` s with another ``robot`` (and contact frames)."""
    src = (ROOT / "cosim" / "scenarios" / "paper-full-pose.toml").read_text()
    head = f'robot = "{robot}"\n' + (f"contact_frames = {json.dumps(list(frames))}\n" if frames else "") + extra
    text = src.replace('robot = "two_arm_humanoid"\n', head).replace("t_end = 20.0", f"t_end = {T_END}")
    assert head in text and f"t_end = {T_END}" in text
    path.write_text(text.replace('name = "paper-full-pose"', f'name = "{path.stem}"'))
    return path


def run(args: list[str], cache: Path | None = None, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    if cache is not None:
        env["FMU_CONTROLLER_CACHE"] = str(cache)
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=600, env=env, cwd=cwd)


def build_info(fmu: Path) -> str:
    import zipfile

    with zipfile.ZipFile(fmu) as zf:
        return zf.read("resources/build_info.txt").decode().strip()


# ---------------------------------------------------------------- the loader

def test_contact_frames_give_the_shipped_contacts(tmp_path):
    stock = load_robot(stock_urdf(tmp_path / "arms.urdf"), ["tool0", "tool1"])
    ref = load_robot("two_arm_humanoid")
    assert stock.name == "stock_arms" and stock.contact_frames == ("tool0:rigid", "tool1:rigid")
    assert [c.name for c in stock.contacts] == ["tool0", "tool1"] and stock.contact_kind == "rigid"
    for c, r in zip(stock.contacts, ref.contacts, strict=True):
        assert c.parent == r.parent and c.kind == r.kind
        np.testing.assert_array_equal(c.p, r.p)
        np.testing.assert_array_equal(c.R, r.R)
    assert stock.sizes == ref.sizes
    # without the list the stock URDF has no contacts; the order of the list is the contact order
    assert load_robot(tmp_path / "arms.urdf").n_contacts == 0
    assert [c.name for c in load_robot(tmp_path / "arms.urdf", ["tool1:point", "tool0:point"]).contacts] == ["tool1", "tool0"]
    # a movable joint's own link is a valid contact frame too: its joint frame
    c = load_robot(tmp_path / "arms.urdf", ["r_hand"]).contacts[0]
    np.testing.assert_array_equal(c.p, np.zeros(3))


@pytest.mark.parametrize("frames, kind, msg", [
    (["tool9"], None, "unknown contact frame 'tool9'"),
    (["tool0", "tool0"], None, "given twice"),
    (["tool0:hand"], None, "kind 'hand'"),
    (["tool0:rigid", "tool1:point"], None, "mix rigid and point"),
    (["shoulders"], None, "fixed to the base"),
    (["tool0"], "finger", "contact kind 'finger'"),
])
def test_bad_contact_frames(tmp_path, frames, kind, msg):
    path = stock_urdf(tmp_path / "arms.urdf")
    with pytest.raises(ValueError) as exc:
        load_robot(path, frames, kind)
    assert msg in str(exc.value) and str(path) in str(exc.value) and "\n" not in str(exc.value)


@pytest.mark.parametrize("joint2, extra, msg", [
    ('type="revolute"', '<mimic joint="j1" multiplier="1"/>', "joint 'j2' is a <mimic> joint"),
    ('type="floating"', "", "joint 'j2' is a floating joint: unsupported type"),
    ('type="planar"', "", "joint 'j2' is a planar joint"),
])
def test_unsupported_joints_named(tmp_path, joint2, extra, msg):
    path = tiny_urdf(tmp_path / "tiny.urdf", joint2, extra)
    with pytest.raises(ValueError) as exc:
        load_robot(path, ["tool0"])
    assert msg in str(exc.value) and str(path) in str(exc.value)


def test_effort_limits_are_the_default_tau_max(tmp_path):
    tau_max = next(v for v in VARIABLES if v.name == "tau_max")
    # oracle: the <limit effort=...> attributes, read again from the XML, in the order of q
    for urdf in (SHIPPED, ROBOTS_DIR / "three_finger_hand.urdf"):
        root = ET.parse(urdf).getroot()
        efforts = [float(j.find("limit").get("effort")) for j in root.findall("joint") if j.get("type") != "fixed"]
        model = load_robot(urdf)
        np.testing.assert_array_equal(model.effort_limits, efforts)
        assert start_values(tau_max, model) == efforts
    # no effort attribute: no limit (inf), i.e. tau_max 0 (no clipping)
    model = load_robot(tiny_urdf(tmp_path / "tiny.urdf", effort2=""), ["tool0"])
    assert model.effort_limits[0] == 3.0 and math.isinf(model.effort_limits[1])
    assert start_values(tau_max, model) == [3.0, 0.0]


def test_joint_names_and_the_joints_command(tmp_path):
    root = ET.parse(SHIPPED).getroot()
    movable = [j for j in root.findall("joint") if j.get("type") != "fixed"]
    model = load_robot("two_arm_humanoid")
    assert model.joint_names == [j.get("name") for j in movable]
    r = run(["-m", "fmu_controller", "joints", "--robot", "two_arm_humanoid"])
    assert r.returncode == 0, r.stderr
    rows = [line.split() for line in r.stdout.splitlines() if not line.startswith("#")][1:]
    assert len(rows) == len(movable)
    for i, (row, j) in enumerate(zip(rows, movable), start=1):
        lim = j.find("limit")
        assert row[:3] == [str(i), j.get("name"), "revolute"]
        assert [float(x) for x in row[3:6]] == [float(x) for x in j.find("axis").get("xyz").split()]
        assert [float(x) for x in row[6:9]] == [float(lim.get(k)) for k in ("lower", "upper", "effort")]
    assert "rigid_contact_right, rigid_contact_left" in r.stdout.splitlines()[-1]


# ---------------------------------------------------------------- scenarios

def test_scenario_resolves_the_urdf_and_checks_the_grasp(tmp_path):
    stock_urdf(tmp_path / "arms.urdf")
    sc = load_scenario(scenario_file(tmp_path / "s.toml", "arms.urdf"))
    assert sc.robot == str((tmp_path / "arms.urdf").resolve())
    assert [c.name for c in sc.robot_model.contacts] == ["tool0", "tool1"] and sc.grasp == "two_hand"
    # overrides keep the scenario file's folder; an absolute path works the same
    assert load_scenario(sc, {"simulation.t_end": 0.1}).robot_model.contact_frames == ("tool0:rigid", "tool1:rigid")
    assert load_scenario(scenario_file(tmp_path / "abs.toml", str(tmp_path / "arms.urdf"))).robot == sc.robot
    # without contact_kind the frames take the grasp's kind: three fingertips -> point contacts
    p = tmp_path / "pt.toml"
    p.write_text((tmp_path / "s.toml").read_text().replace('grasp = "two_hand"', 'grasp = "three_finger"'))
    assert load_scenario(p).robot_model.contact_kind == "point"
    cases = [
        (scenario_file(tmp_path / "g.toml", "arms.urdf", extra='contact_kind = "rigid"\n').read_text().replace(
            'grasp = "two_hand"', 'grasp = "three_finger"'),
         "'grasp' = 'three_finger' does not match the robot's rigid contacts"),
        (scenario_file(tmp_path / "n.toml", "arms.urdf", frames=None).read_text(), "has no contact frames"),
        (scenario_file(tmp_path / "k.toml", "arms.urdf", frames=None, extra='contact_kind = "rigid"\n').read_text(),
         "'contact_kind' applies to 'contact_frames'"),
        (scenario_file(tmp_path / "e.toml", "arms.urdf", frames=[]).read_text().replace(
            'robot = "arms.urdf"\n', 'robot = "arms.urdf"\ncontact_frames = "tool0"\n'), "'contact_frames' must be"),
    ]
    for i, (text, msg) in enumerate(cases):
        p = tmp_path / f"bad{i}.toml"
        p.write_text(text)
        with pytest.raises(ScenarioError) as exc:
            load_scenario(p)
        assert msg in str(exc.value) and str(p) in str(exc.value)


def test_urdf_scenario_runs_holds_the_object_and_hits_the_cache(tmp_path):
    """`cosim run` with robot = "arms.urdf": builds the FMU once, reuses it, matches the shipped robot."""
    stock_urdf(tmp_path / "arms.urdf")
    scen = scenario_file(tmp_path / "stock.toml", "arms.urdf")
    cache = tmp_path / "cache"
    r1 = run(["-m", "cosim", "run", str(scen), "--out", str(tmp_path / "o1"), "--quiet", "--no-plots"], cache, cwd=tmp_path.parent)
    assert r1.returncode == 0, r1.stderr
    s1 = json.loads((tmp_path / "o1" / "summary.json").read_text())
    fmu = Path(s1["fmu"])
    assert s1["status"] == "ok" and s1["t_reached"] == pytest.approx(T_END) and fmu.parent.parent == cache
    assert fmu.name == "stock_arms_fmi3.fmu"
    assert s1["object_position_max_drift_m"] < 2e-3  # measured 0.99 mm in 0.2 s
    mtime = fmu.stat().st_mtime_ns
    r2 = run(["-m", "cosim", "run", str(scen), "--out", str(tmp_path / "o2"), "--quiet", "--no-plots"], cache)
    assert r2.returncode == 0, r2.stderr
    s2 = json.loads((tmp_path / "o2" / "summary.json").read_text())
    assert s2["fmu"] == str(fmu) and fmu.stat().st_mtime_ns == mtime  # cache hit, no rebuild
    assert sorted(p.name for p in cache.rglob("*.fmu")) == ["stock_arms_fmi3.fmu"]
    # the FMU of `python -m fmu_controller build --contact-frame` is the same build (same source hash)
    r3 = run(["-m", "fmu_controller", "build", "--out", str(tmp_path / "b"), "--robot", str(tmp_path / "arms.urdf"),
              "--contact-frame", "tool0", "--contact-frame", "tool1", "--fmi", "3"], cache)
    assert r3.returncode == 0, r3.stderr
    assert build_info(Path(r3.stdout.strip())) == build_info(fmu)
    from fmpy import read_model_description

    md = read_model_description(r3.stdout.strip())
    var = {v.name: v for v in md.modelVariables}
    assert [float(x) for x in var["tau_max"].start.split()] == [1000.0] * 14  # the URDF's effort="1000"
    assert [int(d.start) for d in var["f"].dimensions] == [12]  # two rigid contacts: 6 rows each
    # oracle: the shipped robot, whose contacts are the same frames, runs the same co-simulation
    from cosim.master import run_scenario

    ref = run_scenario(load_scenario("paper-full-pose", {"simulation.t_end": T_END}), None, plots=False).summary
    np.testing.assert_allclose(s1["final_q_deg"], ref["final_q_deg"], rtol=0, atol=1e-9)
    assert s1["object_position_max_drift_m"] == pytest.approx(ref["object_position_max_drift_m"], rel=1e-9, abs=1e-12)


# ---------------------------------------------------------------- one-line errors

def _bad_inputs(d: Path) -> dict[str, tuple[str, list[str], str]]:
    """case -> (robot, contact frames, text the message must contain)."""
    stock_urdf(d / "arms.urdf")
    (d / "malformed.urdf").write_text(SHIPPED.read_text()[:3000])
    tiny_urdf(d / "mimic.urdf", extra='<mimic joint="j1"/>')
    tiny_urdf(d / "floating.urdf", joint2='type="floating"')
    return {
        "unknown": ("no_such_robot", [], "unknown robot 'no_such_robot'"),
        "malformed": (str(d / "malformed.urdf"), ["tool0"], "not valid XML"),
        "mimic": (str(d / "mimic.urdf"), ["tool0"], "joint 'j2' is a <mimic> joint"),
        "floating": (str(d / "floating.urdf"), ["tool0"], "joint 'j2' is a floating joint: unsupported type"),
        "frame": (str(d / "arms.urdf"), ["tool0", "tool9"], "unknown contact frame 'tool9'"),
    }


def _one_line(r: subprocess.CompletedProcess, code: int, msg: str) -> None:
    assert r.returncode == code, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert msg in r.stderr


@pytest.mark.parametrize("case", ["unknown", "malformed", "mimic", "floating", "frame"])
def test_one_line_errors_cosim_run_and_fmu_build(tmp_path, case):
    robot, frames, msg = _bad_inputs(tmp_path)[case]
    scen = scenario_file(tmp_path / "s.toml", robot, frames)
    _one_line(run(["-m", "cosim", "run", str(scen), "--out", str(tmp_path / "o"), "--quiet", "--no-plots"]), 1, msg)
    assert not (tmp_path / "o" / "summary.json").exists()
    args = ["-m", "fmu_controller", "build", "--out", str(tmp_path / "b"), "--robot", robot, "--fmi", "3"]
    _one_line(run(args + [a for f in frames for a in ("--contact-frame", f)]), 2, msg)


@pytest.mark.parametrize("case", ["unknown", "malformed"])
@pytest.mark.parametrize("command", ["linearize", "sweep"])
def test_one_line_errors_linearize_and_sweep(tmp_path, case, command):
    robot, frames, msg = _bad_inputs(tmp_path)[case]
    scen = scenario_file(tmp_path / "s.toml", robot, frames)
    extra = ["--param", "controller.kP=0.1,0.2"] if command == "sweep" else []
    _one_line(run(["-m", "cosim", command, str(scen), "--out", str(tmp_path / "o"), "--no-plots", *extra]), 1, msg)
