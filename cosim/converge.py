"""How large is the co-simulation error?  A scenario at H, H/2, H/4 ... as one study.

``cosim converge SCENARIO --out DIR [--levels 4]`` runs the scenario at the macro steps
``H_k = H / 2^k`` (``k = 0 .. levels-1``, ``H`` the scenario's macro step) with the plant's
internal step scaled alike (``h_k = H_k / n``, ``n`` the number of internal steps per macro step
at level 0), on the study engine (:func:`cosim.sweep.run_study`, same workers and schedulers).
The runs record at the same instants, so their time series compare sample by sample.

Per signal group (:data:`SIGNAL_GROUPS`: commanded joints, free joints, object position and
orientation, contact forces, f_int) it reports

* ``diff_vs_finest``: the largest difference (over time and over the group's elements) of each
  level from the finest one;
* ``diff_successive``: the largest difference between successive levels, ``d_k = max|x_k - x_{k+1}|``;
* ``observed_order``: ``p_k = log2(d_k / d_{k+1})`` (1 for a first-order coupling error);
* ``richardson_error_at_H``: the estimate ``d_0 / (1 - 2^-p)`` of the error at ``H`` itself
  (``p`` the observed order of the coarsest pair; when that is below 0.5 the levels are not in
  the asymptotic range, ``p = 1``, the order of the zero-order-hold coupling, is assumed and
  ``richardson_order_assumed`` is true);
* ``at``: for the requested instants, each element's difference from the finest level.

It writes ``converge.json`` and ``converge.png`` (difference from the finest level against H,
log axes) next to the study's ``results.csv`` and ``runs/``.
"""
from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .study import Study, validate_study

__all__ = ["SIGNAL_GROUPS", "convergence_study", "analyze_convergence", "run_convergence", "plot_convergence",
           "add_converge_parser", "converge_command"]

#: Signal groups: name -> (column pattern, scale to the reported unit, unit).
SIGNAL_GROUPS: dict[str, tuple[str, float, str]] = {
    "commanded joints": (r"^q(\d+)$", 180.0 / math.pi, "deg"),
    "free joints": (r"^q(\d+)$", 180.0 / math.pi, "deg"),
    "object position": (r"^object_position_[xyz]$", 1e3, "mm"),
    "object orientation": (r"^object_euler_[xyz]$", 180.0 / math.pi, "deg"),
    "contact forces": (r"^f\d+_[xyz]$", 1.0, "N"),
    "f_int": (r"^f_int_\d+$", 1.0, "N"),
}


def _plant_substeps(sc: Any) -> int:
    """Internal plant steps per macro step of the scenario as it is (its own or the automatic step)."""
    h = sc.plant.get("step_size")
    if h is None:
        from plant_exudyn import build_plant

        h = build_plant(sc.robot_model, sc.grasp, **sc.plant).step_size
    return max(1, math.ceil(sc.macro_step / float(h) - 1e-9))


def convergence_study(scenario: str | Path, levels: int = 4, overrides: Mapping[str, Any] | None = None) -> tuple[Study, dict[str, Any]]:
    """The study of a convergence check: one point per level (macro step and plant step together).

    Returns
    -------
    (Study, dict)
        The study (explicit cases ``simulation.macro_step``, ``plant.step_size``) and its
        description (``macro_steps_s``, ``plant_steps_s``, ``substeps``, ``record_interval_s``).
    """
    from .scenario import ScenarioError, load_scenario, scenario_path

    if levels < 2:
        raise ScenarioError(f"--levels must be >= 2, got {levels}")
    sc = load_scenario(scenario, overrides)
    H = sc.macro_step
    n = _plant_substeps(sc)
    ri = max(H, H * round(float(sc.simulation["record_interval"]) / H))  # a multiple of every level's step
    Hs = [H / 2 ** k for k in range(levels)]
    cases = [{"simulation.macro_step": h, "plant.step_size": h / n} for h in Hs]
    ov = {**dict(overrides or {}), "simulation.record_interval": ri}
    name = str(scenario) if str(scenario) in _builtin() else str(scenario_path(scenario))
    study = Study(f"<cosim converge {scenario}>", name, ov, cases=cases)
    validate_study(study)
    info = {"scenario": sc.name, "macro_steps_s": Hs, "plant_steps_s": [h / n for h in Hs], "substeps": n,
            "record_interval_s": ri, "t_end_s": sc.t_end,
            "commanded_joints": [i for i, v in enumerate(sc.controller.get("Kj", [])) if v != 0]}
    return study, info


def _builtin() -> dict:
    from .scenario import builtin_scenarios

    return builtin_scenarios()


def _load_ts(path: Path) -> tuple[np.ndarray, list[str]]:
    z = np.load(path)
    return z["data"], [str(c).split(" [")[0] for c in z["columns"]]


