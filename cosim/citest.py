"""``cosim test PATH...``: the pass criteria of scenario and study files, run on the study engine (``docs/testing.md``).

1. **Discovery.**  Every ``.toml`` file under the paths given (a file given by name must be
   one) that has ``[[expect]]`` tables: a scenario file is one test case, a study file (it has
   a ``scenario`` key) one test case per point.
2. **Checks before any run.**  Each file is loaded with the ``--set`` overrides, its criteria
   are parsed and their names checked (:func:`cosim.expect.check_criteria`), and a user's
   FMU (``--fmu``, else the file's ``fmu`` key) is checked against what the scenario wires
   (:func:`cosim.ports.check_ports`).  A file that fails a check is an error; the others run.
3. **Runs** on the engine of the studies, :func:`cosim.sweep.run_study` (the scenario and the
   FMU travel as bytes; a crashed point is a row with its message): in this process with
   ``--workers 1``, on one ``LocalCluster`` of ``--workers N`` processes, or on the Dask
   scheduler at ``--scheduler ADDRESS``; the test files go to the cluster at once.
4. **Report.**  One line per criterion (``PASS``/``FAIL``/``ERROR``, the measured value, the
   bound), ``--junit FILE`` (one ``testcase`` per scenario or point, one ``failure`` per failed
   criterion, an ``error`` for a file error or a crashed run), the run's files in
   ``--out DIR/<test>/`` and the four plots of every test that does not pass (all with ``--plots``).

Exit code: 0 every criterion passes, 1 a criterion fails, 2 a file error or a run that crashed
or was killed (a run that diverges fails its criteria; any other failed run is an error, never
a pass).
"""
from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import shutil
import socket
import sys
import time
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

__all__ = ["TestCase", "TestReport", "find_test_files", "load_cases", "run_cases", "run_tests", "write_junit",
           "add_test_parser", "test_command", "DEFAULT_OUT"]

#: Default output folder of ``cosim test``.
DEFAULT_OUT = Path("cosim-test-results")

_DIVERGED = "diverged at"


@dataclass
class TestCase:
    """One test: a scenario file, or one point of a study file.

    Attributes
    ----------
    name : str
        The scenario's name (a study point: ``<study>[<swept values>]``).
    file : Path
        The file the test comes from.
    classname : str
        The file's folder, dotted (JUnit ``classname``).
    criteria : list
        The :class:`~cosim.expect.Criterion` list.
    scenario : Scenario or None
        The loaded scenario (None after a file error).
    study : Study or None
        The study, for a study point.
    point : StudyPoint or None
        The point, for a study point.
    fmu : Path or None
        The controller FMU (None: the built FMU of the scenario's robot).
    error : str or None
        A file error, or the failure of a run that crashed (the test is an error).
    outcomes : list
        The :class:`~cosim.expect.Outcome` of each criterion after the run.
    summary : dict or None
        The run's summary.json.
    run_dir : Path or None
        The folder of the run's files.
    wall : float
        Wall time of the run, s.
    plots : list of str
        Plot files written for this test.
    overrides : dict
        The ``--set`` overrides the scenario was loaded with (its run applies them).
    """

    name: str
    file: Path
    classname: str = ""
    criteria: list[Any] = field(default_factory=list)
    scenario: Any = None
    study: Any = None
    point: Any = None
    fmu: Path | None = None
    error: str | None = None
    outcomes: list[Any] = field(default_factory=list)
    summary: dict[str, Any] | None = None
    run_dir: Path | None = None
    wall: float = 0.0
    plots: list[str] = field(default_factory=list)
    overrides: dict[str, Any] = field(default_factory=dict)

    @property
    def state(self) -> str:
        """``pass``, ``fail`` or ``error``."""
        if self.error is not None or any(o.state == "error" for o in self.outcomes):
            return "error"
        if not self.outcomes or any(o.state == "fail" for o in self.outcomes):
            return "fail" if self.outcomes else "error"
        return "pass"

    def lines(self) -> list[str]:
        """The report lines of this test: one per criterion, or its error."""
        if self.error is not None:
            return [f"ERROR {self.name}: {self.error}"]
        return [f"{o.state.upper():5s} {self.name}: {o.criterion.key} {o.message}" for o in self.outcomes]

    def failure_text(self) -> str:
        """What failed, one line per failed criterion (or the error): the message of a test that does not pass."""
        if self.error is not None:
            return f"{self.name} ({self.file}): {self.error}"
        bad = [o for o in self.outcomes if o.state != "pass"]
        return "\n".join(f"{o.criterion.key} {o.message}" for o in bad)


