"""Tests of one controller instance (``fmu_controller/c/model.c`` over ``law.c``) through ctypes.

The plant that stands in for the robot is Pinocchio (M, c, contact Jacobians, J_dot q_dot),
independent of the C rigid-body model; the object-space quantities (G, h, F, dy, y_dd*)
are recomputed in numpy from DESIGN.md sec. 3 as oracles.
"""
from __future__ import annotations

import ctypes
import re

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from clib import core_library
from robot_model.so3 import skew
from robot_model.urdf import documented_q0, load_robot
from fmu_controller.variables import ENUMERATIONS, VARIABLES

MODEL_OK, MODEL_ERROR = 0, 3
DEG = np.pi / 180


class VarInfo(ctypes.Structure):
    """Mirror of ``VarInfo`` in the generated ``model_vars.h``."""

    _fields_ = [("name", ctypes.c_char_p), ("vr", ctypes.c_uint), ("size", ctypes.c_uint), ("type", ctypes.c_int),
                ("causality", ctypes.c_int), ("variability", ctypes.c_int), ("offset", ctypes.c_size_t),
                ("items", ctypes.POINTER(ctypes.c_int)), ("n_items", ctypes.c_uint)]


LOGGER = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)


class Instance:
    """A ``Model`` held in a ctypes buffer; variables read/written by name as numpy views."""

    def __init__(self, robot: str, **params):
        lib = self.lib = core_library(robot)
        lib.model_sizeof.restype = ctypes.c_ulong
        lib.model_do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double]
        lib.model_debug_array.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.POINTER(ctypes.c_double),
                                          ctypes.c_int]
        self.buf = (ctypes.c_char * lib.model_sizeof())()
        table = (VarInfo * len(VARIABLES)).in_dll(lib, "model_var_table")
        self.vars = {t.name.decode(): (t.offset, t.size, t.type) for t in table}
        self.log: list[tuple[int, str, str]] = []
        self._cb = LOGGER(lambda env, st, cat, msg: self.log.append((st, cat.decode(), msg.decode())))
        lib.model_set_logger(self.buf, self._cb, None)
        lib.model_reset(self.buf)
        for k, v in params.items():
            self[k] = v

    def __getitem__(self, name: str) -> np.ndarray:
        off, n, typ = self.vars[name]
        return np.frombuffer(self.buf, dtype=np.float64 if typ == 0 else np.int32, count=n, offset=off)

    def __setitem__(self, name: str, value) -> None:
        self[name][:] = value

    def init(self) -> int:
        return self.lib.model_exit_initialization(self.buf)

    def step(self, t: float = 0.0, h: float = 1e-3) -> int:
        return self.lib.model_do_step(self.buf, t, h)

    def debug(self, name: str) -> np.ndarray:
        out = np.zeros(4096)
        n = self.lib.model_debug_array(self.buf, name.encode(), out.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                                       out.size)
        assert n >= 0, name
        return out[:n].copy()

    def errors(self) -> list[str]:
        return [m for st, _, m in self.log if st == MODEL_ERROR]


# ---- robots, start poses, Pinocchio plant -------------------------------------------------------

def start_pose(robot: str) -> np.ndarray:
    """The start pose documented in the robot's URDF (the paper's pose for the two arms)."""
    return documented_q0(load_robot(robot))


ROBOTS = ["two_arm_humanoid", "three_finger_hand"]  # shipped: a missing URDF fails, it is not skipped


class Plant:
    """Pinocchio model of the same URDF: the independent oracle for M, c, J, J_dot q_dot."""

    def __init__(self, robot: str):
        import pinocchio as pin

        self.pin = pin
        self.rm = load_robot(robot)
        self.model = pin.buildModelFromUrdf(str(self.rm.urdf_path))
        self.model.gravity.linear = np.asarray(self.rm.gravity, float)
        self.data = self.model.createData()
        self.fids = [self.model.getFrameId(c.name) for c in self.rm.contacts]
        self.rows = self.rm.contact_rows

    def evaluate(self, q, qd):
        pin, mo, da = self.pin, self.model, self.data
        M = pin.crba(mo, da, q)
        M = np.triu(M) + np.triu(M, 1).T
        c = pin.rnea(mo, da, q, qd, np.zeros_like(q))
        pin.forwardKinematics(mo, da, q, qd, np.zeros_like(q))
        pin.computeJointJacobians(mo, da, q)
        pin.updateFramePlacements(mo, da)
        J, Jd, pc = [], [], []
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for fid in self.fids:
            J.append(pin.getFrameJacobian(mo, da, fid, lwa)[: self.rows])
            a = pin.getFrameClassicalAcceleration(mo, da, fid, lwa)
            Jd.append(np.concatenate([a.linear, a.angular])[: self.rows])
            pc.append(da.oMf[fid].translation.copy())
        return M, c, np.vstack(J), np.concatenate(Jd), np.array(pc)


