"""A second, independent FMI master as a test oracle: OSP libcosim (through ``libcosimpy``).

Our co-simulation master and the other FMU tests drive the controller through fmpy.  Here
the FMI 2 two-arm FMU is run by libcosim, a C++ master with its own FMU loader (FMI Library)
and its own modelDescription parser, and the results are compared with the same sequence
run directly through fmpy's low-level :class:`fmpy.fmi2.FMU2Slave` API, to 1e-12.

How both masters see the same input sequence
--------------------------------------------
libcosim sets *initial values* (``CosimExecution.real_initial_value``) between
``fmi2EnterInitializationMode`` and ``fmi2ExitInitializationMode``; during the run an
*override manipulator* (``CosimManipulator.slave_real_values``) sets inputs before the
next ``fmi2DoStep``.  The fmpy reference does the same: parameters and the inputs of step 0
are set in initialization mode, and the inputs of step ``k`` are set before the ``k``-th
``doStep``.  The inputs of step 0 are also given to the override manipulator, so the FMU
sees the same values whether libcosim applies the first overrides during initialization or
before the first step.  Outputs are read by libcosim's last-value observer after each step.
The value references on the libcosim side come from libcosim's own parse of the
description (looked up by name), on the fmpy side from :func:`fmpy.read_model_description`.

FMI 3: libcosim (libcosimpy 0.0.6) supports FMI 1 and 2 only; an FMI 3 FMU is rejected
with "Unsupported FMI version", so the FMI 3 FMU is compared with FMI 2 under fmpy in
``fmu_test.py`` instead.

TBB: the ``libcosimc.so`` of libcosimpy 0.0.6 does not load a TBB shared library (no
``libtbb`` among its ``NEEDED`` entries, only libc/libm/libstdc++ and friends), so the
``tbb`` wheel is not needed.  Should a wheel need it, :func:`_load_libcosimc` preloads the
library of the ``tbb`` wheel (``<prefix>/lib/libtbb.so*``) with ``ctypes`` when loading
libcosimc fails, so no ``LD_LIBRARY_PATH`` is needed either way.
"""
from __future__ import annotations

import ctypes
import glob
import math
import os
import re
import shutil
import sys

import libcosimpy  # noqa: F401 - a hard test requirement (pyproject [test]): missing it fails, never skips
import numpy as np
import pytest
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

from fmu_helpers import built_fmu  # noqa: E402

ROBOT = "two_arm_humanoid"
H = 0.0005            # communication step [s]
H_NS = 500_000        # the same in libcosim's integer nanoseconds
STEPS = 6
ATOL = 1e-12


def _load_libcosimc():
    """Load libcosimc, preloading the TBB shared library of the ``tbb`` wheel if needed."""
    from libcosimpy import _internal
    try:
        return _internal.libcosimc()
    except OSError as first:
        libs = sorted(glob.glob(os.path.join(sys.prefix, "lib", "libtbb.so*")))
        if not libs:
            raise RuntimeError(f"libcosimc could not be loaded ({first}); if it needs TBB, "
                               "install the `tbb` wheel (pip install tbb)") from first
        ctypes.CDLL(libs[0], mode=ctypes.RTLD_GLOBAL)
        return _internal.libcosimc()


_load_libcosimc()

from libcosimpy.CosimExecution import CosimExecution  # noqa: E402
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level  # noqa: E402
from libcosimpy.CosimManipulator import CosimManipulator  # noqa: E402
from libcosimpy.CosimObserver import CosimObserver  # noqa: E402
from libcosimpy.CosimSlave import CosimLocalSlave  # noqa: E402
from libcosimpy._internal import get_last_error_message  # noqa: E402

log_output_level(CosimLogLevel.ERROR)

REAL_OUTPUTS = ("tau", "qdd_cmd", "y_est", "yd_est", "F_est", "dy", "f_int", "jhat_cond", "jhat_sigma_min")
INT_OUTPUTS = ("jhat_rank", "jhat_rows")


def _start_values(nq: int, nx: int) -> dict[str, np.ndarray]:
    """Parameters and inputs given in initialization mode (inputs = those of step 0)."""
    q = np.zeros(nq)
    q[3] = q[10] = math.pi / 2          # paper start pose: q[4] = q[11] = pi/2 (1-based)
    kj = np.linspace(0.0, 50.0, nq)
    kj[0] = 600.0                       # Kj[1]
    return {"q": q, "qd": 0.05 * np.cos(np.arange(1, nq + 1)),
            "f": 3.0 * np.sin(np.arange(nx)) + np.where(np.arange(nx) % 6 == 0, 8.0, 0.0),
            "f_int_ref": np.array([20.0]), "Kj": kj, "kI": np.array([0.05]), "kP": np.array([0.2])}


def _inputs(k: int, start: dict[str, np.ndarray], varying: bool) -> dict[str, np.ndarray]:
    """Inputs of step ``k``: the start inputs, optionally moved smoothly with ``k``."""
    if not varying or k == 0:
        return {n: start[n] for n in ("q", "qd", "f")}
    nq, nx = start["q"].size, start["f"].size
    return {"q": start["q"] + 0.01 * np.sin(0.7 * k + np.arange(nq)),
            "qd": start["qd"] + 0.02 * np.cos(0.5 * k + np.arange(nq)),
            "f": start["f"] + 1.5 * np.sin(0.3 * k + np.arange(nx))}


