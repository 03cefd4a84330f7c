"""End-to-end co-simulation of the paper scenarios (real controller FMU + real Exudyn plant).

Short runs (a few seconds) check what can be checked early: the object position is held, the
squeeze force converges to f*_12 = 20 N and stays within 0.5 N from 2 s on, the object rotates,
the commanded joints move toward their references; FMI 2 and FMI 3 give the same trajectories.
The full-length runs with the issue's outcome bounds are marked ``slow``.
"""
from __future__ import annotations


import numpy as np
import pytest

from cosim import run_scenario

Q1, Q9 = 0, 8  # indices of the commanded joints q1, q9


#: docs/cosim.md "Residual joint error with Mj = M": the bound on |observed - predicted| and the static part
RESIDUAL_ATOL_DEG = 1e-4
STATIC_PART_DEG = (-1.17, -1.12)


def predicted_joint_error_deg(res, t, kj=600.0, bj=20.0, mj_identity=False, creep=True):
    """Residual error of q1, q9 from the equilibrium relation (24) of DESIGN.md sec. 6.

    Independent oracle (Pinocchio model from the URDF): at the recorded instant, the null-space
    projector N of J_hat (hand motions that keep the object position and the grasp, i.e. only
    rotate the object about O), M(q), the contact torques tau_f = -J^T f and the (slow) creep
    velocity give N Mj^-1 (Kj dq + Bj qd - tau_f) = 0; solved for (dq1, dq9) in least squares.
    ``creep=False`` drops the creep term (``qd = 0``: the static part, contact torques only).
    Returns the prediction and the relative residual of that solve.
    """
    import pinocchio as pin
    from robot_model.so3 import skew
    from robot_model.urdf import load_robot

    rob = load_robot("two_arm_humanoid")
    model = pin.buildModelFromUrdf(str(rob.urdf_path))
    data = model.createData()
    frames = [model.getFrameId(c.name) for c in rob.contacts]
    k = int(np.argmin(np.abs(res.time - t)))
    q, qd, f = res["q"][k], res["qd"][k] if creep else np.zeros(14), res["f"][k]
    O = res["y_est"][k, :3]
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    J = np.vstack([pin.getFrameJacobian(model, data, i, pin.LOCAL_WORLD_ALIGNED) for i in frames])
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T

    A = np.vstack(sum(([-skew(data.oMf[i].translation - O), np.eye(3)] for i in frames), []))
    C = (np.eye(12) - A @ np.linalg.pinv(A)) @ J
    _, sv, Vt = np.linalg.svd(C)
    rank = int(np.sum(sv > 1e-8 * sv[0]))
    N = Vt[rank:].T @ Vt[rank:]
    Minv = np.eye(14) if mj_identity else np.linalg.inv(M)
    K = np.zeros((14, 2))
    K[Q1, 0] = K[Q9, 1] = kj
    lhs, rhs = N @ Minv @ K, N @ Minv @ (-J.T @ f - bj * qd)
    dq, *_ = np.linalg.lstsq(lhs, rhs, rcond=None)
    return np.degrees(dq), float(np.linalg.norm(lhs @ dq - rhs) / np.linalg.norm(rhs))


def drift_mm(res):
    return 1e3 * res.summary["object_position_max_drift_m"]


def squeeze_error_after(res, t0=2.0):
    sel = res.time >= t0
    return float(np.max(np.abs(res["f_int"][sel, 0] - res["f_int_ref"][sel, 0])))