# ---- numpy oracles of the object-space quantities ----------------------------------------------

def grasp(r, rows):
    blocks = []
    for ri in r:
        blocks.append(np.hstack([np.eye(3), -skew(ri)]))
        if rows == 6:
            blocks.append(np.hstack([np.zeros((3, 3)), np.eye(3)]))
    return np.vstack(blocks)


def selection(task, mask=None):
    return np.array({1: [1] * 6, 2: [1, 1, 1, 0, 0, 0], 3: [0, 0, 0, 1, 1, 1]}.get(task, mask), bool)


def ydd_oracle(inst, G, yd):
    """y_dd* of (22) with F from (18) and dy from sec. II, all recomputed in numpy."""
    y = inst["y_est"]
    R = Rotation.from_euler("XYZ", y[3:]).as_matrix()
    Rref = Rotation.from_euler("XYZ", inst["y_ref"][3:]).as_matrix()
    dy = np.concatenate([y[:3] - inst["y_ref"][:3], Rotation.from_matrix(R @ Rref.T).as_rotvec()])
    g = inst["gravity"]
    rG = R @ inst["object_com"]
    F = -G.T @ inst["f"] - inst["object_mass"] * np.concatenate([g, np.cross(rG, g)])
    Mo, Bo, Ko = (inst[k].reshape(6, 6) for k in ("Mo", "Bo", "Ko"))
    return np.linalg.solve(Mo, F - inst["F_ref"] - Bo @ yd - Ko @ dy), F, dy


def setup_state(inst, robot, rng, scale=1.0):
    """Initialise at the start pose (captures the offsets), then move to a generic state."""
    q0 = start_pose(robot)
    inst["q"] = q0
    inst["q_ref"] = q0
    assert inst.init() == MODEL_OK, inst.log
    nq, nx = q0.size, inst["f"].size
    small = 0.05 if robot == "two_arm_humanoid" else 0.02
    inst["q"] = q0 + scale * rng.uniform(-small, small, nq)
    inst["qd"] = scale * rng.normal(scale=0.3, size=nq)
    inst["f"] = rng.normal(scale=3.0, size=nx)
    inst["q_ref"] = q0 + rng.uniform(-0.2, 0.2, nq)
    inst["y_ref"] = inst["y_est"] + rng.normal(scale=0.02, size=6)
    inst["F_ref"] = rng.normal(scale=1.0, size=6)
    inst["Kj"] = rng.uniform(0, 50, nq)
    # the oracles are the unclipped law: these random states may ask for more than the URDF
    # effort limits, the default tau_max (clipping has its own test below)
    inst["tau_max"] = np.zeros(nq)
    return inst["q"].copy(), inst["qd"].copy()


