"""Tests of the URDF loader (``robot_model/urdf.py``).

Oracles: the numbers of the paper's Table I (DESIGN.md sec. 2), the three-finger hand's
documented design, Pinocchio's own URDF parser (body inertias after merging fixed links),
and hand-written malformed URDF files.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin  # a test dependency: missing is an error, not a skip
import pytest

from robot_model.urdf import SHIPPED_ROBOTS, load_robot, robot_urdf_path, rpy_to_matrix


# ---- shipped robots -----------------------------------------------------------------------

@pytest.mark.parametrize(
    "name,nq,nc,kind,rows",
    [("two_arm_humanoid", 14, 2, "rigid", 6), ("three_finger_hand", 12, 3, "point", 3)],
)
def test_dimensions(name, nq, nc, kind, rows):
    r = load_robot(name)
    assert r.name == name
    assert (r.nq, r.n_contacts, r.contact_kind, r.contact_rows, r.nx) == (nq, nc, kind, rows, nc * rows)
    assert r.grasp == ("two_hand" if kind == "rigid" else "three_finger")
    assert all(j.parent < i for i, j in enumerate(r.joints)), "parents must precede children"
    np.testing.assert_array_equal(r.gravity, [0.0, 0.0, -9.81])


@pytest.mark.parametrize(
    "name,sizes",
    [("two_arm_humanoid", {"nq": 14, "nx": 12, "npairs": 1, "nc6": 12}),
     ("three_finger_hand", {"nq": 12, "nx": 9, "npairs": 3, "nc6": 18})],
)
def test_symbolic_sizes(name, sizes):
    """The sizes the FMU variables and the connection table are declared in (DESIGN.md sec. 2)."""
    r = load_robot(name)
    assert r.sizes == sizes
    assert r.n_pairs == sizes["npairs"]


def test_shipped_names_resolve():
    for name in SHIPPED_ROBOTS:
        assert robot_urdf_path(name).is_file()


def test_two_arm_table_one():
    """Table I: arms 7 kg diag(0.1, 0.1, 0.001) COM at mid-link; hand 2 kg diag(0.008); shoulder 0.2 about q1."""
    r = load_robot("two_arm_humanoid")
    for arm in (0, 7):
        j = r.joints[arm:arm + 7]
        assert j[0].mass == 0.0 and j[0].inertia[0, 0] == pytest.approx(0.2)
        np.testing.assert_array_equal(j[0].axis, [1, 0, 0])
        for link in (j[2], j[4]):  # upper arm (q3 body), forearm (q5 body)
            assert link.mass == pytest.approx(7.0)
            np.testing.assert_allclose(link.com, [0, 0, -0.2])
            np.testing.assert_allclose(link.inertia, np.diag([0.1, 0.1, 0.001]))
        assert j[6].mass == pytest.approx(2.0)
        np.testing.assert_allclose(j[6].com, [0, 0, -0.05])
        np.testing.assert_allclose(j[6].inertia, 0.008 * np.eye(3))
        for k in (1, 3, 5):  # pure joint links carry nothing
            assert j[k].mass == 0.0 and not np.any(j[k].inertia)
        # upper arm and forearm are 0.4 m, the hand 0.1 m
        np.testing.assert_allclose(j[3].origin_p, [0, 0, -0.4])
        np.testing.assert_allclose(j[5].origin_p, [0, 0, -0.4])
    assert sum(j.mass for j in r.joints) == pytest.approx(2 * (7 + 7 + 2))
    # shoulders at +-0.2 m, mirrored roll and wrist-yaw axes
    np.testing.assert_allclose(r.joints[0].origin_p, [0.2, 0, 0])
    np.testing.assert_allclose(r.joints[7].origin_p, [-0.2, 0, 0])
    np.testing.assert_allclose(r.joints[1].axis, [0, 1, 0])
    np.testing.assert_allclose(r.joints[8].axis, [0, -1, 0])
    np.testing.assert_allclose(r.joints[6].axis, [0, 1, 0])
    np.testing.assert_allclose(r.joints[13].axis, [0, -1, 0])
    assert [c.parent for c in r.contacts] == [6, 13]
    for c in r.contacts:
        np.testing.assert_allclose(c.p, [0, 0, -0.1])
        np.testing.assert_allclose(c.R, np.eye(3))
    assert [c.name for c in r.contacts] == ["rigid_contact_right", "rigid_contact_left"]


def test_three_finger_design():
    r = load_robot("three_finger_hand")
    assert [c.name for c in r.contacts] == ["point_contact_1", "point_contact_2", "point_contact_3"]
    assert [c.parent for c in r.contacts] == [3, 7, 11]
    masses = [j.mass for j in r.joints]
    np.testing.assert_allclose(masses, [0.01, 0.04, 0.03, 0.02] * 3)
    for f in range(3):
        j = r.joints[4 * f:4 * f + 4]
        assert j[0].parent == -1 and [x.parent for x in j[1:]] == [4 * f, 4 * f + 1, 4 * f + 2]
        np.testing.assert_allclose(np.linalg.norm(j[0].origin_p), 0.05)
        for x, length in zip(j[1:], (0.05, 0.035, 0.03)):
            np.testing.assert_allclose(x.com, [0, 0, length / 2])
            ev = np.linalg.eigvalsh(x.inertia)
            assert np.all(ev > 0)
            assert ev[0] + ev[1] >= ev[2]  # triangle inequality of a physical inertia


@pytest.mark.parametrize("name", SHIPPED_ROBOTS)
def test_bodies_match_pinocchio(name):
    r = load_robot(name)
    model = pin.buildModelFromUrdf(str(r.urdf_path))
    assert list(model.names)[1:] == r.joint_names
    for i, j in enumerate(r.joints):
        Y = model.inertias[i + 1]
        assert Y.mass == pytest.approx(j.mass, abs=1e-14)
        if j.mass > 0:
            np.testing.assert_allclose(Y.lever, j.com, atol=1e-14)
        np.testing.assert_allclose(Y.inertia, j.inertia, atol=1e-14)
        assert model.parents[i + 1] == j.parent + 1


# ---- merging of fixed links, compared with Pinocchio ------------------------------------

MERGE_URDF = """<?xml version="1.0"?>
<robot name="merge_test">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/>
    <origin xyz="0.1 0.2 0.3" rpy="0.3 -0.2 0.5"/><axis xyz="0 0.6 0.8"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  <link name="l1">
    <inertial><origin xyz="0.01 0.02 0.03" rpy="0.1 0.2 0.3"/><mass value="1.5"/>
      <inertia ixx="0.02" ixy="0.001" ixz="0.002" iyy="0.03" iyz="0.003" izz="0.04"/></inertial>
  </link>
  <joint name="fix1" type="fixed">
    <parent link="l1"/><child link="l1b"/><origin xyz="0 0 0.2" rpy="0 0.4 0"/>
  </joint>
  <link name="l1b">
    <inertial><origin xyz="0.05 0 0" rpy="0 0 0.7"/><mass value="0.5"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.005"/></inertial>
  </link>
  <joint name="j2" type="prismatic">
    <parent link="l1b"/><child link="l2"/>
    <origin xyz="0 0.1 0" rpy="0 0 0.2"/><axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  <link name="l2">
    <inertial><origin xyz="0 0 0.1"/><mass value="0.8"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="tip" type="fixed">
    <parent link="l2"/><child link="point_contact_a"/><origin xyz="0 0 0.2" rpy="0.1 0 0"/>
  </joint>
  <link name="point_contact_a"/>
