"""The study engine: many independent co-simulations, serial, on a local cluster or on a Dask cluster.

Each point of a :class:`~cosim.study.Study` is one run (its own plant and FMU instance).  The
points run on

* an existing ``dask.distributed`` scheduler (``scheduler="tcp://HOST:PORT"``),
* a ``LocalCluster`` of ``workers`` processes (``scheduler="distributed"``, the default for
  ``workers > 1``),
* a local process or thread pool (``"processes"``, ``"threads"``), or in this process
  (``"sync"``, the default for ``workers <= 1``).

**Nothing travels by path.**  The client reads the scenario file and the controller FMU(s) and
sends their bytes (on Dask: scattered once to every worker); a worker writes them into its own
temporary directory, named by their SHA-256, and runs from there.  Workers need the ``cosim``
package installed, not the client's file system.

**Streamed and resumable.**  As each run finishes (in completion order) its row is appended to
``OUT/results.csv`` and the file is flushed: point id, index, swept values, status, failure and
the summary figures (:data:`RESULT_FIELDS`); the run's ``summary.json`` goes to
``OUT/runs/<point id>/``.  A failing point (diverged run, bad value, lost worker) is a row with
its error and never stops the study.  With ``resume=True`` the points whose id is already in
``results.csv`` are skipped (a half-written last line, left by a killed study, is dropped first).

**Deterministic.**  A run depends only on its scenario and overrides, so the same study gives
the same table on 1 or N workers, up to the row order (compare with :func:`load_results`, which
sorts by point index) and the timing columns :data:`TIMING_FIELDS`.

**Stopped cleanly.**  Ctrl-C, SIGTERM or SIGHUP to the study's process (:mod:`cosim.signals`)
stop it: the rows written stay in ``results.csv``, the point being run when the signal came is
not written (``--resume`` runs it again), the local workers are stopped, and the
:class:`~cosim.signals.StopSignal` goes on to the caller with its ``detail`` saying how many
points ``results.csv`` holds.  A signal to a worker alone ends that worker's point as a failed
row naming the signal, as a lost worker does.

**Encrypted clusters.**  ``scheduler="tls://HOST:PORT"`` connects with the certificates of the
Dask configuration (``distributed.comm.tls.*``, ``docs/studies.md``); a missing or unreadable
certificate file and a failed TLS handshake give a one-line :class:`~cosim.study.StudyError`.
"""
from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import sys
import tempfile
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

import numpy as np

from .signals import stop_on_signals, stop_requested
from .study import Study, StudyError, StudyPoint, study_from_grid

__all__ = ["run_study", "run_sweep", "run_point", "grid_points", "load_results", "results_header",
           "RESULT_FIELDS", "TIMING_FIELDS", "SWEEP_FIELDS", "LOCAL_SCHEDULERS", "TLS_CLIENT_KEYS", "is_address"]

#: Summary figures of a run in the results table (after point_id, index and the swept keys).
RESULT_FIELDS = (
    "status", "failure", "t_end", "t_reached", "macro_step", "wall_time_s", "realtime_factor",
    "object_position_max_drift_m", "object_rotation_change_deg", "object_rotation_max_deg",
    "internal_force_final_N", "internal_force_max_error_after_2s_N", "max_abs_qd_rad_s",
    "commanded_joint_max_abs_error_deg",
    # friction contacts ([contacts] model = "friction"; empty otherwise)
    "max_slip_m", "first_slip_time_s", "time_open_s", "max_cone_utilization", "max_required_mu",
)
#: Columns that depend on the machine's load, not on the study (left out of comparisons).
TIMING_FIELDS = ("wall_time_s", "realtime_factor")
#: Columns of the legacy ``sweep.csv`` (``--param`` sweeps).
SWEEP_FIELDS = (
    "status", "failure", "t_reached", "wall_time_s", "realtime_factor", "object_position_max_drift_m",
    "object_rotation_change_deg", "object_rotation_max_deg", "internal_force_final_N",
    "internal_force_max_error_after_2s_N", "max_abs_qd_rad_s",
)
#: Schedulers that need no cluster.
LOCAL_SCHEDULERS = ("distributed", "processes", "threads", "sync")


def is_address(scheduler: str | None) -> bool:
    """True if ``scheduler`` is the address of a Dask scheduler (``tcp://HOST:PORT``, ``tls://HOST:PORT`` ...)."""
    return scheduler is not None and "://" in scheduler


