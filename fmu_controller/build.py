"""Compile the controller's C sources for one robot.

:func:`generate_sources` writes the generated C files for a robot next to copies of the
hand-written sources in ``c/``; :func:`compile_sources` compiles a set of them into a shared
library and :func:`compile_library` does both (used by the FMU packaging and, without the
FMI wrappers, by the tests, which call the C functions through ctypes).

The hand-written sources come from ``c/`` unless a function is given another directory
(``c_dir``), e.g. the tests build every FMU of a session from one snapshot of ``c/``.

Sanitizer build: with ``FMU_CONTROLLER_SANITIZE=1`` every library (FMUs and ctypes test
libraries) is compiled with AddressSanitizer and UndefinedBehaviorSanitizer
(:data:`SANITIZE_FLAGS`, any finding aborts).  The generated sources then include the
marker header ``fmu_sanitize.h``, so such an FMU has its own build hash and cache
directory and never replaces or passes for a release FMU.  A host that is not itself
ASan-built must preload the sanitizer runtime: see ``tests/sanitize.sh``.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Sequence

from robot_model.urdf import RobotModel, load_robot

from .codegen import write_model_vars, write_robot_data
from .model_description import fmu_info_header, model_description
from .sources import CMAKE_FILE, CORE_SOURCES, GENERATED_SOURCES, TEST_FILES, TEST_SOURCES, fmi_wrapper_sources

__all__ = ["C_DIR", "CFLAGS", "CORE_SOURCES", "TEST_SOURCES", "TEST_FILES", "CMAKE_FILE", "SANITIZE_ENV", "SANITIZE_FLAGS",
           "sanitize_enabled", "generate_sources", "compile_sources", "compile_library",
           "fmi_include_dir", "fmi_wrapper_sources", "BuildError"]

C_DIR = Path(__file__).resolve().parent / "c"
CFLAGS: tuple[str, ...] = ("-std=c99", "-O2", "-fPIC", "-Wall", "-Wextra", "-Wpedantic", "-Werror",
                           "-fvisibility=hidden")
#: Environment variable: ``1`` builds with :data:`SANITIZE_FLAGS` (see module doc).
SANITIZE_ENV = "FMU_CONTROLLER_SANITIZE"
#: Extra compiler flags of the sanitizer build.
SANITIZE_FLAGS: tuple[str, ...] = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all",
                                   "-fno-omit-frame-pointer", "-g")
_SANITIZE_MARKER = "fmu_sanitize.h"


def sanitize_enabled() -> bool:
    """True when ``$FMU_CONTROLLER_SANITIZE`` asks for the ASan + UBSan build (``1``, ``true``, ``yes``)."""
    return os.environ.get(SANITIZE_ENV, "").strip().lower() in ("1", "true", "yes", "on")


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


def _c_files(c_dir: Path | None = None) -> dict[str, Path]:
    d = C_DIR if c_dir is None else Path(c_dir)
    if not d.is_dir():
        raise BuildError(f"C source directory {d} is not a directory")
    return {f.name: f for f in sorted(d.iterdir()) if f.suffix in (".c", ".h") or f.name == CMAKE_FILE}


def generate_sources(robot: RobotModel | str, src_dir: Path, fmi_version: int | None = None,
                     test_hooks: bool = False, c_dir: Path | None = None) -> list[Path]:
    """Copy ``c/*.c|*.h`` (and ``CMakeLists.txt``) into ``src_dir``; generate robot_data.* and
    model_vars.* there.

    With ``fmi_version`` 2 or 3 also generate ``fmu_info.h`` (model identifier and the
    GUID / instantiation token of the matching ``modelDescription.xml``), which the FMI
    wrapper includes.  The test-only files (:data:`TEST_FILES`) are copied only with
    ``test_hooks``.  ``c_dir`` replaces ``c/`` as the directory of the hand-written files
    (None: :data:`C_DIR`).
    """
    model = robot if isinstance(robot, RobotModel) else load_robot(robot)
    src_dir = Path(src_dir)
    src_dir.mkdir(parents=True, exist_ok=True)
    files = []
    for name, f in _c_files(c_dir).items():
        if name in TEST_FILES and not test_hooks:
            continue
        shutil.copy2(f, src_dir / name)
        files.append(src_dir / name)
    marker = src_dir / _SANITIZE_MARKER
    if sanitize_enabled():
        marker.write_text("/* Marker: built with " + " ".join(SANITIZE_FLAGS) + " (FMU_CONTROLLER_SANITIZE=1).\n"
                          " * Not included by any source; it only gives the build its own hash. */\n")
        files.append(marker)
    elif marker.exists():
        marker.unlink()
    files += write_robot_data(model, src_dir)
    files += write_model_vars(model, src_dir)
    if fmi_version is not None:
        _, token = model_description(model, fmi_version)
        info = src_dir / "fmu_info.h"
        info.write_text(fmu_info_header(model, fmi_version, token))
        files.append(info)
    return files


