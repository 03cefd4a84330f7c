"""Tests of the robot's C rigid-body model (``robot_model/c/rbd.c``, compiled into the controller).

Oracles: Pinocchio (frame placements, Jacobians, classical accelerations, CRBA, RNEA) built
from the same URDF file; central finite differences of the C forward kinematics; the
Lagrangian identity c = Mdot qd - 1/2 d(qd^T M qd)/dq + dV/dq with finite differences; the
paper's start pose (DESIGN.md sec. 2) and the documented q0 of the three-finger hand.
"""
from __future__ import annotations

import ctypes

import numpy as np
import pytest

from clib import core_library, ptr
from robot_model.so3 import rotation_vector
from robot_model.urdf import load_robot

import pinocchio as pin

ROBOTS = ("two_arm_humanoid", "three_finger_hand", "general_tree")

#: A test-only tree exercising what the shipped robots do not: rotated joint origins,
#: general (non-coordinate) axes, prismatic joints, branching, fixed links with mass and
#: contacts on different branches and at different depths.
GENERAL_TREE_URDF = """<?xml version="1.0"?>
<robot name="general_tree">
  <link name="base"/>
  <joint name="a1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0.1 -0.2 0.3" rpy="0.3 -0.2 0.5"/><axis xyz="0 0.6 0.8"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="l1"><inertial><origin xyz="0.05 0.02 -0.1" rpy="0.1 0.2 0.3"/><mass value="1.5"/>
    <inertia ixx="0.02" ixy="0.001" ixz="0.002" iyy="0.03" iyz="0.003" izz="0.04"/></inertial></link>
  <joint name="a2" type="prismatic"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0.1 -0.2" rpy="0 0.4 0"/><axis xyz="0.48 0.6 0.64"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <link name="l2"><inertial><origin xyz="0 0 -0.1"/><mass value="0.8"/>
    <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.001"/></inertial></link>
  <joint name="fx" type="fixed"><parent link="l2"/><child link="l2b"/><origin xyz="0.1 0 0" rpy="0 0 0.7"/></joint>
  <link name="l2b"><inertial><origin xyz="0.02 0 0" rpy="0.5 0 0"/><mass value="0.3"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.0015"/></inertial></link>
  <joint name="a3" type="revolute"><parent link="l2b"/><child link="l3"/>
    <origin xyz="0 0 -0.25" rpy="-0.6 0.1 0.2"/><axis xyz="0 0 -1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="l3"><inertial><origin xyz="0 0.03 -0.12"/><mass value="0.6"/>
    <inertia ixx="0.003" ixy="0.0002" ixz="0" iyy="0.003" iyz="0" izz="0.0008"/></inertial></link>
  <joint name="c1" type="fixed"><parent link="l3"/><child link="rigid_contact_a"/>
    <origin xyz="0.01 0.02 -0.2" rpy="0.2 0.3 -0.4"/></joint>
  <link name="rigid_contact_a"/>
  <joint name="b1" type="revolute"><parent link="l1"/><child link="m1"/>
    <origin xyz="-0.1 0 -0.3" rpy="0 0 0"/><axis xyz="-0.6 0 0.8"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="m1"><inertial><origin xyz="0 0 -0.15"/><mass value="1.1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.002"/></inertial></link>
  <joint name="b2" type="prismatic"><parent link="m1"/><child link="m2"/>
    <origin xyz="0 0 -0.3" rpy="1.0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <link name="m2"><inertial><origin xyz="0.01 0 -0.05"/><mass value="0.4"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.0005"/></inertial></link>
  <joint name="c2" type="fixed"><parent link="m2"/><child link="rigid_contact_b"/>
    <origin xyz="0 0.05 -0.1" rpy="0 -0.5 0"/></joint>
  <link name="rigid_contact_b"/>
</robot>
"""


def _robot_source(name: str, tmp_dir) -> str:
    if name != "general_tree":
        return name
    path = tmp_dir / "general_tree.urdf"
    path.write_text(GENERAL_TREE_URDF)
    return str(path)
GRAVITY = np.array([0.0, 0.0, -9.81])
SEEDS = (0, 1, 2)


def _rbd_struct(nq: int) -> type[ctypes.Structure]:
    """ctypes mirror of ``RbdData`` (all doubles, so no padding)."""
    d = ctypes.c_double

    class RbdData(ctypes.Structure):
        _fields_ = [
            ("R", d * 9 * nq), ("p", d * 3 * nq), ("z", d * 3 * nq), ("w", d * 3 * nq),
            ("v", d * 3 * nq), ("ab", d * 3 * nq), ("lb", d * 3 * nq),
            ("q", d * nq), ("qd", d * nq),
            ("rc", d * 3 * nq), ("com", d * 3 * nq), ("Iw", d * 9 * nq),
        ]

    return RbdData


