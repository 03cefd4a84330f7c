"""Timing figures of the co-simulation master (printed, never asserted).

The loop figures of issue 8 (SolveSteps, plant step, master step, overhead ratio, FMU exchange,
real-time factors, sweep scaling) are ``python -m cosim bench`` (``cosim/bench.py``); this script
keeps what that does not cover: the raw exchange against fmpy's list-based calls for both FMI
versions, every built-in scenario, and the full-length paper runs.

Usage: ``python benchmarks/cosim_bench.py [--t-end 2] [--full]``

* per-macro-step cost of the FMU exchange (packed setReal/getReal on preallocated buffers)
  versus fmpy's list-based convenience calls, and of doStep, for FMI 2 and FMI 3;
* wall time and realtime factor of short runs of every built-in scenario;
* with ``--full``: the full-length paper runs (20 s, and paper-position-only to 30 s) with
  their outcome figures (these are too long for the CI test budget).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a plain checkout


def exchange_bench(n: int = 20000) -> None:
    from fmu_controller import fmu_path
    from robot_model.urdf import load_robot

    from cosim.connections import ConnectionTable
    from cosim.fmu_io import ControllerFMU

    rob = load_robot("two_arm_humanoid")
    tb = ConnectionTable(rob)
    for ver in (2, 3):
        fmu = ControllerFMU(fmu_path("two_arm_humanoid", ver), ver)
        u, y = np.zeros(tb.n_in), np.zeros(tb.n_out)
        fmu.instantiate(0.0)
        fmu.enter_initialization()
        q0 = np.zeros(rob.nq)
        q0[3] = q0[10] = np.pi / 2
        u[tb.input_slice["q"]] = q0
        u[tb.input_slice["q_ref"]] = q0
        fmu.bind(tb.input_names(), [tb.size(c) for c, _ in tb.inputs], u,
                 tb.output_names(), [tb.size(c) for c, _ in tb.outputs], y)
        fmu.set_inputs()
        fmu.exit_initialization()
        fmu.get_outputs()
        u[tb.input_slice["y_ref"]] = y[tb.output_slice["y_est"]]
        t0 = time.perf_counter()
        for _ in range(n):
            fmu.set_inputs()
            fmu.get_outputs()
        t_x = (time.perf_counter() - t0) / n
        vr_in = sum((fmu.vars[c.target]["vrs"] for c, _ in tb.inputs), [])
        vr_out = sum((fmu.vars[c.source]["vrs"] for c, _ in tb.outputs), [])
        f = fmu.fmu
        t0 = time.perf_counter()
        for _ in range(n // 10):
            if ver == 2:
                f.setReal(vr_in, list(u))
                f.getReal(vr_out)
            else:
                f.setFloat64(vr_in, list(u))
                f.getFloat64(vr_out, tb.n_out)
        t_l = (time.perf_counter() - t0) / (n // 10)
        t0 = time.perf_counter()
        for k in range(n // 10):
            fmu.do_step(k * 5e-4, 5e-4)
        t_s = (time.perf_counter() - t0) / (n // 10)
        fmu.close()
        print(f"FMI {ver}: packed set+get {t_x * 1e6:6.1f} us, fmpy list set+get {t_l * 1e6:6.1f} us, "
              f"doStep {t_s * 1e6:6.1f} us  ({tb.n_in} inputs, {tb.n_out} outputs)")


def scenario_bench(t_end: float) -> None:
    import cosim

    for name in cosim.builtin_scenarios():
        w0 = time.perf_counter()
        r = cosim.run_scenario(name, t_end=t_end, plots=False)
        s = r.summary
        print(f"{name:34s} {s['status']:6s} t={s['t_reached']:5.2f} s wall {time.perf_counter() - w0:6.1f} s "
              f"(loop {s['wall_time_s']:6.1f} s, realtime factor {s['realtime_factor'] or 0:5.3f})")


def full_runs() -> None:
    import cosim

    keys = ("status", "failure", "wall_time_s", "realtime_factor", "final_q_deg", "object_position_max_drift_m",
            "object_rotation_change_deg", "object_rotation_max_deg", "internal_force_final_N",
            "internal_force_max_error_after_2s_N", "commanded_joint_error_deg")
    for name, t_end in (("paper-position-only", 30.0), ("paper-position-only-mj-identity", 20.0),
                        ("paper-full-pose", 20.0)):
        r = cosim.run_scenario(name, f"bench_out/{name}", t_end=t_end)
        s = r.summary
        extra = {f"q{i}_deg_at_{tt:g}s": float(np.degrees(r.at("q", tt)[i - 1])) for i in (1, 9) for tt in (10.0, 20.0)}
        print(name, json.dumps({**{k: s.get(k) for k in keys}, **extra}, indent=1))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=1.0)
    ap.add_argument("--full", action="store_true")
    a = ap.parse_args()
    exchange_bench()
    scenario_bench(a.t_end)
    if a.full:
        full_runs()