TASKS = [(1, None), (2, None), (3, None), (4, [1, 0, 1, 0, 1, 0]), (4, [0, 0, 1, 1, 1, 1])]


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("task,mask", TASKS)
@pytest.mark.parametrize("E_method", [0, 1])
def test_object_task_is_met_in_selected_dofs(robot, task, mask, E_method):
    """Plant qdd = M^-1 (tau + tau_f - c) with Pinocchio's M, c: S (y_dd - y_dd*) = 0."""
    rng = np.random.default_rng(task * 7 + E_method)
    inst = Instance(robot, task=task, E_method=E_method, kP=0.0, kI=0.0)
    if mask is not None:
        inst["task_mask"] = mask
    q, qd = setup_state(inst, robot, rng)
    assert inst.step() == MODEL_OK, inst.log
    plant = Plant(robot)
    M, c, J, Jd, pc = plant.evaluate(q, qd)
    f = inst["f"]
    tau_f = -J.T @ f
    qdd = np.linalg.solve(M, inst["tau"] + tau_f - c)
    np.testing.assert_allclose(qdd, inst["qdd_cmd"], rtol=1e-7, atol=1e-7 * (1 + np.abs(qdd).max()))

    pO = inst["y_est"][:3]
    r = pc - pO
    G = grasp(r, plant.rows)
    yd = np.linalg.lstsq(G, J @ qd, rcond=None)[0]  # (19)
    np.testing.assert_allclose(inst["yd_est"], yd, atol=1e-10)
    w = yd[3:]
    h = np.zeros(len(f))
    for i, ri in enumerate(r):
        h[plant.rows * i: plant.rows * i + 3] = np.cross(w, np.cross(w, ri))
    xdd = J @ qdd + Jd
    ydd, res, *_ = np.linalg.lstsq(G, xdd - h, rcond=None)
    assert np.linalg.norm(G @ ydd - (xdd - h)) < 1e-8 * (1 + np.linalg.norm(xdd))  # rigid-object consistent
    ydd_star, F, dy = ydd_oracle(inst, G, yd)
    np.testing.assert_allclose(inst["F_est"], F, atol=1e-10)
    np.testing.assert_allclose(inst["dy"], dy, atol=1e-10)
    S = selection(task, mask)
    err = (ydd - ydd_star)[S]
    assert np.abs(err).max() < 1e-7 * (1 + np.abs(ydd_star).max()), (err, ydd_star)
    assert inst["jhat_rows"] == len(f) + S.sum() - 6
    assert inst["jhat_rank"] == inst["jhat_rows"]

    # the joint task only acts in the null space: other Kj, q_ref, Bj give the same z_dd
    inst["Kj"] = rng.uniform(0, 100, q.size)
    inst["q_ref"] = q + rng.uniform(-0.5, 0.5, q.size)
    inst["Bj"] = rng.uniform(0, 40, q.size)
    qdd1 = inst["qdd_cmd"].copy()
    assert inst.step() == MODEL_OK
    qdd2 = inst["qdd_cmd"].copy()
    assert np.abs(qdd2 - qdd1).max() > 1e-3  # the joint task did change something
    Jhat = inst.debug("Jhat").reshape(-1, q.size)
    assert np.abs(Jhat @ (qdd2 - qdd1)).max() < 1e-9 * (1 + np.abs(qdd1).max())
    ydd2 = np.linalg.lstsq(G, J @ qdd2 + Jd - h, rcond=None)[0]
    assert np.abs((ydd2 - ydd)[S]).max() < 1e-7 * (1 + np.abs(ydd).max())


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("task,mask", TASKS)
def test_explicit_and_numeric_E_give_same_command(robot, task, mask):
    outs = []
    for E_method in (0, 1):
        rng = np.random.default_rng(task)
        inst = Instance(robot, task=task, E_method=E_method, pinv_sigma_min=1e-8)
        if mask is not None:
            inst["task_mask"] = mask
        setup_state(inst, robot, rng)
        inst["f_int_ref"] = 5.0
        assert inst.step() == MODEL_OK, inst.log
        assert inst["jhat_rank"] == inst["jhat_rows"] and inst["jhat_sigma_min"] > 1e-6
        outs.append((inst["qdd_cmd"].copy(), inst["tau"].copy(), inst.debug("E").size))
    (q0, t0, _), (q1, t1, _) = outs
    np.testing.assert_allclose(q1, q0, rtol=1e-8, atol=1e-8 * np.abs(q0).max())
    np.testing.assert_allclose(t1, t0, rtol=1e-8, atol=1e-8 * np.abs(t0).max())