class CModel:
    """Thin numpy wrapper over the C rigid-body functions for one robot."""

    def __init__(self, robot: str):
        self.robot = load_robot(robot)
        self.lib = core_library(robot, sources=("linalg.c", "rbd.c"))
        self.nq = self.robot.nq
        self.nc = self.robot.n_contacts
        self.rows = self.robot.contact_rows
        self.lib.rbd_data_size.restype = ctypes.c_ulong
        self.data = _rbd_struct(self.nq)()
        assert ctypes.sizeof(self.data) == self.lib.rbd_data_size()
        self.dp = ctypes.byref(self.data)

    def forward(self, q, qd=None):
        q = np.ascontiguousarray(q, dtype=float)
        qd = np.zeros(self.nq) if qd is None else np.ascontiguousarray(qd, dtype=float)
        self.lib.rbd_forward(ptr(q), ptr(qd), self.dp)
        return self

    def pose(self, c):
        R, p = np.zeros(9), np.zeros(3)
        self.lib.rbd_contact_pose(self.dp, c, ptr(R), ptr(p))
        return R.reshape(3, 3), p

    def jacobian(self, c):
        J = np.zeros((self.rows, self.nq))
        self.lib.rbd_contact_jacobian(self.dp, c, ptr(J))
        return J

    def jdot_qd(self, c):
        a = np.zeros(self.rows)
        self.lib.rbd_contact_jdot_qd(self.dp, c, ptr(a))
        return a

    def mass_matrix(self):
        M = np.zeros((self.nq, self.nq))
        self.lib.rbd_mass_matrix(self.dp, ptr(M))
        return M

    def bias(self, gravity=GRAVITY):
        c = np.zeros(self.nq)
        g = np.ascontiguousarray(gravity, dtype=float)
        self.lib.rbd_bias_forces(self.dp, ptr(g), ptr(c))
        return c

    def com(self):
        return np.array(self.data.com).reshape(self.nq, 3)


@pytest.fixture(scope="module", params=ROBOTS)
def models(request, tmp_path_factory):
    cm = CModel(_robot_source(request.param, tmp_path_factory.mktemp("urdf")))
    pm = pin.buildModelFromUrdf(str(cm.robot.urdf_path))
    return cm, pm, pm.createData()


def _random_state(nq, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(-np.pi, np.pi, nq), rng.uniform(-2.0, 2.0, nq)


def _rel(a, b):
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)


def test_pinocchio_model_matches(models):
    cm, pm, _ = models
    assert pm.nq == cm.nq
    assert [pm.names[i + 1] for i in range(cm.nq)] == cm.robot.joint_names


@pytest.mark.parametrize("seed", SEEDS)
def test_contact_pose_vs_pinocchio(models, seed):
    cm, pm, pd = models
    q, _ = _random_state(cm.nq, seed)
    cm.forward(q)
    pin.framesForwardKinematics(pm, pd, q)
    for c, ct in enumerate(cm.robot.contacts):
        R, p = cm.pose(c)
        X = pd.oMf[pm.getFrameId(ct.name)]
        np.testing.assert_allclose(p, X.translation, atol=1e-14)
        np.testing.assert_allclose(R, X.rotation, atol=1e-14)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)


@pytest.mark.parametrize("seed", SEEDS)
def test_joint_frames_vs_pinocchio(models, seed):
    cm, pm, pd = models
    q, _ = _random_state(cm.nq, seed)
    cm.forward(q)
    pin.forwardKinematics(pm, pd, q)
    R = np.array(cm.data.R).reshape(cm.nq, 3, 3)
    p = np.array(cm.data.p).reshape(cm.nq, 3)
    for i in range(cm.nq):
        np.testing.assert_allclose(p[i], pd.oMi[i + 1].translation, atol=1e-14)
        np.testing.assert_allclose(R[i], pd.oMi[i + 1].rotation, atol=1e-14)


