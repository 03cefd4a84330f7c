"""The contracts between the packages, as typed :class:`typing.Protocol` classes.

:class:`Plant`
    What the master (:mod:`cosim.master`) and the linear analysis (:mod:`cosim.analysis`) need
    from a plant: time, stepping, measurement, state save/restore, and the dynamic state as a
    vector with its rate.  ``plant_exudyn.Plant`` implements it (tested in
    ``tests/plant_test.py``), and so does the toy plant of the analysis tests.
:class:`LeanPlant`, :class:`FaultPlant`
    A plant with the lean per-step measurement of the hot loop, and one that injects faults
    (``plant_exudyn.Plant`` is both).
:class:`CoSimFMU`
    What the master needs from the controller FMU wrapper (:class:`cosim.fmu_io.ControllerFMU`).
:class:`SampledController`
    What the controller linearization needs from a sampled controller: named inputs and
    outputs, one step, and state save/restore (:class:`cosim.analysis.controller_linearization.FmuController`
    adapts a :class:`CoSimFMU`).

The protocols are ``runtime_checkable``: ``isinstance(plant, Plant)`` checks that the methods
exist (not their signatures).
"""
from __future__ import annotations

from typing import Any, Mapping, Protocol, Sequence, runtime_checkable

import numpy as np

__all__ = ["Plant", "LeanPlant", "FaultPlant", "CoSimFMU", "SampledController"]


@runtime_checkable
class Plant(Protocol):
    """A plant of the co-simulation.

    The state vector ``x`` of :meth:`state_vector` / :meth:`state_rate` is the part of the state
    that evolves by an ODE (for plant_exudyn the ODE2 coordinates and velocities); time, held
    torque and sensor state are not in it.  It is the vector that
    :class:`cosim.analysis.plant_state.StateCodec` makes of :meth:`get_state`.
    """

    @property
    def time(self) -> float:
        """Simulation time, s."""
        ...

    @property
    def internal_step(self) -> float:
        """Internal integration step, s (the default differentiation interval of the analysis)."""
        ...

    def step(self, tau: np.ndarray, dt: float) -> None:
        """Advance by ``dt`` with the joint torques ``tau`` held constant."""
        ...

    def measure(self) -> Mapping[str, np.ndarray]:
        """The measurement at the current state (``q``, ``qd``, ``f``, object and contact signals)."""
        ...

    def get_state(self) -> Any:
        """Everything needed for an exact continuation (a copy)."""
        ...

    def set_state(self, state: Any) -> None:
        """Restore a state returned by :meth:`get_state`."""
        ...

    def state_vector(self) -> np.ndarray:
        """The dynamic state ``x`` at the current time (a copy)."""
        ...

    def state_rate(self, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """The continuous rate ``x' = f(x, tau)``; leaves the plant's state unchanged."""
        ...


@runtime_checkable
class LeanPlant(Plant, Protocol):
    """A :class:`Plant` with a lean per-step measurement for the co-simulation hot loop.

    The master calls :meth:`measure_control` every macro step and :meth:`measure_extras` only at
    record instants; together they hold what :meth:`Plant.measure` returns.  A plant without
    them is measured with :meth:`Plant.measure` every step.

    The arrays of :meth:`measure_control` are the plant's, with a fixed identity: every call
    returns the same mapping holding the same array objects for the plant's lifetime, so a
    caller (e.g. a compiled exchange) may take their addresses once.  If
    :attr:`measurement_is_live`, :meth:`Plant.step` (and the plant's own state changes such as
    :meth:`Plant.set_state`) keep them current and the caller need not call
    :meth:`measure_control` after a step; otherwise each :meth:`measure_control` call fills them.
    Callers never write into them.
    """

    @property
    def measurement_is_live(self) -> bool:
        """True if ``step()`` keeps the :meth:`measure_control` arrays current by itself (fixed at construction)."""
        ...

    def measure_control(self) -> Mapping[str, np.ndarray]:
        """``q``, ``qd``, ``f``, ``object_position`` and ``object_R``: the same array objects at every call.

        Live (:attr:`measurement_is_live`): views the plant keeps current; else buffers that
        this call fills with the current values.
        """
        ...

    def measure_extras(self) -> Mapping[str, np.ndarray]:
        """The recorded extras: object twist, contact deflections and relative velocities."""
        ...

    @property
    def engine(self) -> str:
        """The simulation engine and its build (recorded in the run's summary as ``plant_engine``)."""
        ...


@runtime_checkable
class FaultPlant(Plant, Protocol):
    """A :class:`Plant` that injects the scenario's ``[[faults]]`` (the plant option ``faults``)."""

    def fault_report(self) -> dict[str, Any]:
        """What the faults did so far (``faults``, ``saturated_fraction``, ``saturated_steps_per_joint``)."""
        ...


@runtime_checkable
class CoSimFMU(Protocol):
    """The controller FMU as the master drives it (:class:`cosim.fmu_io.ControllerFMU`)."""

    def instantiate(self, start_time: float = 0.0) -> None:
        """Instantiate and set up the experiment at ``start_time``."""
        ...

    def enter_initialization(self) -> None:
        """Enter initialization mode."""
        ...

    def exit_initialization(self) -> None:
        """Exit initialization mode."""
        ...

    def size(self, name: str) -> int:
        """Number of scalars of the variable ``name``."""
        ...

    def set_values(self, name: str, values: Sequence[Any]) -> None:
        """Set a (vector) variable by name."""
        ...

    def get_values(self, name: str) -> list:
        """Get a (vector) variable by name."""
        ...

    def bind(self, in_names: Sequence[str], in_sizes: Sequence[int], in_buf: np.ndarray,
             out_names: Sequence[str], out_sizes: Sequence[int], out_buf: np.ndarray) -> None:
        """Bind the packed input and output buffers used by :meth:`set_inputs` / :meth:`get_outputs`."""
        ...

    def set_inputs(self) -> None:
        """Write the bound input buffer to the FMU."""
        ...

    def get_outputs(self) -> None:
        """Read the FMU outputs into the bound output buffer."""
        ...

    def do_step(self, t: float, h: float) -> None:
        """One communication step from ``t`` to ``t + h``."""
        ...

    def close(self) -> None:
        """Terminate and free the instance."""
        ...


@runtime_checkable
class SampledController(Protocol):
    """A sampled controller as the controller linearization probes it (e.g. the FMU).

    ``inputs`` / ``outputs`` map base names to sizes.  The state token of :meth:`get_state`
    restores outputs, internal state and the inputs set so far.
    """

    inputs: dict[str, int]
    outputs: dict[str, int]

    def set_input(self, name: str, values: np.ndarray) -> None:
        """Set the input ``name``."""
        ...

    def get_input(self, name: str) -> np.ndarray:
        """The value last set for the input ``name``."""
        ...

    def get_output(self, name: str) -> np.ndarray:
        """The output ``name`` after the last :meth:`do_step`."""
        ...

    def do_step(self, t: float, h: float) -> None:
        """One step from ``t`` to ``t + h``."""
        ...

    def get_state(self) -> Any:
        """A token of the complete controller state."""
        ...

    def set_state(self, token: Any) -> None:
        """Restore a token of :meth:`get_state`."""
        ...
