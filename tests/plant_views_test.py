"""The plant's views of Exudyn's state memory (``GetODE2Coordinates(copy=False)``) and the kernel on them.

Oracles: Exudyn's copying fetch (``GetODE2Coordinates()``, ``GetODE2Coordinates_t()``) after
every operation that changes the state, and the kernel's copying ``evaluate(x, v)``.
"""
from __future__ import annotations

import gc

import numpy as np
import pytest

from plant_exudyn import build_plant

CASES = {
    "arms-rk4": ("two_arm_humanoid", {}),
    "arms-galpha": ("two_arm_humanoid", {"solver": "generalized_alpha"}),
    "flexible-galpha": ("two_arm_humanoid", {"object": "flexible"}),
    "hand-rk4": ("three_finger_hand", {}),
    "arms-alone": ("two_arm_humanoid", {"object": "none"}),
}


def _check(p):
    sd = p.mbs.systemData
    x, v = sd.GetODE2Coordinates(), sd.GetODE2Coordinates_t()
    np.testing.assert_array_equal(p._xs, x)
    np.testing.assert_array_equal(p._vs, v)
    return x, v


@pytest.mark.parametrize("case", list(CASES))
def test_views_follow_the_state(case):
    """After steps, set_state (also into the past), get_state, state_rate and a contact change."""
    robot, opts = CASES[case]
    p = build_plant(robot, **opts)
    xs, vs = p._xs, p._vs
    assert not xs.flags.writeable and not vs.flags.writeable
    _check(p)
    rng = np.random.default_rng(2)
    st = None
    for k in range(30):
        p.step(rng.normal(0.0, 2.0, p.nq), 5e-4)
        x, _ = _check(p)
        if k == 10:
            st = p.get_state()  # the generalized-alpha solver restarts here
            _check(p)
    assert np.abs(x[: p.nq] - p.q0).max() > 1e-4
    p.set_state(st)
    x, v = _check(p)
    np.testing.assert_array_equal(x, st["system"][0])
    p.state_rate(np.concatenate([x, v]) + 0.01, np.ones(p.nq))  # sets another state, then restores
    _check(p)
    if p._contacts:
        p.set_contact_parameters(0, stiffness=0.0)
    p.step(np.zeros(p.nq), 5e-4)
    _check(p)
    assert p._xs is xs and p._vs is vs  # Exudyn's memory never moved: the same view objects


@pytest.mark.parametrize("robot", ["two_arm_humanoid", "three_finger_hand"])
def test_bound_kernel_equals_the_copying_evaluate(robot):
    p = build_plant(robot)
    k = p._kernel
    rng = np.random.default_rng(4)
    for _ in range(5):
        p.step(rng.normal(0.0, 2.0, p.nq), 5e-4)
        k.evaluate_bound()
        bound = k._out.copy()
        sd = p.mbs.systemData
        k.evaluate(sd.GetODE2Coordinates(), sd.GetODE2Coordinates_t())
        np.testing.assert_array_equal(bound, k._out)
        assert np.abs(bound[: p.nx]).max() > 0.0
    with pytest.raises(ValueError, match="bind"):
        k.bind(np.zeros(3), np.zeros(3))


def test_views_keep_the_exudyn_system_alive():
    """A view outliving the plant still reads the plant's last state (it owns the SystemContainer)."""
    p = build_plant("two_arm_humanoid")
    p.step(np.ones(p.nq), 5e-4)
    x, last = p._xs, p.mbs.systemData.GetODE2Coordinates()
    del p
    gc.collect()
    np.testing.assert_array_equal(x, last)
