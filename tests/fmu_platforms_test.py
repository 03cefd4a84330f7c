"""The multi-platform FMU: Linux x86_64, Windows x86_64 (MinGW-w64) and Linux aarch64 binaries.

* ``plan_platforms`` / the build name every platform and what was skipped and why.
* The FMI 2 FMU carries ``linux64`` and ``win64``, the FMI 3 FMU ``x86_64-linux``,
  ``x86_64-windows`` and ``aarch64-linux`` (FMI 2.0 has no folder for aarch64); fmpy's
  validator is clean.
* Smoke tests: ``tests/smoke/fmu_smoke_driver.c``, compiled natively, with MinGW (run under
  wine) and with aarch64-linux-gnu-gcc (run under ``qemu-aarch64 -L /usr/aarch64-linux-gnu``),
  loads each binary, sets the start inputs, runs ``STEPS`` doSteps and prints every output.
  The native driver's ``tau`` equals fmpy's (a second master) bit for bit, and each cross
  binary's ``tau`` equals the native binary's bit for bit (``tests/smoke/compare_platforms.py``
  measures the difference over more steps and without ``-ffp-contract=off``).

The cross tools (``x86_64-w64-mingw32-gcc``, ``aarch64-linux-gnu-gcc``, ``cmake``,
``wine``, ``qemu-aarch64``) are installed by ``tools/system_packages.sh`` (README's first command,
``.ci/run``): a missing one fails these tests, it
does not skip them.
"""
from __future__ import annotations

import os
import shutil
import struct
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from fmu_controller import __main__ as cli
from fmu_controller.build import PLATFORMS, BuildError, fmi_include_dir, native_platform, platform_unavailable
from fmu_controller.package import build_fmu, plan_platforms
from fmu_helpers import C_SNAPSHOT, Driver, inputs_at, start_pose

ROBOT = "two_arm_humanoid"
STEPS, H = 40, 0.0005
SMOKE_C = Path(__file__).resolve().parent / "smoke" / "fmu_smoke_driver.c"
CROSS = ("x86_64-windows", "aarch64-linux")
EXPECTED_BINARIES = {
    2: {"binaries/linux64", "binaries/win64"},
    3: {"binaries/x86_64-linux", "binaries/x86_64-windows", "binaries/aarch64-linux"},
}


def _tool(*names: str) -> str:
    for n in names:
        p = shutil.which(n) or (n if os.path.isabs(n) and os.access(n, os.X_OK) else None)
        if p:
            return p
    raise AssertionError(f"{' or '.join(names)} not found: tools/system_packages.sh installs it (apt-get install -y "
                         f"gcc-mingw-w64-x86-64 gcc-aarch64-linux-gnu wine64 qemu-user)")


def _run(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    res = subprocess.run(cmd, capture_output=True, text=True, **kw)
    assert res.returncode == 0, f"{' '.join(cmd)} -> {res.returncode}:\n{res.stdout[-2000:]}\n{res.stderr[-4000:]}"
    return res


def build_all_platforms(out: Path, c_dir: Path | None = C_SNAPSHOT) -> dict[int, Path]:
    """The FMI 2 and FMI 3 FMUs of ROBOT with every platform (each required)."""
    platforms, skipped = plan_platforms("all")
    assert not skipped
    return {v: build_fmu(ROBOT, v, out, c_dir=c_dir, platforms=platforms) for v in (2, 3)}


def build_drivers(d: Path) -> dict[str, list[str]]:
    """Build the smoke driver for each platform in ``d``; return the command prefix running it."""
    d.mkdir(parents=True, exist_ok=True)
    inc = ["-I", str(fmi_include_dir(2))]
    flags = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]
    native = d / "driver"
    _run([_tool("cc", "gcc"), *flags, *inc, str(SMOKE_C), "-o", str(native), "-ldl"])
    win = d / "driver.exe"
    _run([_tool(PLATFORMS["x86_64-windows"].compiler), *flags, *inc, str(SMOKE_C), "-o", str(win)])
    arm = d / "driver-aarch64"
    _run([_tool(PLATFORMS["aarch64-linux"].compiler), *flags, *inc, str(SMOKE_C), "-o", str(arm), "-ldl"])
    return {
        native_platform().name: [str(native)],
        "x86_64-windows": [_tool("wine64", "/usr/lib/wine/wine64", "wine"), str(win)],
        "aarch64-linux": [_tool("qemu-aarch64", "qemu-aarch64-static"), "-L", "/usr/aarch64-linux-gnu", str(arm)],
    }


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[int, Path]:
    return build_all_platforms(tmp_path_factory.mktemp("xplat"))


@pytest.fixture(scope="module")
def drivers(tmp_path_factory) -> dict[str, list[str]]:
    return build_drivers(tmp_path_factory.mktemp("smoke"))


def _bits(x: float) -> str:
    return struct.pack(">d", float(x)).hex()


def _start_inputs(nq: int, nx: int) -> dict[str, np.ndarray]:
    """Start inputs: the robot's documented start pose (the paper's), at rest, with the
    contact forces of ``fmu_helpers.inputs_at`` at t = 0 (5 N normal per contact)."""
    q0 = start_pose(ROBOT, nq)
    return {"q": q0, "qd": np.zeros(nq), "f": inputs_at(0, nq, nx, q0)["f"]}