@pytest.mark.parametrize("task", [1, 2])
def test_singular_pose_stays_bounded(task):
    """Arms stretched straight down (q = 0): J_hat loses rank; outputs stay finite and bounded,
    the damped inverse is the documented one and N qdd_ns has no retained row-space component."""
    inst = Instance("two_arm_humanoid", task=task)
    inst["q"] = np.zeros(14)
    assert inst.init() == MODEL_OK, inst.log
    rng = np.random.default_rng(1)
    smin, lmax = inst["pinv_sigma_min"][0], inst["pinv_lambda_max"][0]
    for eps in (0.0, 1e-6, 1e-4, 1e-3, 1e-2):
        q = np.zeros(14)
        q[3] = q[10] = eps
        inst["q"] = q
        inst["qd"] = rng.normal(scale=0.1, size=14)
        inst["f"] = rng.normal(scale=2.0, size=12)
        inst["y_ref"] = inst["y_est"] + [0.01, -0.01, 0.02, 0.05, 0, 0]
        assert inst.step() == MODEL_OK, inst.log
        for name in ("tau", "qdd_cmd", "y_est", "yd_est", "F_est", "dy"):
            assert np.all(np.isfinite(inst[name])), name
        Jhat = inst.debug("Jhat").reshape(-1, 14)
        b = inst.debug("bhat")
        qdd_ns = inst.debug("qdd_ns")
        U, s, Vt = np.linalg.svd(Jhat, full_matrices=False)
        if eps == 0.0:
            assert inst["jhat_sigma_min"] < 1e-12 and inst["jhat_rank"] == inst["jhat_rows"] - (2 if task == 1 else 1)
        else:
            assert inst["jhat_sigma_min"] == pytest.approx(s.min(), rel=1e-6, abs=1e-12)
        tol = 1e-9 * s.max()
        inv = np.array([0 if v <= tol else (1 / v if v >= smin else v / (v * v + lmax**2 * (1 - (v / smin) ** 2)))
                        for v in s])
        x = Vt.T @ (inv * (U.T @ b))
        ns = inst["qdd_cmd"] - x
        Vr = Vt[s > tol]
        assert np.abs(Vr @ ns).max() < 1e-9 * (1 + np.abs(qdd_ns).max())
        np.testing.assert_allclose(ns, qdd_ns - Vr.T @ (Vr @ qdd_ns), atol=1e-9 * (1 + np.abs(qdd_ns).max()))
        assert np.linalg.norm(inst["qdd_cmd"]) <= np.linalg.norm(b) / smin + np.linalg.norm(qdd_ns) + 1e-9


@pytest.mark.parametrize("robot", ROBOTS)
def test_start_pose_estimate(robot):
    inst = Instance(robot)
    q0 = start_pose(robot)
    inst["q"] = q0
    inst["q_ref"] = q0
    assert inst.init() == MODEL_OK
    if robot == "two_arm_humanoid":
        expected = [0, 0.5, -0.4, 90 * DEG, 0, 0]
        np.testing.assert_allclose(inst["y_est"], expected, atol=1e-9)
    else:
        np.testing.assert_allclose(inst["y_est"][:3], [0, 0, 0.104729], atol=2e-6)
    inst["y_ref"] = inst["y_est"]
    assert inst.step() == MODEL_OK
    np.testing.assert_allclose(inst["dy"], 0, atol=1e-12)
    # offsets given explicitly (the captured ones) reproduce the estimate after a motion
    op, oR = inst.debug("offset_p").reshape(-1, 3), inst.debug("offset_R").reshape(-1, 3, 3)
    offs = np.concatenate([np.concatenate([p, Rotation.from_matrix(R).as_rotvec()]) for p, R in zip(op, oR)])
    inst2 = Instance(robot, grasp_offsets_given=1, grasp_offset=offs)
    q1 = q0 + 0.01
    for m in (inst, inst2):
        m["q"] = q0
        m["q_ref"] = q0
        assert m.init() == MODEL_OK
        m["q"] = q1
        assert m.step() == MODEL_OK
    np.testing.assert_allclose(inst2["y_est"], inst["y_est"], atol=1e-12)


INPUTS = ["q", "qd", "f", "q_ref", "y_ref", "F_ref", "f_int_ref"]


@pytest.mark.parametrize("name", INPUTS)
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_bad_input_is_rejected_and_instance_recovers(name, bad):
    inst = Instance("two_arm_humanoid")
    inst["q"] = start_pose("two_arm_humanoid")
    assert inst.init() == MODEL_OK
    assert inst.step(0.0) == MODEL_OK
    tau = inst["tau"].copy()
    k = inst[name].size - 1
    good = inst[name][k]
    inst[name][k] = bad
    assert inst.step(1e-3) == MODEL_ERROR
    assert re.search(rf"input {name}\[{k + 1}\]", inst.errors()[-1]), inst.errors()
    np.testing.assert_array_equal(inst["tau"], tau)  # outputs unchanged
    inst[name][k] = good
    assert inst.step(1e-3) == MODEL_OK
    np.testing.assert_allclose(inst["tau"], tau, atol=1e-9)