@dataclass
class TestReport:
    """The outcome of ``cosim test``: the test cases and the exit code."""

    cases: list[TestCase]
    out_dir: Path
    wall: float = 0.0

    @property
    def exit_code(self) -> int:
        """0 all pass, 1 a criterion fails, 2 a file error or a crashed run (or no test at all)."""
        states = {c.state for c in self.cases}
        if not self.cases or "error" in states:
            return 2
        return 1 if "fail" in states else 0

    def counts(self) -> dict[str, int]:
        """Number of tests that pass, fail, are errors."""
        out = {"pass": 0, "fail": 0, "error": 0}
        for c in self.cases:
            out[c.state] += 1
        return out

    def text(self) -> str:
        """Every report line and the closing count."""
        lines = [ln for c in self.cases for ln in c.lines()]
        n = self.counts()
        lines.append(f"cosim test: {len(self.cases)} tests: {n['pass']} passed, {n['fail']} failed, {n['error']} "
                     f"errors (exit {self.exit_code})")
        return "\n".join(lines)


# ------------------------------------------------------------------------------ discovery

def _read_toml(p: Path) -> dict[str, Any]:
    from .scenario import ScenarioError

    try:
        return tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{p}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise ScenarioError(f"{p}: {exc}") from None


def find_test_files(paths: Sequence[str | Path]) -> tuple[list[Path], list[TestCase]]:
    """The files with ``[[expect]]`` under ``paths``, and an error case for each path or file that is wrong.

    A folder is searched recursively for ``*.toml`` (hidden folders left out); files without
    ``expect`` are skipped there.  A file named directly must have ``[[expect]]`` tables.

    Returns
    -------
    (files, errors)
        The test files in order (each once), and error :class:`TestCase` objects.
    """
    from .scenario import ScenarioError, file_stem

    files: list[Path] = []
    errors: list[TestCase] = []
    for arg in paths:
        p = Path(arg)
        if p.is_dir():
            cands = sorted(q for q in p.rglob("*.toml")
                           if not any(part.startswith(".") for part in q.relative_to(p).parts[:-1]))
            named = False
        elif p.is_file():
            cands, named = [p], True
        else:
            errors.append(TestCase(p.name, p, error=f"{p}: no such file or folder"))
            continue
        for q in cands:
            try:
                raw = _read_toml(q)
            except ScenarioError as exc:
                errors.append(TestCase(file_stem(q), q, error=str(exc)))
                continue
            if "expect" not in raw:
                if named:
                    errors.append(TestCase(file_stem(q), q, error=f"{q}: no [[expect]] tables: nothing to test"))
                continue
            if q.resolve() not in {f.resolve() for f in files}:
                files.append(q)
    return files, errors


def _classname(p: Path) -> str:
    try:
        rel = p.resolve().relative_to(Path.cwd().resolve())
    except ValueError:
        rel = p
    parts = [x for x in rel.parent.parts if x not in ("/", "")]
    return ".".join(parts) or "."


def _fmt_params(params: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in params.items())


