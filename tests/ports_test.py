"""A user's own controller FMU (issue 19 item 5): the port check of cosim/ports.py in the master and in cosim test.

Two FMUs besides the built one:

* a real build with other gains baked in: ``fmu_controller.package.build_fmu`` in a subprocess whose
  ``Ko`` start value is diag(400, 400, 400, 5, 5, 5) instead of diag(200, ..., 5) (the build has no
  option for start values, so the subprocess replaces the variable table the build reads); its ports
  fit, and a run with it equals, bit for bit, a run of the built FMU with ``controller.Ko`` set to
  those values;
* a copy of the built FMU whose ``modelDescription.xml`` lacks the output ``f_int`` and declares ``q``
  with 7 elements: one error listing both differences, raised before the run takes a step.
"""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim import run_scenario
from cosim.master import default_fmu_path
from cosim.ports import PortError, check_ports, fmu_ports, port_differences
from cosim.scenario import load_scenario
from scenario_text import pushed_grasp

ROOT = Path(__file__).resolve().parents[1]

STATUS_OK = "[[expect]]\nstatus = \"ok\"\n"

BUILD = textwrap.dedent("""\
    import dataclasses, sys
    import numpy as np
    import fmu_controller.variables as V
    from fmu_controller import codegen, documentation, model_description
    ko = lambda robot: list(np.diag([400.0, 400.0, 400.0, 5.0, 5.0, 5.0]).ravel())
    table = tuple(dataclasses.replace(v, start=ko) if v.name == "Ko" else v for v in V.VARIABLES)
    for mod in (V, codegen, documentation, model_description):
        mod.VARIABLES = table
    from fmu_controller.package import build_fmu
    print(build_fmu("two_arm_humanoid", 3, sys.argv[1]))
    """)


@pytest.fixture(scope="module")
def stiff_fmu(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("stiff")
    r = subprocess.run([sys.executable, "-c", BUILD, str(out)], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert r.returncode == 0, r.stderr
    return Path(r.stdout.strip().splitlines()[-1])


def builtin_fmu() -> Path:
    return default_fmu_path(load_scenario("object-push").robot_model, 3)


def broken_copy(dst: Path) -> Path:
    """The built FMI 3 FMU without the output f_int and with q declared as 7 elements."""
    src = builtin_fmu()
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "modelDescription.xml":
                xml = data.decode()
                m = re.search(r'<Float64 name="f_int" valueReference="(\d+)".*?</Float64>\s*', xml, re.S)
                vr = m.group(1)
                xml = xml.replace(m.group(0), "")
                xml = re.sub(rf'\s*<(Output|InitialUnknown) valueReference="{vr}"[^>]*/>', "", xml)
                q = re.search(r'<Float64 name="q" .*?</Float64>', xml, re.S).group(0)
                xml = xml.replace(q, q.replace('<Dimension start="14" />', '<Dimension start="7" />'))
                data = xml.encode()
            zout.writestr(item, data)
    return dst


def test_the_built_fmus_fit_their_scenarios():
    for name in ("object-push", "three-finger-position-only"):
        for v in (2, 3):
            sc = load_scenario(name, {"simulation.fmi_version": v})
            check_ports(default_fmu_path(sc.robot_model, v), sc)


def test_another_robots_fmu_lists_every_difference():
    sc = load_scenario("three-finger-position-only", {"simulation.fmi_version": 2})
    with pytest.raises(PortError) as exc:
        check_ports(builtin_fmu(), sc)
    msg = str(exc.value)
    assert "FMI version 3.0, the scenario runs FMI 2" in msg
    assert "'q' has 14 elements, the scenario wires 12 elements" in msg
    assert "'f' has 12 elements, the scenario wires 9 elements" in msg
    assert "'f_int' has 1 element, the scenario wires 3 elements" in msg
    assert "\n" not in msg and msg.count(";") >= 3


def test_a_missing_port_and_a_size_are_one_error_before_any_step(tmp_path):
    fmu = broken_copy(tmp_path / "broken.fmu")
    sc = load_scenario("object-push")
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    assert "f_int" not in fmu_ports(md) and fmu_ports(md)["q"]["n"] == 7
    assert port_differences(md, sc) == ["'q' has 7 elements, the scenario wires 14 elements",
                                        "missing output 'f_int' (1 element)"]
    out = tmp_path / "run"
    with pytest.raises(PortError, match=r"broken.fmu: does not fit the scenario .*object-push.toml .*2 differences: "
                                        r"'q' has 7 elements, the scenario wires 14 elements; missing output 'f_int' \(1 element\)"):
        run_scenario("object-push", out, fmu=fmu, t_end=0.05, plots=False)
    assert not out.exists()  # not even the "running" summary.json: no step was taken


def test_cosim_test_reports_the_ports_of_the_fmu_key(tmp_path):
    from cosim.citest import run_tests

    broken_copy(tmp_path / "broken.fmu")
    (tmp_path / "t.toml").write_text(pushed_grasp("push-with-my-fmu", t_end=0.3, fmu="broken.fmu", expect=STATUS_OK))
    rep = run_tests([tmp_path / "t.toml"], tmp_path / "out")
    assert rep.exit_code == 2
    (case,) = rep.cases
    assert case.error.startswith(f"{tmp_path / 'broken.fmu'}: does not fit") and "missing output 'f_int'" in case.error
    assert case.summary is None  # checked before any run


@pytest.mark.slow
def test_an_fmu_with_other_gains_as_start_values(stiff_fmu, tmp_path):
    from fmpy import read_model_description

    sc = load_scenario("object-push")
    check_ports(stiff_fmu, sc)  # start values are not ports
    ko = next(v for v in read_model_description(str(stiff_fmu)).modelVariables if v.name == "Ko")
    assert ko.start.split()[:2] == ["400.0", "0.0"]
    # the scenario names the FMU (relative to its file) and leaves Ko to the FMU's start value
    shutil.copy(stiff_fmu, tmp_path / "stiff.fmu")
    path = tmp_path / "push.toml"
    path.write_text(pushed_grasp("push-with-my-fmu", t_end=0.3, fmu="stiff.fmu", expect=STATUS_OK))
    mine = run_scenario(path, plots=False)
    builtin_400 = run_scenario(path, fmu=builtin_fmu(), plots=False,
                               overrides={"controller.Ko": [400, 400, 400, 5, 5, 5]})
    builtin_200 = run_scenario(path, fmu=builtin_fmu(), plots=False)
    assert mine.summary["fmu"] == str(tmp_path / "stiff.fmu") and mine.ok, mine.summary["failure"]
    a, b, c = (r.recorder.data[: r.recorder.n] for r in (mine, builtin_400, builtin_200))
    assert np.array_equal(a, b)  # the baked-in Ko acts as the parameter set to the same values
    y = mine.recorder.header().index("object_position_y [m]")
    # the stiffer object impedance moves the pushed object less (static 10 N / Ko: 25 mm against 50 mm)
    assert a[-1, y] - a[0, y] < c[-1, y] - c[0, y]
    # --fmu on the command line wins over the file's key
    from cosim.citest import run_tests

    rep = run_tests([path], tmp_path / "out", fmu=builtin_fmu())
    # the engine runs a copy of the FMU's bytes, under its file name
    assert rep.exit_code == 0 and Path(rep.cases[0].summary["fmu"]).name == builtin_fmu().name