#: The Dask configuration keys of a TLS client (``docs/studies.md`` "Encrypted clusters").
TLS_CLIENT_KEYS = ("distributed.comm.tls.ca-file", "distributed.comm.tls.client.cert",
                   "distributed.comm.tls.client.key")


def _tls_settings_error(address: str) -> str | None:
    """What is wrong with the Dask configuration's TLS client settings for ``address`` (None: nothing seen)."""
    import dask

    if not address.startswith("tls://"):
        return None
    missing = []
    for key in TLS_CLIENT_KEYS:
        value = dask.config.get(key, None)
        if key.endswith(".key") and not value:
            continue  # the key may be in the certificate file
        if not value:
            missing.append(key)
        elif not Path(value).expanduser().is_file():
            return f"{key} = {value}: no such file"
    if missing:
        return (f"a tls:// scheduler needs the client's certificate and the CA: set {', '.join(missing)} in the "
                "Dask configuration (a YAML file in ~/.config/dask/ or DASK_DISTRIBUTED__COMM__TLS__... "
                "variables; docs/studies.md)")
    return None


def _connect(address: str, timeout: float) -> Any:
    """A ``dask.distributed.Client`` at ``address``; every failure to connect is a one-line StudyError."""
    from dask.distributed import Client

    why = _tls_settings_error(address)
    if why is None:
        try:
            return Client(address, timeout=timeout)
        except TypeError as exc:  # distributed's "TLS expects a ssl_context argument": no client certificate
            if "ssl_context" not in str(exc):
                raise
            why = _tls_settings_error(address) or f"no TLS settings for the client ({exc})"
        except (OSError, TimeoutError) as exc:
            text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            low = type(exc).__name__.lower() + " " + text.lower()
            closed = any(w in low for w in ("closed", "reset", "eof"))
            if "certificate" in low or "ssl" in low or (address.startswith("tls://") and closed):
                # a refused handshake reaches the client as a TLS alert, an EOF or a reset, by timing
                why = (f"the TLS handshake failed ({text}): the scheduler's certificate is not signed by the CA "
                       f"of distributed.comm.tls.ca-file, or the scheduler does not trust the client's certificate")
            elif address.startswith("tcp://") and closed:
                why = f"the scheduler closed the connection ({text}); if it requires TLS, give its tls:// address"
            else:
                why = text
    raise StudyError(f"cannot connect to the Dask scheduler at {address}: {why}")


def grid_points(grid: Mapping[str, Sequence[Any]]) -> list[dict[str, Any]]:
    """Cartesian product of the swept values, as a list of override dictionaries."""
    import itertools

    keys = list(grid)
    return [dict(zip(keys, vals)) for vals in itertools.product(*(grid[k] for k in keys))]


# ------------------------------------------------------------------------------ files as bytes

def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


def _materialize(name: str, data: bytes) -> Path:
    """Write ``data`` as ``<tmp>/cosim-study-files/<sha>/<name>`` (once; atomic) and return the path."""
    d = Path(tempfile.gettempdir()) / "cosim-study-files" / _sha(data)
    p = d / name
    if p.is_file() and p.stat().st_size == len(data):
        return p
    d.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=d, prefix=".part-")
    with os.fdopen(fd, "wb") as fh:
        fh.write(data)
    os.replace(tmp, p)
    return p


def _collect_files(study: Study, points: Sequence[StudyPoint], fmu: str | Path | None) -> tuple[dict[str, tuple[str, bytes]], dict[str, str]]:
    """Read the scenario and the FMU(s) the points need: ``({key: (file name, bytes)}, {point id: fmu key})``."""
    from .master import default_fmu_path
    from .scenario import load_scenario, scenario_path

    sp = scenario_path(study.scenario)
    files: dict[str, tuple[str, bytes]] = {"scenario": (sp.name, sp.read_bytes())}
    fmu_of: dict[str, str] = {}
    robot = load_scenario(study.scenario).robot
    if robot.lower().endswith(".urdf"):  # the worker's copy of the scenario finds its URDF by this file
        files["urdf"] = (Path(robot).name, Path(robot).read_bytes())
    if fmu is not None:
        files["fmu"] = (Path(fmu).name, Path(fmu).read_bytes())
        return files, {pt.id: "fmu" for pt in points}
    for pt in points:
        sc = load_scenario(study.scenario, pt.overrides)
        own = sc.fmu is not None  # the scenario file's own FMU (its `fmu` key)
        key = f"fmu:file:{sc.fmu}" if own else f"fmu:{sc.robot}:{sc.robot_model.contact_frames}:{sc.fmi_version}"
        if key not in files:
            path = Path(sc.fmu) if own else default_fmu_path(sc.robot_model, sc.fmi_version)
            files[key] = (path.name, path.read_bytes())
        fmu_of[pt.id] = key
    return files, fmu_of