def _bad_params():
    Mo = np.eye(6)
    Mo[2, 2] = -1.0
    Ko = np.diag([200.0] * 6)
    Ko[0, 1] = 5.0
    Bo = np.diag([30.0] * 6)
    Bo[4, 4] = -3.0
    return [
        ("Mo", {"Mo": Mo.ravel()}, "positive definite"),
        ("Ko", {"Ko": Ko.ravel()}, "symmetric"),
        ("Bo", {"Bo": Bo.ravel()}, "semidefinite"),
        ("task", {"task": 7}, "expected 1"),
        ("task_mask", {"task": 4, "task_mask": [0] * 6}, "selects no DOF"),
        ("Mj_diag", {"Mj_mode": 1, "Mj_diag": np.r_[np.ones(13), 0.0]}, "> 0"),
        ("Bj", {"Bj": np.r_[np.ones(13), -1.0]}, ">= 0"),
        ("kP", {"kP": -0.1}, ">= 0"),
        ("Mo", {"Mo": np.r_[np.nan, np.eye(6).ravel()[1:]]}, "not finite"),
        ("E_method", {"E_method": 2}, "expected 0"),
    ]


@pytest.mark.parametrize("param,values,text", _bad_params())
def test_bad_parameter_is_named(param, values, text):
    inst = Instance("two_arm_humanoid", **values)
    inst["q"] = start_pose("two_arm_humanoid")
    assert inst.init() == MODEL_ERROR
    msgs = inst.errors()
    assert msgs and any(re.search(rf"\b{param}\b", m) and text in m for m in msgs), msgs


def test_tunable_parameter_checked_during_run():
    inst = Instance("two_arm_humanoid")
    inst["q"] = start_pose("two_arm_humanoid")
    assert inst.init() == MODEL_OK and inst.step(0.0) == MODEL_OK
    tau = inst["tau"].copy()
    inst["Mo"][0] = -1.0
    assert inst.step(1e-3) == MODEL_ERROR and "Mo" in inst.errors()[-1]
    np.testing.assert_array_equal(inst["tau"], tau)
    inst["Mo"][0] = 1.0
    assert inst.step(1e-3) == MODEL_OK


def test_servo_integral_and_interaction_force():
    """f_12 = (f1 - f2) . u_12; the integral advances by e h after the outputs are computed."""
    inst = Instance("two_arm_humanoid", kP=0.2, kI=1.5)
    inst["q"] = start_pose("two_arm_humanoid")
    assert inst.init() == MODEL_OK
    pc = inst.debug("pc").reshape(2, 3)
    u = (pc[1] - pc[0]) / np.linalg.norm(pc[1] - pc[0])
    f = np.zeros(12)
    f[0:3] = 4.0 * u  # hand 1 pushes the object toward hand 2, hand 2 back: squeeze
    f[6:9] = -4.0 * u
    inst["f"] = f
    inst["f_int_ref"] = 20.0
    h = 2e-3
    for k in range(3):
        assert inst.step(k * h, h) == MODEL_OK
        assert inst["f_int"][0] == pytest.approx(8.0)
        assert inst.debug("f_int_integral")[0] == pytest.approx((k + 1) * h * 12.0)
    # the servo term enters h: a_rel_1 = (kP e + kI int) u_12, a_rel_2 = -(same) u_12
    a = 0.2 * 12.0 + 1.5 * 2 * h * 12.0
    hv = inst.debug("h")
    w = inst["yd_est"][3:]
    r = inst.debug("r").reshape(2, 3)
    np.testing.assert_allclose(hv[0:3] - np.cross(w, np.cross(w, r[0])), a * u, atol=1e-12)
    np.testing.assert_allclose(hv[6:9] - np.cross(w, np.cross(w, r[1])), -a * u, atol=1e-12)


def test_torque_clipping_warns_once():
    inst = Instance("two_arm_humanoid")
    inst["q"] = start_pose("two_arm_humanoid")
    inst["tau_max"] = np.full(14, 5.0)
    assert inst.init() == MODEL_OK
    for k in range(3):
        assert inst.step(k * 1e-3) == MODEL_OK
        assert np.abs(inst["tau"]).max() <= 5.0
    warns = [m for st, _, m in inst.log if st == 1]
    assert len(warns) == 1 and "tau_max" in warns[0]


