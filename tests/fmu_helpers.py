"""Test helpers: build the controller FMUs once per session and drive them through fmpy.

:class:`Driver` hides the FMI 2 / FMI 3 differences behind one interface that addresses
variables by their base name (``q``, ``Mo``) and takes flat numpy arrays.  Its mapping
from names to value references is read from the FMU's own ``modelDescription.xml`` (via
fmpy), not from the generator, so the description is exercised too.  Log messages of
the FMU are collected in :attr:`Driver.messages`.
"""
from __future__ import annotations

import ctypes
import re
import shutil
import tempfile
from functools import lru_cache
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy import calloc as fmpy_calloc
from fmpy import free as fmpy_free
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.fmi3 import FMU3Slave

from fmu_controller.build import C_DIR, CMAKE_FILE, ROBOT_C_DIR
from fmu_controller.package import available_robots, build_fmu
from robot_model.urdf import documented_q0, load_robot

_TMP = Path(tempfile.mkdtemp(prefix="fmus_"))


def _snapshot_c_sources() -> Path:
    """One flat snapshot of ``robot_model/c`` and ``fmu_controller/c`` from which every FMU of
    the session is built (passed to :func:`build_fmu` as ``c_dir``), so that FMI 2 and FMI 3
    binaries compared with each other come from the same sources even while the C files are
    being edited."""
    snap = _TMP / "c_snapshot"
    snap.mkdir()
    for f in [*sorted(ROBOT_C_DIR.iterdir()), *sorted(C_DIR.iterdir())]:
        if f.suffix in (".c", ".h") or f.name == CMAKE_FILE:
            assert not (snap / f.name).exists(), f"{f.name} is in both {ROBOT_C_DIR} and {C_DIR}"
            shutil.copy2(f, snap / f.name)
    return snap


#: The session's snapshot of the C sources.
C_SNAPSHOT = _snapshot_c_sources()

#: Robots whose URDF exists (the test matrix).
ROBOTS = available_robots()


@lru_cache(maxsize=None)
def built_fmu(robot: str, fmi_version: int) -> Path:
    """Build (once per session) and return the FMU of ``robot``."""
    return build_fmu(robot, fmi_version, _TMP / "built", c_dir=C_SNAPSHOT)


@lru_cache(maxsize=None)
def unzipped(robot: str, fmi_version: int) -> str:
    """Directory with the extracted FMU (shared by all drivers of the session)."""
    return extract(str(built_fmu(robot, fmi_version)), unzipdir=str(_TMP / f"x_{robot}_{fmi_version}"))


def start_pose(robot: str, nq: int) -> np.ndarray:
    """A regular start configuration: the pose documented in the robot's URDF."""
    q = documented_q0(load_robot(robot))
    assert q.size == nq
    return q


@lru_cache(maxsize=None)
def _description(unzipdir: str):
    return read_model_description(unzipdir)


class Driver:
    """One FMU instance driven through fmpy's low-level API."""

    def __init__(self, robot: str, fmi_version: int, logging_on: bool = False, unzipdir: str | None = None,
                 instance_name: str = "ctl"):
        self.robot, self.version = robot, fmi_version
        self.unzipdir = unzipdir or unzipped(robot, fmi_version)
        md = _description(str(self.unzipdir))
        self.md = md
        self.vars: dict[str, tuple[str, list[int], int]] = {}  # base name -> (type, vrs, elements)
        for v in md.modelVariables:
            if fmi_version == 2:
                base = re.sub(r"\[.*\]$", "", v.name)
                t, vrs, _ = self.vars.get(base, (v.type, [], 0))
                self.vars[base] = (t, vrs + [v.valueReference], len(vrs) + 1)
            else:
                n = int(np.prod([int(d.start) for d in v.dimensions])) if v.dimensions else 1
                self.vars[v.name] = (v.type, [v.valueReference], n)
        self.messages: list[tuple[int, str, str]] = []
        self.time = 0.0
        kw = dict(guid=md.guid, unzipDirectory=self.unzipdir,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance_name)
        if fmi_version == 2:
            self.fmu = FMU2Slave(**kw)
            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(self._log2)
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy_calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy_free)
            self._cb = cb
            self.fmu.instantiate(callbacks=cb, loggingOn=logging_on)
        else:
            self.fmu = FMU3Slave(**kw)
            self.fmu.instantiate(loggingOn=logging_on, logMessage=self._log3)

    # ---- logging ------------------------------------------------------------------
    def _log2(self, env, name, status, category, message):
        self.messages.append((status, category.decode(), message.decode()))

    def _log3(self, env, status, category, message):
        self.messages.append((status, category.decode(), message.decode()))

    def log_text(self) -> str:
        """All messages so far, one per line."""
        return "\n".join(m for _, _, m in self.messages)

    # ---- variables ----------------------------------------------------------------
    def size(self, name: str) -> int:
        return self.vars[name][2]

    def vr(self, name: str) -> list[int]:
        return list(self.vars[name][1])

    def set(self, name: str, values) -> None:
        """Set all elements of ``name`` (flat, row-major)."""
        t = self.vars[name][0]
        vals = np.ravel(np.asarray(values, dtype=float if t in ("Real", "Float64") else int)).tolist()
        f = self.fmu
        if self.version == 2:
            {"Real": f.setReal, "Integer": f.setInteger, "Boolean": f.setBoolean}[t](self.vr(name), vals)
        else:
            {"Float64": f.setFloat64, "Int32": f.setInt32, "Enumeration": f.setInt64,
             "Boolean": f.setBoolean}[t](self.vr(name), vals)

    def get(self, name: str) -> np.ndarray:
        t = self.vars[name][0]
        f = self.fmu
        if self.version == 2:
            vals = {"Real": f.getReal, "Integer": f.getInteger, "Boolean": f.getBoolean}[t](self.vr(name))
        else:
            vals = {"Float64": f.getFloat64, "Int32": f.getInt32, "Enumeration": f.getInt64,
                    "Boolean": f.getBoolean}[t](self.vr(name), self.size(name))
        return np.array(vals)

    def outputs(self) -> dict[str, np.ndarray]:
        names = [n for n, v in ((v.name, v) for v in self.md.modelVariables) if v.causality == "output"]
        bases = sorted({re.sub(r"\[.*\]$", "", n) for n in names})
        return {b: self.get(b) for b in bases}

    # ---- life cycle ---------------------------------------------------------------
    def enter_init(self, start_time: float = 0.0) -> None:
        self.time = start_time
        if self.version == 2:
            self.fmu.setupExperiment(startTime=start_time)
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(startTime=start_time)

    def exit_init(self) -> None:
        self.fmu.exitInitializationMode()

    def init(self, start_values: dict | None = None, start_time: float = 0.0) -> None:
        self.enter_init(start_time)
        for k, v in (start_values or {}).items():
            self.set(k, v)
        self.exit_init()

    def step(self, h: float) -> None:
        self.fmu.doStep(self.time, h)
        self.time += h

    def free(self) -> None:
        self.fmu.freeInstance()