# ------------------------------------------------------------------------------ one point (worker side)

def run_point(task: Mapping[str, Any], files: Mapping[str, tuple[str, bytes]]) -> dict[str, Any]:
    """Run one point on a worker; never raises.

    Parameters
    ----------
    task
        ``id``, ``overrides`` and ``fmu`` (the key of the FMU in ``files``); optional
        ``timeseries`` (return the recorded time series too).
    files
        ``{"scenario": (file name, bytes), <fmu key>: (file name, bytes)}``: written into the
        worker's own temporary directory before the run.

    Returns
    -------
    dict
        ``id``, ``summary`` (the run's summary.json content; on an error that prevented the run:
        ``status = "failed"`` and ``failure``), optionally ``timeseries`` (``.npz`` bytes:
        ``columns`` and ``data``).
    """
    out: dict[str, Any] = {"id": task["id"]}
    try:
        from .master import run_scenario
        from .results import _jsonable

        scen = _materialize(*files["scenario"])
        fmu = _materialize(*files[task["fmu"]])
        ov = dict(task["overrides"])
        if "urdf" in files:
            ov = {"robot": str(_materialize(*files["urdf"])), **ov}
        res = run_scenario(scen, None, fmu=fmu, overrides=ov, progress=False, plots=False)
        out["summary"] = _jsonable(res.summary)
        if task.get("timeseries"):
            buf = io.BytesIO()
            rec = res.recorder
            np.savez_compressed(buf, data=rec.data[: rec.n], columns=np.array(rec.header()))
            out["timeseries"] = buf.getvalue()
    except Exception as exc:  # a bad point is a row of the table, not a crash of the study
        out["summary"] = {"status": "failed", "failure": f"{type(exc).__name__}: {exc}"}
    return out


# ------------------------------------------------------------------------------ the results table

def results_header(study: Study) -> list[str]:
    """Columns of ``results.csv``: ``point_id``, ``index``, the swept keys, :data:`RESULT_FIELDS`."""
    return ["point_id", "index", *study.keys, *RESULT_FIELDS]


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    if isinstance(v, (list, dict)):
        return json.dumps(v)
    return str(v)


def _uncell(s: str) -> Any:
    if s == "":
        return None
    try:
        return json.loads(s)
    except ValueError:
        return s


def _row(pt: StudyPoint, summary: Mapping[str, Any]) -> dict[str, Any]:
    row: dict[str, Any] = {"point_id": pt.id, "index": pt.index, **pt.params}
    for k in RESULT_FIELDS:
        row[k] = summary.get(k)
    err = summary.get("commanded_joint_error_deg")
    if err:
        row["commanded_joint_max_abs_error_deg"] = max(abs(v) for v in err.values())
    return row