@pytest.fixture(scope="module")
def short_position_only(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper_short")
    return run_scenario("paper-position-only", out, t_end=5.0)


def test_paper_position_only_short(short_position_only):
    res = short_position_only
    s = res.summary
    assert s["status"] == "ok", s["failure"]
    assert drift_mm(res) < 5.0
    assert squeeze_error_after(res) < 0.5
    assert s["internal_force_final_N"] == pytest.approx(20.0, abs=0.5)
    assert s["object_rotation_max_deg"] > 10.0  # the null-space task rotates the free orientation
    q = np.degrees(res["q"])
    # the commanded joints head for 30 and -10 deg (the motion is slow: judge direction, not timing)
    assert q[-1, Q1] > 10.0
    assert q[-1, Q9] < -5.0
    # the true object and the controller's estimate agree on the held position (mm level)
    est = res["y_est"][:, :3]
    assert np.max(np.abs(est - res["object_position"])) < 5e-3
    for name in ("timeseries.csv", "summary.json", "object_pose.png", "joint_angles.png",
                 "interaction_force.png", "contact_deflections.png"):
        assert (res.out_dir / name).is_file()


def test_fmi2_and_fmi3_give_the_same_trajectories():
    r2 = run_scenario("paper-position-only", t_end=0.5, fmi_version=2, record_interval=0.0005, plots=False)
    r3 = run_scenario("paper-position-only", t_end=0.5, fmi_version=3, record_interval=0.0005, plots=False)
    assert r2.ok and r3.ok
    assert len(r2.time) == len(r3.time) == 1001
    for name in ("q", "qd", "tau", "f", "f_int", "object_position"):
        np.testing.assert_allclose(r2[name], r3[name], rtol=0, atol=1e-9, err_msg=name)


def test_jacobi_order_runs_and_differs():
    gs = run_scenario("paper-position-only", t_end=0.2, plots=False)
    ja = run_scenario("paper-position-only", t_end=0.2, order="jacobi", macro_step=0.00025, plots=False)
    assert gs.ok and ja.ok, (gs.summary["failure"], ja.summary["failure"])
    assert ja.summary["order"] == "jacobi"
    assert abs(ja.summary["internal_force_final_N"] - gs.summary["internal_force_final_N"]) < 2.0


# ---------------------------------------------------------------- full-length runs (slow)
# One run per scenario, shared by the tests below (module scope); the figures that README.md and
# docs/cosim.md state are asserted at the precision they are printed with (``stated``).

def stated(x, value, decimals):
    """``x`` rounds to the printed figure ``value`` (``decimals`` digits after the point)."""
    assert abs(float(x) - value) <= 0.5 * 10.0 ** -decimals + 1e-9, f"{x} is not {value} as printed"


def window_figures(res, t1):
    """Drift max [mm], rotation change at t1 and max up to t1 [deg] from the recorded pose."""
    from scipy.spatial.transform import Rotation

    sel = res.time <= t1 + 1e-9
    p = res["object_position"][sel]
    R = Rotation.from_euler("XYZ", res["object_euler"][sel])  # R = Rx Ry Rz (docs/cosim.md)
    ang = np.degrees((R * R[0].inv()).magnitude())
    return 1e3 * np.max(np.linalg.norm(p - p[0], axis=1)), float(ang[-1]), float(np.max(ang))


def mean_force(res, t0, t1):
    sel = (res.time >= t0 - 1e-9) & (res.time <= t1 + 1e-9)
    return float(np.mean(res["f_int"][sel, 0]))


@pytest.fixture(scope="module")
def paper_full(tmp_path_factory):
    """Table II as printed (Mj = M) at its 0.125 ms macro step, 20 s and on to 30 s."""
    return run_scenario("paper-position-only", tmp_path_factory.mktemp("paper_full"), t_end=30.0)


@pytest.fixture(scope="module")
def mj_identity_full(tmp_path_factory):
    return run_scenario("paper-position-only-mj-identity", tmp_path_factory.mktemp("mj_identity"), t_end=20.0)


@pytest.fixture(scope="module")
def full_pose_full(tmp_path_factory):
    return run_scenario("paper-full-pose", tmp_path_factory.mktemp("full_pose"), t_end=20.0)


@pytest.mark.slow
def test_paper_position_only_full(paper_full):
    """Table II as printed (Mj = M), 20 s and on to 30 s without divergence."""
    res = paper_full
    s = res.summary
    assert s["status"] == "ok", s["failure"]
    assert drift_mm(res) < 2.0  # README: "held to within 2 mm" (every macro step, to 30 s)
    assert s["object_rotation_change_deg"] > 10.0
    assert squeeze_error_after(res) < 0.5
    q20 = np.degrees(res.at("q", 20.0))
    assert abs(q20[Q1] - 30.0) < 2.0
    assert abs(q20[Q9] + 10.0) < 4.0
    pred, rel = predicted_joint_error_deg(res, 20.0)
    np.testing.assert_allclose(q20[[Q1, Q9]] - [30.0, -10.0], pred, atol=0.05)


@pytest.mark.slow
def test_paper_position_only_stated_figures(paper_full):
    """docs/cosim.md "Outcomes" rows of paper-position-only (20 s) and its 30 s continuation; README."""
    res = paper_full
    drift20, rot20, rotmax20 = window_figures(res, 20.0)
    stated(drift20, 1.7, 1)
    stated(rot20, 51.9, 1)
    stated(rotmax20, 51.9, 1)
    stated(mean_force(res, 19.5, 20.0), 20.000, 3)
    sel = (res.time >= 2.0) & (res.time <= 20.0 + 1e-9)
    stated(np.max(np.abs(res["f_int"][sel, 0] - 20.0)), 0.0007, 4)
    q20 = np.degrees(res.at("q", 20.0))
    stated(q20[Q1], 29.01, 2)
    stated(q20[Q9], -12.96, 2)
    stated(q20[Q1] - 30.0, -0.99, 2)  # README: "about 1 and 3 deg short"
    stated(q20[Q9] + 10.0, -2.96, 2)
    s = res.summary  # the 30 s row
    stated(drift_mm(res), 1.7, 1)
    stated(s["object_rotation_change_deg"], 60.9, 1)
    stated(s["internal_force_final_N"], 20.000, 3)
    q30 = s["final_q_deg"]
    stated(q30[Q1], 28.67, 2)
    stated(q30[Q9], -13.04, 2)


@pytest.mark.slow
def test_paper_residual_is_predicted_by_relation_24(paper_full):
    """docs/cosim.md "Residual joint error with Mj = M": observed vs predicted at 20 s."""
    res = paper_full
    q20 = np.degrees(res.at("q", 20.0))
    obs = q20[[Q1, Q9]] - [30.0, -10.0]
    pred, rel = predicted_joint_error_deg(res, 20.0)
    static, _ = predicted_joint_error_deg(res, 20.0, creep=False)
    np.testing.assert_allclose(obs, pred, rtol=0, atol=RESIDUAL_ATOL_DEG)
    # the static part as printed (2 decimals); both values in the message if it fails
    np.testing.assert_allclose(static, STATIC_PART_DEG, rtol=0, atol=0.005 + 1e-9)


@pytest.mark.slow
def test_paper_mj_identity_full(mj_identity_full):
    res = mj_identity_full
    s = res.summary
    assert s["status"] == "ok", s["failure"]
    assert drift_mm(res) < 5.0
    assert s["object_rotation_change_deg"] > 10.0
    assert squeeze_error_after(res) < 0.5
    q = np.degrees(res["q"][-1])
    assert abs(q[Q1] - 30.0) < 0.2
    assert abs(q[Q9] + 10.0) < 0.2
    pred, _ = predicted_joint_error_deg(res, res.time[-1], mj_identity=True)
    np.testing.assert_allclose(q[[Q1, Q9]] - [30.0, -10.0], pred, atol=0.01)
    # docs/cosim.md, outcomes row and "the relation gives (-0.0056, -0.0002) deg"
    stated(drift_mm(res), 3.7, 1)
    stated(s["object_rotation_change_deg"], 48.7, 1)
    stated(s["object_rotation_max_deg"], 48.9, 1)
    stated(s["internal_force_final_N"], 20.000, 3)
    stated(q[Q1], 29.994, 3)
    stated(q[Q9], -10.000, 3)
    stated(q[Q1] - 30.0, -0.006, 3)
    stated(q[Q9] + 10.0, -0.0002, 4)
    stated(pred[0], -0.0056, 4)
    stated(pred[1], -0.0002, 4)


@pytest.mark.slow
def test_paper_full_pose_full(full_pose_full):
    res = full_pose_full
    s = res.summary
    assert s["status"] == "ok", s["failure"]
    assert drift_mm(res) < 5.0
    assert s["object_rotation_max_deg"] < 1.0
    assert squeeze_error_after(res) < 0.5


@pytest.mark.slow
def test_paper_full_pose_stall_figures(full_pose_full):
    """docs/cosim.md: the joints stall near the start for about 10 s, then leave the saddle."""
    res = full_pose_full
    s = res.summary
    stated(drift_mm(res), 2.2, 1)
    stated(s["object_rotation_change_deg"], 0.66, 2)
    stated(s["object_rotation_max_deg"], 0.66, 2)
    stated(s["internal_force_final_N"], 20.000, 3)
    q10, q12, q20 = (np.degrees(res.at("q", t)) for t in (10.0, 12.0, 20.0))
    stated(q10[Q1], 1.19, 2)
    stated(q10[Q9], -9.04, 2)
    stated(q12[Q1], 10.0, 0)
    stated(q20[Q1], 28.19, 2)
    stated(q20[Q9], -9.02, 2)