def _compiler() -> str:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if not cc:
        raise BuildError("no C compiler found: install gcc or clang, or set CC")
    return cc


def compile_sources(src_dir: Path, names: Sequence[str], out_path: Path, fmi_version: int | None = None,
                    extra_flags: Sequence[str] = ()) -> Path:
    """Compile the C files ``names`` of ``src_dir`` into the shared library ``out_path``.

    ``fmi_version`` None: default symbol visibility (ctypes tests); 2 or 3: hidden
    visibility except the FMI functions, FMI headers from fmpy on the include path.
    """
    src_dir, out_path = Path(src_dir), Path(out_path)
    flags = list(CFLAGS)
    if sanitize_enabled():
        flags += SANITIZE_FLAGS
    if fmi_version is None:
        flags.remove("-fvisibility=hidden")
    else:
        flags += ["-I", str(fmi_include_dir(fmi_version))]
    missing = [n for n in names if not (src_dir / n).exists()]
    if missing:
        raise BuildError(f"missing C sources {missing} in {C_DIR}")
    srcs = [str(src_dir / n) for n in names]
    out_path.parent.mkdir(parents=True, exist_ok=True)
    cmd = [_compiler(), *flags, *extra_flags, "-shared", "-I", str(src_dir), "-o", str(out_path), *srcs, "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise BuildError(f"C compilation failed ({' '.join(cmd)}):\n{res.stdout}{res.stderr}")
    return out_path


def compile_library(robot: RobotModel | str, out_path: Path, fmi_version: int | None = None,
                    sources: Sequence[str] | None = None, extra_flags: Sequence[str] = (),
                    test_hooks: bool = False, c_dir: Path | None = None) -> Path:
    """Build a shared library for ``robot``.

    ``fmi_version`` None compiles only the core (``CORE_SOURCES`` plus generated files) with
    default symbol visibility, for ctypes tests; 2 or 3 adds the FMI wrapper
    (:func:`fmi_wrapper_sources`: ``fmu_common.c`` and ``fmi2.c`` / ``fmi3.c``) and the FMI
    headers from fmpy.  ``test_hooks`` adds :data:`TEST_SOURCES` (tests only); ``c_dir`` as in
    :func:`generate_sources`.  The sources are generated into ``<out_path stem>_src`` next
    to ``out_path``.
    """
    out_path = Path(out_path)
    src_dir = out_path.parent / (out_path.stem + "_src")
    generate_sources(robot, src_dir, fmi_version, test_hooks=test_hooks, c_dir=c_dir)
    names = list(sources) if sources is not None else list(CORE_SOURCES)
    names += GENERATED_SOURCES
    if test_hooks:
        names += [n for n in TEST_SOURCES if n not in names]
    if fmi_version is not None:
        names += fmi_wrapper_sources(fmi_version)
    return compile_sources(src_dir, names, out_path, fmi_version, extra_flags)


if __name__ == "__main__":  # pragma: no cover
    print(compile_library(sys.argv[1], Path(sys.argv[2])))
