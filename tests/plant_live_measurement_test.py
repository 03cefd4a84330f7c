"""The contract of ``Plant.measure_control`` and ``Plant.measurement_is_live`` (cosim.protocols.LeanPlant).

Oracle: :meth:`Plant.measure` (copies, its own fetch of the state and of the contact data)
after every state change; the contract is checked on the arrays a caller took once.
"""
from __future__ import annotations

import numpy as np
import pytest

from cosim.protocols import LeanPlant
from plant_exudyn import build_plant

KEYS = ("q", "qd", "f", "object_position", "object_R")
H = 5e-4

LIVE = {
    "arms-rk4": ("two_arm_humanoid", {}),
    "arms-galpha": ("two_arm_humanoid", {"solver": "generalized_alpha"}),
    "hand-rk4": ("three_finger_hand", {}),
    "arms-faults": ("two_arm_humanoid", {"faults": [{"kind": "contact_break", "time": 0.004, "contact": 1},
                                                    {"kind": "torque_saturation", "scale": 0.002}],
                                         "disturbance": [(0.002, (2.0, 0.0, -1.0, 0.0, 0.1, 0.0))]}),
}
NOT_LIVE = {
    "noise": ("two_arm_humanoid", {"noise": {"q": 1e-4, "f": 0.05}}),
    "filter": ("three_finger_hand", {"filter_time_constant": {"f": 0.003}}),
    "dropout": ("two_arm_humanoid", {"faults": [{"kind": "sensor_dropout", "time": 0.002, "duration": 0.003}]}),
    "flexible": ("two_arm_humanoid", {"object": "flexible"}),
    "arms-alone": ("two_arm_humanoid", {"object": "none"}),
}


def _same_as_measure(p, held):
    seen = {k: held[k].copy() for k in KEYS}  # before measure(), which may evaluate the kernel itself
    m = p.measure()
    for k in KEYS:
        np.testing.assert_array_equal(seen[k], m[k], err_msg=k)


@pytest.mark.parametrize("case", list(LIVE))
def test_live_arrays_follow_step_without_calls(case):
    """measure_control() once; then step, set_state, set_contact_parameters, state_rate: the held arrays = measure()."""
    robot, opts = LIVE[case]
    p = build_plant(robot, **opts)
    assert p.measurement_is_live and isinstance(p, LeanPlant)
    held = p.measure_control()
    arrays = {k: held[k] for k in KEYS}
    _same_as_measure(p, arrays)
    for k in KEYS:
        assert not arrays[k].flags.writeable, k
    with pytest.raises(ValueError):
        arrays["q"][0] = 1.0
    rng = np.random.default_rng(8)
    st = None
    f_seen = []
    for i in range(20):
        p.step(rng.normal(0.0, 2.0, p.nq), H)
        _same_as_measure(p, arrays)
        f_seen.append(arrays["f"].copy())
        if i == 5:
            st = p.get_state()
            _same_as_measure(p, arrays)
    assert np.abs(f_seen[-1] - f_seen[0]).max() > 1e-3  # the arrays did change under the caller
    p.set_state(st)
    _same_as_measure(p, arrays)
    x = p.state_vector()
    p.state_rate(x + 0.01, np.ones(p.nq))
    _same_as_measure(p, arrays)
    p.set_contact_parameters(1, stiffness=2.0 * p.options.contact_stiffness)
    _same_as_measure(p, arrays)
    again = p.measure_control()
    assert again is held and all(again[k] is arrays[k] for k in KEYS)
    with pytest.raises(AttributeError):
        p.measurement_is_live = False


@pytest.mark.parametrize("case", list(NOT_LIVE))
def test_not_live_arrays_are_the_same_objects_filled_per_call(case):
    robot, opts = NOT_LIVE[case]
    p = build_plant(robot, **opts)
    assert not p.measurement_is_live and isinstance(p, LeanPlant)
    held = p.measure_control()
    arrays = {k: held[k] for k in KEYS}
    rng = np.random.default_rng(9)
    before = arrays["q"].copy()
    for _ in range(12):
        p.step(rng.normal(0.0, 2.0, p.nq), H)
        m = p.measure_control()
        assert m is held and all(m[k] is arrays[k] for k in KEYS)
        _same_as_measure(p, arrays)
    assert np.abs(arrays["q"] - before).max() > 1e-6
    p.step(np.zeros(p.nq), H)  # without a call the buffers keep the previous values
    assert not np.array_equal(arrays["q"], p.measure()["q"])
