"""Compile the robot's C code: the one compile helper and the one set of C flags.

The robot's C rigid-body model lives in ``robot_model/c`` (:data:`C_DIR`: ``mat3.[ch]``,
``rbd.[ch]``) and reads the tables that :func:`robot_model.codegen.write_robot_data`
generates from the URDF.  Both the controller FMU (:mod:`fmu_controller.build`, which adds its
own sources and the FMI wrappers) and the plant's contact kernel (:mod:`plant_exudyn.kernel`)
compile it with :func:`compile_shared`, so that both use the same compiler, the same
:data:`CFLAGS` and the same sanitizer switch.

Sanitizer build: with ``FMU_CONTROLLER_SANITIZE=1`` (:data:`SANITIZE_ENV`) every library is
compiled with :data:`SANITIZE_FLAGS` (AddressSanitizer and UndefinedBehaviorSanitizer, any
finding aborts); see ``tests/sanitize.sh``.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
from pathlib import Path
from typing import Sequence

__all__ = ["C_DIR", "CFLAGS", "CACHE_ENV", "cache_root", "SANITIZE_ENV", "SANITIZE_FLAGS", "BuildError", "cached_shared",
           "sanitize_enabled", "find_compiler", "compile_shared"]

#: The robot's hand-written C sources (``mat3.[ch]``, ``rbd.[ch]``).
C_DIR = Path(__file__).resolve().parent / "c"
#: ``-ffp-contract=off``: no fused multiply-add contraction (GCC's default in ISO C mode, not
#: clang's), so that the aarch64 binary gives the x86_64 one's results bit for bit.  ``-O3``:
#: the controller's doStep takes 7 % fewer instructions than at ``-O2`` (callgrind of
#: ``benchmarks/bench_dostep.c``: 72.7 k against 78.3 k per set + doStep + get), with the same
#: results (no reassociation without ``-ffast-math``; tests/golden_dostep_test.py).
CFLAGS: tuple[str, ...] = ("-std=c99", "-O3", "-fPIC", "-ffp-contract=off", "-Wall", "-Wextra", "-Wpedantic",
                           "-Werror", "-fvisibility=hidden")
#: Environment variable: ``1`` builds with :data:`SANITIZE_FLAGS`.
SANITIZE_ENV = "FMU_CONTROLLER_SANITIZE"
#: Extra compiler flags of the sanitizer build.
SANITIZE_FLAGS: tuple[str, ...] = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all",
                                   "-fno-omit-frame-pointer", "-g")


#: Environment variable: root of the build cache (FMUs, the plant's kernel).
CACHE_ENV = "FMU_CONTROLLER_CACHE"


def cache_root() -> Path:
    """Root of the build cache: ``$FMU_CONTROLLER_CACHE``, else ``$XDG_CACHE_HOME/fmu_controller``
    (default ``~/.cache/fmu_controller``)."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "fmu_controller"


class BuildError(RuntimeError):
    """The C compiler is missing or failed; the message holds its command line and output."""


def sanitize_enabled() -> bool:
    """True when ``$FMU_CONTROLLER_SANITIZE`` asks for the ASan + UBSan build (``1``, ``true``, ``yes``)."""
    return os.environ.get(SANITIZE_ENV, "").strip().lower() in ("1", "true", "yes", "on")


def find_compiler() -> str:
    """The host's C compiler: ``$CC``, else ``cc``, ``gcc`` or ``clang`` on the PATH.

    Raises
    ------
    BuildError
        None of them is there.
    """
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if not cc:
        raise BuildError("no C compiler found: install gcc or clang, or set CC")
    return cc


def compile_shared(src_dir: Path, names: Sequence[str], out_path: Path, extra_flags: Sequence[str] = (),
                   hidden: bool = False) -> Path:
    """Compile the C files ``names`` of ``src_dir`` into the shared library ``out_path``.

    Parameters
    ----------
    src_dir : path-like
        Directory of the sources (flat layout; also on the include path).
    names : sequence of str
        File names in ``src_dir`` to compile.
    out_path : path-like
        The library to write (its folder is created).
    extra_flags : sequence of str
        Flags after :data:`CFLAGS` (and :data:`SANITIZE_FLAGS` when enabled).
    hidden : bool
        Keep ``-fvisibility=hidden`` (FMU: only the FMI functions are exported); False
        exports every function (ctypes libraries).

    Returns
    -------
    pathlib.Path
        ``out_path``.

    Raises
    ------
    BuildError
        A source is missing, there is no compiler, or the compilation fails (with its command
        line and output).
    """
    src_dir, out_path = Path(src_dir), Path(out_path)
    flags = list(CFLAGS)
    if sanitize_enabled():
        flags += SANITIZE_FLAGS
    if not hidden:
        flags.remove("-fvisibility=hidden")
    missing = [n for n in names if not (src_dir / n).exists()]
    if missing:
        raise BuildError(f"missing C sources {missing} in {src_dir}")
    srcs = [str(src_dir / n) for n in names]
    out_path.parent.mkdir(parents=True, exist_ok=True)
    cmd = [find_compiler(), *flags, *extra_flags, "-shared", "-I", str(src_dir), "-o", str(out_path), *srcs, "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise BuildError(f"C compilation failed ({' '.join(cmd)}):\n{res.stdout}{res.stderr}")
    return out_path


def cached_shared(kind: str, src_dir: Path, names: Sequence[str], hashed: Sequence[Path],
                  extra_flags: Sequence[str] = ()) -> Path:
    """Compile ``names`` of ``src_dir`` once into ``<cache_root>/<kind>/<hash>/<kind>.so``; return its path.

    The hash covers the flags (with the sanitizer switch) and the name and bytes of every file in
    ``hashed``, so a changed source or flag gives a new library and an unchanged one is a cache
    hit.  A concurrent builder writes a private file and renames it into place (atomic).

    Parameters
    ----------
    kind : str
        Library name and cache folder (``"plant_kernel"``, ``"cosim_exchange"``).
    src_dir : path-like
        Directory of the sources (see :func:`compile_shared`).
    names : sequence of str
        The C files to compile.
    hashed : sequence of path-like
        Every file the build reads (sources and headers), in a fixed order.
    extra_flags : sequence of str
        Flags after :data:`CFLAGS` (hashed too).

    Raises
    ------
    BuildError
        As :func:`compile_shared`.
    """
    flags = (*CFLAGS, *SANITIZE_FLAGS, *extra_flags) if sanitize_enabled() else (*CFLAGS, *extra_flags)
    h = hashlib.sha256(" ".join(flags).encode())
    for f in hashed:
        f = Path(f)
        h.update(f.name.encode() + b"\0" + f.read_bytes())
    out = cache_root() / kind / h.hexdigest()[:16] / f"{kind}.so"
    if not out.is_file():
        out.parent.mkdir(parents=True, exist_ok=True)
        part = out.parent / f".{kind}.{os.getpid()}.so"
        compile_shared(src_dir, names, part, extra_flags=extra_flags)
        os.replace(part, out)
    return out
