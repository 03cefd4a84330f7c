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

__all__ = ["OperatingPoint", "Settling", "operating_point"]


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

    info
        How the point was found (``method``, ``t``, and for a settled point the residual,
        bound, number of checks, ``converged`` and ``reason``: :meth:`Settling.report`).
    """

    def __init__(self, scenario: Any, plant: Plant, fmu: "_HoldingFMU", table: Any, u: np.ndarray, y: np.ndarray,
                 t: float, info: dict[str, Any] | None = None) -> None:
        self.scenario, self.plant, self.fmu, self.table = scenario, plant, fmu, table
        self.u, self.y, self.t = u, y, t
        self.info = info if info is not None else {"method": "explicit t_op", "t": t}

    def inputs(self) -> dict[str, np.ndarray]:
        """The FMU inputs at the operating point, by name (copies)."""
        return {c.target: self.u[s].copy() for c, s in self.table.inputs}

    def close(self) -> None:
        """Terminate and free the FMU instance."""
        self.fmu.release()


class Settling:
    """The settling criterion of the default operating point (see ``docs/stability.md``).

    The fast dynamics count as settled when the *residual acceleration* -- the velocity part of the
    state rate, ``|v'|_inf`` (rad/s^2 for joints, m/s^2 and rad/s^2 for the object and beam nodes), of
    a second-order plant with ``x = (c, v)`` (:meth:`cosim.protocols.Plant.state_vector`), estimated
    as the change of ``v`` over one macro step -- stays below ``bound`` at every check (one every
    ``interval`` seconds) over the last ``window`` seconds.  The velocities themselves are not
    bounded: free null-space joints (``Kj = 0``, ``Mj = M``) creep at a nearly constant velocity
    (DESIGN.md sec. 6), a manifold of quasi-steady states rather than an equilibrium.  The window
    (0.8 s) is longer than the period of the slowest oscillatory fast mode of the built-ins (the
    object impedance, 0.77 s), so a zero crossing of a decaying oscillation does not count as settled.

    Parameters
    ----------
    bound
        Residual acceleration bound, 1/s^2 units of the velocity coordinates.
    t_max
        Time budget of the co-simulation, s; not settled by then: ``converged = False``.
    window, interval
        Length of the window that must stay below the bound and the time between checks, s.
    """

    def __init__(self, bound: float = 0.1, t_max: float = 5.0, window: float = 0.8, interval: float = 0.02) -> None:
        if not (bound > 0 and t_max > 0 and window >= 0 and interval > 0):
            raise ValueError(f"settling: bound, t_max and interval must be > 0 and window >= 0, got "
                             f"bound={bound}, t_max={t_max}, window={window}, interval={interval}")
        self.bound, self.t_max, self.window, self.interval = float(bound), float(t_max), float(window), float(interval)
        self.history: list[tuple[float, float]] = []
        self.converged = False

    def monitor(self, plants: list[Plant], H: float) -> Callable[[int, float], bool]:
        """The hold predicate for :class:`_HoldingFMU`: called before every ``doStep`` with the step number."""
        every = max(2, int(round(self.interval / H)))
        prev: dict[str, np.ndarray] = {}
        self.history, self.converged = [], False

        def check(step: int, t: float) -> bool:
            k = step % every
            if k == every - 1:
                prev["v"] = _velocities(plants[-1])
                return False
            if k != 0 or "v" not in prev:
                return False
            r = float(np.max(np.abs(_velocities(plants[-1]) - prev.pop("v")))) / H
            self.history.append((t, r))
            if not np.isfinite(r) or r > self.bound:
                return False
            t_first = next((tt for tt, rr in reversed(self.history) if rr > self.bound), self.history[0][0] - H)
            self.converged = t - t_first >= self.window
            return self.converged

        return check

    def report(self, t: float) -> dict[str, Any]:
        """``operating_point`` entry of poles.json: method, ``t``, residual, bound, checks, ``converged``, ``reason``."""
        r = self.history[-1][1] if self.history else None
        out: dict[str, Any] = {
            "method": "co-simulation (Gauss-Seidel, the master's loop) until the residual acceleration settles",
            "t": t, "residual_acceleration_inf": r, "bound": self.bound,
            "residual_definition": "max |v'| (velocity part of the state rate, change of v over one macro step), "
                                   f"below the bound at every check ({self.interval:g} s apart) over the last "
                                   f"{self.window:g} s",
            "iterations": len(self.history), "time_budget_s": self.t_max, "converged": self.converged,
            "max_residual_in_window": (max(rr for tt, rr in self.history if tt > t - self.window + 1e-9)
                                       if self.history else None),
        }
        if not self.converged:
            out["reason"] = (f"the residual acceleration did not stay below {self.bound:g} for {self.window:g} s "
                             f"within the time budget of {self.t_max:g} s (last residual "
                             f"{'n/a' if r is None else f'{r:.3g}'}): no settled operating point; "
                             f"linearized at the end of the budget, t = {t:g} s, which is not settled")
        return out


def _velocities(plant: Plant) -> np.ndarray:
    x = np.asarray(plant.state_vector(), dtype=float)
    return x[x.size // 2:]


class _Hold(BaseException):
    """Stops the master's loop at the operating point (not an error: it passes the master's handlers)."""


class _HoldingFMU(ControllerFMU):
    """The master's FMU wrapper, stopping the run before its ``doStep`` number ``hold_at`` (0-based).

    ``close()`` from the master is deferred to :meth:`release`, so that the instance outlives the run;
    after the hold, ``do_step`` steps normally (the linearization probes it).
    """

    def __init__(self, path: str | Path, fmi_version: int, hold_at: int,
                 monitor: Callable[[int, float], bool] | None = None) -> None:
        super().__init__(path, fmi_version, instance_name="linearize")
        self.hold_at, self.steps, self.monitor = hold_at, 0, monitor
        self.held: float | None = None
        self.buffers: tuple[np.ndarray, np.ndarray] | None = None

    def bind(self, in_names, in_sizes, in_buf, out_names, out_sizes, out_buf) -> None:
        """Bind as :meth:`ControllerFMU.bind` and keep the buffers."""
        super().bind(in_names, in_sizes, in_buf, out_names, out_sizes, out_buf)
        self.buffers = (in_buf, out_buf)

    def do_step(self, t: float, h: float) -> None:
        """``doStep``, except the ``hold_at``-th call of the run (or the first for which ``monitor(step, t)``
        is true), which raises :class:`_Hold` instead."""
        if self.held is None and (self.steps == self.hold_at
                                  or (self.monitor is not None and self.monitor(self.steps, t))):
            self.steps += 1
            self.held = t  # once: afterwards (the linearization probes) every call steps
            raise _Hold(t)
        self.steps += 1
        super().do_step(t, h)

    def close(self) -> None:
        """Deferred: the master's close at the end of the run keeps the instance (see :meth:`release`)."""

    def release(self) -> None:
        """Terminate and free the instance."""
        super().close()


