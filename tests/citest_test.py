"""cosim test (cosim/citest.py): discovery, exit codes, report lines, JUnit XML read back with junitparser.

Short runs (0.1-0.2 s of simulated time) of a pushed two-hand grasp; the criteria are set so
that their outcome is known: a drift bound far above / below what 10 N on Ko = 200 N/m gives
in 0.2 s, a diverging macro step (5 ms, the divergence of tests/cosim_e2e_test.py), and a gain
the FMU rejects (Ko = -5), whose own message must reach the JUnit error.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest
from junitparser import Error, Failure, JUnitXml

from cosim.citest import find_test_files, load_cases, run_tests
from cosim.cli import main
from scenario_text import pushed_grasp

HOLDS = """
[[expect]]
status = "ok"
[[expect]]
metric = "object_position_max_drift_m"
max = 0.5
[[expect]]
signal = "f_int_12"
after = 0.1
min = 15.0
max = 25.0
"""

TOO_STRICT = """
[[expect]]
status = "ok"
[[expect]]
metric = "object_position_max_drift_m"
max = 1e-6
[[expect]]
signal = "object_position_y"
stat = "final"
max = 0.5
"""


def write(d: Path, name: str, expects: str, **extra: str) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    p = d / f"{name}.toml"
    text = pushed_grasp(name, t_end=0.2)
    for k, v in extra.items():
        text = text.replace(f"[{k}]\n", f"[{k}]\n{v}\n", 1)
    p.write_text(text + expects)
    return p


def test_discovery(tmp_path):
    write(tmp_path / "a", "holds", HOLDS)
    write(tmp_path / "a" / "sub", "strict", TOO_STRICT)
    write(tmp_path / "a", "no-criteria", "")  # skipped in a folder
    (tmp_path / "a" / ".hidden").mkdir()
    write(tmp_path / "a" / ".hidden", "hidden", HOLDS)
    (tmp_path / "a" / "broken.toml").write_text("[[expect]\n")
    files, errors = find_test_files([tmp_path / "a", tmp_path / "a" / "holds.toml", tmp_path / "nowhere",
                                     tmp_path / "a" / "no-criteria.toml"])
    assert [f.name for f in files] == ["holds.toml", "strict.toml"]
    msgs = sorted(e.error for e in errors)
    assert any("broken.toml: not valid TOML" in m for m in msgs)
    assert any("nowhere: no such file or folder" in m for m in msgs)
    assert any("no-criteria.toml: no [[expect]] tables" in m for m in msgs)


def test_a_cosim_toml_file_is_named_by_its_stem_whether_it_runs_or_errs(tmp_path):
    """hold.cosim.toml (without a name key) is the case "hold" when it runs, and also when it is broken
    TOML, has no criteria or a criterion that cannot be evaluated: a CI's test history keeps one name
    per file (the error cases were "hold.cosim")."""
    d = tmp_path / "t"
    d.mkdir()
    (d / "broken.cosim.toml").write_text("[[expect]\n")
    (d / "empty.cosim.toml").write_text('robot = "two_arm_humanoid"\n')
    (d / "late.cosim.toml").write_text(pushed_grasp("late", t_end=0.2, expect=HOLDS.replace("after = 0.1", "after = 0.3")))
    files, errors = find_test_files([d / "broken.cosim.toml", d / "empty.cosim.toml", d / "late.cosim.toml"])
    assert sorted(e.name for e in errors) == ["broken", "empty"]
    (late,) = load_cases(files[0])
    assert late.error is not None and "'expect[3].after'" in late.error
    assert late.name == "late"
    (d / "late.cosim.toml").write_text(HOLDS)  # no name key, no error: the scenario's default name
    (ok,) = load_cases(d / "late.cosim.toml")
    assert ok.error is None and ok.name == "late"


def test_exit_codes_report_lines_and_junit(tmp_path, capsys):
    d = tmp_path / "tests"
    write(d, "holds", HOLDS)
    write(d, "too-strict", TOO_STRICT)
    write(d, "bad-gain", HOLDS, controller="Ko = -5")
    write(d, "diverges", HOLDS, simulation="macro_step = 0.005\nqd_max = 20.0")
    write(d, "typo", '[[expect]]\nsignal = "f_int12"\nmax = 1.0\n')
    junit = tmp_path / "report.xml"
    out = tmp_path / "out"
    code = main(["test", str(d), "--junit", str(junit), "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 2  # a file error and a crashed run
    assert "PASS  holds: expect[2] metric object_position_max_drift_m = " in text and "(bound x <= 0.5)" in text
    assert "FAIL  too-strict: expect[2] metric object_position_max_drift_m = " in text
    assert "(bound x <= 1e-06)" in text
    assert "FAIL  too-strict: expect[3] signal object_position_y [final, start <= t <= t_end] = " in text
    assert "FAIL  diverges: expect[1] status = failed: diverged at t = " in text
    assert "ERROR typo: " in text and "'expect[1].signal' = 'f_int12'" in text and "closest: f_int_12" in text
    assert "tests: 1 passed, 2 failed, 2 errors" in text

    xml = JUnitXml.fromfile(str(junit))
    cases = {c.name: c for suite in xml for c in suite}
    assert set(cases) == {"holds", "too-strict", "bad-gain", "diverges", "typo"}
    assert cases["holds"].is_passed
    strict = [r for r in cases["too-strict"].result if isinstance(r, Failure)]
    assert len(strict) == 2  # one failure per failed criterion
    assert strict[0].message.startswith("expect[2] metric object_position_max_drift_m = ")
    assert "bound x <= 1e-06" in strict[0].message
    (err,) = [r for r in cases["bad-gain"].result if isinstance(r, Error)]
    assert err.message.startswith("the run failed: controller FMU error at t = 0.0000 s: exitInitializationMode failed")
    # the FMU's own reason (issue 19 item 2) reaches the JUnit message, not only stderr
    assert "parameter Ko is not positive semidefinite" in err.message
    assert all(isinstance(r, Failure) for r in cases["diverges"].result)
    assert "joint velocity |qd|" in cases["diverges"].result[0].message
    assert isinstance(cases["typo"].result[0], Error)
    suite = next(iter(xml))
    assert (suite.tests, suite.failures, suite.errors) == (5, 2, 2)
    assert cases["holds"].classname.endswith("tests") and cases["holds"].time > 0
    assert f"[[ATTACHMENT|{out / 'too-strict' / 'object_pose.png'}]]" in cases["too-strict"].system_out
    assert "ATTACHMENT" not in cases["holds"].system_out

    # the run's files; plots only for the tests that do not pass
    assert (out / "holds" / "timeseries.csv").is_file()
    assert json.loads((out / "holds" / "summary.json").read_text())["status"] == "ok"
    assert not list((out / "holds").glob("*.png"))
    assert len(list((out / "too-strict").glob("*.png"))) == 4
    assert main(["test", str(d / "holds.toml"), "--out", str(out), "--plots"]) == 0
    assert len(list((out / "holds").glob("*.png"))) == 4
    assert main(["test", str(d / "holds.toml"), str(d / "too-strict.toml"), "--out", str(out)]) == 1


def test_overrides_and_windows_past_t_end(tmp_path):
    p = write(tmp_path, "holds", HOLDS)
    rep = run_tests([p], tmp_path / "o", overrides={"simulation.t_end": 0.1})
    assert rep.exit_code == 2
    assert "'expect[3].after' = 0.1 s is not before t_end = 0.1 s" in rep.cases[0].error
    rep = run_tests([p], tmp_path / "o", overrides={"simulation.t_end": 0.15})
    assert rep.exit_code == 0 and rep.cases[0].summary["t_end"] == 0.15


def test_study_points_are_test_cases(tmp_path):
    write(tmp_path, "push", "")
    st = tmp_path / "gains.toml"
    st.write_text('scenario = "push.toml"\n[grid]\n"controller.kP" = [0.2, 0.4]\n'
                  '[[expect]]\nstatus = "ok"\n[[expect]]\nsignal = "f_int_12"\nafter = 0.15\nstat = "mean"\n'
                  'min = 19.0\nmax = 21.0\n')
    cases = load_cases(st)
    assert [c.name for c in cases] == ["gains[controller.kP=0.2]", "gains[controller.kP=0.4]"]
    rep = run_tests([st], tmp_path / "o")
    assert [c.state for c in rep.cases] == ["pass", "pass"], rep.text()
    assert {c.run_dir.parent.name for c in rep.cases} == {"runs"}


def test_baseline_criterion_and_update(tmp_path):
    p = write(tmp_path, "reg", '[[expect]]\nbaseline = "baselines/reg"\nsignals = ["object_position_*", "f_int_12"]\n')
    rep = run_tests([p], tmp_path / "o")
    assert rep.exit_code == 2 and "timeseries.csv not found" in rep.cases[0].error
    rep = run_tests([p], tmp_path / "o", update_baselines=True)
    assert rep.exit_code == 0 and (tmp_path / "baselines" / "reg" / "timeseries.csv").is_file()
    rep = run_tests([p], tmp_path / "o")
    assert rep.exit_code == 0, rep.text()
    # a softer squeeze loop: the interaction force leaves its band
    rep = run_tests([p], tmp_path / "o", overrides={"controller.kP": 0.05})
    assert rep.exit_code == 1
    (o,) = rep.cases[0].outcomes
    assert "f_int_12:" in o.message and "samples outside the band" in o.message
    assert (tmp_path / "o" / "reg" / "compare_expect1" / "signal_f_int_12.png").is_file()


@pytest.mark.slow
def test_workers_on_one_local_cluster_give_the_serial_outcomes(tmp_path):
    d = tmp_path / "t"
    write(d, "holds", HOLDS)
    write(d, "too-strict", TOO_STRICT)
    serial = run_tests([d], tmp_path / "s")
    parallel = run_tests([d], tmp_path / "p", workers=2)
    assert serial.exit_code == parallel.exit_code == 1
    assert [ln.split(" = ")[0] for c in serial.cases for ln in c.lines()] == \
        [ln.split(" = ")[0] for c in parallel.cases for ln in c.lines()]
    for a, b in zip(serial.cases, parallel.cases):
        assert [o.value for o in a.outcomes] == [o.value for o in b.outcomes]  # the same runs, bit for bit


def test_the_example_of_docs_testing_md_passes(tmp_path):
    """docs/testing.md's first example: a *.cosim.toml file named after its stem, drift 1.6 mm, squeeze 20.0 N."""
    text = (Path(__file__).resolve().parents[1] / "docs" / "testing.md").read_text()
    block = text.split("```toml\n", 1)[1].split("```", 1)[0]
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "hold.cosim.toml").write_text(block)
    rep = run_tests([tmp_path / "tests"], tmp_path / "out")
    assert rep.exit_code == 0, rep.text()
    (case,) = rep.cases
    assert case.name == "hold" and (tmp_path / "out" / "hold" / "summary.json").is_file()
    drift, force = case.outcomes[1].value, case.outcomes[2]
    assert round(1e3 * drift, 1) == 1.6
    assert force.measured.startswith("20.00") and force.measured.split(" ... ")[1].startswith("20.00")
