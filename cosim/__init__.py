"""Co-simulation master: the controller FMU (fmpy, FMI 2/3) with the Exudyn plant.

Public API: :func:`run_scenario` (returns a :class:`Result`), :func:`load_scenario`,
:func:`builtin_scenarios`, :func:`run_sweep`; the command line is :mod:`cosim.cli`.
"""
from __future__ import annotations

from .results import Result
from .scenario import Scenario, ScenarioError, builtin_scenarios, load_scenario

__all__ = ["run_scenario", "Result", "Scenario", "ScenarioError", "load_scenario", "builtin_scenarios", "run_sweep",
           "CoSimulation"]


def __getattr__(name: str):  # lazy: importing cosim must not load fmpy, Exudyn or Dask
    if name in ("run_scenario", "CoSimulation"):
        from . import master
        return getattr(master, name)
    if name == "run_sweep":
        from .sweep import run_sweep
        return run_sweep
    raise AttributeError(name)
