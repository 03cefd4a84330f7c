"""Controller linearization: the FMU's directional derivatives against the finite-difference path.

For each scenario and FMI version: the wall time of ``linearize_controller`` with
``method="fmu"`` and ``method="fd"`` (median of ``--repeats``), and the error of each ``D``
against an eighth-order central stencil over perturbed doSteps (the oracle of
tests/fmu_derivative_test.py), relative to the largest entry of ``D``'s row.

usage: python benchmarks/controller_derivative_bench.py [--repeats 3] [SCENARIO ...]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from cosim.analysis.controller_linearization import FmuController, linearize_controller
from cosim.analysis.operating_point import operating_point

_W8 = (4.0 / 5.0, -1.0 / 5.0, 4.0 / 105.0, -1.0 / 280.0)


def oracle_D(ctrl: FmuController, names: list[str], t0: float, h: float, rel: float = 4e-3) -> np.ndarray:
    """``d tau / d u`` by an eighth-order stencil, state restored around every doStep."""
    token = ctrl.get_state()
    u0 = {n: ctrl.get_input(n) for n in names}
    cols = []

    def run(name, u):
        ctrl.set_state(token)
        ctrl.set_input(name, u)
        ctrl.do_step(t0, h)
        return ctrl.get_output("tau")

    for n in names:
        for j in range(u0[n].size):
            s = rel * max(1.0, abs(u0[n][j]))
            col = 0.0
            for k, w in enumerate(_W8, start=1):
                e = np.zeros(u0[n].size)
                e[j] = k * s
                col = col + w * (run(n, u0[n] + e) - run(n, u0[n] - e))
            cols.append(col / s)
    ctrl.set_state(token)
    for n in names:
        ctrl.set_input(n, u0[n])
    return np.array(cols).T


def rel_err(A: np.ndarray, B: np.ndarray) -> float:
    """max |A - B| / (row max of |B|)."""
    return float(np.max(np.abs(A - B) / (np.max(np.abs(B), axis=1, keepdims=True) + 1e-300)))


def main() -> None:
    """Print one line per scenario and FMI version."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", default=["paper-position-only", "three-finger-position-only"])
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    print("scenario                     FMI  nu   t_fmu[ms]  t_fd[ms]  speed-up  err_fmu   err_fd")
    for scn in a.scenarios:
        for v in (2, 3):
            op = operating_point(scn, {"simulation.fmi_version": v, "controller.kI": 0.5})
            try:
                ctrl = FmuController(op.fmu, op.inputs(), ["tau", "f_int", "y_est", "yd_est"])
                H = op.scenario.macro_step
                times: dict[str, list[float]] = {"fmu": [], "fd": []}
                res = {}
                for _ in range(a.repeats):
                    for m in ("fmu", "fd"):
                        t = time.perf_counter()
                        res[m] = linearize_controller(ctrl, op.t, H, method=m)
                        times[m].append(time.perf_counter() - t)
                names = list(res["fd"].input_groups)
                Dref = oracle_D(ctrl, names, op.t, H)
                tf, td = np.median(times["fmu"]) * 1e3, np.median(times["fd"]) * 1e3
                print(f"{scn:28s} {v}   {res['fd'].D.shape[1]:3d}  {tf:9.1f}  {td:8.1f}  {td / tf:8.2f}  "
                      f"{rel_err(res['fmu'].D, Dref):.1e}  {rel_err(res['fd'].D, Dref):.1e}")
                ctrl.free_states()
            finally:
                op.close()


if __name__ == "__main__":
    main()