def load_cases(path: str | Path, overrides: Mapping[str, Any] | None = None, fmu: str | Path | None = None,
               check_baselines: bool = True) -> list[TestCase]:
    """The test cases of one file, each checked before any run (a failed check is an error case).

    Parameters
    ----------
    path
        A scenario or study file with ``[[expect]]`` tables.
    overrides
        Dotted keys applied to every scenario (``--set``).
    fmu
        The controller FMU for every case (``--fmu``; wins over the file's ``fmu`` key).
    check_baselines
        Check that every baseline folder holds a ``timeseries.csv`` (off to write them).

    Returns
    -------
    list of TestCase
    """
    from .expect import check_criteria, parse_expect
    from .fmu_io import FMUError
    from .ports import check_ports
    from .scenario import ScenarioError, file_stem, load_scenario
    from .study import format_params, load_study

    p = Path(path)
    cls = _classname(p)
    ov = dict(overrides or {})
    try:
        raw = _read_toml(p)
        if "scenario" in raw:  # a study file
            study = load_study(p, overrides=ov)
            cases = []
            for pt in study.points():
                sc = load_scenario(study.scenario, pt.overrides)
                where = f"{p} (point {pt.index}: {format_params(pt.params)})"
                crit = list(sc.expect) + parse_expect(study.expect, where, sc.simulation, p.resolve().parent)
                cases.append(TestCase(f"{file_stem(p)}[{_fmt_params(pt.params)}]", p, cls, crit, sc, study, pt))
        else:
            sc = load_scenario(p, ov)
            cases = [TestCase(sc.name, p, cls, list(sc.expect), sc, overrides=ov)]
        for c in cases:
            if not c.criteria:
                raise ScenarioError(f"{p}: no [[expect]] criteria: nothing to test")
            c.fmu = Path(fmu) if fmu is not None else c.scenario.fmu
            check_criteria(c.criteria, c.scenario, check_baselines=check_baselines)
            if c.fmu is not None:
                check_ports(c.fmu, c.scenario)
        return cases
    except (ScenarioError, FMUError) as exc:
        return [TestCase(file_stem(p), p, cls, error=str(exc))]


# ------------------------------------------------------------------------------ running

def _out_names(files: Sequence[Path]) -> dict[Path, str]:
    """A folder name per test file: its stem, or its relative path where stems repeat."""
    from .scenario import file_stem

    stems: dict[str, int] = {}
    for f in files:
        stems[file_stem(f)] = stems.get(file_stem(f), 0) + 1
    out = {}
    for f in files:
        if stems[file_stem(f)] == 1:
            out[f] = file_stem(f)
        else:
            try:
                rel = f.resolve().relative_to(Path.cwd().resolve())
            except ValueError:
                rel = Path(*f.resolve().parts[1:])
            out[f] = "__".join(rel.with_suffix("").parts)
    return out


def _fresh_dir(d: Path) -> None:
    """Empty a test's output folder of an earlier ``cosim test`` (only one that holds its results.csv)."""
    if d.exists():
        if not (d / "results.csv").is_file() and any(d.iterdir()):
            raise RuntimeError(f"{d} exists and is not a folder of cosim test: choose another --out")
        shutil.rmtree(d)


def _write_csv(run_dir: Path) -> tuple[list[str], Any] | None:
    """The run's record from ``timeseries.npz`` (written as ``timeseries.csv``, the npz removed)."""
    import numpy as np

    from .results import CSV_FORMAT

    npz = run_dir / "timeseries.npz"
    if not npz.is_file():
        return None
    with np.load(npz) as z:
        cols = [str(c) for c in z["columns"]]
        data = np.array(z["data"], dtype=float).reshape(-1, len(cols))
    np.savetxt(run_dir / "timeseries.csv", data, delimiter=",", header=",".join(cols), comments="", fmt=CSV_FORMAT)
    npz.unlink()
    return cols, data


def _plots(case: TestCase, cols: list[str], data: Any) -> None:
    """The four plots of :func:`cosim.plots.write_plots` from the record brought back by the engine."""
    from .connections import ConnectionTable
    from .master import channel_list
    from .plots import write_plots
    from .results import Recorder, Result

    sc = case.scenario
    rec = Recorder(channel_list(ConnectionTable(sc.robot_model), sc.robot_model,
                                bool(sc.disturbances.get("object_wrench"))), max(1, data.shape[0]))
    if rec.header() != cols:
        case.plots.append("plots skipped: the record's columns are not this scenario's")
        return
    rec.data[: data.shape[0]] = data
    rec.n = data.shape[0]
    try:
        case.plots += [str(p) for p in write_plots(Result(dict(case.summary or {}), rec, sc), case.run_dir)]
    except Exception as exc:  # a plotting problem must not hide the test's result
        case.plots.append(f"plots failed: {type(exc).__name__}: {exc}")