def _element_names(md) -> dict[str, list[str]]:
    """Base name -> scalar names in value-reference order (FMI 2 structured names)."""
    out: dict[str, list[str]] = {}
    for v in md.modelVariables:
        out.setdefault(re.sub(r"\[.*\]$", "", v.name), []).append(v.name)
    return out


def _run_fmpy(fmu: str, names: dict[str, list[str]], start: dict, varying: bool) -> list[dict[str, np.ndarray]]:
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    vrs = {b: [vr[s] for s in names[b]] for b in names}
    unzipdir = extract(fmu)
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="ctl")
    results = []
    try:
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        for n, x in start.items():
            slave.setReal(vrs[n], x.tolist())
        slave.exitInitializationMode()
        for k in range(STEPS):
            for n, x in _inputs(k, start, varying).items():
                slave.setReal(vrs[n], x.tolist())
            slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
            r = {n: np.array(slave.getReal(vrs[n])) for n in REAL_OUTPUTS + ("q", "qd", "f")}
            r.update({n: np.array(slave.getInteger(vrs[n])) for n in INT_OUTPUTS})
            results.append(r)
        slave.terminate()
    finally:
        slave.freeInstance()
        shutil.rmtree(unzipdir, ignore_errors=True)
    return results


def _run_libcosim(fmu: str, names: dict[str, list[str]], start: dict, varying: bool) -> list[dict[str, np.ndarray]]:
    execution = CosimExecution.from_step_size(H_NS)
    slave = CosimLocalSlave(fmu_path=fmu, instance_name="ctl")
    assert slave.ptr(), f"libcosim could not load {fmu}: {get_last_error_message()}"
    index = execution.add_local_slave(slave)
    assert index >= 0, get_last_error_message()
    # value references as libcosim itself parsed them from the description
    vr = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
    vrs = {b: [vr[s] for s in names[b]] for b in names}
    manipulator = CosimManipulator.create_override()
    observer = CosimObserver.create_last_value()
    assert execution.add_manipulator(manipulator) and execution.add_observer(observer)
    for n, x in start.items():
        for r, value in zip(vrs[n], x.tolist()):
            assert execution.real_initial_value(index, r, value), get_last_error_message()
    results = []
    for k in range(STEPS):
        for n, x in _inputs(k, start, varying).items():
            assert manipulator.slave_real_values(index, vrs[n], x.tolist()), get_last_error_message()
        assert execution.step(1), f"libcosim step {k}: {get_last_error_message()}"
        r = {n: np.array(observer.last_real_values(index, vrs[n])) for n in REAL_OUTPUTS + ("q", "qd", "f")}
        r.update({n: np.array(observer.last_integer_values(index, vrs[n])) for n in INT_OUTPUTS})
        results.append(r)
    status = execution.status()
    assert status.current_time == STEPS * H_NS, f"libcosim time {status.current_time} ns"
    del execution, manipulator, observer, slave
    return results


@pytest.mark.parametrize("varying", [False, True], ids=["constant_inputs", "varying_inputs"])
def test_libcosim_and_fmpy_agree_on_fmi2_fmu(varying):
    fmu = str(built_fmu(ROBOT, 2))
    names = _element_names(read_model_description(fmu))
    start = _start_values(len(names["q"]), len(names["f"]))
    ref = _run_fmpy(fmu, names, start, varying)
    got = _run_libcosim(fmu, names, start, varying)
    worst = 0.0
    for k, (a, b) in enumerate(zip(got, ref)):
        # the inputs reached the FMU: the master read them back as we set them
        for n, x in _inputs(k, start, varying).items():
            np.testing.assert_array_equal(a[n], x, err_msg=f"libcosim input {n} at step {k}")
        for n in REAL_OUTPUTS + INT_OUTPUTS:
            np.testing.assert_allclose(a[n], b[n], rtol=0, atol=ATOL, err_msg=f"{n} at step {k}")
            worst = max(worst, float(np.max(np.abs(a[n] - b[n]))))
    print(f"libcosim vs fmpy ({'varying' if varying else 'constant'} inputs, {STEPS} steps): "
          f"max |difference| = {worst:.3e}")
    # the comparison is not vacuous: torques are large, f_int moves, the run changes outputs
    assert np.max(np.abs(ref[-1]["tau"])) > 10.0
    assert np.all(ref[-1]["jhat_rank"] > 0)
    assert np.any(ref[-1]["f_int"] != ref[0]["f_int"]) or np.any(ref[-1]["tau"] != ref[0]["tau"])


def test_libcosim_rejects_fmi3_with_a_clear_message():
    """libcosim (FMI 1/2 only) refuses the FMI 3 FMU cleanly; if a future libcosim loads it,
    this test tells us to extend the comparison to FMI 3."""
    slave = CosimLocalSlave(fmu_path=str(built_fmu(ROBOT, 3)), instance_name="ctl3")
    if slave.ptr():
        pytest.fail("libcosim now loads FMI 3 FMUs: extend second_master_test.py to compare the FMI 3 FMU")
    assert "Unsupported FMI version" in get_last_error_message()