def _group_columns(cols: list[str], commanded: Sequence[int]) -> dict[str, list[int]]:
    out: dict[str, list[int]] = {}
    for g, (pat, _, _) in SIGNAL_GROUPS.items():
        idx = []
        for i, c in enumerate(cols):
            m = re.match(pat, c)
            if not m:
                continue
            if g in ("commanded joints", "free joints"):
                is_cmd = (int(m.group(1)) - 1) in commanded
                if is_cmd != (g == "commanded joints"):
                    continue
            idx.append(i)
        if idx:
            out[g] = idx
    return out


def analyze_convergence(series: Sequence[tuple[np.ndarray, list[str]]], Hs: Sequence[float], commanded: Sequence[int],
                        at: Sequence[float] = ()) -> dict[str, Any]:
    """Differences between the levels of a convergence study.

    Parameters
    ----------
    series
        Per level (coarsest first): the recorded array (column 0 = time) and the column labels.
    Hs
        The macro step of each level, s.
    commanded
        0-based indices of the commanded joints (Kj != 0).
    at
        Instants (s) at which to report each element's difference from the finest level.

    Returns
    -------
    dict
        Per group (see the module docstring), plus ``t_compared_s`` (the instants common to all levels).
    """
    L = len(series)
    t_all = [np.round(d[:, 0] / Hs[0]).astype(np.int64) for d, _ in series]  # record instants in units of H
    common = t_all[0]
    for t in t_all[1:]:
        common = np.intersect1d(common, t)
    rows = [np.searchsorted(t, common) for t in t_all]
    cols = series[-1][1]
    groups = _group_columns(cols, commanded)
    out: dict[str, Any] = {"t_compared_s": [float(common[0] * Hs[0]), float(common[-1] * Hs[0])] if common.size else None,
                           "groups": {}}
    for g, idx in groups.items():
        _, scale, unit = SIGNAL_GROUPS[g]
        X = [series[k][0][rows[k]][:, idx] * scale for k in range(L)]
        fin = X[-1]
        dvf = [float(np.nanmax(np.abs(X[k] - fin))) for k in range(L - 1)]
        dsu = [float(np.nanmax(np.abs(X[k] - X[k + 1]))) for k in range(L - 1)]
        order = [math.log2(dsu[k] / dsu[k + 1]) if dsu[k] > 0 and dsu[k + 1] > 0 else None for k in range(L - 2)]
        measured = bool(order) and order[0] is not None and order[0] >= 0.5
        p = order[0] if measured else 1.0  # outside the asymptotic range: assume the coupling's first order
        rich = dsu[0] / (1.0 - 2.0 ** -p)
        worst = int(np.argmax(np.nanmax(np.abs(X[0] - fin), axis=0)))
        res = {"unit": unit, "elements": [cols[i] for i in idx], "diff_vs_finest": dvf, "diff_successive": dsu,
               "observed_order": order, "richardson_order_used": p, "richardson_order_assumed": not measured,
               "richardson_error_at_H": rich,
               "largest_element": cols[idx[worst]], "at": {}}
        for ta in at:
            j = int(np.argmin(np.abs(common * Hs[0] - ta)))
            res["at"][f"{common[j] * Hs[0]:g}"] = {cols[i]: [float(abs(X[k][j, c] - fin[j, c])) for k in range(L - 1)]
                                                    for c, i in enumerate(idx)}
        out["groups"][g] = res
    return out


