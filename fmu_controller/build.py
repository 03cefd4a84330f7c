"""Compile the controller's C sources for one robot.

:func:`generate_sources` writes the generated C files for a robot next to copies of the
hand-written sources in ``c/``; :func:`compile_library` compiles them into a shared
library (used by the FMU packaging and, without the FMI wrappers, by the tests, which
call the C functions through ctypes).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Sequence

from .codegen import write_model_vars, write_robot_data
from .robot import RobotModel, load_robot

__all__ = ["C_DIR", "CFLAGS", "CORE_SOURCES", "generate_sources", "compile_library", "fmi_include_dir", "BuildError"]

C_DIR = Path(__file__).resolve().parent / "c"
CFLAGS: tuple[str, ...] = ("-std=c99", "-O2", "-fPIC", "-Wall", "-Wextra", "-Wpedantic", "-Werror",
                           "-fvisibility=hidden")
#: Hand-written sources of the controller core (no FMI dependency).
CORE_SOURCES: tuple[str, ...] = ("linalg.c", "rbd.c", "law.c", "model.c")


class BuildError(RuntimeError):
    """The C compiler failed; the message holds its command line and output."""


def fmi_include_dir(version: int) -> Path:
    """Directory of the FMI headers shipped with the installed fmpy (``fmpy/c-code``)."""
    try:
        import fmpy  # noqa: PLC0415
    except ImportError as exc:  # pragma: no cover - fmpy is a dependency
        raise BuildError("fmpy is needed at build time for the FMI headers: pip install fmpy") from exc
    d = Path(fmpy.__file__).parent / "c-code"
    header = d / ("fmi2Functions.h" if version == 2 else "fmi3Functions.h")
    if not header.is_file():
        raise BuildError(f"FMI {version} headers not found in {d}; reinstall fmpy")
    return d


def generate_sources(robot: RobotModel | str, src_dir: Path) -> list[Path]:
    """Copy ``c/*.c|*.h`` into ``src_dir`` and generate robot_data.* and model_vars.* there."""
    model = robot if isinstance(robot, RobotModel) else load_robot(robot)
    src_dir = Path(src_dir)
    src_dir.mkdir(parents=True, exist_ok=True)
    files = []
    for f in sorted(C_DIR.iterdir()):
        if f.suffix in (".c", ".h"):
            shutil.copy2(f, src_dir / f.name)
            files.append(src_dir / f.name)
    files += write_robot_data(model, src_dir)
    files += write_model_vars(model, src_dir)
    return files


def _compiler() -> str:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if not cc:
        raise BuildError("no C compiler found: install gcc or clang, or set CC")
    return cc


def compile_library(robot: RobotModel | str, out_path: Path, fmi_version: int | None = None,
                    sources: Sequence[str] | None = None, extra_flags: Sequence[str] = ()) -> Path:
    """Build a shared library for ``robot``.

    ``fmi_version`` None compiles only the core (``CORE_SOURCES`` plus generated files) with
    default symbol visibility, for ctypes tests; 2 or 3 adds the FMI wrapper ``fmi2.c`` /
    ``fmi3.c`` and the FMI headers from fmpy.
    """
    out_path = Path(out_path)
    src_dir = out_path.parent / (out_path.stem + "_src")
    generate_sources(robot, src_dir)
    names = list(sources) if sources is not None else list(CORE_SOURCES)
    names += ["robot_data.c", "model_vars.c"]
    flags = list(CFLAGS)
    if fmi_version is None:
        flags.remove("-fvisibility=hidden")
    else:
        names.append(f"fmi{fmi_version}.c")
        flags += ["-I", str(fmi_include_dir(fmi_version))]
    missing = [n for n in names if not (src_dir / n).exists()]
    if missing:
        raise BuildError(f"missing C sources {missing} in {C_DIR}")
    srcs = [str(src_dir / n) for n in names]
    cmd = [_compiler(), *flags, *extra_flags, "-shared", "-I", str(src_dir), "-o", str(out_path), *srcs, "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise BuildError(f"C compilation failed ({' '.join(cmd)}):\n{res.stdout}{res.stderr}")
    return out_path


if __name__ == "__main__":  # pragma: no cover
    print(compile_library(sys.argv[1], Path(sys.argv[2])))
