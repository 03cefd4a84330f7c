"""Scenario profiles: where a signal holds still (``hold_until``), checked against evaluation itself."""
from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.profiles import SignalProfile, SignalSampler, parse_profile
from plant_exudyn.disturbance import HeldDisturbance

TABLES = {
    "constant": {"kind": "constant", "value": 3.0},
    "step": {"kind": "step", "time": 1.0, "after": 10.0, "index": [2]},
    "ramp": {"kind": "ramp", "t0": 0.5, "t1": 1.5, "to": 2.0},
    "table": {"kind": "table", "t": [0.2, 0.4, 1.0], "values": [[1.0] * 6, [2.0] * 6, [0.0] * 6]},
}


@pytest.mark.parametrize("kind", list(TABLES))
def test_hold_until_is_where_the_value_stays_bitwise_the_same(kind):
    """Every time in [t, hold_until(t)) gives bitwise the value at t; a finite end is where it changes."""
    sig = SignalProfile("object_wrench", 6, [parse_profile(TABLES[kind], 6, "test")])
    sig.bind(np.arange(6.0))
    for t in np.linspace(0.0, 2.5, 51):
        end = sig.hold_until(float(t))
        v = sig.evaluate(float(t)).copy()
        assert end >= t
        probe_end = min(end, t + 3.0)
        for s in np.linspace(t, probe_end, 9, endpoint=False):
            assert np.array_equal(sig.evaluate(float(s)), v), (kind, t, s, end)
        if math.isfinite(end) and end > t:
            # just after the end the value changes (step, start of a ramp or table segment)
            assert not np.array_equal(sig.evaluate(end + 1e-3), v), (kind, t, end)


def test_hold_until_of_several_profiles_is_the_earliest():
    sig = SignalProfile("object_wrench", 6, [parse_profile(TABLES["step"], 6, "a"),
                                              parse_profile({"kind": "step", "time": 0.3, "after": 1.0, "index": [5]}, 6, "b")])
    assert sig.hold_until(0.0) == 0.3
    assert sig.hold_until(0.5) == 1.0
    assert sig.hold_until(1.0) == math.inf
    assert SignalProfile("x", 3).hold_until(0.0) == math.inf


def test_sampler_is_a_held_disturbance_returning_copies():
    sig = SignalProfile("object_wrench", 6, [parse_profile(TABLES["step"], 6, "test")])
    f = sig.sampler()
    assert isinstance(f, SignalSampler) and isinstance(f, HeldDisturbance)
    a = f(2.0)
    assert a[1] == 10.0 and a is not sig.value
    a[1] = -1.0
    assert f(2.0)[1] == 10.0
    assert f.hold_until(0.0) == 1.0