def plot_convergence(path: str | Path, analysis: Mapping[str, Any], Hs: Sequence[float], title: str = "") -> None:
    """Log-log plot of each group's largest difference from the finest level against H."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    gs = analysis["groups"]
    nc = min(3, len(gs))
    nr = -(-len(gs) // nc)
    fig, axes = plt.subplots(nr, nc, figsize=(3.6 * nc, 3.0 * nr), squeeze=False)
    for a in axes.flat[len(gs):]:
        a.set_visible(False)
    H = np.asarray(Hs[:-1]) * 1e3
    for a, (g, r) in zip(axes.flat, gs.items()):
        d = np.asarray(r["diff_vs_finest"])
        a.loglog(H, np.where(d > 0, d, np.nan), "o-", label="vs finest")
        s = np.asarray(r["diff_successive"])
        a.loglog(H, np.where(s > 0, s, np.nan), "s--", ms=4, label="successive")
        if d[0] > 0:
            a.loglog(H, d[0] * H / H[0], "k:", lw=1, label="slope 1")
        a.set_title(g, fontsize=9)
        a.set_xticks(H, [f"{h:g}" for h in H])
        a.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        a.set_xlabel("H [ms]")
        a.set_ylabel(f"max difference [{r['unit']}]", fontsize=8)
        a.grid(True, which="both", alpha=0.3)
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def run_convergence(scenario: str | Path, out_dir: str | Path, *, levels: int = 4,
                    overrides: Mapping[str, Any] | None = None, at: Sequence[float] = (), fmu: str | Path | None = None,
                    workers: int = 1, scheduler: str | None = None, resume: bool = False, progress: bool = True,
                    plots: bool = True) -> dict[str, Any]:
    """Run a convergence study and write ``converge.json`` (and ``converge.png``).

    Parameters
    ----------
    scenario
        Built-in name or ``.toml`` path.
    out_dir
        Output directory.
    levels
        Number of macro steps ``H, H/2, ...`` (>= 2; the order needs >= 3).
    overrides
        Dotted-key overrides of the scenario (``--set``, ``--t-end``).
    at
        Instants at which each element's difference is reported (default: the end time).
    fmu, workers, scheduler, resume, progress
        As in :func:`cosim.sweep.run_study`.
    plots
        Write ``converge.png``.

    Returns
    -------
    dict
        The content of ``converge.json``: the study description, the runs' status and the
        analysis of :func:`analyze_convergence`.
    """
    from .sweep import run_study

    study, info = convergence_study(scenario, levels, overrides)
    out = Path(out_dir)
    rows = run_study(study, out, fmu=fmu, workers=workers, scheduler=scheduler, resume=resume, progress=progress,
                     timeseries=True)
    res: dict[str, Any] = {**info, "runs": [{k: r[k] for k in ("point_id", "simulation.macro_step", "status", "failure",
                                                                "t_reached", "wall_time_s")} for r in rows]}
    series = []
    for pt in study.points():
        f = out / f"runs/{pt.id}/timeseries.npz"
        if not f.is_file():
            raise FileNotFoundError(f"{f}: missing (resumed from a study run without time series?)")
        series.append(_load_ts(f))
    res.update(analyze_convergence(series, info["macro_steps_s"], info["commanded_joints"],
                                   at=list(at) or [info["t_end_s"]]))
    (out / "converge.json").write_text(json.dumps(res, indent=2) + "\n")
    if plots:
        plot_convergence(out / "converge.png", res, info["macro_steps_s"],
                         f"{info['scenario']}: difference from H = {info['macro_steps_s'][-1] * 1e3:g} ms "
                         f"over {res['t_compared_s'][1]:g} s")
    return res


def add_converge_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``converge SCENARIO --out DIR [--levels 4] ...`` to an argparse sub-parser set."""
    p = subparsers.add_parser("converge", help="co-simulation error: the scenario at H, H/2, H/4 ... (one study)")
    p.add_argument("scenario", help="built-in scenario name (see `cosim scenarios`) or path to a .toml file")
    p.add_argument("--out", required=True, type=Path, help="output directory")
    p.add_argument("--levels", type=int, default=4, help="number of macro steps H, H/2, ... (default 4)")
    p.add_argument("--t-end", type=float, help="simulated time [s] (default: the scenario's)")
    p.add_argument("--macro-step", type=float, help="coarsest macro step H [s] (default: the scenario's)")
    p.add_argument("--at", type=float, action="append", default=[], metavar="T",
                   help="also report each signal's difference at time T [s] (repeatable; default: the end)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scenario key (TOML value)")
    p.add_argument("--fmu", type=Path, help="controller FMU file")
    p.add_argument("--workers", type=int, default=1, help="local workers (default 1: in this process)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="address of a dask.distributed scheduler, or distributed, processes, threads, sync")
    p.add_argument("--resume", action="store_true", help="skip the levels already in OUT/results.csv")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--no-plots", action="store_true", help="do not write converge.png")
    return p


def converge_command(args: argparse.Namespace) -> int:
    """Run the ``converge`` sub-command; returns the exit code."""
    from .scenario import ScenarioError, parse_override

    try:
        ov = dict(parse_override(s) for s in args.set)
        for key, val in (("t_end", args.t_end), ("macro_step", args.macro_step)):
            if val is not None:
                ov[f"simulation.{key}"] = val
        res = run_convergence(args.scenario, args.out, levels=args.levels, overrides=ov, at=args.at, fmu=args.fmu,
                              workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                              progress=not args.quiet, plots=not args.no_plots)
    except (ScenarioError, FileNotFoundError) as exc:
        print(f"cosim converge: {exc}", file=sys.stderr)
        return 1
    Hs = ", ".join(f"{h * 1e3:g}" for h in res["macro_steps_s"])
    print(f"{res['scenario']}: H = {Hs} ms ({res['substeps']} plant steps per macro step)")
    for g, r in res["groups"].items():
        d = "/".join(f"{x:.3g}" for x in r["diff_vs_finest"])
        o = "/".join("-" if x is None else f"{x:.2f}" for x in r["observed_order"])
        assumed = " (order 1 assumed)" if r["richardson_order_assumed"] else ""
        print(f"  {g:19s} max diff vs finest {d} {r['unit']}; order {o}; Richardson error at H "
              f"{r['richardson_error_at_H']:.3g} {r['unit']}{assumed} (worst: {r['largest_element']})")
    failed = [r for r in res["runs"] if r["status"] != "ok"]
    for r in failed:
        print(f"cosim converge: H = {r['simulation.macro_step'] * 1e3:g} ms failed: {r['failure']}", file=sys.stderr)
    print(f"results in {args.out}")
    return 0 if not failed else 2