def operating_point(scenario: Any, overrides: Mapping[str, Any] | None = None, *, fmu: str | Path | None = None,
                    t_op: float = 0.0, plant_factory: Callable[..., Plant] | None = None,
                    settle: Settling | None = None) -> OperatingPoint:
    """Plant and FMU of a scenario as the master has them at ``t_op`` (Gauss-Seidel run), or where it settles.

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
    settle
        Instead of ``t_op``: stop at the first macro step where the :class:`Settling` criterion
        holds, else at its time budget (then ``info["converged"]`` is False, with the reason).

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
    n_op = int(round((settle.t_max if settle is not None else t_op) / H))
    t_end = (n_op + 1) * H  # the run is stopped at the macro step n_op, before it ends
    run_sc = load_scenario(scenario, {**dict(overrides or {}), "simulation.order": "gauss-seidel",
                                      "simulation.t_end": t_end, "simulation.record_interval": t_end})
    path = Path(fmu) if fmu is not None else default_fmu_path(sc.robot_model, sc.fmi_version)
    held: list[_HoldingFMU] = []
    plants: list[Plant] = []

    def fmu_factory(_path: Path, version: int) -> _HoldingFMU:
        held.append(_HoldingFMU(path, version, n_op, None if settle is None else settle.monitor(plants, H)))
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
        t = float(hold.args[0])
        return OperatingPoint(sc, plants[-1], f, sim.table, u, y, t, None if settle is None else settle.report(t))
    except BaseException:
        for f in held:
            f.release()
        raise
    for f in held:
        f.release()
    what = "no settled operating point" if settle is not None else f"no operating point at t_op = {n_op * H:g} s"
    raise ValueError(f"{sc.source}: {what}: the co-simulation "
                     f"{result.summary['status']} before ({result.summary.get('failure')})")