def inputs_at(k: int, nq: int, nx: int, q0: np.ndarray) -> dict[str, np.ndarray]:
    """Deterministic, smoothly varying inputs for step ``k`` (same for FMI 2 and 3)."""
    t = 0.0005 * k
    i = np.arange(1, nq + 1)
    return {
        "q": q0 + 0.02 * np.sin(3.0 * t + i),
        "qd": 0.06 * np.cos(3.0 * t + i),
        "f": 2.0 * np.sin(2.0 * t + np.arange(nx)) + np.where(np.arange(nx) % 6 == 0, 5.0, 0.0),
    }


def c_double_array(values) -> ctypes.Array:
    vals = list(values)
    return (ctypes.c_double * len(vals))(*vals)


def replay_fmi3(d: Path, model: str, cols: list[str], fmu: Path | None = None) -> dict[str, np.ndarray]:
    """A ``--fmu-io`` recording in ``d`` replayed through fmpy's FMU3Slave, row by row.

    fmpy 0.3.32's ``simulate_fmu`` cannot take FMI 3 array inputs of different sizes (its
    ``Input`` stacks all Float64 inputs), so this sets ``{model}_start.json``'s parameters and
    each row of ``{model}_in.csv`` itself before every ``doStep``, as the cross-check's
    ``_ref.opt`` says (start time, step size).

    Parameters
    ----------
    d
        the recording's folder.
    model
        the recording's file stem (``{robot}_fmi3``).
    cols
        the outputs to read after every step.
    fmu
        the FMU to replay (default: the recorded one, ``{model}.fmu``).

    Returns
    -------
    dict
        per output, an array of one row per step (the rows of ``_ref.csv``).
    """
    import json

    from fmpy.util import read_csv, read_ref_opt_file

    fmu = d / f"{model}.fmu" if fmu is None else fmu
    md = read_model_description(str(fmu))
    var = {mv.name: mv for mv in md.modelVariables}
    opt = read_ref_opt_file(str(d / f"{model}_ref.opt"))
    inp = read_csv(d / f"{model}_in.csv")
    start = json.loads((d / f"{model}_start.json").read_text())
    s = FMU3Slave(guid=md.guid, unzipDirectory=extract(str(fmu)), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="replay")
    setter = {"Float64": s.setFloat64, "Int32": s.setInt32, "Enumeration": s.setInt64, "Boolean": s.setBoolean}

    def put(name, value):
        setter[var[name].type]([var[name].valueReference], list(np.atleast_1d(value)))

    # from t_1 on _in.csv has each time twice (the inputs of the step ending there, then of the one
    # starting there): step k's inputs are row 0, then every second row
    rows = [inp[0]] + [inp[i] for i in range(2, len(inp), 2)]
    out: dict[str, list] = {c: [] for c in cols}
    s.instantiate()
    s.enterInitializationMode(startTime=opt["StartTime"])
    for name, value in start.items():
        put(name, value)
    for c in inp.dtype.names[1:]:
        put(c, rows[0][c])
    s.exitInitializationMode()
    h, t0 = opt["StepSize"], opt["StartTime"]
    for k, row in enumerate(rows):
        for c in inp.dtype.names[1:]:
            put(c, row[c])
        s.doStep(currentCommunicationPoint=t0 + k * h, communicationStepSize=h)
        for c in cols:
            n = int(np.prod([int(x.start) for x in var[c].dimensions])) if var[c].dimensions else 1
            out[c].append(s.getFloat64([var[c].valueReference], n))
    s.terminate()
    s.freeInstance()
    return {c: np.array(v).reshape(len(rows), -1) for c, v in out.items()}
