"""Command line of the controller FMU build.

``python -m fmu_controller build --out DIR [--robot NAME|URDF ...] [--fmi 2 3]`` writes
``DIR/<robot>_fmi2.fmu`` and ``DIR/<robot>_fmi3.fmu`` for every shipped robot (or the
given ones) and prints their paths, one per line.  Exit status 0 on success, 1 if a build
failed (compiler message on stderr), 2 for bad arguments (unknown robot, missing URDF).
"""
from __future__ import annotations

import argparse
import sys
from typing import Sequence

from .build import BuildError
from .package import available_robots, build_fmu

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m fmu_controller", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="build the controller FMUs")
    b.add_argument("--out", required=True, help="output directory (created if needed)")
    b.add_argument("--robot", nargs="+", metavar="NAME|URDF",
                   help=f"shipped robot name(s) or URDF path(s); default: all shipped ({', '.join(available_robots())})")
    b.add_argument("--fmi", nargs="+", type=int, choices=(2, 3), default=[2, 3], help="FMI version(s), default: 2 3")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status."""
    args = _parser().parse_args(argv)
    robots = args.robot or available_robots()
    if not robots:
        print("error: no shipped robot URDF found in robot_model/robots/", file=sys.stderr)
        return 2
    for robot in robots:
        for version in args.fmi:
            try:
                path = build_fmu(robot, version, args.out)
            except ValueError as exc:
                print(f"error: {exc}", file=sys.stderr)
                return 2
            except BuildError as exc:
                print(f"error: building the FMI {version} FMU of {robot} failed:\n{exc}", file=sys.stderr)
                return 1
            except OSError as exc:
                print(f"error: {exc}", file=sys.stderr)
                return 1
            print(path, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
