"""Cost of the recorded extras: ``Plant.measure_extras()`` from the contact kernel against the
Exudyn-output path it replaced (prints, never asserts).

Usage::

    python benchmarks/extras_bench.py [--repeats 15] [--number 300]

Per robot (rigid object, default options, a state reached by 200 torque-driven macro steps) it
times, in this one process and interleaved (``timeit``, ``--repeats`` rounds of ``--number``
calls each, the minimum per call reported):

* ``measure_extras()``: one call of the kernel's ``plant_kernel_extras`` and four copies;
* the Exudyn path (``Plant._exudyn_extras`` with its per-state cache cleared before every call,
  plus the same four copies): 16 (hands) or 12 (fingers) marker outputs, 2 node outputs and the
  Python log map, what ``measure_extras()`` did before;
* the per-step kernel call (``ContactKernel.evaluate_bound``) and the extras kernel call alone
  (``evaluate_extras_bound``), the ctypes overhead included.
"""
from __future__ import annotations

import argparse
import sys
import timeit
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from plant_exudyn import build_plant  # noqa: E402


def moving_plant(robot: str):
    """A plant of ``robot`` after 200 macro steps (0.5 ms) of smooth torques under a joint hold.

    Parameters
    ----------
    robot : str

    Returns
    -------
    plant_exudyn.plant.Plant
    """
    hold, amp = ((200.0, 5.0), 6.0) if robot == "two_arm_humanoid" else ((0.5, 0.005), 0.05)
    p = build_plant(robot, joint_pd=hold)
    j = np.arange(p.nq)
    for _ in range(200):
        p.step(amp * np.sin(2 * np.pi * (2.0 + 0.7 * j) * p.time + 0.9 * j), 5e-4)
    return p


def timings(p, repeats: int, number: int) -> dict[str, float]:
    """Minimum time per call (us) of the four timed calls of the module docstring, interleaved.

    Parameters
    ----------
    p : plant_exudyn.plant.Plant
        a rigid-object plant (with the contact kernel).
    repeats, number : int
        ``timeit`` rounds and calls per round.

    Returns
    -------
    dict
        name -> us per call.
    """
    def exudyn_path():
        p._cache = None
        vel, om, dx, dv = p._exudyn_extras()
        return {"object_velocity": vel.copy(), "object_omega": om.copy(), "contact_deflection": dx.copy(),
                "contact_velocity": dv.copy()}

    k = p._kernel
    fns = {"measure_extras (kernel)": p.measure_extras, "Exudyn-output path": exudyn_path,
           "kernel per-step call": k.evaluate_bound, "kernel extras call": k.evaluate_extras_bound}
    best = dict.fromkeys(fns, float("inf"))
    for _ in range(repeats):
        for name, fn in fns.items():
            best[name] = min(best[name], timeit.timeit(fn, number=number) / number * 1e6)
    return best


def main() -> None:
    """Print the timings for both shipped robots."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--number", type=int, default=300)
    a = ap.parse_args()
    for robot in ("two_arm_humanoid", "three_finger_hand"):
        p = moving_plant(robot)
        t = timings(p, a.repeats, a.number)
        print(robot + ": " + ", ".join(f"{n} {v:.2f} us" for n, v in t.items())
              + f"; ratio {t['measure_extras (kernel)'] / t['Exudyn-output path']:.3f}")


if __name__ == "__main__":
    main()
