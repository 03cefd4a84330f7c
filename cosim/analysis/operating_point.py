"""The operating point of a scenario: the real plant and controller FMU as the master has them at ``t_op``.

The master itself (:class:`cosim.master.CoSimulation`) produces the operating point: it starts
the run as always (plant from ``[plant]``, disturbances, FMU parameters from ``[controller]``,
inputs from the first measurement and the references at ``t0``, ``exitInitializationMode``:
:func:`cosim.master.initialize_controller`) and runs its own loop in Gauss-Seidel order.  At the
macro step at ``t_op`` (rounded to a multiple of the macro step), after the master has measured
the plant and set the FMU inputs and before the FMU's ``doStep``, the run is stopped and the
plant and the FMU instance are kept: there is no second copy of the co-simulation loop here.
"""
from __future__ import annotations

import functools
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from ..fmu_io import ControllerFMU
from ..protocols import Plant

__all__ = ["OperatingPoint", "operating_point"]


class OperatingPoint:
    """Plant, FMU and exchange buffers of a scenario at time ``t`` (see :func:`operating_point`).

    Attributes
    ----------
    scenario
        The scenario as loaded (its own ``[simulation]`` order and macro step).
    plant
        The plant at ``t``.
    fmu
        The FMU instance at ``t``, inputs set, before its ``doStep`` at ``t``.
    table
        The connection table (:class:`cosim.connections.ConnectionTable`).
    u, y
        The packed FMU input and output buffers bound to ``fmu``.
    t
        Time of the operating point, s.
    """

    def __init__(self, scenario: Any, plant: Plant, fmu: "_HoldingFMU", table: Any, u: np.ndarray, y: np.ndarray,
                 t: float) -> None:
        self.scenario, self.plant, self.fmu, self.table = scenario, plant, fmu, table
        self.u, self.y, self.t = u, y, t

    def inputs(self) -> dict[str, np.ndarray]:
        """The FMU inputs at the operating point, by name (copies)."""
        return {c.target: self.u[s].copy() for c, s in self.table.inputs}

    def close(self) -> None:
        """Terminate and free the FMU instance."""
        self.fmu.release()


class _Hold(BaseException):
    """Stops the master's loop at the operating point (not an error: it passes the master's handlers)."""


class _HoldingFMU(ControllerFMU):
    """The master's FMU wrapper, stopping the run before its ``doStep`` number ``hold_at`` (0-based).

    ``close()`` from the master is deferred to :meth:`release`, so that the instance outlives the run;
    after the hold, ``do_step`` steps normally (the linearization probes it).
    """

    def __init__(self, path: str | Path, fmi_version: int, hold_at: int) -> None:
        super().__init__(path, fmi_version, instance_name="linearize")
        self.hold_at, self.steps = hold_at, 0
        self.buffers: tuple[np.ndarray, np.ndarray] | None = None

    def bind(self, in_names, in_sizes, in_buf, out_names, out_sizes, out_buf) -> None:
        """Bind as :meth:`ControllerFMU.bind` and keep the buffers."""
        super().bind(in_names, in_sizes, in_buf, out_names, out_sizes, out_buf)
        self.buffers = (in_buf, out_buf)

    def do_step(self, t: float, h: float) -> None:
        """``doStep``, except the ``hold_at``-th call of the run, which raises :class:`_Hold` instead."""
        if self.steps == self.hold_at:
            self.steps += 1
            raise _Hold(t)
        self.steps += 1
        super().do_step(t, h)

    def close(self) -> None:
        """Deferred: the master's close at the end of the run keeps the instance (see :meth:`release`)."""

    def release(self) -> None:
        """Terminate and free the instance."""
        super().close()


def operating_point(scenario: Any, overrides: Mapping[str, Any] | None = None, *, fmu: str | Path | None = None,
                    t_op: float = 0.0, plant_factory: Callable[..., Plant] | None = None) -> OperatingPoint:
    """Plant and FMU of a scenario as the master has them at ``t_op`` (Gauss-Seidel run).

    Parameters
    ----------
    scenario, overrides
        As for :func:`cosim.scenario.load_scenario`.
    fmu
        Controller FMU file; default the built FMU of the scenario's robot.
    t_op
        Time of the operating point, s, rounded to a multiple of the macro step (0: the start).
    plant_factory
        Replaces ``plant_exudyn.build_plant`` (as for :class:`cosim.master.CoSimulation`).

    Returns
    -------
    OperatingPoint
        Call :meth:`OperatingPoint.close` when done.

    Raises
    ------
    ValueError
        if the run fails before ``t_op`` (the master's failure message is quoted).
    """
    from ..master import CoSimulation, default_fmu_path
    from ..scenario import load_scenario

    sc = load_scenario(scenario, overrides)
    H = sc.macro_step
    n_op = int(round(t_op / H))
    t_end = (n_op + 1) * H  # the run is stopped at the macro step n_op, before it ends
    run_sc = load_scenario(scenario, {**dict(overrides or {}), "simulation.order": "gauss-seidel",
                                      "simulation.t_end": t_end, "simulation.record_interval": t_end})
    path = Path(fmu) if fmu is not None else default_fmu_path(sc.robot_model, sc.fmi_version)
    held: list[_HoldingFMU] = []
    plants: list[Plant] = []

    def fmu_factory(_path: Path, version: int) -> _HoldingFMU:
        held.append(_HoldingFMU(path, version, n_op))
        return held[-1]

    sim = CoSimulation(run_sc, fmu=path, plant_factory=plant_factory, fmu_factory=fmu_factory)
    build = sim.plant_factory

    @functools.wraps(build)
    def keep_plant(*args: Any, **kwargs: Any) -> Plant:
        plants.append(build(*args, **kwargs))
        return plants[-1]

    sim.plant_factory = keep_plant
    try:
        result = sim.run()
    except _Hold as hold:  # the master's loop at t_op: plant measured, FMU inputs set
        f = held[-1]
        u, y = f.buffers
        return OperatingPoint(sc, plants[-1], f, sim.table, u, y, float(hold.args[0]))
    except BaseException:
        for f in held:
            f.release()
        raise
    for f in held:
        f.release()
    raise ValueError(f"{sc.source}: no operating point at t_op = {n_op * H:g} s: the co-simulation "
                     f"{result.summary['status']} before ({result.summary.get('failure')})")