def load_results(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a ``results.csv``, values parsed back (numbers, lists), sorted by point index.

    A half-written last line (a study killed while writing) is ignored.
    """
    text = Path(path).read_text()
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    rows = [{k: _uncell(v) for k, v in r.items()} for r in csv.DictReader(io.StringIO(text))]
    return sorted(rows, key=lambda r: r["index"])


def _open_results(path: Path, header: list[str], resume: bool) -> tuple[Any, set[str]]:
    """Open ``results.csv`` for appending; returns (file, ids already done)."""
    done: set[str] = set()
    if path.exists() and path.stat().st_size > 0:
        if not resume:
            raise StudyError(f"{path} already holds results: pass --resume to continue that study, "
                             "or choose another --out directory")
        raw = path.read_bytes()
        if not raw.endswith(b"\n"):  # killed while writing a row: drop the partial line
            raw = raw[: raw.rfind(b"\n") + 1]
            path.write_bytes(raw)
        lines = raw.decode().splitlines()
        old = next(csv.reader([lines[0]])) if lines else []
        if old != header:
            raise StudyError(f"{path}: its columns ({', '.join(old)}) are not those of this study "
                             f"({', '.join(header)}): use another --out directory")
        for r in csv.DictReader(io.StringIO(raw.decode())):
            done.add(r["point_id"])
        fh = open(path, "a", newline="")
    else:
        path.parent.mkdir(parents=True, exist_ok=True)
        fh = open(path, "w", newline="")
        csv.writer(fh).writerow(header)
        fh.flush()
    return fh, done


# ------------------------------------------------------------------------------ executors

def _iter_serial(tasks: list[dict], files: dict) -> Iterator[tuple[dict, dict]]:
    for t in tasks:
        yield t, run_point(t, files)


def _import_point_modules() -> None:
    """Import the modules a point's run needs (the master, fmpy, Exudyn).

    A pool that forks its workers calls this first, so that the workers start with them: each
    worker would otherwise import them in its first point (about 0.2 s on the 2-core machine of
    ``docs/cosim.md``, most of the start-up of a point).  A thread pool calls it too: two
    threads importing Exudyn at once failed with a partially initialized module.
    """
    import fmpy.fmi2  # noqa: F401
    import fmpy.fmi3  # noqa: F401

    from plant_exudyn.engine import load_exudyn

    from . import master  # noqa: F401

    load_exudyn()


def _stop_pool(pool: Any) -> None:
    """Cancel a pool's waiting points and end its worker processes (a thread pool's running points finish)."""
    pool.shutdown(wait=False, cancel_futures=True)
    kill = getattr(pool, "kill_workers", None)  # Python 3.14
    if kill is not None:
        kill()
        return
    for p in list((getattr(pool, "_processes", None) or {}).values()):
        try:
            p.kill()
        except (OSError, AttributeError):
            pass


def _iter_pool(tasks: list[dict], files: dict, workers: int, kind: str) -> Iterator[tuple[dict, dict]]:
    import concurrent.futures as cf
    import multiprocessing as mp

    if kind == "threads" or mp.get_start_method() == "fork":
        _import_point_modules()
    pool = (cf.ProcessPoolExecutor if kind == "processes" else cf.ThreadPoolExecutor)(max_workers=max(1, workers))
    try:
        futs = {pool.submit(run_point, t, files): t for t in tasks}
        for f in cf.as_completed(futs):
            t = futs[f]
            try:
                res = f.result()
            except Exception as exc:  # a worker process that died
                res = {"id": t["id"], "summary": {"status": "failed", "failure": f"{type(exc).__name__}: {exc}"}}
            yield t, res
    except BaseException:  # a stop (Ctrl-C, SIGTERM) or the study closing this iterator early
        _stop_pool(pool)
        raise
    pool.shutdown(wait=True)


def _iter_dask(client: Any, tasks: list[dict], files: dict) -> Iterator[tuple[dict, dict]]:
    from dask.distributed import as_completed

    # once per worker, as bytes, under a key of this study's own (hash=False): studies of the same
    # files on one scheduler (cosim test runs its files at once) do not share, and release, one key
    [files_f] = client.scatter([files], broadcast=True, hash=False)
    futs = {}
    for t in tasks:
        f = client.submit(run_point, t, files_f, pure=False)
        futs[f.key] = (f, t)
    try:
        # this client's loop: by default as_completed takes the default client's, the last one made in
        # the process, which may be another thread's study that closes first; its futures then finish
        # unseen and this study waits forever
        for f in as_completed([f for f, _ in futs.values()], loop=client.loop):
            t = futs[f.key][1]
            try:
                yield t, f.result()
            except Exception as exc:  # KilledWorker, lost connection, ...
                yield t, {"id": t["id"], "summary": {"status": "failed", "failure": f"{type(exc).__name__}: {exc}"}}
            f.release()
    finally:
        for f, _ in futs.values():
            f.cancel()


# ------------------------------------------------------------------------------ the study

def run_study(study: Study, out_dir: str | Path, *, fmu: str | Path | None = None, workers: int = 1,
              scheduler: str | None = None, resume: bool = False, progress: bool = True,
              timeseries: bool = False, run_dir: Callable[[StudyPoint], str] | None = None,
              on_row: Callable[[dict[str, Any]], None] | None = None,
              connect_timeout: float = 30.0) -> list[dict[str, Any]]:
    """Run every point of ``study``, appending each finished point to ``OUT/results.csv``.

    Parameters
    ----------
    study
        The study (:func:`cosim.study.load_study` or :func:`cosim.study.study_from_grid`).
    out_dir
        Output directory: ``results.csv`` and ``runs/<point id>/summary.json``.
    fmu
        Controller FMU file for every point (default: the built FMU of the scenario's robot
        and FMI version, per point).
    workers
        Number of local workers (ignored with a scheduler address).
    scheduler
        ``"tcp://HOST:PORT"`` (an existing Dask scheduler), ``"distributed"`` (a ``LocalCluster``),
        ``"processes"``, ``"threads"`` or ``"sync"``; default ``"distributed"`` for ``workers > 1``,
        else ``"sync"``.
    resume
        Skip the points already in ``results.csv`` (otherwise an existing table is an error).
    progress
        Progress bar on stderr (done, failed, remaining).
    timeseries
        Also bring back each run's recorded time series (``runs/<id>/timeseries.npz``).
    run_dir
        Name of a point's directory under ``out_dir`` (default ``runs/<point id>``).
    on_row
        Called with every new row (after it is written).
    connect_timeout
        Seconds to wait for the scheduler at a ``tcp://`` address.

    Returns
    -------
    list of dict
        All rows of ``results.csv`` (earlier ones included when resuming), sorted by point index.

    Raises
    ------
    StudyError
        ``results.csv`` exists without ``resume``, or holds another study's columns, or the
        scheduler at the address cannot be reached (or refuses the TLS settings).
    KeyboardInterrupt
        Ctrl-C, or :class:`cosim.signals.StopSignal` for SIGTERM or SIGHUP: the study stopped;
        its ``detail`` says how many points ``results.csv`` holds (all rows written are kept).
    """
    with stop_on_signals():
        return _run_study(study, out_dir, fmu, workers, scheduler, resume, progress, timeseries, run_dir, on_row,
                          connect_timeout)


def _run_study(study: Study, out_dir: str | Path, fmu: str | Path | None, workers: int, scheduler: str | None,
               resume: bool, progress: bool, timeseries: bool, run_dir: Callable[[StudyPoint], str] | None,
               on_row: Callable[[dict[str, Any]], None] | None, connect_timeout: float) -> list[dict[str, Any]]:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    points = study.points()
    header = results_header(study)
    path = out / "results.csv"
    fh, done = _open_results(path, header, resume)
    run_dir = run_dir or (lambda pt: f"runs/{pt.id}")
    todo = [pt for pt in points if pt.id not in done]
    n_failed = 0
    bar = None
    it: Iterator = iter(())
    try:
        files, fmu_of = _collect_files(study, todo, fmu) if todo else ({}, {})
        by_id = {pt.id: pt for pt in todo}
        tasks = [{"id": pt.id, "overrides": pt.overrides, "fmu": fmu_of[pt.id], "timeseries": timeseries}
                 for pt in todo]
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(points), initial=len(points) - len(todo), file=sys.stderr, unit="point",
                       desc="study", dynamic_ncols=True)
            bar.set_postfix(failed=0, remaining=len(todo))
        writer = csv.writer(fh)
        sched = scheduler or ("distributed" if workers > 1 else "sync")
        client = cluster = None
        try:
            if not tasks:
                pass
            elif is_address(sched) or sched == "distributed":
                from dask.distributed import Client, LocalCluster

                if is_address(sched):
                    client = _connect(sched, connect_timeout)
                else:
                    cluster = LocalCluster(n_workers=max(1, workers), threads_per_worker=1, processes=True,
                                           dashboard_address=None)
                    client = Client(cluster)
                it = _iter_dask(client, tasks, files)
            elif sched in ("processes", "threads"):
                it = _iter_pool(tasks, files, workers, sched)
            elif sched == "sync":
                it = _iter_serial(tasks, files)
            else:
                raise StudyError(f"unknown scheduler {sched!r}: use tcp://HOST:PORT or one of {', '.join(LOCAL_SCHEDULERS)}")
            for k, (task, res) in enumerate(it):
                stop = stop_requested()
                if stop is not None:  # this point's run absorbed the stop (a failed run): not a result
                    raise stop
                pt = by_id[task["id"]]
                summary = res["summary"]
                row = _row(pt, summary)
                writer.writerow([_cell(row.get(c)) for c in header])
                fh.flush()
                os.fsync(fh.fileno())
                d = out / run_dir(pt)
                d.mkdir(parents=True, exist_ok=True)
                (d / "summary.json").write_text(json.dumps({"point_id": pt.id, "params": pt.params, **summary},
                                                           indent=2) + "\n")
                if res.get("timeseries") is not None:
                    (d / "timeseries.npz").write_bytes(res["timeseries"])
                if row["status"] != "ok":
                    n_failed += 1
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(failed=n_failed, remaining=len(tasks) - k - 1)
                if on_row is not None:
                    on_row(row)
        finally:
            close = getattr(it, "close", None)
            if close is not None:  # a pool's or Dask's iterator: stops its workers or cancels its futures now
                close()
            if client is not None:
                client.close()
            if cluster is not None:
                cluster.close()
    except KeyboardInterrupt as exc:
        fh.close()
        _study_stopped(exc, path, {pt.id for pt in points})
        raise
    finally:
        fh.close()
        if bar is not None:
            bar.close()
    ids = {pt.id for pt in points}
    return [r for r in load_results(path) if r["point_id"] in ids]


def _study_stopped(exc: KeyboardInterrupt, path: Path, ids: set[str]) -> None:
    """Give a stop that ends a study its ``detail``: how many of its points ``results.csv`` holds."""
    try:  # counted in the file: the stop may come between a row's write and any counter
        n_rows = len({r["point_id"] for r in load_results(path)} & ids) if path.is_file() else 0
    except (OSError, ValueError, KeyError):
        return
    n_points = len(ids)
    try:
        exc.detail = (f"{n_rows} of {n_points} points are in {path}"  # type: ignore[attr-defined]
                      + (" (--resume runs the rest)" if n_rows < n_points else ""))
    except AttributeError:  # pragma: no cover - an exception class with slots
        pass


def run_sweep(scenario: str | Path, grid: Mapping[str, Sequence[Any]], out_dir: str | Path, *,
              fmu: str | Path | None = None, overrides: Mapping[str, Any] | None = None, workers: int = 2,
              scheduler: str = "distributed", resume: bool = False, progress: bool = False) -> list[dict[str, Any]]:
    """Run ``scenario`` at every point of ``grid`` (the ``--param`` form) and write the sweep table.

    Runs :func:`run_study` on a grid study, then also writes ``sweep.csv`` and ``sweep.json``
    (one row per point, in grid order: swept values, ``run_dir``, :data:`SWEEP_FIELDS` and the
    commanded joints' errors ``q<i>_error_deg``); the point ``i`` has its ``summary.json`` in
    ``OUT/run_<i>``.

    Parameters
    ----------
    scenario
        Built-in name or ``.toml`` path.
    grid
        Dotted key -> list of values, e.g. ``{"controller.kP": [0.1, 0.2]}``.
    out_dir
        Output directory.
    overrides
        Overrides common to all points.
    workers, scheduler, resume, progress
        As in :func:`run_study`.

    Returns
    -------
    list of dict
        One row per point, in grid order.
    """
    study = study_from_grid(scenario, grid, overrides)
    out = Path(out_dir)
    run_study(study, out, fmu=fmu, workers=workers, scheduler=scheduler, resume=resume, progress=progress,
              run_dir=lambda pt: f"run_{pt.index}")
    table = []
    for pt in study.points():
        s = json.loads((out / f"run_{pt.index}" / "summary.json").read_text())
        row = {**pt.params, "run_dir": f"run_{pt.index}", **{k: s.get(k) for k in SWEEP_FIELDS}}
        row.update({f"{k}_error_deg": v for k, v in (s.get("commanded_joint_error_deg") or {}).items()})
        table.append(row)
    cols: list[str] = []
    for r in table:
        cols += [c for c in r if c not in cols]
    with open(out / "sweep.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in table:
            w.writerow({k: (json.dumps(v) if isinstance(v, (list, dict)) else v) for k, v in r.items()})
    (out / "sweep.json").write_text(json.dumps({"scenario": str(scenario), "grid": {k: list(v) for k, v in grid.items()},
                                                "runs": table}, indent=2) + "\n")
    return table