def _finish_case(case: TestCase, summary: dict[str, Any], plots: bool, update_baselines: bool) -> tuple | None:
    """Evaluate a finished run's criteria; returns ``(case, columns, data)`` if its plots are to be drawn."""
    from .expect import evaluate

    case.summary = summary
    case.wall = float(summary.get("wall_time_s") or 0.0)
    rec = _write_csv(case.run_dir)
    names = None if rec is None else [c.split(" [", 1)[0] for c in rec[0]]
    status = summary.get("status")
    failure = summary.get("failure")
    if status != "ok" and not (failure or "").startswith(_DIVERGED):
        case.error = f"the run failed: {failure or status}"
    else:
        if update_baselines and status == "ok":
            for c in case.criteria:
                if c.kind == "baseline":
                    c.baseline_dir.mkdir(parents=True, exist_ok=True)
                    shutil.copyfile(case.run_dir / "timeseries.csv", c.baseline_dir / "timeseries.csv")
                    shutil.copyfile(case.run_dir / "summary.json", c.baseline_dir / "summary.json")
        case.outcomes = evaluate(case.criteria, summary, None if rec is None else (names, rec[1]), case.run_dir)
    if rec is not None and (plots or case.state != "pass"):
        return case, rec[0], rec[1]
    return None


def _study_of(case: TestCase) -> Any:
    """The study the engine runs for a case's file: the study itself, or one point of the scenario with its overrides."""
    from .study import Study

    if case.study is not None:
        return case.study
    return Study(str(case.file), str(case.file), dict(case.overrides), cases=[{}])


def _run_group(cases: list[TestCase], out: Path, scheduler: str, workers: int, plots: bool,
               update_baselines: bool) -> list[tuple]:
    """Run the cases of one file (a scenario, or a study's points) with :func:`cosim.sweep.run_study`.

    Returns the plots to draw (in the calling thread: pyplot is not thread-safe).
    """
    from .sweep import run_study

    study = _study_of(cases[0])
    single = cases[0].study is None
    by_id = {c.point.id: c for c in cases} if not single else {}
    try:
        _fresh_dir(out)
        rows = run_study(study, out, fmu=cases[0].fmu, workers=workers, scheduler=scheduler, progress=False,
                         timeseries=True, run_dir=(lambda pt: ".") if single else None)
    except Exception as exc:  # a scheduler that cannot be reached, an unwritable folder, ...
        for c in cases:
            c.error = f"{type(exc).__name__}: {exc}" if not str(exc).startswith(str(c.file)) else str(exc)
        return []
    todo = []
    for row in rows:
        case = cases[0] if single else by_id.get(row["point_id"])
        if case is None:
            continue
        case.run_dir = out if single else out / "runs" / row["point_id"]
        try:
            summary = json.loads((case.run_dir / "summary.json").read_text())
        except (OSError, ValueError) as exc:
            case.error = f"the run left no summary.json ({exc})"
            continue
        job = _finish_case(case, summary, plots, update_baselines)
        if job is not None:
            todo.append(job)
    for c in cases:
        if c.summary is None and c.error is None:
            c.error = "the run gave no result"
    return todo