def _pinv_reference(Jhat, b, z, smin, lmax):
    """q_dd* of (21) from numpy's SVD with the documented regularisation and N = I - V_r V_r^T."""
    U, s, Vt = np.linalg.svd(Jhat, full_matrices=False)
    tol = 1e-9 * s.max()
    inv = np.array([0 if v <= tol else (1 / v if v >= smin else v / (v * v + lmax**2 * (1 - (v / smin) ** 2)))
                    for v in s])
    Vr = Vt[s > tol]
    return Vt.T @ (inv * (U.T @ b)) + z - Vr.T @ (Vr @ z), s


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("task", [1, 2, 3])
def test_gram_and_svd_paths_agree(robot, task):
    """Well-conditioned J_hat: the Cholesky (Gram) path and the SVD path give the same q_dd*."""
    rng = np.random.default_rng(40 + task)
    inst = Instance(robot, task=task, pinv_sigma_min=1e-9)
    setup_state(inst, robot, rng)
    assert inst.step() == MODEL_OK
    assert inst.debug("path")[0] == 1.0
    s = np.linalg.svd(inst.debug("Jhat").reshape(inst["jhat_rows"][0], -1), compute_uv=False)
    assert inst["jhat_sigma_min"][0] == pytest.approx(s.min(), rel=1e-7)
    assert inst["jhat_cond"][0] == pytest.approx(s.max() / s.min(), rel=1e-7)
    qdd_gram = inst["qdd_cmd"].copy()
    inst["pinv_sigma_min"] = 0.9 * s.min()  # Gram path refused (margin 2), SVD path undamped
    inst["pinv_lambda_max"] = s.min()  # >= pinv_sigma_min / sqrt(2), the bound model.c enforces
    assert inst.step() == MODEL_OK
    assert inst.debug("path")[0] == 0.0
    np.testing.assert_allclose(inst["qdd_cmd"], qdd_gram, rtol=1e-9, atol=1e-9 * np.abs(qdd_gram).max())
    assert inst["jhat_sigma_min"][0] == pytest.approx(s.min(), rel=1e-10)


@pytest.mark.parametrize("sigma_min", [1e-9, 10.0])
def test_warm_started_trajectory_matches_reference(sigma_min):
    """Along a smooth motion (warm starts of the eigen/SVD iterations every step) every
    q_dd* and diagnostic matches numpy.  sigma_min = 10 damps every singular value and forces
    the warm-started SVD path; 1e-9 keeps the Gram path."""
    robot = "two_arm_humanoid"
    inst = Instance(robot, task=2, pinv_sigma_min=sigma_min, pinv_lambda_max=20.0)
    rng = np.random.default_rng(3)
    q0 = start_pose(robot)
    inst["q"] = q0
    assert inst.init() == MODEL_OK
    inst["f"] = rng.normal(scale=2, size=12)
    phase = rng.uniform(0, 6, 14)
    h = 1e-3
    for k in range(300):
        t = k * h
        inst["q"] = q0 + 0.3 * np.sin(2.0 * t + phase)
        inst["qd"] = 0.6 * np.cos(2.0 * t + phase)
        assert inst.step(t, h) == MODEL_OK
        assert inst.debug("path")[0] == (1.0 if sigma_min < 1 else 0.0)
        Jhat = inst.debug("Jhat").reshape(9, 14)
        ref, s = _pinv_reference(Jhat, inst.debug("bhat"), inst.debug("qdd_ns"), sigma_min, 20.0)
        np.testing.assert_allclose(inst["qdd_cmd"], ref, rtol=1e-8, atol=1e-8 * np.abs(ref).max())
        assert inst["jhat_sigma_min"][0] == pytest.approx(s.min(), rel=1e-7)
        assert inst["jhat_cond"][0] == pytest.approx(s.max() / s.min(), rel=1e-7)


def test_var_table_lists_the_enumeration_items():
    """The generated table carries the named values of ENUMERATIONS (the FMI 3 wrapper checks
    fmi3SetInt64 against them) and no items for any other variable."""
    lib = core_library(ROBOTS[0])
    table = (VarInfo * len(VARIABLES)).in_dll(lib, "model_var_table")
    for t in table:
        name = t.name.decode()
        if name in ENUMERATIONS:
            assert [t.items[i] for i in range(t.n_items)] == sorted(ENUMERATIONS[name].values()), name
        else:
            assert not t.items and t.n_items == 0, name
