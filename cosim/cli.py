"""Command line: ``cosim run``, ``cosim scenarios``, ``cosim sweep``, ``cosim converge`` (also ``python -m cosim``)."""
from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path
from typing import Sequence

__all__ = ["main", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``cosim`` command."""
    p = argparse.ArgumentParser(prog="cosim", description="Co-simulation of the object impedance controller FMU with the Exudyn plant.")
    sub = p.add_subparsers(dest="command", required=True)

    def common(sp: argparse.ArgumentParser) -> None:
        sp.add_argument("scenario", help="built-in scenario name (see `cosim scenarios`) or path to a .toml file")
        sp.add_argument("--out", required=True, type=Path, help="output directory")
        sp.add_argument("--t-end", type=float, help="simulated time [s] (default: the scenario's)")
        sp.add_argument("--macro-step", type=float, help="communication step H [s] (default: the scenario's)")
        sp.add_argument("--fmi", type=int, choices=(2, 3), help="FMI version of the controller FMU")
        sp.add_argument("--order", choices=("gauss-seidel", "jacobi"), help="co-simulation order")
        sp.add_argument("--fmu", type=Path, help="controller FMU file (default: the built FMU of the scenario's robot)")
        sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a scenario key, e.g. --set controller.kP=0.3 (repeatable; VALUE is TOML)")

    r = sub.add_parser("run", help="run one scenario")
    common(r)
    r.add_argument("--no-plots", action="store_true", help="do not write the PNG plots")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    sub.add_parser("scenarios", help="list the built-in scenarios")
    s = sub.add_parser("sweep", help="run a study (a STUDY.toml, or a scenario with --param) in parallel (Dask)",
                       description="Run a study: STUDY.toml (see docs/studies.md), or SCENARIO with --param grids.")
    common(s)
    s.add_argument("--param", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="swept key and values (repeatable: the grid is the Cartesian product); "
                        "with --param the positional argument is a scenario, without it a study file")
    s.add_argument("--workers", type=int, default=2, help="local Dask workers (default 2; 1 runs in this process)")
    s.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="address of an existing dask.distributed scheduler, or one of "
                        "distributed (LocalCluster, the default), processes, threads, sync")
    s.add_argument("--resume", action="store_true", help="skip the points already in OUT/results.csv")
    s.add_argument("--no-plots", action="store_true", help="do not draw the stability map / histograms")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    from .converge import add_converge_parser

    add_converge_parser(sub)
    from .linear_scenario import add_linearize_parser

    add_linearize_parser(sub)
    return p


def _overrides(args: argparse.Namespace) -> dict:
    from .scenario import parse_override

    ov = dict(parse_override(s) for s in args.set)
    for key, val in (("t_end", args.t_end), ("macro_step", args.macro_step), ("fmi_version", args.fmi),
                     ("order", args.order)):
        if val is not None:
            ov[f"simulation.{key}"] = val
    return ov


def _parse_param(text: str) -> tuple[str, list]:
    if "=" not in text:
        raise SystemExit(f"cosim sweep: --param {text!r}: expected KEY=V1,V2,...")
    key, vals = text.split("=", 1)
    try:
        values = tomllib.loads(f"v = [{vals}]")["v"]
    except tomllib.TOMLDecodeError:
        values = [v.strip() for v in vals.split(",")]
    if not values:
        raise SystemExit(f"cosim sweep: --param {text!r}: no values")
    return key.strip(), values


def _sweep(args: argparse.Namespace, ov: dict) -> int:
    """``cosim sweep``: a study file, or a scenario with ``--param`` grids."""
    from .study import load_study, study_from_grid
    from .sweep import LOCAL_SCHEDULERS, is_address, run_study, run_sweep

    if args.scheduler is not None and not is_address(args.scheduler) and args.scheduler not in LOCAL_SCHEDULERS:
        raise SystemExit(f"cosim sweep: --scheduler {args.scheduler!r}: give tcp://HOST:PORT or one of "
                         f"{', '.join(LOCAL_SCHEDULERS)}")
    sched = args.scheduler or ("distributed" if args.workers > 1 else "sync")
    if args.param:
        grid = dict(_parse_param(p) for p in args.param)
        table = run_sweep(args.scenario, grid, args.out, fmu=args.fmu, overrides=ov, workers=args.workers,
                          scheduler=sched, resume=args.resume, progress=not args.quiet)
        study = study_from_grid(args.scenario, grid, ov, validate=False)
    else:
        study = load_study(args.scenario, overrides=ov)
        table = run_study(study, args.out, fmu=args.fmu, workers=args.workers, scheduler=sched, resume=args.resume,
                          progress=not args.quiet)
    n_fail = sum(r["status"] != "ok" for r in table)
    if not args.no_plots:
        from .study_plots import write_study_plots

        try:
            for p in write_study_plots(study, args.out, fmu=args.fmu):
                print(f"cosim sweep: wrote {p}")
        except Exception as exc:  # a plotting problem must not hide the results
            print(f"cosim sweep: plots failed ({type(exc).__name__}: {exc}); the results are in "
                  f"{args.out / 'results.csv'}", file=sys.stderr)
    print(f"cosim sweep: {len(table)} points, {len(table) - n_fail} ok, {n_fail} failed; "
          f"results in {args.out / 'results.csv'}")
    return 0 if n_fail == 0 else 2


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``cosim`` console script; returns the exit code."""
    args = build_parser().parse_args(argv)
    if args.command == "converge":
        from .converge import converge_command

        return converge_command(args)
    if args.command == "linearize":
        from .linear_scenario import linearize_command

        return linearize_command(args)
    from .scenario import ScenarioError
    from .study import StudyError

    if args.command == "scenarios":
        from .scenario import builtin_scenarios

        for name, path in builtin_scenarios().items():
            try:
                desc = tomllib.loads(path.read_text()).get("description", "").strip().splitlines()[0]
            except (tomllib.TOMLDecodeError, IndexError):
                desc = ""
            print(f"{name:34s} {desc}")
        return 0
    try:
        ov = _overrides(args)
        if args.command == "run":
            from .master import run_scenario

            res = run_scenario(args.scenario, args.out, fmu=args.fmu, overrides=ov, progress=not args.quiet,
                               plots=not args.no_plots)
            s = res.summary
            print(f"{s['scenario']}: {s['status']}, t = {s['t_reached']:.4g} s, wall {s['wall_time_s']:.1f} s "
                  f"(realtime factor {s['realtime_factor'] or 0:.3g}); results in {args.out}")
            if not res.ok:
                print(f"cosim: {s['failure']}; results up to then are in {args.out}", file=sys.stderr)
                return 2
            return 0
        return _sweep(args, ov)
    except StudyError as exc:
        print(f"cosim {args.command}: {exc}", file=sys.stderr)
        return 1
    except ScenarioError as exc:
        print(f"cosim: scenario error: {exc}", file=sys.stderr)
        return 1
    except FileNotFoundError as exc:
        print(f"cosim: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # FMUError (missing/incompatible FMU) and plant construction errors
        from .fmu_io import FMUError

        if isinstance(exc, FMUError) or type(exc).__name__ == "PlantError":
            print(f"cosim: {exc}", file=sys.stderr)
            return 1
        raise


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
