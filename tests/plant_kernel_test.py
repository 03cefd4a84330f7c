"""The plant's compiled contact kernel (plant_exudyn/kernel.py, c/plant_kernel.c).

Oracle: Exudyn's own connector and node outputs (GetObjectOutput, GetMarkerOutput,
GetNodeOutput) on random states, and tracemalloc for the allocation-free hot path.
"""
from __future__ import annotations

import tracemalloc

import exudyn as exu
import numpy as np
import pytest

from plant_exudyn import build_plant

OV = exu.OutputVariableType


def _random_states(p, n, seed=1, scale=1.0):
    st = p.get_state()
    rng = np.random.default_rng(seed)
    for _ in range(n):
        sysst = [a.copy() for a in st["system"]]
        sysst[0] = sysst[0] + rng.normal(0.0, 0.01 * scale, sysst[0].shape)
        sysst[1] = sysst[1] + rng.normal(0.0, 0.1 * scale, sysst[1].shape)
        p.set_state({**st, "system": sysst})
        yield


def _connector_wrenches(p):
    """Wrenches on the object from the connectors' own outputs (the pre-kernel path)."""
    mbs, r = p.mbs, p.robot.contact_rows
    f = np.zeros(p.nx)
    for i, (cs, m0, _) in enumerate(p._contacts):
        if r == 6:
            A0 = np.asarray(mbs.GetMarkerOutput(m0, OV.RotationMatrix)).reshape(3, 3)
            f[6 * i:6 * i + 3] = -A0 @ mbs.GetObjectOutput(cs, OV.ForceLocal)
            f[6 * i + 3:6 * i + 6] = -A0 @ mbs.GetObjectOutput(cs, OV.TorqueLocal)
        else:
            f[3 * i:3 * i + 3] = -np.asarray(mbs.GetObjectOutput(cs, OV.Force))
    return f


@pytest.mark.parametrize("robot", ["two_arm_humanoid", "three_finger_hand"])
@pytest.mark.parametrize("scale", [1.0, 10.0])
def test_kernel_equals_exudyn_outputs_on_random_states(robot, scale):
    """f, the object pose and the contact distances against Exudyn to 1e-12 (relative to the largest)."""
    p = build_plant(robot)
    assert p._kernel is not None
    mbs, nd = p.mbs, p._obj_node
    worst = 0.0
    for _ in _random_states(p, 6, seed=3, scale=scale):
        m = p.measure_control()
        ref = _connector_wrenches(p)
        assert np.abs(ref).max() > 1e-3  # the states do load the contacts
        np.testing.assert_allclose(m["f"], ref, rtol=0, atol=1e-12 * np.abs(ref).max())
        worst = max(worst, np.abs(m["f"] - ref).max() / np.abs(ref).max())
        np.testing.assert_allclose(m["object_position"], mbs.GetNodeOutput(nd, OV.Position), rtol=0, atol=1e-14)
        R = np.asarray(mbs.GetNodeOutput(nd, OV.RotationMatrix)).reshape(3, 3) @ p._obj_Roff
        np.testing.assert_allclose(m["object_R"], R, rtol=0, atol=1e-14)
        d2 = max(float(np.sum((np.asarray(mbs.GetMarkerOutput(m1, OV.Position))
                               - mbs.GetMarkerOutput(m0, OV.Position)) ** 2)) for _, m0, m1 in p._contacts)
        x, v = mbs.systemData.GetODE2Coordinates(), mbs.systemData.GetODE2Coordinates_t()
        p._kernel.evaluate(x, v)
        dmax2, total, vmax = p._kernel.checks
        assert abs(dmax2 - d2) <= 1e-14 * d2
        assert abs(total - (x.sum() + v.sum())) <= 1e-12 * (np.abs(x).sum() + np.abs(v).sum())
        assert vmax == np.abs(v).max()
    x[3], v[2] = np.nan, np.inf  # the divergence check's inputs see a non-finite state
    p._kernel.evaluate(x, v)
    assert not np.isfinite(p._kernel.checks[1]) and not p._kernel.checks[2] <= 1e4
    print(f"{robot} scale {scale}: largest kernel - connector difference {worst:.2e} of the largest wrench")