def _layout(unzipdir: Path, version: int) -> tuple[str, dict[str, tuple[list[int], int]]]:
    """(GUID / token, {name: (value references, element count)}) read by fmpy."""
    d = Driver(ROBOT, version, unzipdir=str(unzipdir), instance_name="layout")
    token = d.md.guid if version == 2 else d.md.instantiationToken
    out = {n: (d.vr(n), d.size(n)) for n in ("q", "qd", "f", "tau")}
    d.free()
    return token, out


def run_smoke(prefix: list[str], lib: Path, unzipdir: Path, version: int, lib_arg: str | None = None,
           env: dict | None = None) -> dict[int, list[float]]:
    """Run the driver; return {step: tau values}."""
    token, layout = _layout(unzipdir, version)
    nq, nx = layout["q"][1], layout["f"][1]
    args = [str(version), lib_arg or str(lib), token, str(STEPS), _bits(H)]
    for name, vals in _start_inputs(nq, nx).items():
        vrs = layout[name][0]
        if version == 2:
            for vr, x in zip(vrs, vals, strict=True):
                args += ["-i", str(vr), _bits(x)]
        else:
            args += ["-i", str(vrs[0]), ",".join(_bits(x) for x in vals)]
    if version == 2:
        for vr in layout["tau"][0]:
            args += ["-o", str(vr), "1"]
    else:
        args += ["-o", str(layout["tau"][0][0]), str(nq)]
    res = _run([*prefix, *args], env=env, timeout=600)
    steps: dict[int, list[float]] = {}
    cur = None
    for line in res.stdout.splitlines():
        parts = line.split()
        if parts[:1] == ["step"]:
            cur = int(parts[1])
            steps[cur] = []
        elif len(parts) == 4 and cur is not None:
            x = struct.unpack(">d", bytes.fromhex(parts[3]))[0]
            assert repr(x) == repr(float(parts[2])) or x == float(parts[2]), line  # %.17g round-trips
            steps[cur].append(x)
    assert sorted(steps) == list(range(1, STEPS + 1)), res.stdout[-2000:]
    assert all(len(v) == nq for v in steps.values())
    return steps


def _extract(fmu: Path, d: Path) -> Path:
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(d)
    return d


def test_plan_names_unknown_and_missing_platforms(monkeypatch):
    with pytest.raises(ValueError, match="sparc-linux"):
        plan_platforms("sparc-linux")
    assert plan_platforms("native") == ([native_platform().name], {})
    monkeypatch.setenv("PATH", "/nonexistent")  # no cross compiler, no cmake
    monkeypatch.setenv("CC", shutil.which("cc") or "cc")
    chosen, skipped = plan_platforms()
    assert chosen == [native_platform().name]
    assert set(skipped) == set(CROSS)
    assert "x86_64-w64-mingw32-gcc not found" in skipped["x86_64-windows"]
    assert "aarch64-linux-gnu-gcc not found" in skipped["aarch64-linux"]
    with pytest.raises(BuildError, match="x86_64-windows: cross compiler x86_64-w64-mingw32-gcc not found"):
        plan_platforms("x86_64-windows")
    with pytest.raises(BuildError, match="aarch64-linux"):
        plan_platforms("all")


