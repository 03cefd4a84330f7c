"""The object frame of point-contact robots (``law_triangle_frame``, docs/architecture.md
"Object frame") for 2 and 4 fingertips, on tiny URDFs generated here.

Oracle: the rule as the documentation states it, written again in numpy.  Coordinates past
the contacts the rule may read are filled with NaN, so reading them shows up as NaN.
"""
from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np
import pytest

from clib import core_library, ptr
from robot_model.urdf import load_robot


def finger_urdf(path: Path, n: int) -> Path:
    """Write a robot with ``n`` two-joint fingers, each ending in ``point_contact_k``."""
    parts = ['<?xml version="1.0"?>', f'<robot name="fingers{n}">',
             '<link name="base"><inertial><mass value="1"/>'
             '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>']
    for k in range(1, n + 1):
        a = 2 * np.pi * (k - 1) / n
        parts += [
            f'<joint name="q{k}" type="revolute"><parent link="base"/><child link="l{k}"/>'
            f'<origin xyz="{0.05 * np.cos(a):.6f} {0.05 * np.sin(a):.6f} 0" rpy="0 0 {a + np.pi:.6f}"/>'
            '<axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="5" velocity="10"/></joint>',
            f'<link name="l{k}"><inertial><origin xyz="0 0 0.025"/><mass value="0.05"/>'
            '<inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-6"/></inertial></link>',
            f'<joint name="q{k}b" type="revolute"><parent link="l{k}"/><child link="m{k}"/>'
            '<origin xyz="0 0 0.05"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="5" velocity="10"/></joint>',
            f'<link name="m{k}"><inertial><origin xyz="0 0 0.025"/><mass value="0.05"/>'
            '<inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-6"/></inertial></link>',
            f'<joint name="tip{k}" type="fixed"><parent link="m{k}"/><child link="point_contact_{k}"/>'
            '<origin xyz="0 0 0.05"/></joint>',
            f'<link name="point_contact_{k}"/>',
        ]
    parts.append("</robot>")
    path.write_text("\n".join(parts))
    return path


@pytest.fixture(scope="module")
def libs(tmp_path_factory) -> dict[int, ctypes.CDLL]:
    d = tmp_path_factory.mktemp("urdf")
    out = {}
    for n in (2, 4):
        urdf = finger_urdf(d / f"fingers{n}.urdf", n)
        model = load_robot(urdf)
        assert model.n_contacts == n and model.contact_rows == 3
        out[n] = core_library(str(urdf))
    return out


def _frame_c(lib, nc: int, pc: np.ndarray) -> np.ndarray:
    R = np.zeros(9)
    lib.law_triangle_frame(ctypes.c_int(nc), ptr(np.ascontiguousarray(pc, dtype=float)), ptr(R))
    return R.reshape(3, 3)


def _two_point_oracle(p1, p2) -> np.ndarray:
    x = p2 - p1
    x = x / np.linalg.norm(x) if np.linalg.norm(x) > 0 else np.array([1.0, 0, 0])
    for u in (np.array([0, 0, 1.0]), np.array([0, 1.0, 0])):
        z = u - (u @ x) * x
        if np.linalg.norm(z) >= 1e-6:
            break
    z /= np.linalg.norm(z)
    return np.column_stack([x, np.cross(z, x), z])


def _triangle_oracle(p1, p2, p3) -> np.ndarray:
    x = (p2 - p1) / np.linalg.norm(p2 - p1)
    z = np.cross(p2 - p1, p3 - p1)
    z /= np.linalg.norm(z)
    return np.column_stack([x, np.cross(z, x), z])


def _is_rotation(R):
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12) and np.isclose(np.linalg.det(R), 1.0, atol=1e-12)


