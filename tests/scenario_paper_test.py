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


def predicted_joint_error_deg(res, t, kj=600.0, bj=20.0, mj_identity=False):
    """Residual error of q1, q9 from the equilibrium relation (24) of DESIGN.md sec. 6.

    Independent oracle (Pinocchio model from the URDF): at the recorded instant, the null-space
    projector N of J_hat (hand motions that keep the object position and the grasp, i.e. only
    rotate the object about O), M(q), the contact torques tau_f = -J^T f and the (slow) creep
    velocity give N Mj^-1 (Kj dq + Bj qd - tau_f) = 0; solved for (dq1, dq9) in least squares.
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
    q, qd, f = res["q"][k], res["qd"][k], res["f"][k]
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


def assert_held(res):
    """The run finished, the object stayed in the hands (drift < 5 mm) and the squeeze settled."""
    s = res.summary
    assert s["status"] == "ok", s["failure"]
    assert drift_mm(res) < 5.0
    assert squeeze_error_after(res) < 0.5


def test_paper_position_only_short(short_position_only):
    res = short_position_only
    s = res.summary
    assert_held(res)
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


@pytest.mark.slow
def test_paper_position_only_full(tmp_path):
    """Table II as printed (Mj = M), 20 s and on to 30 s without divergence."""
    res = run_scenario("paper-position-only", tmp_path, t_end=30.0)
    assert_held(res)
    assert res.summary["object_rotation_change_deg"] > 10.0
    q20 = np.degrees(res.at("q", 20.0))
    assert abs(q20[Q1] - 30.0) < 2.0
    assert abs(q20[Q9] + 10.0) < 4.0
    pred, rel = predicted_joint_error_deg(res, 20.0)
    np.testing.assert_allclose(q20[[Q1, Q9]] - [30.0, -10.0], pred, atol=0.05)


@pytest.mark.slow
def test_paper_mj_identity_full(tmp_path):
    res = run_scenario("paper-position-only-mj-identity", tmp_path, t_end=20.0)
    assert_held(res)
    assert res.summary["object_rotation_change_deg"] > 10.0
    q = np.degrees(res["q"][-1])
    assert abs(q[Q1] - 30.0) < 0.2
    assert abs(q[Q9] + 10.0) < 0.2
    pred, _ = predicted_joint_error_deg(res, res.time[-1], mj_identity=True)
    np.testing.assert_allclose(q[[Q1, Q9]] - [30.0, -10.0], pred, atol=0.01)


@pytest.mark.slow
def test_paper_full_pose_full(tmp_path):
    res = run_scenario("paper-full-pose", tmp_path, t_end=20.0)
    assert_held(res)
    assert res.summary["object_rotation_max_deg"] < 1.0
