"""Replay files (``cosim run --fmu-io DIR``): a second master reproduces ``_ref.csv`` from ``_in.csv``.

A short co-simulation with the real plant writes the files; then the FMU alone is replayed

* by fmpy's own simulation loop, ``fmpy.simulate_fmu(input=read_csv(_in.csv), start_values=...)``
  with the ``_ref.opt`` step size and stop time (FMI 2 and FMI 3), and
* by OSP libcosim (FMI 2; libcosim does not load FMI 3), inputs through an override
  manipulator, outputs from a last-value observer,

and both must give every ``_ref.csv`` value to 1e-12 (absolute).
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.util import read_csv, read_ref_opt_file

from cosim.fmu_replay import FMUReplayWriter, write_ref_opt
from cosim.master import run_scenario
from fmu_helpers import replay_fmi3

ROOT = Path(__file__).resolve().parents[1]
ATOL = 1e-12
T_END = 0.02  # 160 macro steps of the paper's H = 0.125 ms


@pytest.fixture(scope="module", params=[2, 3], ids=["fmi2", "fmi3"])
def replay(request, tmp_path_factory):
    v = request.param
    d = tmp_path_factory.mktemp(f"fmu_io{v}")
    res = run_scenario("paper-position-only", None, fmi_version=v, t_end=T_END, plots=False, fmu_io=d,
                       overrides={"controller.kI": 0.5})  # kI: the servo integral (FMU state) matters
    assert res.ok, res.summary["failure"]
    model = f"two_arm_humanoid_fmi{v}"
    return v, d, model, res


def _ref_columns(ref) -> list[str]:
    return [n for n in ref.dtype.names if n != "time"]


def test_files_in_cross_check_layout(replay):
    v, d, model, res = replay
    for suffix in (".fmu", "_in.csv", "_ref.csv", "_ref.opt", "_start.json"):
        assert (d / f"{model}{suffix}").is_file(), suffix
    opt = read_ref_opt_file(str(d / f"{model}_ref.opt"))
    H = res.summary["macro_step"]
    assert opt["StartTime"] == 0.0 and opt["StepSize"] == H
    assert opt["StopTime"] == pytest.approx(T_END + H, abs=1e-15)  # the master also steps at t_end
    ref = read_csv(d / f"{model}_ref.csv")
    inp = read_csv(d / f"{model}_in.csv")
    n = int(round(T_END / H)) + 1
    assert len(ref) == n and len(inp) == 2 * n - 1
    np.testing.assert_allclose(ref["time"], H * np.arange(1, n + 1), rtol=0, atol=1e-15)
    # every column is an FMI variable of that causality
    md = read_model_description(str(d / f"{model}.fmu"))
    caus = {mv.name: mv.causality for mv in md.modelVariables}
    assert all(caus[c] == "output" for c in _ref_columns(ref))
    assert all(caus[c] == "input" for c in _ref_columns(inp))
    assert {c for c, k in caus.items() if k == "input"} == set(_ref_columns(inp))
    # the recorded inputs are the master's (u_k is row 2k) and so are the outputs: the master's
    # tau recorded at t_k is the FMU output after doStep(t_k), i.e. the _ref row at t_k + H
    arr = (lambda t, b: t[b]) if v == 3 else (lambda t, b: np.column_stack([t[f"{b}[{i}]"] for i in range(1, 15)]))
    every = int(round(res.scenario.simulation["record_interval"] / H))
    m = len(res["q"]) - 1
    np.testing.assert_array_equal(res["q"][:m], arr(inp, "q")[0::2][::every][:m])
    np.testing.assert_array_equal(res["tau"][:m], arr(ref, "tau")[::every][:m])
    assert m >= 2


def _simulate_fmu(d: Path, model: str, cols: list[str], with_start: bool = True):
    opt = read_ref_opt_file(str(d / f"{model}_ref.opt"))
    start = json.loads((d / f"{model}_start.json").read_text()) if with_start else {}
    return simulate_fmu(str(d / f"{model}.fmu"), start_time=opt["StartTime"], stop_time=opt["StopTime"],
                        step_size=opt["StepSize"], output_interval=opt["StepSize"],
                        input=read_csv(d / f"{model}_in.csv"), start_values=start, output=cols)


def test_fmpy_reproduces_ref(replay):
    v, d, model, _ = replay
    ref = read_csv(d / f"{model}_ref.csv")
    cols = _ref_columns(ref)
    if v == 2:
        out = _simulate_fmu(d, model, cols)
        got = out[1:]  # fmpy also samples after initialization (t0), which _ref.csv leaves out
        assert len(got) == len(ref)
        np.testing.assert_allclose(got["time"], ref["time"], rtol=0, atol=1e-12)
    else:
        # fmpy 0.3.32's simulate_fmu cannot take FMI 3 array inputs of different sizes
        # (fmpy.simulation.Input np.stack()s all Float64 inputs), so drive FMU3Slave row by row
        with pytest.raises(ValueError, match="same shape"):
            _simulate_fmu(d, model, cols)
        got = replay_fmi3(d, model, cols)
    worst = 0.0
    for c in cols:
        np.testing.assert_allclose(np.squeeze(got[c]), ref[c], rtol=0, atol=ATOL, err_msg=c)
        worst = max(worst, float(np.max(np.abs(np.squeeze(got[c]) - ref[c]))))
    print(f"fmpy replay FMI {v}: {len(ref)} steps, max |difference| = {worst:.3e}")
    # not vacuous: the outputs move, and a replay without the parameters differs
    tau = np.asarray(ref["tau"] if v == 3 else ref["tau[1]"])
    assert np.ptp(tau) > 1.0
    if v == 2:
        bad = _simulate_fmu(d, model, cols, with_start=False)
        assert max(float(np.max(np.abs(np.asarray(bad[c][1:]) - ref[c]))) for c in cols) > 1e-6


def test_libcosim_reproduces_ref(replay):
    v, d, model, _ = replay
    from second_master_test import CosimExecution, CosimLocalSlave, CosimManipulator, CosimObserver, \
        get_last_error_message

    if v == 3:  # libcosim (libcosimpy 0.0.6) loads FMI 1 and 2 FMUs only: it refuses the copy cleanly
        assert not CosimLocalSlave(fmu_path=str(d / f"{model}.fmu"), instance_name="ctl3").ptr()
        assert "Unsupported FMI version" in get_last_error_message()
        return

    opt = read_ref_opt_file(str(d / f"{model}_ref.opt"))
    ref = read_csv(d / f"{model}_ref.csv")
    inp = read_csv(d / f"{model}_in.csv")
    start = json.loads((d / f"{model}_start.json").read_text())
    in_cols, out_cols = _ref_columns(inp), _ref_columns(ref)
    h_ns = int(round(opt["StepSize"] * 1e9))
    assert h_ns * 1e-9 == opt["StepSize"]
    execution = CosimExecution.from_step_size(h_ns)
    slave = CosimLocalSlave(fmu_path=str(d / f"{model}.fmu"), instance_name="ctl")
    assert slave.ptr(), get_last_error_message()
    index = execution.add_local_slave(slave)
    info = {x.name.decode(): x for x in execution.slave_variables(index)}
    vr = {n: info[n].reference for n in info}
    manipulator = CosimManipulator.create_override()
    observer = CosimObserver.create_last_value()
    assert execution.add_manipulator(manipulator) and execution.add_observer(observer)
    md = read_model_description(str(d / f"{model}.fmu"))
    types = {mv.name: mv.type for mv in md.modelVariables}
    for name, value in start.items():
        set_ = {"Real": execution.real_initial_value, "Integer": execution.integer_initial_value,
                "Boolean": execution.boolean_initial_value}[types[name]]
        assert set_(index, vr[name], value), get_last_error_message()
    in_vrs = [vr[c] for c in in_cols]
    out_vrs = [vr[c] for c in out_cols]
    # the value of each step is the last row of its time (after the discontinuity)
    rows = [inp[0]] + [inp[i] for i in range(2, len(inp), 2)]
    assert len(rows) == len(ref)
    worst = 0.0
    for k, row in enumerate(rows):
        u = [float(row[c]) for c in in_cols]
        if k == 0:
            for r, x in zip(in_vrs, u):
                assert execution.real_initial_value(index, r, x)
        assert manipulator.slave_real_values(index, in_vrs, u)
        assert execution.step(1), get_last_error_message()
        got = np.array(observer.last_real_values(index, out_vrs))
        want = np.array([ref[k][c] for c in out_cols])
        np.testing.assert_allclose(got, want, rtol=0, atol=ATOL, err_msg=f"step {k}")
        worst = max(worst, float(np.max(np.abs(got - want))))
    print(f"libcosim replay FMI 2: {len(rows)} steps, max |difference| = {worst:.3e}")
    del execution, manipulator, observer, slave


def test_cli_fmu_io_option(tmp_path):
    r = subprocess.run([sys.executable, "-m", "cosim", "run", "paper-position-only", "--out", str(tmp_path / "r"),
                        "--t-end", "0.001", "--fmi", "2", "--quiet", "--no-plots", "--fmu-io", str(tmp_path / "io")],
                       capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert len(read_csv(tmp_path / "io" / "two_arm_humanoid_fmi2_ref.csv")) == 9


def test_early_stop_keeps_rows_and_stop_time(tmp_path):
    """A run that stops early closes the files with what it had and a StopTime that matches."""
    u, y = np.arange(3.0), np.zeros(2)
    from robot_model.urdf import load_robot

    w = FMUReplayWriter(tmp_path, "m", 3, load_robot("two_arm_humanoid"), [("q", slice(0, 3))],
                        [("tau", slice(0, 2))], u, y, 0.0, 0.5, 10.0)
    w.step(0.0)
    u += 1
    y += 2
    w.step(0.5)
    w.close()
    opt = read_ref_opt_file(str(tmp_path / "m_ref.opt"))
    assert opt["StopTime"] == 1.0
    inp, ref = read_csv(tmp_path / "m_in.csv"), read_csv(tmp_path / "m_ref.csv")
    np.testing.assert_array_equal(inp["time"], [0.0, 0.5, 0.5])
    np.testing.assert_array_equal(inp["q"], [[0, 1, 2], [0, 1, 2], [1, 2, 3]])
    np.testing.assert_array_equal(ref["tau"], [[0, 0], [2, 2]])
    write_ref_opt(tmp_path / "x.opt", 0.0, 0.1 + 0.2, 1e-3)  # 17 digits: read back bit for bit
    assert read_ref_opt_file(str(tmp_path / "x.opt"))["StopTime"] == 0.1 + 0.2
