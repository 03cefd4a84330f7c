"""Timing and accuracy figures of the Exudyn plant (prints, never asserts).

Usage::

    python benchmarks/plant_bench.py            # all configurations, two-arm plant
    python benchmarks/plant_bench.py --quick    # fewer repeats
    EXUDYN_MODULE=standard python benchmarks/plant_bench.py   # Exudyn's range-checked build (the default is fast)

For every solver configuration it reports: microseconds per internal step, per 0.5 ms and per
1 ms macro step (``plant.step(tau, dt)`` incl. setting the torques), per ``measure()``, the
real-time factor of the plant alone for a 0.5 ms macro step (simulated time / wall time, median
of repeated runs), and the accuracy: max joint-angle error after 0.5 s of a torque-driven motion
against an RK4 reference at 1/10 of the default step.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from plant_exudyn import build_plant  # noqa: E402  (first: it selects Exudyn's build, plant_exudyn/engine.py)

import exudyn as exu  # noqa: E402, I001

#: joint PD hold about q0, like the controller's joint stiffness/damping of the paper experiment
HOLD = (600.0, 20.0)

CONFIGS = {
    "rk4 h=0.25ms per-body inverse (default)": dict(solver="rk4", step_size=2.5e-4),
    "rk4 h=0.125ms": dict(solver="rk4", step_size=1.25e-4),
    "rk4 h=0.5ms (stability check off)": dict(solver="rk4", step_size=5e-4, check_step_size=False),
    "rk4 h=0.25ms global mass matrix": dict(
        solver="rk4", step_size=2.5e-4,
        solver_settings={"timeIntegration.explicit.computeMassMatrixInversePerBody": False}),
    "gen-alpha h=0.25ms sparse modNewton": dict(solver="generalized_alpha", step_size=2.5e-4),
    "gen-alpha h=0.5ms sparse modNewton": dict(solver="generalized_alpha", step_size=5e-4),
    "gen-alpha h=0.25ms EXUdense modNewton": dict(
        solver="generalized_alpha", step_size=2.5e-4,
        solver_settings={"linearSolver.solverType": exu.LinearSolverType.EXUdense}),
    "gen-alpha h=0.25ms EigenDense modNewton": dict(
        solver="generalized_alpha", step_size=2.5e-4,
        solver_settings={"linearSolver.solverType": exu.LinearSolverType.EigenDense}),
    "gen-alpha h=0.25ms sparse fullNewton": dict(
        solver="generalized_alpha", step_size=2.5e-4,
        solver_settings={"timeIntegration.newton.useModifiedNewton": False}),
}


def _torques(n_steps: int, nq: int) -> np.ndarray:
    t = np.arange(n_steps) * 5e-4
    return 5.0 * np.sin(2 * np.pi * 2.0 * t)[:, None] * np.linspace(1.0, -1.0, nq)[None, :]


def time_macro(opts: dict, dt: float, n: int, repeats: int) -> tuple[float, float]:
    """Median wall time per macro step (s) and the internal step size used."""
    runs = []
    for _ in range(repeats):
        p = build_plant("two_arm_humanoid", "two_hand", joint_pd=HOLD, **opts)
        taus = _torques(n, p.nq)
        t0 = time.perf_counter()
        for k in range(n):
            p.step(taus[k], dt)
        runs.append((time.perf_counter() - t0) / n)
    return statistics.median(runs), p.options.step_size


def time_measure(n: int) -> float:
    p = build_plant("two_arm_humanoid", "two_hand")
    t0 = time.perf_counter()
    for _ in range(n):
        p._version += 1  # defeat the per-step cache: the cost of the first measure() after a step
        p.measure()
    return (time.perf_counter() - t0) / n


def accuracy(opts: dict, ref_q: np.ndarray, n: int) -> float:
    p = build_plant("two_arm_humanoid", "two_hand", joint_pd=HOLD, **opts)
    taus = _torques(n, p.nq)
    for k in range(n):
        p.step(taus[k], 5e-4)
    return float(np.max(np.abs(p.measure()["q"] - ref_q)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps and repeats")
    args = ap.parse_args()
    n, rep = (400, 3) if args.quick else (2000, 5)
    n_acc = 1000  # 0.5 s
    fast = "exudyn.exudynCPPfast" in sys.modules
    print(f"Exudyn {exu.__version__}, {'fast (exudynCPPfast)' if fast else 'standard (exudynCPP)'} build")
    ref = build_plant("two_arm_humanoid", "two_hand", joint_pd=HOLD, solver="rk4", step_size=2.5e-5)
    taus = _torques(n_acc, ref.nq)
    for k in range(n_acc):
        ref.step(taus[k], 5e-4)
    ref_q = ref.measure()["q"]
    print(f"measure(): {time_measure(2000) * 1e6:.1f} us per call")
    print(f"{'configuration':42s} {'h [ms]':>7s} {'us/step':>8s} {'us/0.5ms':>9s} {'us/1ms':>8s} {'RTF(0.5ms)':>10s} {'q err 0.5s':>11s}")
    for name, opts in CONFIGS.items():
        try:
            t05, h = time_macro(opts, 5e-4, n, rep)
            t1, _ = time_macro(opts, 1e-3, n // 2, rep)
            err = accuracy(opts, ref_q, n_acc)
        except Exception as exc:  # noqa: BLE001 - report, do not stop the benchmark
            print(f"{name:42s} failed: {exc}")
            continue
        per_step = t05 / max(1, round(5e-4 / h))
        print(f"{name:42s} {h * 1e3:7.3f} {per_step * 1e6:8.1f} {t05 * 1e6:9.1f} {t1 * 1e6:8.1f} {5e-4 / t05:10.2f} {err:11.2e}")
    for label, kw in (("three_finger_hand rk4 auto", dict(robot="three_finger_hand")),
                      ("two_arm flexible beam (gen-alpha)", dict(robot="two_arm_humanoid", object="flexible"))):
        robot = kw.pop("robot")
        runs = []
        for _ in range(rep):
            p = build_plant(robot, joint_pd=HOLD if robot == "two_arm_humanoid" else (0.5, 0.005), **kw)
            t0 = time.perf_counter()
            for _ in range(n // 2):
                p.step(np.zeros(p.nq), 5e-4)
            runs.append((time.perf_counter() - t0) / (n // 2))
        t05 = statistics.median(runs)
        print(f"{label:42s} {p.options.step_size * 1e3:7.3f} {'':8s} {t05 * 1e6:9.1f} {'':8s} {5e-4 / t05:10.2f}")


if __name__ == "__main__":
    main()
