"""Faults in the loop, end to end: contact break, sensor dropout, torque saturation, absurd gains.

Every fault must end in a clear error or a flagged summary field, and the results up to that
point must be on disk (docs/scenarios.md, "Faults").  The oracles are the fault's own definition:
a broken contact transmits exactly zero wrench, a held wrench equals the last valid sample, the
saturated fraction is recounted from the recorded commanded torques and the URDF effort limits,
a saturated plant equals an unsaturated one fed the clipped torques.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cosim.master import CoSimulation, run_scenario
from cosim.scenario import ScenarioError, load_scenario
from robot_model.urdf import load_robot
from plant_exudyn import build_plant

H = 0.0005


def _run(tmp_path, faults, t_end=0.3, scenario="object-push", **kw):
    res = run_scenario(scenario, tmp_path, overrides={"faults": faults}, t_end=t_end, record_interval=H,
                       plots=False, **kw)
    disk = json.loads((tmp_path / "summary.json").read_text())
    lines = (tmp_path / "timeseries.csv").read_text().splitlines()
    header = lines[0].split(",")
    data = np.loadtxt(lines[1:], delimiter=",", ndmin=2)
    return res, disk, header, data


def _cols(header, prefix):
    return [i for i, h in enumerate(header) if h.split(" ")[0].startswith(prefix)]


# ------------------------------------------------------------------ contact break

def test_contact_break_transmits_zero_wrench_from_its_time_and_is_reported(tmp_path):
    res, disk, header, data = _run(tmp_path, [{"kind": "contact_break", "time": 0.1, "contact": 2}])
    t = data[:, 0]
    f1, f2 = data[:, _cols(header, "f1_")], data[:, _cols(header, "f2_")]
    assert len(_cols(header, "f2_")) == 6
    # before the break both hands carry the 2 kg object; after it the left hand's spring and damper are 0
    assert np.all(np.linalg.norm(f2[(t > 0.05) & (t <= 0.1 + 1e-9), :3], axis=1) > 1.0)  # unstressed at t = 0
    assert np.all(f2[t > 0.1 + 1e-9] == 0.0)
    assert np.all(np.linalg.norm(f1[t > 0.1 + 1e-9, :3], axis=1) > 1.0)
    ev = disk["faults"]
    assert [e["kind"] for e in ev] == ["contact_break"]
    assert ev[0]["time"] == pytest.approx(0.1, abs=1e-12) and ev[0]["contact"] == 2
    assert ev[0]["name"] == load_robot("two_arm_humanoid").contacts[1].name
    assert disk == json.loads(json.dumps(res.summary))  # the written summary is the returned one
    assert disk["status"] == "ok", disk["failure"]  # the right hand alone holds the object: flagged, not failed
    assert t[-1] == pytest.approx(0.3)


def test_contact_break_between_macro_steps_takes_effect_at_the_next_internal_step():
    p = build_plant("two_arm_humanoid", faults=[{"kind": "contact_break", "time": 0.0102, "contact": 1}])
    for _ in range(21):
        p.step(np.zeros(p.nq), H)
    (ev,) = p.fault_report()["faults"]
    h = p.step_size
    assert ev["scheduled"] == 0.0102 and 0.0102 <= ev["time"] < 0.0102 + h + 1e-12
    assert np.all(p.measure()["f"][:6] == 0.0) and np.linalg.norm(p.measure()["f"][6:9]) > 0.1


def test_plant_state_carries_the_broken_contacts():
    p = build_plant("two_arm_humanoid", faults=[{"kind": "contact_break", "time": 0.005, "contact": 1}])
    s0 = p.get_state()
    tau = np.full(p.nq, 1.0)
    for _ in range(20):
        p.step(tau, H)
    q_broken = p.measure()["q"]
    p.set_state(s0)  # back before the break: the contact is restored and the break pending again
    assert p.fault_report()["faults"] == []
    intact = build_plant("two_arm_humanoid")
    for _ in range(5):
        p.step(tau, H)
        intact.step(tau, H)
    np.testing.assert_array_equal(p.measure()["f"], intact.measure()["f"])  # contact 1 carries force again
    assert np.linalg.norm(p.measure()["f"][:3]) > 0.1
    for _ in range(15):
        p.step(tau, H)
    np.testing.assert_array_equal(p.measure()["q"], q_broken)
    assert len(p.fault_report()["faults"]) == 1


# ------------------------------------------------------------------ sensor dropout

def test_sensor_dropout_holds_the_last_valid_wrench_and_counts_the_steps(tmp_path):
    res, disk, header, data = _run(tmp_path, [{"kind": "sensor_dropout", "time": 0.1, "duration": 0.01}])
    t = data[:, 0]
    f = data[:, _cols(header, "f")[: 12]]
    assert header[_cols(header, "f")[0]].startswith("f1_x")
    k0 = int(np.argmin(np.abs(t - 0.1)))
    inside = (t >= 0.1 - 1e-9) & (t < 0.11 - 1e-9)
    assert inside.sum() == 20
    # the controller saw (and the time series records) the sample before the dropout, then live values again
    np.testing.assert_array_equal(f[inside], np.broadcast_to(f[k0 - 1], f[inside].shape))
    assert np.all(np.isfinite(f))
    assert not np.array_equal(f[k0 + 20], f[k0 - 1])
    assert disk["sensor_dropout_steps"] == 20 == res.summary["sensor_dropout_steps"]
    assert [e["kind"] for e in disk["faults"]] == ["sensor_dropout"]
    assert disk["faults"][0]["time"] == pytest.approx(0.1) and disk["faults"][0]["duration"] == 0.01
    assert disk["status"] == "ok", disk["failure"]


def test_plant_dropout_reads_nan_wrench_only_inside_its_window():
    p = build_plant("three_finger_hand", faults=[{"kind": "sensor_dropout", "time": 0.002, "duration": 0.001}])
    seen = []
    for _ in range(8):
        m = p.measure()
        seen.append(bool(np.all(np.isnan(m["f"]))))
        assert np.all(np.isfinite(m["q"])) and np.all(np.isfinite(m["contact_deflection"]))
        assert not np.any(np.isnan(m["f"])) or seen[-1]
        p.step(np.zeros(p.nq), H)
    assert seen == [False, False, False, False, True, True, False, False]


def test_undeclared_nan_wrench_still_stops_the_run(tmp_path):
    # a plant whose sensor drops out although the scenario declares no fault: the master does not hold
    def plant_factory(robot, grasp, **opts):
        return build_plant(robot, grasp, faults=[{"kind": "sensor_dropout", "time": 0.05}], **opts)

    res = run_scenario("object-push", tmp_path, t_end=0.2, plots=False, plant_factory=plant_factory)
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["status"] == "failed" and "non-finite plant measurement" in s["failure"]
    assert s["failure_time"] == pytest.approx(0.05) and "t = 0.0500 s" in s["failure"]
    assert res.time[-1] == pytest.approx(0.05)


# ------------------------------------------------------------------ torque saturation

@pytest.mark.parametrize("scale", [0.03, 0.01])
def test_torque_saturation_fraction_matches_the_recorded_torques(tmp_path, scale):
    res, disk, header, data = _run(tmp_path, [{"kind": "torque_saturation", "scale": scale}], t_end=0.2)
    limit = scale * np.array([j.effort for j in load_robot("two_arm_humanoid").joints])
    tau = data[:, _cols(header, "tau")]
    assert tau.shape[1] == 14
    n = disk["n_steps"] if disk["status"] == "ok" else len(tau) - 1
    over = np.abs(tau[:n]) > limit  # row k: the torque commanded at t_k, applied over [t_k, t_k + H)
    assert over.any()
    assert disk["saturated_fraction"] == pytest.approx(over.any(axis=1).mean(), abs=1e-12)
    assert disk["saturated_steps_per_joint"] == over.sum(axis=0).tolist()
    assert disk["faults"][0]["kind"] == "torque_saturation"
    if disk["status"] != "ok":  # a too-weak arm may let the object go: a clear failure with its time
        assert disk["failure_time"] is not None and "t = " in disk["failure"]


def test_saturated_plant_equals_the_plant_fed_clipped_torques():
    eff = np.array([j.effort for j in load_robot("two_arm_humanoid").joints])
    a = build_plant("two_arm_humanoid", faults=[{"kind": "torque_saturation", "scale": 0.02}])
    b = build_plant("two_arm_humanoid")
    rng = np.random.default_rng(1)
    for _ in range(10):
        tau = rng.normal(0.0, 30.0, a.nq)
        a.step(tau, H)
        b.step(np.clip(tau, -0.02 * eff, 0.02 * eff), H)
    np.testing.assert_array_equal(a.measure()["q"], b.measure()["q"])
    assert 0.0 < a.fault_report()["saturated_fraction"] <= 1.0


def test_saturation_starts_at_its_time():
    p = build_plant("two_arm_humanoid", faults=[{"kind": "torque_saturation", "scale": 0.001, "time": 0.002}])
    for _ in range(8):
        p.step(np.full(p.nq, 5.0), H)
    r = p.fault_report()
    assert r["saturated_fraction"] == pytest.approx(4 / 8) and r["faults"][0]["time"] == pytest.approx(0.002)


# ------------------------------------------------------------------ absurd gains

def test_absurd_but_valid_gain_diverges_with_growth_time_and_cause(tmp_path):
    res = run_scenario("object-push", tmp_path, overrides={"controller.Ko": [1e12] * 6}, t_end=0.5,
                       record_interval=H, plots=False)
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["status"] == "failed" and s["failure"].startswith("diverged at t = ")
    assert "qd_max" in s["failure"] and 0 < s["failure_time"] < 0.5
    # the example of docs/scenarios.md "Faults"
    assert s["failure"] == "diverged at t = 0.0010 s: joint velocity |qd| = 45.6 rad/s exceeds qd_max = 20 rad/s"
    data = np.loadtxt(tmp_path / "timeseries.csv", delimiter=",", skiprows=1, ndmin=2)
    assert data[-1, 0] == pytest.approx(s["failure_time"])
    qd = np.abs(res["qd"]).max(axis=1)
    # growth: the joint rates rise by orders of magnitude up to the stop, beyond qd_max
    assert qd[-1] > 20.0 and qd[-1] > 100.0 * qd[0] and qd[-1] > 10.0 * np.max(qd[:-2])


def test_invalid_gain_is_rejected_by_the_fmu_at_initialization(tmp_path, capfd):
    res = run_scenario("object-push", tmp_path, overrides={"controller.Ko": [-200.0] * 6}, t_end=0.1, plots=False)
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["status"] == "failed" and s["failure_time"] == 0.0
    assert s["failure"].startswith("controller FMU error at t = 0.0000 s: exitInitializationMode failed")
    log = capfd.readouterr()
    assert "parameter Ko is not positive semidefinite" in log.out + log.err  # the FMU log names the parameter
    assert len(res.time) == 1 and (tmp_path / "timeseries.csv").exists()


def test_nan_gain_in_the_file_is_rejected_naming_key_and_file(tmp_path):
    f = tmp_path / "nan.toml"
    f.write_text('robot = "two_arm_humanoid"\n[controller]\nKo = [200, 200, nan, 5, 5, 5]\n')
    with pytest.raises(ScenarioError, match=r"nan\.toml.*controller\.Ko.*finite"):
        load_scenario(f)


def test_nan_gain_bypassing_the_file_is_rejected_by_the_fmu():
    sc = load_scenario("object-push", {"simulation.t_end": 0.05})
    sc.controller["Ko"] = [math.nan] * 36
    s = CoSimulation(sc).run().summary
    assert s["status"] == "failed" and "setting 'Ko'" in s["failure"] and s["failure_time"] == 0.0


# ------------------------------------------------------------------ validation

@pytest.mark.parametrize("faults, match", [
    ([{"kind": "contact_brake", "time": 1.0, "contact": 1}], r"faults\[0\]\.kind.*contact_break"),
    ([{"kind": "contact_break", "time": 1.0}], r"faults\[0\].*missing.*contact"),
    ([{"kind": "contact_break", "time": 1.0, "contact": 3}], r"faults\[0\]\.contact.*1\.\.2"),
    ([{"kind": "sensor_dropout", "time": 1.0, "durration": 0.01}], r"faults\[0\].*unknown.*durration"),
    ([{"kind": "sensor_dropout", "time": 0.0}], r"faults\[0\]\.time.*> 0"),
    ([{"kind": "torque_saturation"}, {"kind": "torque_saturation", "scale": -1}], r"faults\[1\]\.scale.*> 0"),
    ({"kind": "torque_saturation"}, r"'faults' must be an array of tables"),
])
def test_bad_fault_tables_name_the_key_and_the_file(tmp_path, faults, match):
    with pytest.raises(ScenarioError, match=r"object-push\.toml.*" + match):
        load_scenario("object-push", {"faults": faults})


def test_faults_in_the_toml_file(tmp_path):
    f = tmp_path / "f.toml"
    f.write_text('robot = "three_finger_hand"\n[[faults]]\nkind = "contact_break"\ntime = 0.5\ncontact = 3\n'
                 '[[faults]]\nkind = "sensor_dropout"\ntime = 1.0\n')
    sc = load_scenario(f)
    assert sc.faults == [{"kind": "contact_break", "time": 0.5, "contact": 3},
                         {"kind": "sensor_dropout", "time": 1.0, "duration": 0.01}]
    with pytest.raises(ScenarioError, match=r"f\.toml.*plant\.faults.*\[\[faults\]\]"):
        load_scenario(f, {"plant.faults": []})
