"""One Exudyn kinematic tree per independent subtree (plant option ``split_trees``).

Oracles: the same plant built with one tree for all joints (``split_trees=False``, the model
before the split), a robot whose URDF lists the same chains interleaved (one tree, joints in
another order: compared under the joint permutation), and Exudyn's own object parameters.
"""
from __future__ import annotations

import numpy as np
import pytest

from plant_exudyn import build_plant
from plant_exudyn.tree import tree_partition
from robot_model.urdf import load_robot
from urdf_gen import RobotSpec, write_urdf

H = 5e-4

CASES = {
    "arms-rigid-rk4": ("two_arm_humanoid", {}),
    "arms-rigid-galpha": ("two_arm_humanoid", {"solver": "generalized_alpha"}),
    "arms-flexible-galpha": ("two_arm_humanoid", {"object": "flexible"}),
    "hand-rk4": ("three_finger_hand", {}),
    "hand-galpha": ("three_finger_hand", {"solver": "generalized_alpha"}),
    "arms-pd-friction-faults": ("two_arm_humanoid", {
        "joint_pd": (50.0, 2.0), "joint_friction": 0.3, "disturbance": [(0.005, (1.0, -2.0, 0.5, 0.1, 0.0, -0.1))],
        "faults": [{"kind": "torque_saturation", "scale": 0.002}, {"kind": "contact_break", "time": 0.012, "contact": 2}]}),
    "arms-alone": ("two_arm_humanoid", {"object": "none"}),
}


def _rel(a, b):
    return float(np.abs(np.asarray(a) - np.asarray(b)).max() / max(1e-300, np.abs(np.asarray(b)).max()))


def _pair(robot, opts):
    return build_plant(robot, split_trees=True, **opts), build_plant(robot, split_trees=False, **opts)


def test_partition_of_the_shipped_robots():
    assert tree_partition(load_robot("two_arm_humanoid")) == [(0, 7), (7, 14)]
    assert tree_partition(load_robot("three_finger_hand")) == [(0, 4), (4, 8), (8, 12)]
    s, one = _pair("three_finger_hand", {})
    assert s.tree_joint_ranges == ((0, 4), (4, 8), (8, 12)) and len(set(s.tree_objects)) == 3
    assert one.tree_joint_ranges == ((0, 12),) and len(one.tree_objects) == 1


@pytest.mark.parametrize("case", list(CASES))
def test_split_equals_single_tree(case):
    """50 macro steps with random torques: state, measurement, M, rate and energy agree to 1e-12."""
    robot, opts = CASES[case]
    ps = _pair(robot, opts)
    assert len(ps[0].tree_objects) > 1 and len(ps[1].tree_objects) == 1
    assert ps[0].step_size == ps[1].step_size
    rng = np.random.default_rng(7)
    for _ in range(50):
        tau = rng.normal(0.0, 2.0, ps[0].nq)
        for p in ps:
            p.step(tau, H)
    x = [p.state_vector() for p in ps]
    assert np.abs(x[1][: ps[1].nq] - ps[1].q0).max() > 1e-3  # the arms did move
    worst = _rel(x[0], x[1])
    print(f"{case}: largest state difference {worst:.2e} of the largest entry")
    assert worst <= 1e-12
    m = [p.measure() for p in ps]
    for k in ("q", "qd", "f", "object_position", "contact_deflection"):
        if np.all(np.isfinite(m[1][k])):
            assert _rel(m[0][k], m[1][k]) <= 1e-12, k
    assert _rel(ps[0].mass_matrix(), ps[1].mass_matrix()) <= 1e-12
    tau = rng.normal(0.0, 2.0, ps[0].nq)
    assert _rel(ps[0].state_rate(x[1], tau), ps[1].state_rate(x[1], tau)) <= 1e-12
    if robot == "two_arm_humanoid" and opts.get("object") != "flexible":
        e = [p.energy() for p in ps]
        assert abs(e[0] - e[1]) <= 1e-12 * abs(e[1])
    assert ps[0].fault_report() == ps[1].fault_report()
    if opts.get("faults"):
        assert ps[0].fault_report()["saturated_fraction"] > 0.5
        assert [f["kind"] for f in ps[0].fault_report()["faults"]] == ["torque_saturation", "contact_break"]


