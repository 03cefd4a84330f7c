"""Benchmark: median doStep time of the two-arm controller FMU, from C and through fmpy.

Builds the FMI 2 FMU, then

* C: ``bench_dostep.c`` dlopens the FMU's shared library and times every ``fmi2DoStep``
  (and set inputs + doStep + get tau) of a run with smoothly varying inputs; several
  repeats (fresh instance each), median per repeat;
* fmpy: the same loop through fmpy's low-level ``FMU2Slave`` API (``setReal``, ``doStep``,
  ``getReal``), timed with ``time.perf_counter_ns``.

Prints medians (microseconds) and the fmpy / C ratio.  With ``--instructions`` (needs
valgrind) also the instructions per ``fmi2DoStep`` of the C driver, counted by callgrind
(repeatable on a noisy machine, unlike the wall-clock medians).  No asserts: figures only.
Usage: ``python benchmarks/fmu_bench.py [--steps N] [--repeats R] [--robot NAME] [--instructions]``.
"""
from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

from fmu_controller.build import fmi_include_dir  # noqa: E402
from fmu_controller.package import build_fmu, platform_folder  # noqa: E402
from robot_model.urdf import documented_q0, load_robot  # noqa: E402

HERE = Path(__file__).resolve().parent




def vrs(md, base: str) -> list[int]:
    return [v.valueReference for v in md.modelVariables if v.name.startswith(base + "[")]


def bench_c(unzipdir: str, md, q0: np.ndarray, nx: int, steps: int, repeats: int,
            work: Path) -> tuple[list, list, list]:
    """Medians per repeat of doStep and set+doStep+get [ns], and the driver's command line."""
    exe = work / "bench_dostep"
    cc = os.environ.get("CC") or shutil.which("cc") or "gcc"
    subprocess.run([cc, "-std=c99", "-O2", "-Wall", "-I", str(fmi_include_dir(2)), str(HERE / "bench_dostep.c"),
                    "-o", str(exe), "-ldl", "-lm"], check=True)
    folder, ext = platform_folder(2)
    lib = Path(unzipdir) / "binaries" / folder / (md.coSimulation.modelIdentifier + ext)
    args = [str(exe), str(lib), md.guid, str(vrs(md, "q")[0]), str(vrs(md, "qd")[0]), str(vrs(md, "f")[0]),
            str(vrs(md, "tau")[0]), str(nx), str(steps), str(repeats), *[repr(float(x)) for x in q0]]
    out = subprocess.run(args, check=True, capture_output=True, text=True).stdout.split("\n")
    rows = [list(map(float, line.split())) for line in out if line.strip()]
    return [r[0] for r in rows], [r[1] for r in rows], args


def count_instructions(exe: Path, args: list[str], steps: int, work: Path) -> float | None:
    """Instructions per fmi2DoStep of the C driver under callgrind (one repeat), or None
    without valgrind."""
    vg = shutil.which("valgrind")
    if not vg:
        return None
    out = work / "callgrind.out"
    args = list(args)
    args[8], args[9] = str(steps), "1"  # STEPS, REPEATS
    subprocess.run([vg, "--tool=callgrind", f"--callgrind-out-file={out}", "--toggle-collect=fmi2DoStep",
                    str(exe), *args[1:]], check=True, capture_output=True, text=True)
    for line in out.read_text().splitlines():
        if line.startswith("totals:") or line.startswith("summary:"):
            return int(line.split()[1]) / steps
    return None


def bench_fmpy(unzipdir: str, md, q0: np.ndarray, nx: int, steps: int, repeats: int) -> tuple[list, list]:
    nq = len(q0)
    vr_in = vrs(md, "q") + vrs(md, "qd") + vrs(md, "f")
    vr_q, vr_tau = vrs(md, "q"), vrs(md, "tau")
    assert len(vr_in) == 2 * nq + nx
    med_step, med_io = [], []
    h = 0.0005
    for _ in range(repeats):
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName="bench")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setReal(vr_q, list(q0))
        fmu.exitInitializationMode()
        t = 0.0
        ts_step, ts_io = [], []
        i = np.arange(1, nq + 1)
        for _k in range(steps):
            x = np.concatenate([q0 + 0.02 * np.sin(3.0 * t + i), 0.06 * np.cos(3.0 * t + i),
                                2.0 * np.sin(2.0 * t + np.arange(nx)) + np.where(np.arange(nx) % 6 == 0, 5.0, 0.0)])
            vals = x.tolist()
            t0 = time.perf_counter_ns()
            fmu.setReal(vr_in, vals)
            t1 = time.perf_counter_ns()
            fmu.doStep(t, h)
            t2 = time.perf_counter_ns()
            fmu.getReal(vr_tau)
            t3 = time.perf_counter_ns()
            ts_step.append(t2 - t1)
            ts_io.append(t3 - t0)
            t += h
        med_step.append(statistics.median(ts_step))
        med_io.append(statistics.median(ts_io))
        fmu.terminate()
        fmu.freeInstance()
    return med_step, med_io


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", default="two_arm_humanoid")
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--instructions", action="store_true", help="also count instructions per doStep (valgrind)")
    a = p.parse_args(argv)
    instr = None
    model = load_robot(a.robot)
    q0 = documented_q0(model)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        fmu = build_fmu(a.robot, 2, work)
        unzipdir = extract(str(fmu), unzipdir=str(work / "x"))
        md = read_model_description(unzipdir)
        c_step, c_io, c_args = bench_c(unzipdir, md, q0, model.nx, a.steps, a.repeats, work)
        if a.instructions:
            instr = count_instructions(work / "bench_dostep", c_args, min(a.steps, 1000), work)
        p_step, p_io = bench_fmpy(unzipdir, md, q0, model.nx, a.steps, a.repeats)
    us = lambda v: statistics.median(v) / 1000.0  # noqa: E731
    print(f"robot {a.robot}: nq = {model.nq}, nx = {model.nx}; {a.steps} steps x {a.repeats} repeats, h = 0.5 ms")
    print(f"{'':28s}{'C (dlopen)':>14s}{'fmpy':>14s}{'fmpy / C':>10s}")
    print(f"{'median doStep [us]':28s}{us(c_step):14.2f}{us(p_step):14.2f}{us(p_step) / us(c_step):10.2f}")
    print(f"{'median set+doStep+get [us]':28s}{us(c_io):14.2f}{us(p_io):14.2f}{us(p_io) / us(c_io):10.2f}")
    print(f"per-repeat C doStep medians [us]: {', '.join(f'{x / 1000:.2f}' for x in c_step)}")
    print(f"per-repeat fmpy doStep medians [us]: {', '.join(f'{x / 1000:.2f}' for x in p_step)}")
    print(f"real-time factor at h = 0.5 ms (C doStep only): {500.0 / us(c_step):.0f}x")
    if a.instructions:
        print("instructions per doStep (callgrind): " + (f"{instr:.0f}" if instr is not None else "valgrind not found"))


if __name__ == "__main__":
    main()
