"""End-to-end runs of the other built-in scenarios (real FMU + plant), short versions.

Tolerances (stated here, measured values in docs/cosim.md):
* Mj = I: q1, q9 within 0.2 deg of 30 / -10 deg once settled (4 s);
* full pose: object position within 5 mm, rotation below 1 deg, the joints stalled near the start;
* orientation-only: rotation below 1 deg while the null-space task moves the object position;
* three-finger position-only: object position within 1 mm while the null-space task rotates it;
* object-push: the object's displacement follows (Mo + m) y'' + Bo y' + Ko dy = F within 10 %
  of the static displacement F / Ko over the whole transient (analytic step response);
* flexible-squeeze: the interaction force follows its 20 N -> 40 N step within 0.5 N once settled.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cosim import run_scenario


def stated(x, value, decimals):
    """``x`` rounds to the figure printed in docs/cosim.md (``decimals`` digits after the point)."""
    assert abs(float(x) - value) <= 0.5 * 10.0 ** -decimals + 1e-9, f"{x} is not {value} as printed"


def force_error(res, t0, t1=np.inf):
    sel = (res.time >= t0) & (res.time < t1)
    return float(np.max(np.abs(res["f_int"][sel] - res["f_int_ref"][sel])))


def test_mj_identity_reaches_references_exactly():
    res = run_scenario("paper-position-only-mj-identity", t_end=4.0, plots=False)
    s = res.summary
    assert s["status"] == "ok", s["failure"]
    q = np.degrees(res["q"][-1])
    assert abs(q[0] - 30.0) < 0.2 and abs(q[8] + 10.0) < 0.2
    assert 1e3 * s["object_position_max_drift_m"] < 5.0
    assert s["object_rotation_change_deg"] > 10.0
    assert force_error(res, 2.0) < 0.5


def test_full_pose_holds_pose_and_stalls_joints():
    res = run_scenario("paper-full-pose", t_end=3.0, plots=False)
    s = res.summary
    assert s["status"] == "ok", s["failure"]
    assert 1e3 * s["object_position_max_drift_m"] < 5.0
    assert s["object_rotation_max_deg"] < 1.0
    assert force_error(res, 2.0) < 0.5
    q = np.degrees(res["q"][-1])
    assert abs(q[0]) < 3.0  # q1 stalls near its start (paper: 1 deg), far from its 30 deg reference


def test_two_hand_orientation_only():
    res = run_scenario("two-hand-orientation-only", t_end=4.0, plots=False)
    s = res.summary
    assert s["status"] == "ok", s["failure"]
    assert s["object_rotation_max_deg"] < 1.0
    assert s["object_position_max_drift_m"] > 0.02  # the free position moves with the joint task
    assert force_error(res, 2.0) < 0.5


def test_object_push_matches_impedance_model():
    res = run_scenario("object-push", plots=False)
    assert res.ok, res.summary["failure"]
    t = res.time
    y = res["object_position"][:, 1]
    y0 = float(np.interp(1.0, t, y))
    m, b, k, F = 1.0 + 2.0, 30.0, 200.0, 10.0  # (Mo + object mass), Bo, Ko, force step at t = 1 s
    wn, z = math.sqrt(k / m), b / (2 * math.sqrt(k * m))
    wd = wn * math.sqrt(1 - z * z)
    tt = np.clip(t - 1.0, 0.0, None)
    ya = F / k * (1 - np.exp(-z * wn * tt) * (np.cos(wd * tt) + z * wn / wd * np.sin(wd * tt)))
    sel = t >= 1.0
    err = (y - y0)[sel] - ya[sel]
    assert np.max(np.abs(err)) < 0.1 * F / k
    assert (y[-1] - y0) == pytest.approx(F / k, rel=0.1)
    assert np.max(y[sel] - y0) == pytest.approx(np.max(ya), rel=0.1)  # overshoot of the underdamped mode
    assert res.summary["internal_force_max_error_after_2s_N"] < 0.5
    # the figures docs/cosim.md states for this run ("Object push"), at their printed precision
    s = res.summary
    stated(1e3 * np.max(np.abs(err)), 0.55, 2)
    assert np.max(np.abs(err)) <= 0.011 * F / k  # "within 1.1 % of the 50 mm static displacement"
    stated(1e3 * s["object_position_max_drift_m"], 53.6, 1)
    stated(s["object_rotation_change_deg"], 6.3, 1)
    stated(s["internal_force_final_N"], 20.000, 3)
    stated(1e3 * (y[-1] - y0), 50.3, 1)
    ip, ia = np.argmax(y[sel]), np.argmax(ya[sel])
    stated(1e3 * (y[sel][ip] - y0), 54.9, 1)
    stated(t[sel][ip], 1.484, 3)
    stated(1e3 * ya[sel][ia], 54.4, 1)
    stated(t[sel][ia], 1.486, 3)
    # least-squares fit of m y'' + b y' + k dy = F on the 2 ms record after the step (np.gradient twice)
    yd = np.gradient(y, t)
    ydd = np.gradient(yd, t)
    after = t > 1.0
    fit, *_ = np.linalg.lstsq(np.column_stack([ydd[after], yd[after], (y - y0)[after]]), np.full(after.sum(), F), rcond=None)
    stated(fit[0], 2.97, 2)
    stated(fit[1], 29.6, 1)
    stated(fit[2], 198.7, 1)


def test_flexible_squeeze_follows_force_step():
    res = run_scenario("flexible-squeeze", t_end=4.0, plots=False)
    assert res.ok, res.summary["failure"]
    assert force_error(res, 1.0, 2.0) < 0.5
    assert force_error(res, 3.0) < 0.5
    assert res.summary["internal_force_ref_N"] == 40.0
    assert 1e3 * res.summary["object_position_max_drift_m"] < 5.0


def test_three_finger_position_only():
    res = run_scenario("three-finger-position-only", t_end=2.0, plots=False)
    s = res.summary
    assert s["status"] == "ok", s["failure"]
    assert 1e3 * s["object_position_max_drift_m"] < 1.0
    assert s["object_rotation_max_deg"] > 5.0
    assert force_error(res, 1.0) < 0.1


def test_three_finger_orientation_only():
    res = run_scenario("three-finger-orientation-only", t_end=1.5, plots=False)
    s = res.summary
    assert s["status"] == "ok", s["failure"]
    assert s["object_rotation_max_deg"] < 0.5
    assert 1e-3 < s["object_position_max_drift_m"] < 2e-2  # the joint impedance moves the free position
    assert force_error(res, 1.0) < 0.1


def test_erratum_roots_of_the_object_impedance():
    """docs/architecture.md "Erratum": 3 s^2 + 30 s + 200 = 0 has -5 +- 6.455j, |s| = 8.165 rad/s, zeta = 0.612."""
    r = np.roots([3.0, 30.0, 200.0])
    s = r[np.argmax(r.imag)]
    stated(s.real, -5.0, 3)
    stated(s.imag, 6.455, 3)
    stated(abs(s), 8.165, 3)
    stated(-s.real / abs(s), 0.612, 3)