@pytest.mark.parametrize("robot", ["two_arm_humanoid", "three_finger_hand"])
def test_changed_contact_parameters_reach_the_kernel(robot):
    """A contact break (k = d = 0 on contact 0) and a stiffer contact 1: kernel = connectors."""
    p = build_plant(robot)
    for _ in range(20):
        p.step(np.zeros(p.nq), 5e-4)
    p.set_contact_parameters(0, stiffness=0.0, damping=0.0, rot_stiffness=0.0, rot_damping=0.0)
    p.set_contact_parameters(1, stiffness=3e4, rot_damping=5.0)
    r = p.robot.contact_rows
    assert p._contact_parameters(0) == [0.0, 0.0, 0.0, 0.0]
    assert p._contact_parameters(1)[0] == 3e4 and (r == 3 or p._contact_parameters(1)[3] == 5.0)
    for _ in range(3):
        m = p.measure_control()
        ref = _connector_wrenches(p)
        assert np.all(ref[:r] == 0.0) and np.all(m["f"][:r] == 0.0)
        np.testing.assert_allclose(m["f"], ref, rtol=0, atol=1e-12 * np.abs(ref).max())
        p.step(np.zeros(p.nq), 5e-4)
    with pytest.raises(ValueError, match="stiffness"):
        p.set_contact_parameters(0, stiffness=-1.0)
    with pytest.raises(ValueError, match="contact"):
        p.set_contact_parameters(7)


def test_flexible_object_keeps_the_connector_path():
    p = build_plant("two_arm_humanoid", "two_hand", object="flexible")
    assert p._kernel is None
    p.step(np.zeros(p.nq), 5e-4)
    np.testing.assert_array_equal(p.measure_control()["f"], _connector_wrenches(p))


def _hot_loop(p, n, tau):
    for _ in range(n):
        p.step(tau, 1.25e-4)
        p.measure_control()


def test_hot_path_does_not_allocate_per_step():
    """tracemalloc: the blocks still allocated after N steps of step + measure_control do not grow with N."""
    p = build_plant("two_arm_humanoid")
    tau = np.zeros(p.nq)
    _hot_loop(p, 50, tau)  # warm-up: lazy caches, interned objects
    tracemalloc.start()
    try:
        counts = []
        for n in (100, 400):
            snap0 = tracemalloc.take_snapshot()
            _hot_loop(p, n, tau)
            snap1 = tracemalloc.take_snapshot()
            grown = sum(s.count_diff for s in snap1.compare_to(snap0, "filename") if s.count_diff > 0)
            counts.append(grown)
    finally:
        tracemalloc.stop()
    print("blocks still allocated after 100 / 400 steps:", counts)
    assert counts[1] <= counts[0] + 2, counts  # independent of N (a per-step leak would give >= 300 more)
    assert counts[1] < 50, counts


@pytest.mark.parametrize("robot", ["two_arm_humanoid", "three_finger_hand"])
def test_broken_contact_is_left_out_of_the_deflection_check(robot):
    """A contact with all parameters 0 holds nothing: the distance check covers the others only."""
    p = build_plant(robot)
    next(_random_states(p, 1, seed=5, scale=10.0))
    mbs = p.mbs
    d2 = [float(np.sum((np.asarray(mbs.GetMarkerOutput(m1, OV.Position)) - mbs.GetMarkerOutput(m0, OV.Position)) ** 2))
          for _, m0, m1 in p._contacts]
    i = int(np.argmax(d2))
    x, v = mbs.systemData.GetODE2Coordinates(), mbs.systemData.GetODE2Coordinates_t()
    p._kernel.evaluate(x, v)
    assert abs(p._kernel.checks[0] - d2[i]) <= 1e-14 * d2[i]
    p.set_contact_parameters(i, stiffness=0.0, damping=0.0, rot_stiffness=0.0, rot_damping=0.0)
    p._kernel.evaluate(x, v)
    rest = max(d for j, d in enumerate(d2) if j != i)
    assert rest < d2[i] and abs(p._kernel.checks[0] - rest) <= 1e-14 * rest
    p.set_contact_parameters(i, damping=1.0)  # not all 0: checked again
    p._kernel.evaluate(x, v)
    assert abs(p._kernel.checks[0] - d2[i]) <= 1e-14 * d2[i]
