"""Replay files of the controller FMU in the FMI cross-check layout (``cosim run --fmu-io DIR``).

A run with ``--fmu-io DIR`` writes, for the FMU with model identifier ``<model>``
(e.g. ``two_arm_humanoid_fmi2``):

``<model>.fmu``
    A copy of the controller FMU that ran.
``<model>_in.csv``
    The FMU inputs set before every ``doStep(t_k, H)``, under their exact FMI names.
``<model>_ref.csv``
    The FMU outputs read after every ``doStep(t_k, H)``, at the time they belong to, ``t_k + H``.
``<model>_ref.opt``
    ``StartTime``, ``StopTime``, ``StepSize`` and ``RelTol`` (the cross-check rules require it;
    a co-simulation FMU without a solver ignores it).
``<model>_start.json``
    The scenario's ``[controller]`` parameters, ``{FMI name: start value}`` (FMI 3 arrays as
    lists), as ``fmpy.simulate_fmu(start_values=...)`` takes them.  The cross-check layout
    has no place for parameters; without them a replay would run the FMU's defaults.

CSV format (modelica/fmi-cross-check, as ``fmpy.util.read_csv`` reads it): a header of quoted
names, ``"time"`` first; FMI 2 has one column per scalar (``"q[1]"``), FMI 3 one column per
array with the elements separated by spaces.  Numbers are written with 17 significant digits,
so they read back bit for bit.

Timing (see ``docs/cosim.md``): the master holds the inputs constant over each macro step,
so ``_in.csv`` is a step signal: from ``t_1`` on every time appears twice, first with the
inputs of the step that ends there and then with those of the step that starts there
(a discontinuity in the cross-check convention; fmpy applies the value after the event).
``_ref.csv`` starts at ``t_0 + H``: the outputs after initialization are not a function of
the replayed inputs, because the master sets ``y_ref`` during initialization before it
knows ``y_est`` (it binds the pose reference to the estimate once it is initialized).
The internal state after initialization (grasp offsets from ``q``) does not depend on
``y_ref``, so a replay that initializes with the first row reproduces every later output.

Only outputs the master exchanges are recorded (``tau`` and the monitored diagnostics of
:data:`cosim.connections.FMU_MONITOR`): recording costs no extra FMI call.
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import IO, Any, Mapping, Sequence

import numpy as np

__all__ = ["FMUReplayWriter", "replay_names", "write_ref_opt"]

_BUFFER = 1 << 20  # bytes of the buffered writers


def replay_names(robot: Any, fmi_version: int, base_names: Sequence[str]) -> list[str]:
    """Column names of the variables ``base_names`` in the FMI naming of ``fmi_version``.

    FMI 2: every scalar (``q[1]``, ..., from :func:`fmu_controller.model_description.scalar_names`);
    FMI 3: the variable names themselves (arrays are one column).
    """
    if fmi_version == 3:
        return list(base_names)
    from fmu_controller.model_description import scalar_names
    from fmu_controller.variables import VARIABLES

    by_name = {v.name: v for v in VARIABLES}
    out: list[str] = []
    for n in base_names:
        if n not in by_name:
            raise ValueError(f"{n!r} is not an FMU variable (fmu_controller/variables.py)")
        out += scalar_names(by_name[n], robot)
    return out


def write_ref_opt(path: str | Path, start: float, stop: float, step: float, rel_tol: float = 1e-6) -> None:
    """Write a cross-check ``_ref.opt`` file (``StartTime``, ``StopTime``, ``StepSize``, ``RelTol``)."""
    Path(path).write_text(f"StartTime,{start!r}\nStopTime,{stop!r}\nStepSize,{step!r}\nRelTol,{rel_tol!r}\n")


class FMUReplayWriter:
    """Writes the replay files of one run while it runs (see the module docstring).

    Parameters
    ----------
    out_dir
        Directory (created).
    model
        Model identifier of the FMU (file name stem of every file).
    fmi_version
        2 or 3 (naming of the columns).
    robot
        The :class:`~robot_model.urdf.RobotModel` (sizes and scalar names).
    inputs, outputs
        ``(FMU variable name, slice)`` of the master's packed input buffer ``u`` and output buffer ``y``.
    u, y
        The packed buffers; :meth:`step` reads them, it never writes them.
    t0, step_size, t_end
        Start time, macro step and the scenario's end time: the master also steps at ``t_end``,
        so the ``StopTime`` of ``_ref.opt`` is ``t_end + step_size``.
    start_values
        Parameters by FMU base name (flat value lists, as ``Scenario.controller``).
    fmu_file
        The FMU that runs; copied into ``out_dir`` if it is a file.
    """

    def __init__(self, out_dir: str | Path, model: str, fmi_version: int, robot: Any,
                 inputs: Sequence[tuple[str, slice]], outputs: Sequence[tuple[str, slice]],
                 u: np.ndarray, y: np.ndarray, t0: float, step_size: float, t_end: float,
                 start_values: Mapping[str, Sequence[Any]] | None = None, fmu_file: str | Path | None = None) -> None:
        self.dir = Path(out_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.model, self.fmi_version = model, fmi_version
        self.t0, self.h = float(t0), float(step_size)
        self._u, self._y = u, y
        self._prev = ""
        self._t_last = self.t0
        self._in_groups = [s for _, s in inputs]
        self._out_groups = [s for _, s in outputs]
        in_names = [n for n, _ in inputs]
        out_names = [n for n, _ in outputs]
        if fmu_file is not None and Path(fmu_file).is_file():
            shutil.copyfile(fmu_file, self.dir / f"{model}.fmu")
        write_ref_opt(self.path("_ref.opt"), self.t0, float(t_end) + self.h, self.h)
        starts: dict[str, Any] = {}
        for name, vals in (start_values or {}).items():
            vals = list(vals)
            if fmi_version == 3:
                starts[name] = vals if len(vals) > 1 or _is_array(name, robot) else vals[0]
            else:
                for col, v in zip(replay_names(robot, 2, [name]), vals):
                    starts[col] = v
        self.path("_start.json").write_text(json.dumps(starts, indent=1) + "\n")
        self._fin: IO[str] = open(self.path("_in.csv"), "w", buffering=_BUFFER)
        self._fref: IO[str] = open(self.path("_ref.csv"), "w", buffering=_BUFFER)
        header = lambda names: ",".join(f'"{n}"' for n in ["time", *replay_names(robot, fmi_version, names)]) + "\n"  # noqa: E731
        self._fin.write(header(in_names))
        self._fref.write(header(out_names))
        self._k = 0

    def path(self, suffix: str) -> Path:
        """``out_dir/<model><suffix>``."""
        return self.dir / f"{self.model}{suffix}"

    def _values(self, buf: np.ndarray, groups: Sequence[slice]) -> str:
        """The formatted values of ``buf`` (without the time), ``","`` between columns."""
        vals = list(map(repr, buf.tolist()))
        if self.fmi_version == 2:
            return ",".join(vals)
        return ",".join([" ".join(vals[s]) for s in groups])

    def step(self, t: float) -> None:
        """Record the macro step ``doStep(t, H)`` just taken: inputs at ``t``, outputs at ``t + H``."""
        ts = repr(float(t))
        u = self._values(self._u, self._in_groups)
        if self._k > 0:  # the end of the previous step: its inputs, formatted then
            self._fin.write(f"{ts},{self._prev}\n")
        self._fin.write(f"{ts},{u}\n")
        self._fref.write(f"{float(t) + self.h!r},{self._values(self._y, self._out_groups)}\n")
        self._prev = u
        self._t_last = t + self.h
        self._k += 1

    def close(self) -> None:
        """Flush and close; after an early stop ``StopTime`` becomes the last recorded time."""
        for f in (self._fin, self._fref):
            if not f.closed:
                f.close()
        if self._k:
            write_ref_opt(self.path("_ref.opt"), self.t0, self._t_last, self.h)


def _is_array(name: str, robot: Any) -> bool:
    from fmu_controller.variables import VARIABLES

    return any(v.name == name and v.shape for v in VARIABLES)
