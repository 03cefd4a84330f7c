"""The operating point of a scenario: the real Exudyn plant and the real controller FMU at a time ``t_op``.

The operating point is set up exactly as the master (:mod:`cosim.master`) starts a run:
plant built from ``[plant]``, FMU parameters from ``[controller]``, inputs from the first
measurement and the reference profiles at ``t0`` (``q_ref`` and ``y_ref`` bound to the
start values), ``exitInitializationMode``.  Optionally the loop is then run in
Gauss-Seidel order up to ``t_op`` and linearized there.

"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np

__all__ = ['OperatingPoint', 'operating_point']


class OperatingPoint:
    """Plant, FMU and exchange buffers of a scenario at ``t`` (see :func:`operating_point`)."""

    def __init__(self, scenario, plant, fmu, table, u, y, refs, t) -> None:
        self.scenario, self.plant, self.fmu, self.table = scenario, plant, fmu, table
        self.u, self.y, self.refs, self.t = u, y, refs, t

    def inputs(self) -> dict[str, np.ndarray]:
        return {c.target: self.u[s].copy() for c, s in self.table.inputs}

    def close(self) -> None:
        self.fmu.close()


def operating_point(scenario: Any, overrides: Mapping[str, Any] | None = None, *, fmu: str | Path | None = None,
                    t_op: float = 0.0, plant_factory: Any = None) -> OperatingPoint:
    """Set up plant and FMU as the master does, and (optionally) run to ``t_op`` (Gauss-Seidel)."""
    from ..connections import MASTER_TO_FMU
    from ..fmu_io import ControllerFMU
    from ..master import CoSimulation, initialize_controller
    from ..profiles import SignalProfile
    from ..scenario import load_scenario

    sc = load_scenario(scenario, overrides)
    sim = CoSimulation(sc, fmu=fmu, plant_factory=plant_factory)
    tb = sim.table
    plant = sim.plant_factory(sc.robot, sc.grasp, **dict(sc.plant))
    f = ControllerFMU(sim.fmu_file, sc.fmi_version, instance_name="linearize")
    u, y = np.zeros(tb.n_in), np.zeros(tb.n_out)
    refs = {c.target: SignalProfile(c.target, tb.size(c), sc.references.get(c.target, ())) for c in MASTER_TO_FMU}
    t0 = float(plant.time)
    m = plant.measure()
    initialize_controller(f, sc, tb, refs, m, u, y, t0)
    H = sc.macro_step
    t = t0
    for _ in range(int(round(t_op / H))):
        m = plant.measure()
        tb.copy_measurements(m, u)
        for c in MASTER_TO_FMU:
            u[tb.input_slice[c.target]] = refs[c.target].evaluate(t)
        f.set_inputs()
        f.do_step(t, H)
        f.get_outputs()
        plant.step(y[tb.output_slice["tau"]], H)
        t += H
    m = plant.measure()
    tb.copy_measurements(m, u)
    for c in MASTER_TO_FMU:
        u[tb.input_slice[c.target]] = refs[c.target].evaluate(t)
    f.set_inputs()
    return OperatingPoint(sc, plant, f, tb, u, y, refs, t)