</robot>
"""


def test_fixed_link_merging_vs_pinocchio(tmp_path):
    p = tmp_path / "merge.urdf"
    p.write_text(MERGE_URDF)
    r = load_robot(p)
    assert r.name == "merge_test"
    assert [j.kind for j in r.joints] == ["revolute", "prismatic"]
    np.testing.assert_allclose(r.joints[0].axis, [0, 0.6, 0.8])
    model = pin.buildModelFromUrdf(str(p))
    for i, j in enumerate(r.joints):
        Y = model.inertias[i + 1]
        assert Y.mass == pytest.approx(j.mass)
        np.testing.assert_allclose(Y.lever, j.com, atol=1e-14)
        np.testing.assert_allclose(Y.inertia, j.inertia, atol=1e-14)
        X = model.jointPlacements[i + 1]
        np.testing.assert_allclose(X.rotation, j.origin_R, atol=1e-14)
        np.testing.assert_allclose(X.translation, j.origin_p, atol=1e-14)
    c = r.contacts[0]
    assert (c.name, c.kind, c.parent, c.rows) == ("point_contact_a", "point", 1, 3)
    F = model.frames[model.getFrameId("point_contact_a")].placement
    np.testing.assert_allclose(c.p, F.translation, atol=1e-14)
    np.testing.assert_allclose(c.R, F.rotation, atol=1e-14)


def test_a_model_is_shared_until_its_file_changes(tmp_path, monkeypatch):
    """One parse per file content: the same path and content give the same model, a rewrite
    (even of the same size, within one tick of the file clock) a new one; arrays are read-only."""
    p = tmp_path / "merge.urdf"
    p.write_text(MERGE_URDF)
    r = load_robot(p)
    assert load_robot(p) is r and load_robot(str(p)) is r
    assert load_robot(p, ["point_contact_a"], "rigid") is not r  # other contact frames: another model
    for a in (r.gravity, r.joints[0].origin_R, r.joints[1].axis, r.joints[0].inertia, r.contacts[0].p):
        with pytest.raises(ValueError, match="read-only"):
            a[0] = 1.0
    heavier = MERGE_URDF.replace('mass value="0.8"', 'mass value="1.8"')
    assert heavier != MERGE_URDF and len(heavier) == len(MERGE_URDF)
    p.write_text(heavier)
    r2 = load_robot(p)
    assert r2 is not r and r2.joints[1].mass == pytest.approx(r.joints[1].mass + 1.0)
    monkeypatch.chdir(tmp_path)  # the same file by a relative path: its own model, with its own urdf_path
    assert load_robot("merge.urdf").urdf_path == Path("merge.urdf")


def test_rpy_to_matrix_vs_pinocchio():
    rpy = np.array([0.3, -0.7, 1.9])
    np.testing.assert_allclose(rpy_to_matrix(rpy), pin.rpy.rpyToMatrix(rpy), atol=1e-15)


# ---- errors -------------------------------------------------------------------------------

def _write(tmp_path: Path, body: str, name: str = "bad.urdf") -> Path:
    p = tmp_path / name
    p.write_text(body)
    return p


def _chain(joint_type="revolute", extra="", axis='<axis xyz="1 0 0"/>'):
    return (f'<robot name="r"><link name="a"/><link name="b"/>'
            f'<joint name="j" type="{joint_type}"><parent link="a"/><child link="b"/>{axis}</joint>{extra}</robot>')


def test_unknown_robot_name():
    with pytest.raises(ValueError, match="unknown robot 'no_such_robot'.*two_arm_humanoid"):
        load_robot("no_such_robot")


def test_missing_urdf_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.urdf"):
        load_robot(tmp_path / "missing.urdf")


@pytest.mark.parametrize(
    "body,match",
    [
        ("", "not valid XML"),
        ("<robot><link name='a'></robot>", "not valid XML"),
        (_chain("floating"), "unsupported type 'floating'"),
        (_chain("planar"), "unsupported type 'planar'"),
        (_chain(axis='<axis xyz="0 0 0"/>'), "zero axis"),
        ('<robot name="r"><link name="a"/><link name="b"/></robot>', "exactly one root link"),
        ('<robot name="r"><link name="a"/><link name="b"/><link name="c"/>'
         '<joint name="j" type="revolute"><parent link="b"/><child link="c"/></joint>'
         '<joint name="k" type="revolute"><parent link="c"/><child link="b"/></joint></robot>',
         "exactly one root link|not connected"),
        ('<robot name="r"><link name="a"/><link name="point_contact_1"/>'
         '<joint name="j" type="fixed"><parent link="a"/><child link="point_contact_1"/></joint></robot>',
         "fixed to the base"),
        (_chain(extra='<link name="point_contact_1"/><link name="rigid_contact_2"/>'
                '<joint name="f1" type="fixed"><parent link="b"/><child link="point_contact_1"/></joint>'
                '<joint name="f2" type="fixed"><parent link="b"/><child link="rigid_contact_2"/></joint>'),
         "mixes rigid_contact_ and point_contact_"),
        (_chain(axis='<axis xyz="1 0"/>'), "expected 3 numbers"),
    ],
    ids=["empty", "unclosed", "floating", "planar", "zero_axis", "two_roots", "cycle", "contact_on_base",
         "mixed_contacts", "short_vector"],
)
def test_malformed_urdf(tmp_path, body, match):
    p = _write(tmp_path, body)
    with pytest.raises(ValueError, match=match):
        load_robot(p)


def test_joint_without_parent(tmp_path):
    p = _write(tmp_path, '<robot name="r"><link name="a"/><link name="b"/>'
                         '<joint name="j" type="revolute"><child link="b"/></joint></robot>')
    with pytest.raises(ValueError, match="bad.urdf"):
        load_robot(p)


def test_undeclared_child_link(tmp_path):
    p = _write(tmp_path, '<robot name="r"><link name="a"/>'
                         '<joint name="j" type="revolute"><parent link="a"/><child link="b"/></joint></robot>')
    with pytest.raises(ValueError, match="bad.urdf"):
        load_robot(p)


def test_negative_mass_rejected(tmp_path):
    p = _write(tmp_path, _chain(extra="").replace('<link name="b"/>',
                                                  '<link name="b"><inertial><mass value="-1"/></inertial></link>'))
    with pytest.raises(ValueError, match="mass"):
        load_robot(p)


def test_non_numeric_value_names_file(tmp_path):
    p = _write(tmp_path, _chain(axis='<axis xyz="1 x 0"/>'))
    with pytest.raises(ValueError, match="bad.urdf"):
        load_robot(p)


def test_link_with_two_parent_joints(tmp_path):
    p = _write(tmp_path, '<robot name="r"><link name="a"/><link name="b"/>'
                         '<joint name="j" type="revolute"><parent link="a"/><child link="b"/></joint>'
                         '<joint name="k" type="revolute"><parent link="a"/><child link="b"/></joint></robot>')
    with pytest.raises(ValueError, match="bad.urdf"):
        load_robot(p)


# ---------------------------------------------------------------- documented start pose
def test_documented_q0_of_the_two_arm_robot_is_the_paper_pose():
    from robot_model.urdf import documented_q0
    q = documented_q0(load_robot("two_arm_humanoid"))
    expected = np.zeros(14)
    expected[[3, 10]] = np.pi / 2  # q4 = q11 = 90 deg (DESIGN.md sec. 4)
    np.testing.assert_array_equal(q, expected)


@pytest.mark.parametrize("comment, expected", [
    ("", [0.0]),                                   # no comment: zeros
    ("<!-- q0 = [0.25] -->", [0.25]),              # radians by default
    ("<!-- q0: (30) deg -->", [np.pi / 6]),
    ("<!-- q1 = 3, not a start pose -->", [0.0]),
])
def test_documented_q0_parses_the_urdf_comment(tmp_path, comment, expected):
    from robot_model.urdf import documented_q0
    p = _write(tmp_path, _chain().replace('<robot name="r">', '<robot name="r">' + comment), "r.urdf")
    np.testing.assert_allclose(documented_q0(load_robot(p)), expected, rtol=0, atol=1e-15)
