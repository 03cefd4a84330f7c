"""The pytest plugin (cosim/pytest_plugin.py, entry point pytest11 ``cosim``) in a user's project made with pytester.

The project: ``tests/test_plain.py`` (an ordinary test), ``tests/hold.cosim.toml`` (passes),
``scenarios/strict.toml`` (its drift bound of 1 um fails), ``scenarios/notes.toml`` (no
``[[expect]]``: not a test) and ``cosim_paths = ["scenarios"]`` in its ``pyproject.toml``.
"""
from __future__ import annotations

from pathlib import Path

import pytest
from scenario_text import pushed_grasp

pytest_plugins = ("pytester",)

ROOT = Path(__file__).resolve().parents[1]
#: the inner runs: no cache, no hypothesis plugin (it would import hypothesis again in every in-process run)
OPTS = ("-p", "no:cacheprovider", "-p", "no:hypothesispytest")

EXPECT = """[[expect]]
status = "ok"
[[expect]]
metric = "object_position_max_drift_m"
max = {drift}
"""


def push(name: str, drift: float) -> str:
    """The pushed grasp of 0.1 s (push at 20 ms), which holds, with a drift bound of ``drift`` [m]."""
    return pushed_grasp(name, t_end=0.1, push_time=0.02, expect=EXPECT.format(drift=drift))


@pytest.fixture(scope="module")
def heavy_modules() -> str:
    """Import the run's modules before pytester's snapshot of sys.modules (its in-process runs drop what they
    import); returns the build cache's folder, which pytester's own HOME would move."""
    import fmpy.validation  # noqa: F401
    import matplotlib.pyplot  # noqa: F401

    import cosim.citest  # noqa: F401
    import cosim.plots  # noqa: F401
    from cosim.master import default_fmu_path
    from cosim.scenario import load_scenario
    from cosim.sweep import _import_point_modules

    _import_point_modules()
    default_fmu_path(load_scenario("object-push").robot_model, 3)  # the FMU build's modules
    from robot_model.cbuild import cache_root

    return str(cache_root())


@pytest.fixture
def project(heavy_modules: str, pytester: pytest.Pytester, monkeypatch: pytest.MonkeyPatch) -> pytest.Pytester:
    from robot_model.cbuild import CACHE_ENV

    monkeypatch.setenv(CACHE_ENV, heavy_modules)  # the compiled exchange and plant kernel, built once
    pytester.makepyprojecttoml('[tool.pytest.ini_options]\ntestpaths = ["tests"]\ncosim_paths = ["scenarios"]\n')
    (pytester.path / "tests").mkdir()
    (pytester.path / "tests" / "test_plain.py").write_text("def test_plain():\n    assert 1 + 1 == 2\n")
    (pytester.path / "tests" / "hold.cosim.toml").write_text(push("hold", 0.5))
    (pytester.path / "scenarios").mkdir()
    (pytester.path / "scenarios" / "strict.toml").write_text(push("strict", 1e-6))
    (pytester.path / "scenarios" / "notes.toml").write_text('name = "notes"\n')
    return pytester


def test_collects_cosim_files_and_cosim_paths(project):
    r = project.runpytest(*OPTS, "-rf")
    r.assert_outcomes(passed=2, failed=1)
    text = r.stdout.str()
    # the failed criterion as the assertion message: measured value and bound, no traceback
    assert "strict (" in text and "expect[2] metric object_position_max_drift_m = " in text
    assert "(bound x <= 1e-06)" in text and "Traceback" not in text
    assert "FAILED scenarios/strict.toml::strict" in text
    ids = project.runpytest("--collect-only", "-q", *OPTS).stdout.str()
    assert "tests/hold.cosim.toml::hold" in ids and "scenarios/strict.toml::strict" in ids and "notes" not in ids


def test_keyword_selection(project):
    r = project.runpytest(*OPTS, "-k", "hold")
    r.assert_outcomes(passed=1, deselected=2)
    r = project.runpytest(*OPTS, "-k", "not strict and not plain")
    r.assert_outcomes(passed=1, deselected=2)


def test_named_paths_only_collect_what_is_named(project):
    r = project.runpytest(*OPTS, "tests")
    r.assert_outcomes(passed=2)  # scenarios/ is not added when paths are given


def test_file_errors_are_collection_errors(project):
    (project.path / "scenarios" / "typo.toml").write_text(
        push("typo", 0.5).replace('metric = "object_position_max_drift_m"', 'metric = "drift"'))
    r = project.runpytest(*OPTS)
    r.assert_outcomes(errors=1)
    text = r.stdout.str()
    assert "typo.toml: 'expect[2].metric' = 'drift' is not a summary.json figure" in text


def test_runs_under_xdist(project):
    r = project.runpytest_subprocess(*OPTS, "-n", "2", "-q")
    r.assert_outcomes(passed=2, failed=1)
    assert "expect[2] metric object_position_max_drift_m = " in r.stdout.str()
    assert (project.path / "cosim-test-results").is_dir()


def test_the_projects_own_suite_collects_no_cosim_items():
    """Nothing under tests/ is a cosim file, and the project sets no cosim_paths: its suite is unchanged."""
    assert not list((ROOT / "tests").rglob("*.cosim.toml"))
    assert "cosim_paths" not in (ROOT / "pyproject.toml").read_text()