def test_two_point_contacts_use_the_level_rule_and_read_only_two_points(libs):
    rng = np.random.default_rng(1)
    for _ in range(50):
        pc = np.full(4 * 3, np.nan)  # anything past the two contacts would poison R
        pc[:6] = rng.normal(size=6)
        R = _frame_c(libs[2], 2, pc)
        assert np.all(np.isfinite(R))
        _is_rotation(R)
        np.testing.assert_allclose(R, _two_point_oracle(pc[:3], pc[3:6]), atol=1e-12)
        assert abs(R[2, 1]) < 1e-12  # y is horizontal: the frame is level about p1 p2
    # a horizontal pair: x along the pair, z = world up
    pc = np.r_[0.0, 0.0, 0.1, 0.0, 0.07, 0.1, np.full(6, np.nan)]
    np.testing.assert_allclose(_frame_c(libs[2], 2, pc), [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)
    # a vertical pair: z = world +y
    pc = np.r_[0.0, 0.0, 0.0, 0.0, 0.0, 0.2, np.full(6, np.nan)]
    np.testing.assert_allclose(_frame_c(libs[2], 2, pc), [[0, 1, 0], [0, 0, 1], [1, 0, 0]], atol=1e-15)
    # coincident points: world +x, level
    pc = np.r_[0.1, 0.2, 0.3, 0.1, 0.2, 0.3, np.full(6, np.nan)]
    np.testing.assert_allclose(_frame_c(libs[2], 2, pc), np.eye(3), atol=1e-15)


def test_four_point_contacts_take_the_first_three(libs):
    rng = np.random.default_rng(2)
    for _ in range(50):
        pc = rng.normal(size=12)
        R = _frame_c(libs[4], 4, pc)
        _is_rotation(R)
        np.testing.assert_allclose(R, _triangle_oracle(pc[:3], pc[3:6], pc[6:9]), atol=1e-12)
        pc[9:] = np.nan  # the fourth contact does not enter the orientation
        np.testing.assert_array_equal(_frame_c(libs[4], 4, pc), R)


def test_collinear_first_three_fall_back_to_the_two_point_rule(libs):
    p1, p2 = np.array([0.0, 0.0, 0.1]), np.array([0.03, 0.04, 0.1])
    pc = np.r_[p1, p2, p1 + 2.5 * (p2 - p1), 0.3, 0.1, 0.0]
    R = _frame_c(libs[4], 4, pc)
    _is_rotation(R)
    np.testing.assert_allclose(R, _two_point_oracle(p1, p2), atol=1e-12)


@pytest.mark.parametrize("n", [2, 4])
def test_captured_pose_is_centroid_and_frame(libs, n):
    """At the capture the object pose is the centroid of the contacts with the frame above."""
    lib = libs[n]
    rng = np.random.default_rng(3 + n)
    pc = rng.normal(size=3 * n)
    Rc = np.tile(np.eye(3).ravel(), n)  # fingertip orientations do not matter
    off_p, off_R = np.zeros(3 * n), np.zeros(9 * n)
    lib.law_capture_offsets(0, n, ptr(Rc), ptr(pc), ptr(off_p), ptr(off_R))
    R_O, p_O = np.zeros(9), np.zeros(3)
    lib.law_object_pose(0, n, ptr(Rc), ptr(pc), ptr(off_p), ptr(off_R), ptr(R_O), ptr(p_O))
    np.testing.assert_allclose(p_O, pc.reshape(n, 3).mean(axis=0), atol=1e-12)
    np.testing.assert_allclose(R_O.reshape(3, 3), _frame_c(lib, n, pc), atol=1e-12)


def test_two_finger_fmu_rejects_the_grasp_clearly(tmp_path):
    """A whole FMU of a 2-finger robot with one joint per finger (nq = 2) builds, and
    exitInitializationMode fails with the "degenerate grasp" error (docs/architecture.md:
    with two point contacts G loses column rank, G^T G in (19) is singular), instead of
    reading past the contact arrays.  Strict by default (Error state); with ``lenient_errors``
    the instance stays usable (still in initialization)."""
    from fmpy import extract
    from fmpy.fmi1 import FMICallException

    from fmu_controller.package import build_fmu
    from fmu_helpers import Driver

    urdf = tmp_path / "one2.urdf"
    parts = ['<?xml version="1.0"?>', '<robot name="one2">',
             '<link name="base"><inertial><mass value="1"/>'
             '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>']
    for k in (1, 2):
        parts += [
            f'<joint name="q{k}" type="revolute"><parent link="base"/><child link="l{k}"/>'
            f'<origin xyz="{0.04 * (2 * k - 3)} 0 0"/><axis xyz="0 1 0"/>'
            '<limit lower="-1" upper="1" effort="5" velocity="10"/></joint>',
            f'<link name="l{k}"><inertial><origin xyz="0 0 0.025"/><mass value="0.05"/>'
            '<inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-6"/></inertial></link>',
            f'<joint name="t{k}" type="fixed"><parent link="l{k}"/><child link="point_contact_{k}"/>'
            '<origin xyz="0 0 0.05"/></joint>',
            f'<link name="point_contact_{k}"/>',
        ]
    urdf.write_text("\n".join([*parts, "</robot>"]))
    for version in (2, 3):
        fmu = build_fmu(urdf, version, tmp_path / "fmu")
        d = Driver("one2", version, logging_on=True,
                   unzipdir=extract(str(fmu), unzipdir=str(tmp_path / f"x{version}")))
        # strict (the default): the failed exitInitializationMode puts the instance in the
        # FMI Error state, so a further set is refused
        d.enter_init()
        d.set("q", np.array([0.2, -0.1]))
        with pytest.raises(FMICallException):
            d.exit_init()
        assert "degenerate grasp" in d.log_text()
        with pytest.raises(FMICallException):
            d.set("q", np.array([0.1, 0.1]))
        d.free()
        # lenient_errors: the instance stays in initialization mode and accepts a corrected set
        d = Driver("one2", version, logging_on=True,
                   unzipdir=extract(str(fmu), unzipdir=str(tmp_path / f"y{version}")))
        d.enter_init()
        d.set("lenient_errors", True)
        d.set("q", np.array([0.2, -0.1]))
        with pytest.raises(FMICallException):
            d.exit_init()
        assert "degenerate grasp" in d.log_text()
        d.set("q", np.array([0.1, 0.1]))  # still in initialization mode: set is accepted
        d.free()
