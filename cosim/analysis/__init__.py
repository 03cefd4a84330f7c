"""Linear analysis of the co-simulation loop (``cosim linearize``, ``docs/stability.md``).

One concept per module:

:mod:`~cosim.analysis.plant_state`
    The plant state as a vector (:class:`~cosim.analysis.plant_state.StateCodec`).
:mod:`~cosim.analysis.plant_linearization`
    The plant sub-system: one-step-map or continuous-rate linearization.
:mod:`~cosim.analysis.controller_linearization`
    The controller sub-system (the FMU as a sampled map), and its fmpy adapter.
:mod:`~cosim.analysis.loops`
    The closed loops (continuous, sampled Gauss-Seidel and Jacobi) and the largest stable macro step.
:mod:`~cosim.analysis.modes`
    Mode damping, frequency and labels.
:mod:`~cosim.analysis.operating_point`
    A scenario's plant and FMU at the operating point, from the master's own loop.
:mod:`~cosim.analysis.scenario_linearization`
    A whole scenario linearized and connected.
:mod:`~cosim.analysis.report`
    ``poles.json``, ``stability.json`` and the plots.
:mod:`~cosim.analysis.numerics`, :mod:`~cosim.analysis.signals`
    Shared helpers: ``phi1``, eigenvalue comparison; signal labels and the connection table.

The sub-modules are imported explicitly (``from cosim.analysis.loops import LoopModel``):
importing the package loads nothing heavy.
"""
__all__: list[str] = []