def test_cli_names_skipped_platforms(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("PATH", "/nonexistent")
    monkeypatch.setenv("CC", shutil.which("cc") or "cc")
    monkeypatch.setattr(cli, "build_fmu", lambda *a, **k: tmp_path / "x.fmu")
    assert cli.main(["build", "--out", str(tmp_path), "--robot", ROBOT]) == 0
    err = capsys.readouterr().err
    assert "not built for x86_64-windows: cross compiler x86_64-w64-mingw32-gcc not found" in err
    assert "not built for aarch64-linux: cross compiler aarch64-linux-gnu-gcc not found" in err
    assert cli.main(["build", "--out", str(tmp_path), "--robot", ROBOT, "--platforms", "all"]) == 1
    assert "x86_64-windows" in capsys.readouterr().err


def test_cross_tools_are_installed():
    for name in CROSS:
        assert platform_unavailable(name) is None, f"{name}: {platform_unavailable(name)} (tools/system_packages.sh installs it)"


@pytest.mark.parametrize("version", [2, 3])
def test_fmu_carries_every_platform_and_validates(fmus, version):
    with zipfile.ZipFile(fmus[version]) as zf:
        libs = [n for n in zf.namelist() if n.startswith("binaries/")]
    assert {n.rsplit("/", 1)[0] for n in libs} == EXPECTED_BINARIES[version]
    ident = f"{ROBOT}_fmi{version}"
    assert sorted(Path(n).name for n in libs) == sorted(
        f"{ident}.dll" if "win" in n else f"{ident}.so" for n in libs)
    assert validate_fmu(str(fmus[version])) == []


def _fmpy_tau(unzipdir: Path, version: int) -> dict[int, list[float]]:
    d = Driver(ROBOT, version, unzipdir=str(unzipdir), instance_name="fmpy_smoke")
    nq, nx = d.size("q"), d.size("f")
    d.enter_init()
    for k, v in _start_inputs(nq, nx).items():
        d.set(k, v)
    d.exit_init()
    out = {}
    for k in range(1, STEPS + 1):
        d.step(H)
        out[k] = [float(x) for x in d.get("tau")]
    d.free()
    return out


def _lib(unzipdir: Path, folder: str, version: int, ext: str) -> Path:
    p = unzipdir / "binaries" / folder / f"{ROBOT}_fmi{version}{ext}"
    assert p.is_file(), p
    return p


@pytest.mark.parametrize("version", [2, 3])
def test_native_driver_matches_fmpy(fmus, drivers, version, tmp_path):
    x = _extract(fmus[version], tmp_path / "x")
    native = native_platform()
    folder = native.folder(version) if version == 3 else "linux64"
    smoke = run_smoke(drivers[native.name], _lib(x, folder, version, native.ext), x, version)
    ref = _fmpy_tau(x, version)
    assert smoke == ref
    assert any(abs(v) > 1e-3 for v in smoke[STEPS])  # a live output, not zeros


def wine_env() -> dict:
    env = dict(os.environ)
    env.setdefault("WINEPREFIX", str(Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "fmu_wine"))
    env.update(WINEDEBUG="-all", WINEDLLOVERRIDES="mscoree,mshtml=")
    return env


@pytest.mark.parametrize("version", [2, 3])
def test_cross_binaries_match_the_native_one(fmus, drivers, version, tmp_path):
    x = _extract(fmus[version], tmp_path / "x")
    native = native_platform()
    ref = run_smoke(drivers[native.name], _lib(x, "linux64" if version == 2 else native.name, version, native.ext),
                 x, version)
    # Windows (wine): the DLL from the FMU, by its Windows path (wine maps / to Z:)
    win = _lib(x, "win64" if version == 2 else "x86_64-windows", version, ".dll")
    got = run_smoke(drivers["x86_64-windows"], win, x, version, lib_arg="Z:" + str(win).replace("/", "\\"),
                 env=wine_env())
    # bitwise: the DLL's libm is MinGW-w64's, linked statically (it imports no maths from
    # msvcrt.dll), so the bits are those of real Windows too
    assert got == ref
    # aarch64 (qemu): FMI 3 only; -ffp-contract=off (no FMA), glibc's libm on both
    if version == 3:
        arm = _lib(x, "aarch64-linux", version, ".so")
        assert run_smoke(drivers["aarch64-linux"], arm, x, version) == ref


def test_windows_dll_takes_no_maths_from_msvcrt(fmus, tmp_path):
    """The DLL's libm is MinGW-w64's, linked in: real Windows runs the same maths as wine."""
    x = _extract(fmus[3], tmp_path / "x")
    dll = _lib(x, "x86_64-windows", 3, ".dll")
    dump = _run([_tool("x86_64-w64-mingw32-objdump"), "-p", str(dll)]).stdout
    dlls = {line.split(":", 1)[1].strip().lower() for line in dump.splitlines() if "DLL Name:" in line}
    assert dlls == {"kernel32.dll", "msvcrt.dll"}
    imported = set(dump.split("DLL Name: msvcrt.dll", 1)[1].split())
    maths = {"sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sqrt", "exp", "log", "pow", "fabs", "hypot"}
    assert not imported & maths


def test_install_hook_with_only_cc_builds_native_and_names_the_rest(monkeypatch, tmp_path):
    """setup.py's hook (build_fmus) on a machine with only ``cc``: no cross compiler, no cmake."""
    import fmu_controller.build as build  # noqa: PLC0415

    real_which = shutil.which
    hidden = {p.compiler for p in PLATFORMS.values()} | {"cmake"}
    monkeypatch.setattr(build.shutil, "which", lambda name, *a, **k: None if name in hidden else real_which(name, *a, **k))
    lines: list[str] = []
    from fmu_controller.package import build_fmus  # noqa: PLC0415
    paths = build_fmus(tmp_path, robots=[ROBOT], fmi_versions=(3,), report=lines.append)
    assert lines == [
        "fmu_controller: not built for x86_64-windows: cross compiler x86_64-w64-mingw32-gcc not found",
        "fmu_controller: not built for aarch64-linux: cross compiler aarch64-linux-gnu-gcc not found",
        f"fmu_controller: FMU binaries for {native_platform().name}",
    ]
    with zipfile.ZipFile(paths[0]) as zf:
        assert [n for n in zf.namelist() if n.startswith("binaries/")] == [
            f"binaries/{native_platform().name}/{ROBOT}_fmi3{native_platform().ext}"]


def test_multi_platform_fmu_is_reproducible(fmus, tmp_path):
    """Rebuilding gives the same archive byte for byte (no link time stamp in the DLL)."""
    platforms, _ = plan_platforms("all")
    again = build_fmu(ROBOT, 3, tmp_path, c_dir=C_SNAPSHOT, platforms=platforms)
    assert again.read_bytes() == fmus[3].read_bytes()
