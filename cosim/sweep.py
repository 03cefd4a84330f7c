"""Parameter sweeps: one scenario over a grid of override values, run in parallel on Dask.

Each grid point is an independent run (its own plant and FMU instance, output directory
``OUT/run_<i>``).  The sweep writes ``OUT/sweep.csv`` and ``OUT/sweep.json``: one row per run
with the swept values, status and the scalar summary figures.
"""
from __future__ import annotations

import csv
import itertools
import json
from pathlib import Path
from typing import Any, Mapping, Sequence

__all__ = ["run_sweep", "grid_points", "SWEEP_FIELDS"]

#: Summary figures copied into the sweep table.
SWEEP_FIELDS = (
    "status", "failure", "t_reached", "wall_time_s", "realtime_factor", "object_position_max_drift_m",
    "object_rotation_change_deg", "object_rotation_max_deg", "internal_force_final_N",
    "internal_force_max_error_after_2s_N", "max_abs_qd_rad_s",
)


def grid_points(grid: Mapping[str, Sequence[Any]]) -> list[dict[str, Any]]:
    """Cartesian product of the swept values, as a list of override dictionaries."""
    keys = list(grid)
    return [dict(zip(keys, vals)) for vals in itertools.product(*(grid[k] for k in keys))]


def _one(scenario: str, overrides: dict, out_dir: str, fmu: str | None) -> dict:
    from .master import run_scenario

    try:
        res = run_scenario(scenario, out_dir, fmu=fmu, overrides=overrides, progress=False)
        s = res.summary
    except Exception as exc:  # a bad grid point is a row of the table, not a crash of the sweep
        s = {"status": "failed", "failure": f"{type(exc).__name__}: {exc}"}
    row = {k: s.get(k) for k in SWEEP_FIELDS}
    if "commanded_joint_error_deg" in s:
        row.update({f"{k}_error_deg": v for k, v in s["commanded_joint_error_deg"].items()})
    return row


def run_sweep(scenario: str | Path, grid: Mapping[str, Sequence[Any]], out_dir: str | Path, *,
              fmu: str | Path | None = None, overrides: Mapping[str, Any] | None = None, workers: int = 2,
              scheduler: str = "distributed") -> list[dict[str, Any]]:
    """Run ``scenario`` at every point of ``grid`` in parallel and write the sweep table.

    Parameters
    ----------
    scenario
        Built-in name or ``.toml`` path.
    grid
        Dotted key -> list of values, e.g. ``{"controller.kP": [0.1, 0.2]}``.
    out_dir
        Output directory (``run_<i>/`` per point, ``sweep.csv``, ``sweep.json``).
    overrides
        Overrides common to all points.
    workers
        Number of Dask workers (processes).
    scheduler
        ``"distributed"`` (a ``LocalCluster``), ``"processes"``, ``"threads"`` or ``"sync"``.

    Returns
    -------
    list of dict
        One row per point (swept values, ``run_dir`` and summary figures).
    """
    import dask
    from .scenario import load_scenario

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    points = grid_points(grid)
    base = dict(overrides or {})
    for pt in points:  # validate every point before starting any run
        load_scenario(scenario, {**base, **pt})
    tasks = [dask.delayed(_one)(str(scenario), {**base, **pt}, str(out / f"run_{i}"), None if fmu is None else str(fmu))
             for i, pt in enumerate(points)]
    if scheduler == "distributed":
        from dask.distributed import Client, LocalCluster

        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
                Client(cluster) as client:
            rows = list(client.compute(tasks, sync=True))
    else:
        kw = {"num_workers": workers} if scheduler in ("processes", "threads") else {}
        rows = list(dask.compute(*tasks, scheduler=scheduler, **kw))
    table = [{**{k: v for k, v in pt.items()}, "run_dir": f"run_{i}", **row} for i, (pt, row) in enumerate(zip(points, rows))]
    cols: list[str] = []
    for r in table:
        cols += [c for c in r if c not in cols]
    with open(out / "sweep.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in table:
            w.writerow({k: (json.dumps(v) if isinstance(v, (list, dict)) else v) for k, v in r.items()})
    (out / "sweep.json").write_text(json.dumps({"scenario": str(scenario), "grid": dict(grid), "runs": table}, indent=2) + "\n")
    return table