@pytest.mark.parametrize("seed", SEEDS)
def test_jacobian_vs_finite_differences(models, seed):
    cm, _, _ = models
    q, _ = _random_state(cm.nq, seed)
    h = 1e-6
    for c in range(cm.nc):
        J = cm.forward(q).jacobian(c)
        Jfd = np.zeros_like(J)
        for j in range(cm.nq):
            dq = np.zeros(cm.nq)
            dq[j] = h
            Rp, pp = cm.forward(q + dq).pose(c)
            Rm, pm_ = cm.forward(q - dq).pose(c)
            Jfd[:3, j] = (pp - pm_) / (2 * h)
            if cm.rows == 6:
                Jfd[3:, j] = rotation_vector(Rp @ Rm.T) / (2 * h)
        assert _rel(J, Jfd) < 1e-8, (c, _rel(J, Jfd))


@pytest.mark.parametrize("seed", SEEDS)
def test_jacobian_vs_pinocchio(models, seed):
    cm, pm, pd = models
    q, _ = _random_state(cm.nq, seed)
    cm.forward(q)
    pin.computeJointJacobians(pm, pd, q)
    pin.updateFramePlacements(pm, pd)
    for c, ct in enumerate(cm.robot.contacts):
        Jp = pin.getFrameJacobian(pm, pd, pm.getFrameId(ct.name), pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(cm.jacobian(c), Jp[: cm.rows], atol=1e-13)


@pytest.mark.parametrize("seed", SEEDS)
def test_jdot_qd_vs_finite_differences(models, seed):
    cm, _, _ = models
    q, qd = _random_state(cm.nq, seed)
    eps = 1e-6
    for c in range(cm.nc):
        a = cm.forward(q, qd).jdot_qd(c)
        Jp = cm.forward(q + eps * qd).jacobian(c)
        Jm = cm.forward(q - eps * qd).jacobian(c)
        afd = (Jp - Jm) @ qd / (2 * eps)
        assert _rel(a, afd) < 1e-7, (c, _rel(a, afd))


@pytest.mark.parametrize("seed", SEEDS)
def test_jdot_qd_vs_pinocchio(models, seed):
    cm, pm, pd = models
    q, qd = _random_state(cm.nq, seed)
    cm.forward(q, qd)
    pin.forwardKinematics(pm, pd, q, qd, np.zeros(cm.nq))
    for c, ct in enumerate(cm.robot.contacts):
        acc = pin.getFrameClassicalAcceleration(pm, pd, pm.getFrameId(ct.name), pin.LOCAL_WORLD_ALIGNED)
        ref = np.r_[acc.linear, acc.angular][: cm.rows]
        assert _rel(cm.jdot_qd(c), ref) < 1e-12


def test_velocities_match_jacobian(models):
    """Joint-frame velocities of rbd_forward equal J qd (contact velocity via J)."""
    cm, pm, pd = models
    q, qd = _random_state(cm.nq, 7)
    cm.forward(q, qd)
    pin.forwardKinematics(pm, pd, q, qd)
    for i in range(cm.nq):
        vel = pin.getVelocity(pm, pd, i + 1, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(np.array(cm.data.w[i]), vel.angular, atol=1e-12)
        np.testing.assert_allclose(np.array(cm.data.v[i]), vel.linear, atol=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
def test_mass_matrix_vs_crba(models, seed):
    cm, pm, pd = models
    q, _ = _random_state(cm.nq, seed)
    M = cm.forward(q).mass_matrix()
    Mp = pin.crba(pm, pd, q)
    Mp = np.triu(Mp) + np.triu(Mp, 1).T
    assert _rel(M, Mp) < 1e-9
    np.testing.assert_array_equal(M, M.T)
    assert np.linalg.eigvalsh(M).min() > 0


@pytest.mark.parametrize("seed", SEEDS)
def test_bias_vs_rnea(models, seed):
    cm, pm, pd = models
    q, qd = _random_state(cm.nq, seed)
    c = cm.forward(q, qd).bias()
    cp = pin.rnea(pm, pd, q, qd, np.zeros(cm.nq))
    assert _rel(c, cp) < 1e-9


def test_bias_lagrangian_identity(models):
    """c = Mdot qd - 1/2 d(qd^T M qd)/dq + dV/dq, all derivatives by central differences."""
    cm, _, _ = models
    q, qd = _random_state(cm.nq, 11)
    masses = np.array([j.mass for j in cm.robot.joints])
    h = 1e-6

    def M_at(x):
        return cm.forward(x).mass_matrix()

    def V_at(x):
        return -masses @ (cm.forward(x).com() @ GRAVITY)

    Mdot = (M_at(q + h * qd) - M_at(q - h * qd)) / (2 * h)
    dT = np.zeros(cm.nq)
    dV = np.zeros(cm.nq)
    for k in range(cm.nq):
        e = np.zeros(cm.nq)
        e[k] = h
        dT[k] = (qd @ M_at(q + e) @ qd - qd @ M_at(q - e) @ qd) / (2 * h)
        dV[k] = (V_at(q + e) - V_at(q - e)) / (2 * h)
    ref = Mdot @ qd - 0.5 * dT + dV
    c = cm.forward(q, qd).bias()
    assert _rel(c, ref) < 1e-7
    # gravity part alone
    g = cm.forward(q).bias()
    assert _rel(g, dV) < 1e-7


def test_kinetic_energy_from_frames(models):
    """1/2 qd^T M qd equals the sum of body kinetic energies from COM/rotation differences."""
    cm, _, _ = models
    q, qd = _random_state(cm.nq, 5)
    h = 1e-6
    M = cm.forward(q).mass_matrix()
    cp = cm.forward(q + h * qd).com()
    Rp = np.array(cm.data.R).reshape(cm.nq, 3, 3)
    cmn = cm.forward(q - h * qd).com()
    Rm = np.array(cm.data.R).reshape(cm.nq, 3, 3)
    cm.forward(q)
    R0 = np.array(cm.data.R).reshape(cm.nq, 3, 3)
    T = 0.0
    for i, jt in enumerate(cm.robot.joints):
        v = (cp[i] - cmn[i]) / (2 * h)
        w = rotation_vector(Rp[i] @ Rm[i].T) / (2 * h)
        Iw = R0[i] @ jt.inertia @ R0[i].T
        T += 0.5 * jt.mass * v @ v + 0.5 * w @ Iw @ w
    assert abs(0.5 * qd @ M @ qd - T) / T < 1e-8


def test_gravity_direction_is_an_argument(models):
    """bias forces with zero velocity are linear in the gravity vector passed in."""
    cm, _, _ = models
    q, _ = _random_state(cm.nq, 3)
    cm.forward(q)
    gx, gz = cm.bias(np.array([1.0, 0, 0])), cm.bias(np.array([0, 0, 1.0]))
    np.testing.assert_allclose(cm.bias(np.array([2.0, 0, -3.0])), 2 * gx - 3 * gz, atol=1e-12)
    np.testing.assert_array_equal(cm.bias(np.zeros(3)), np.zeros(cm.nq))


def test_bad_contact_index_gives_zeros(models):
    cm, _, _ = models
    q, qd = _random_state(cm.nq, 0)
    cm.forward(q, qd)
    for c in (-1, cm.nc, 1000):
        assert not np.any(cm.jacobian(c))
        assert not np.any(cm.jdot_qd(c))
        R, p = cm.pose(c)
        np.testing.assert_array_equal(R, np.eye(3))
        np.testing.assert_array_equal(p, np.zeros(3))


def test_paper_start_pose():
    """DESIGN.md sec. 2: q4 = q11 = 90 deg -> hands at (+-0.2, 0.5, -0.4), rotated 90 deg about x."""
    cm = CModel("two_arm_humanoid")
    q = np.zeros(14)
    q[3] = q[10] = np.pi / 2
    cm.forward(q)
    Rx90 = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], dtype=float)
    for c, x in ((0, 0.2), (1, -0.2)):
        R, p = cm.pose(c)
        np.testing.assert_allclose(p, [x, 0.5, -0.4], atol=1e-15)
        np.testing.assert_allclose(R, Rx90, atol=1e-15)


def test_three_finger_documented_q0():
    """The URDF comment's q0: fingertips on a 0.07 m sphere at (0, 0, 0.104729), not collinear."""
    cm = CModel("three_finger_hand")
    q0 = np.tile([0.0, -0.25, 0.45, 0.5485], 3)
    cm.forward(q0)
    P = np.array([cm.pose(c)[1] for c in range(3)])
    centre = np.array([0.0, 0.0, 0.104729])
    np.testing.assert_allclose(np.linalg.norm(P - centre, axis=1), 0.035, atol=2e-6)
    np.testing.assert_allclose(P[:, 2], centre[2], atol=1e-6)  # on the equator
    area = 0.5 * np.linalg.norm(np.cross(P[1] - P[0], P[2] - P[0]))
    assert area > 1e-3  # equilateral, side 0.0606 m: area 1.59e-3 m^2
    np.testing.assert_allclose(P[0], [0.0, 0.035, 0.104729], atol=2e-6)
    np.testing.assert_allclose(P[1], [-0.030311, -0.0175, 0.104729], atol=2e-6)
    np.testing.assert_allclose(P[2], [0.030311, -0.0175, 0.104729], atol=2e-6)
