"""Measure how far the cross-built binaries are from the native one (docs/architecture.md "Platforms").

Run from the repository root (needs the cross tools, like tests/fmu_platforms_test.py)::

    python tests/smoke/compare_platforms.py [STEPS]

Builds the multi-platform FMUs of the test robot, runs the smoke driver on every binary
(native, wine, qemu-aarch64) and prints, against the native binary, the number of ``tau``
values that differ in any bit and the largest absolute / relative difference.  It also
rebuilds the aarch64 FMI 3 library with ``-ffp-contract=fast`` (GCC's default outside ISO
C mode, which fuses a*b+c into one FMA instruction on aarch64) to show what the ISO C99
mode's ``-ffp-contract=off`` buys.
"""
from __future__ import annotations

import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import fmu_platforms_test as fp  # noqa: E402
from fmu_controller.build import CFLAGS, fmi_include_dir  # noqa: E402
from fmu_controller.sources import source_files  # noqa: E402


def _diff(name: str, got: dict[int, list[float]], ref: dict[int, list[float]]) -> None:
    a = np.array([got[k] for k in sorted(got)])
    b = np.array([ref[k] for k in sorted(ref)])
    differ = int(np.sum(a.view(np.uint64) != b.view(np.uint64)))
    d = np.abs(a - b)
    rel = d / np.maximum(np.abs(b), 1e-300)
    print(f"{name:38s} {differ:5d}/{a.size} values differ; max |diff| {d.max():.3e} N.m, "
          f"max rel {rel.max():.3e}, max |tau| {np.abs(b).max():.3e}")


def main(steps: int) -> None:
    fp.STEPS = steps
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        fmus = fp.build_all_platforms(tmp / "fmu", c_dir=None)
        drivers = fp.build_drivers(tmp / "drv")
        for version in (2, 3):
            x = tmp / f"x{version}"
            with zipfile.ZipFile(fmus[version]) as zf:
                zf.extractall(x)
            ident = f"{fp.ROBOT}_fmi{version}"
            native = x / "binaries" / ("linux64" if version == 2 else "x86_64-linux") / f"{ident}.so"
            ref = fp.run_smoke(drivers["x86_64-linux"], native, x, version)
            win = x / "binaries" / ("win64" if version == 2 else "x86_64-windows") / f"{ident}.dll"
            got = fp.run_smoke(drivers["x86_64-windows"], win, x, version, lib_arg="Z:" + str(win).replace("/", "\\"),
                               env=fp.wine_env())
            _diff(f"FMI {version} x86_64-windows (wine)", got, ref)
            if version == 3:
                arm = x / "binaries" / "aarch64-linux" / f"{ident}.so"
                _diff("FMI 3 aarch64-linux (qemu)", fp.run_smoke(drivers["aarch64-linux"], arm, x, version), ref)
                fast = tmp / "fast" / f"{ident}.so"
                fast.parent.mkdir()
                src = x / "sources"
                flags = [f for f in CFLAGS] + ["-ffp-contract=fast"]
                subprocess.run(["aarch64-linux-gnu-gcc", *flags, "-I", str(fmi_include_dir(3)), "-I", str(src),
                                "-shared", "-o", str(fast), *[str(src / n) for n in source_files(3)], "-lm"],
                               check=True)
                _diff("FMI 3 aarch64-linux -ffp-contract=fast", fp.run_smoke(drivers["aarch64-linux"], fast, x,
                                                                              version), ref)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 400)