def test_state_moves_between_split_and_single_plants():
    """A state saved by the split plant continues in a single-tree plant (same layout) and vice versa."""
    s, one = _pair("two_arm_humanoid", {})
    rng = np.random.default_rng(3)
    taus = rng.normal(0.0, 2.0, (40, s.nq))
    for tau in taus[:20]:
        s.step(tau, H)
    one.set_state(s.get_state())
    for tau in taus[20:]:
        s.step(tau, H)
        one.step(tau, H)
    assert _rel(s.state_vector(), one.state_vector()) <= 1e-12
    s2 = build_plant("two_arm_humanoid")
    s2.set_state(one.get_state())
    np.testing.assert_array_equal(s2.state_vector(), one.state_vector())


@pytest.mark.parametrize("spec", [RobotSpec("rigid", (3, 4)), RobotSpec("point", (2, 3, 2))], ids=lambda s: s.name)
def test_interleaved_joint_order_keeps_one_tree(spec, tmp_path):
    """Joints interleaved in the URDF: no split (x[:nq] must stay q), physics = the contiguous robot's."""
    rob_c = load_robot(write_urdf(spec, tmp_path / "c.urdf"))
    rob_i = load_robot(write_urdf(spec, tmp_path / "i.urdf", interleave=True))
    names_c = [j.name for j in rob_c.joints]
    perm = np.array([names_c.index(j.name) for j in rob_i.joints])  # interleaved joint i = contiguous perm[i]
    assert not np.array_equal(perm, np.arange(rob_c.nq))
    assert tree_partition(rob_i) is None and len(tree_partition(rob_c)) == len(spec.joints)
    pc, pi = build_plant(rob_c), build_plant(rob_i)
    assert len(pc.tree_objects) == len(spec.joints) and len(pi.tree_objects) == 1
    assert pc.step_size == pi.step_size
    rng = np.random.default_rng(11)
    for _ in range(50):
        tau = rng.normal(0.0, 0.05, pc.nq)
        pc.step(tau, H)
        pi.step(tau[perm], H)
    xc, xi = pc.state_vector(), pi.state_vector()
    n, nc = pc.nq, pc.state_vector().size // 2
    assert np.abs(xc[:n] - pc.q0).max() > 1e-3
    qi = np.concatenate([xi[:n], xi[nc:nc + n]])
    qc = np.concatenate([xc[:n][perm], xc[nc:nc + n][perm]])
    obj = np.r_[n:nc, nc + n:2 * nc]
    print(f"{spec.name}: joints {_rel(qi, qc):.2e}, object {_rel(xi[obj], xc[obj]):.2e}")
    assert _rel(qi, qc) <= 1e-10 and _rel(xi[obj], xc[obj]) <= 1e-10
    np.testing.assert_allclose(pi.measure()["f"], pc.measure()["f"], rtol=0, atol=1e-9 * np.abs(pc.measure()["f"]).max())


def test_apply_joint_torques_sets_each_trees_slice():
    """Each tree holds its slice of tau; a replay (apply + SolveSteps) equals Plant.step bitwise."""
    p, q = build_plant("two_arm_humanoid"), build_plant("two_arm_humanoid")
    tau = np.arange(1.0, 15.0) / 7.0
    p.apply_joint_torques(tau)
    for kt, (a, b) in zip(p.tree_objects, p.tree_joint_ranges):
        np.testing.assert_array_equal(np.asarray(p.mbs.GetObjectParameter(kt, "jointForceVector")), tau[a:b])
    np.testing.assert_array_equal(p.get_state()["tau"], tau)
    it, h = p.solver.it, p.step_size
    for k in range(4):
        ts = k * 2 * h
        it.currentTime, it.endTime = ts, ts + 2 * h
        it.currentStepSize = it.maxStepSize = it.initialStepSize = h
        p.apply_joint_torques(tau * k)
        assert p.solver.SolveSteps(p.mbs, p.simulation_settings)
        q.step(tau * k, 2 * h)
    np.testing.assert_array_equal(p.state_vector(), q.state_vector())
    with pytest.raises(ValueError, match="tau"):
        p.apply_joint_torques(np.zeros(13))
    with pytest.raises(ValueError, match="finite"):
        p.apply_joint_torques(np.full(14, np.nan))
    with pytest.raises(ValueError, match="split_trees"):
        build_plant("two_arm_humanoid", split_trees="yes")
