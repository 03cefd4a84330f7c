"""Command line of the controller FMU build.

``python -m fmu_controller build --out DIR [--robot NAME|URDF ...] [--fmi 2 3]
[--platforms auto|native|all|P1,P2,...]`` writes ``DIR/<robot>_fmi2.fmu`` and
``DIR/<robot>_fmi3.fmu`` for every shipped robot (or the given ones) and prints their paths,
one per line.  Each FMU carries the binaries of the chosen platforms (default ``auto``: the
host's and every one whose cross compiler is installed); each platform not built is named
on stderr with the reason (``not built for x86_64-windows: cross compiler
x86_64-w64-mingw32-gcc not found``).  Exit status 0 on success, 1 if a build failed
(compiler message on stderr) or an explicitly asked-for platform cannot be built, 2 for bad
arguments (unknown robot or platform, missing URDF).
"""
from __future__ import annotations

import argparse
import sys
from typing import Sequence

from .build import PLATFORMS, BuildError
from .package import available_robots, build_fmu, plan_platforms

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m fmu_controller", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="build the controller FMUs")
    b.add_argument("--out", required=True, help="output directory (created if needed)")
    b.add_argument("--robot", nargs="+", metavar="NAME|URDF",
                   help=f"shipped robot name(s) or URDF path(s); default: all shipped ({', '.join(available_robots())})")
    b.add_argument("--fmi", nargs="+", type=int, choices=(2, 3), default=[2, 3], help="FMI version(s), default: 2 3")
    b.add_argument("--platforms", default="auto", metavar="auto|native|all|P1,P2",
                   help="binaries in the FMUs: auto (default: the host's and every platform whose cross compiler "
                        "is found; the others are named on stderr), native, all (each required) or a "
                        f"comma-separated list of {', '.join(PLATFORMS)}")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status."""
    args = _parser().parse_args(argv)
    robots = args.robot or available_robots()
    if not robots:
        print("error: no shipped robot URDF found in robot_model/robots/", file=sys.stderr)
        return 2
    try:
        platforms, skipped = plan_platforms(args.platforms)
    except ValueError as exc:
        print(f"error: --platforms: {exc}", file=sys.stderr)
        return 2
    except BuildError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    for name, reason in skipped.items():
        print(f"warning: not built for {name}: {reason}", file=sys.stderr)
    if 2 in args.fmi:
        for name in platforms:
            if PLATFORMS.get(name) is not None and PLATFORMS[name].fmi2_folder is None:
                print(f"note: {name} only in the FMI 3 FMUs (FMI 2.0 defines no binaries folder for it)",
                      file=sys.stderr)
    print(f"platforms: {', '.join(platforms)}", file=sys.stderr)
    for robot in robots:
        for version in args.fmi:
            try:
                path = build_fmu(robot, version, args.out, platforms=platforms)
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