def run_cases(cases: Sequence[TestCase], out_dir: str | Path = DEFAULT_OUT, *, workers: int = 1,
              scheduler: str | None = None, plots: bool = False, update_baselines: bool = False,
              on_done: Callable[[TestCase], None] | None = None) -> None:
    """Run the cases that passed their checks (in place: outcomes, summary, error, run folder).

    Parameters
    ----------
    cases
        From :func:`load_cases`; cases with an error are not run.
    out_dir
        Output folder: ``<out_dir>/<test file's stem>/`` per file.
    workers
        Local worker processes (1: in this process).
    scheduler
        A Dask scheduler address (``tcp://HOST:PORT``), or ``distributed``, ``processes``,
        ``threads``, ``sync`` (:func:`cosim.sweep.run_study`).
    plots
        Draw the plots of every test (default: of those that do not pass).
    update_baselines
        Write each passing run's ``timeseries.csv`` into the folders of its ``baseline`` criteria.
    on_done
        Called with each file's cases as they finish.
    """
    from .sweep import LOCAL_SCHEDULERS, is_address

    out = Path(out_dir)
    groups: dict[Path, list[TestCase]] = {}
    for c in cases:
        if c.error is None:
            groups.setdefault(c.file, []).append(c)
    if not groups:
        return
    names = _out_names(list(groups))
    sched = scheduler or ("distributed" if workers > 1 else "sync")
    if not is_address(sched) and sched not in LOCAL_SCHEDULERS:
        raise ValueError(f"unknown scheduler {sched!r}: use tcp://HOST:PORT or one of {', '.join(LOCAL_SCHEDULERS)}")
    cluster = None
    try:
        if sched == "distributed":  # one cluster for all the files: their runs go to it at once
            from dask.distributed import LocalCluster

            cluster = LocalCluster(n_workers=max(1, workers), threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            sched = cluster.scheduler_address
        if is_address(sched):
            n_threads = min(len(groups), 2 * max(1, workers) if cluster is not None else 16)
            with cf.ThreadPoolExecutor(max_workers=n_threads) as pool:
                futs = {pool.submit(_run_group, g, out / names[f], sched, workers, plots, update_baselines): g
                        for f, g in groups.items()}
                for fut in cf.as_completed(futs):
                    for job in fut.result():
                        _plots(*job)
                    if on_done is not None:
                        for c in futs[fut]:
                            on_done(c)
        else:
            for f, g in groups.items():
                for job in _run_group(g, out / names[f], sched, workers, plots, update_baselines):
                    _plots(*job)
                if on_done is not None:
                    for c in g:
                        on_done(c)
    finally:
        if cluster is not None:
            cluster.close()


def run_tests(paths: Sequence[str | Path], out_dir: str | Path = DEFAULT_OUT, *, workers: int = 1,
              scheduler: str | None = None, fmu: str | Path | None = None,
              overrides: Mapping[str, Any] | None = None, plots: bool = False, update_baselines: bool = False,
              on_done: Callable[[TestCase], None] | None = None) -> TestReport:
    """Find, check and run the tests under ``paths``; the report (``report.exit_code``, ``report.text()``).

    Parameters
    ----------
    paths
        Files and folders (see :func:`find_test_files`).
    out_dir, workers, scheduler, plots, update_baselines, on_done
        As in :func:`run_cases`.
    fmu
        The controller FMU for every test (``--fmu``).
    overrides
        Dotted keys applied to every scenario (``--set``).

    Returns
    -------
    TestReport
    """
    t0 = time.perf_counter()
    files, errors = find_test_files(paths)
    cases: list[TestCase] = list(errors)
    for f in files:
        cases += load_cases(f, overrides, fmu, check_baselines=not update_baselines)
    if on_done is not None:
        for c in cases:
            if c.error is not None:
                on_done(c)
    run_cases(cases, out_dir, workers=workers, scheduler=scheduler, plots=plots, update_baselines=update_baselines,
              on_done=on_done)
    return TestReport(cases, Path(out_dir), time.perf_counter() - t0)


# ------------------------------------------------------------------------------ JUnit XML

def write_junit(report: TestReport, path: str | Path) -> Path:
    """Write JUnit XML: one ``testcase`` per test, one ``failure`` per failed criterion, ``error`` for a crash.

    The layout GitLab, GitHub (test-reporter actions) and Jenkins read: ``testsuites`` >
    ``testsuite`` (counts, time, timestamp, hostname) > ``testcase`` (``classname`` the file's
    folder dotted, ``name`` the scenario, ``file``, ``time``) with ``failure`` / ``error``
    elements (``message`` one line, ``type``, the text the details) and a ``system-out``
    holding every criterion's line and, for a test that does not pass, GitLab's
    ``[[ATTACHMENT|path]]`` of its first plot.
    """
    n = report.counts()
    total_time = sum(c.wall for c in report.cases)
    attrs = {"name": "cosim test", "tests": str(len(report.cases)), "failures": str(n["fail"]),
             "errors": str(n["error"]), "time": f"{total_time:.3f}"}
    root = ET.Element("testsuites", attrs)
    suite = ET.SubElement(root, "testsuite", {**attrs, "skipped": "0",
                                              "timestamp": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%S"),
                                              "hostname": socket.gethostname()})
    for c in report.cases:
        tc = ET.SubElement(suite, "testcase", {"classname": c.classname or ".", "name": c.name, "file": str(c.file),
                                               "time": f"{c.wall:.3f}"})
        if c.error is not None:
            e = ET.SubElement(tc, "error", {"message": c.error.splitlines()[0] if c.error else "error",
                                            "type": "cosim.error"})
            e.text = c.error
        for o in c.outcomes:
            if o.state == "pass":
                continue
            tag = "failure" if o.state == "fail" else "error"
            e = ET.SubElement(tc, tag, {"message": f"{o.criterion.key} {o.message}",
                                        "type": f"cosim.expect.{o.criterion.kind}"})
            e.text = f"{c.file}: {o.criterion.key} {o.message}"
        out_lines = c.lines()
        if c.run_dir is not None:
            out_lines.append(f"run folder: {c.run_dir}")
        out_lines += [f"plot: {p}" for p in c.plots]
        pngs = [p for p in c.plots if p.endswith(".png")]
        if pngs and c.state != "pass":  # GitLab shows the first attachment of a failed test (a path in the artifacts)
            out_lines.append(f"[[ATTACHMENT|{pngs[0]}]]")
        ET.SubElement(tc, "system-out").text = "\n".join(out_lines)
    ET.indent(root)
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_bytes(ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n")
    return p


# ------------------------------------------------------------------------------ command line

def add_test_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``test PATH... [--junit FILE] [--workers N | --scheduler ADDRESS] [--fmu FMU] [--out DIR] [--plots]``."""
    p = subparsers.add_parser("test", help="run the [[expect]] pass criteria of scenario and study files (CI)",
                              description="Find every scenario or study file with [[expect]] tables under PATH, "
                                          "run them and check the criteria (docs/testing.md). Exit 0: all pass, "
                                          "1: a criterion fails, 2: a file error or a crashed run.")
    p.add_argument("paths", nargs="+", type=Path, metavar="PATH", help="scenario/study files or folders")
    p.add_argument("--junit", type=Path, metavar="FILE", help="write a JUnit XML report")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=1, help="local worker processes (default 1: in this process)")
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="a dask.distributed scheduler (tcp://HOST:PORT, tls://...), or distributed, processes, "
                        "threads, sync")
    p.add_argument("--fmu", type=Path, help="controller FMU for every test (wins over the files' fmu key)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    p.add_argument("--plots", action="store_true", help="draw the plots of every test, not only of those that fail")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a key of every scenario, e.g. --set simulation.t_end=1.0 (repeatable; TOML value)")
    p.add_argument("--update-baselines", action="store_true",
                   help="write each passing run's timeseries.csv into the folders of its baseline criteria")
    return p


def test_command(args: argparse.Namespace) -> int:
    """Run ``cosim test``; returns the exit code (0, 1 or 2)."""
    from .scenario import ScenarioError, parse_override

    try:
        ov = dict(parse_override(s) for s in args.set)
    except ScenarioError as exc:
        print(f"cosim test: {exc}", file=sys.stderr)
        return 2
    if args.workers < 1:
        print(f"cosim test: --workers must be >= 1, got {args.workers}", file=sys.stderr)
        return 2

    def done(c: TestCase) -> None:
        for ln in c.lines():
            print(ln, flush=True)

    try:
        report = run_tests(args.paths, args.out, workers=args.workers, scheduler=args.scheduler, fmu=args.fmu,
                           overrides=ov, plots=args.plots, update_baselines=args.update_baselines, on_done=done)
    except ValueError as exc:
        print(f"cosim test: {exc}", file=sys.stderr)
        return 2
    n = report.counts()
    if not report.cases:
        print("cosim test: no test found", file=sys.stderr)
    if args.junit is not None:
        write_junit(report, args.junit)
    plots = [p for c in report.cases for p in c.plots if p.endswith(".png")]
    print(f"cosim test: {len(report.cases)} tests: {n['pass']} passed, {n['fail']} failed, {n['error']} errors "
          f"in {report.wall:.1f} s; results in {args.out}" + (f", {len(plots)} plots" if plots else "")
          + (f", JUnit report {args.junit}" if args.junit else ""))
    return report.exit_code
