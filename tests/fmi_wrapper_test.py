"""Tests of the generic FMI 2 / FMI 3 wrappers (c/fmi2.c, c/fmi3.c) through fmpy.

State machine, value access rules, FMU state (get/set, serialize), bad input with log
messages, logging categories, many instances and instance isolation.  Calls that could
crash a broken wrapper (NULL pointers, garbage states) run in a subprocess so that a crash
fails the test instead of killing pytest.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from robot_model.urdf import load_robot
from fmu_controller.variables import ENUMERATIONS
from fmu_helpers import ROBOTS, Driver, inputs_at, start_pose, unzipped

ROBOT = ROBOTS[0]
MODEL = load_robot(ROBOT)
NQ, NX = MODEL.nq, MODEL.nx
Q0 = start_pose(ROBOT, NQ)
H = 0.0005
ERROR = 3
VERSIONS = [2, 3]


def _feed(d: Driver, k: int) -> None:
    for n, x in inputs_at(k, NQ, NX, Q0).items():
        d.set(n, x)


def _run(d: Driver, k0: int, n: int) -> list[np.ndarray]:
    out = []
    for k in range(k0, k0 + n):
        _feed(d, k)
        d.step(H)
        o = d.outputs()
        out.append(np.concatenate([o["tau"], o["qdd_cmd"], o["f_int"], o["y_est"]]))
    return out


def _started(version: int, logging_on: bool = False, **params) -> Driver:
    d = Driver(ROBOT, version, logging_on=logging_on)
    sv = {"q": Q0, "kI": 0.5, "f_int_ref": np.full(d.size("f_int_ref"), 20.0)}
    sv.update(params)
    d.init(sv)
    return d


# ---- FMU state ------------------------------------------------------------------------

@pytest.mark.parametrize("version", VERSIONS)
def test_get_set_state_reproduces_continuation(version):
    d = _started(version)
    try:
        _run(d, 0, 15)
        state, t_saved = d.fmu.getFMUState(), d.time
        first = _run(d, 15, 15)
        d.fmu.setFMUState(state)
        d.time = t_saved
        again = _run(d, 15, 15)
        np.testing.assert_array_equal(np.array(first), np.array(again))
        # the internal state matters: a fresh instance fed the same inputs from step 15 differs
        fresh = _started(version)
        fresh.time = 0.0
        other = _run(fresh, 15, 15)
        fresh.free()
        assert np.max(np.abs(np.array(other) - np.array(first))) > 1e-9
        d.fmu.freeFMUState(state)
    finally:
        d.free()


@pytest.mark.parametrize("version", VERSIONS)
def test_serialized_state_restores_in_a_new_instance(version):
    # lenient (carried by the state into e): e survives the rejected blobs below
    d = _started(version, lenient_errors=True)
    _run(d, 0, 12)
    state = d.fmu.getFMUState()
    blob = d.fmu.serializeFMUState(state)
    d.fmu.freeFMUState(state)
    t_saved = d.time
    first = _run(d, 12, 10)
    d.free()

    e = Driver(ROBOT, version)  # never initialized: the state carries the mode too
    try:
        st = e.fmu.deserializeFMUState(blob) if version == 3 else e.fmu.deSerializeFMUstate(blob)
        e.fmu.setFMUState(st)
        e.time = t_saved
        again = _run(e, 12, 10)
        np.testing.assert_array_equal(np.array(first), np.array(again))
        # corrupted, truncated or foreign blobs are rejected with a message
        bad = bytearray(blob)
        bad[len(bad) // 2] ^= 0xFF
        for b, word in ((bytes(bad), "corrupted"), (blob[:-8], "bytes given"), (b"x" * len(blob), "not a serialized")):
            with pytest.raises(FMICallException):
                e.fmu.deserializeFMUState(b) if version == 3 else e.fmu.deSerializeFMUstate(b)
            assert word in e.messages[-1][2]
        e.fmu.freeFMUState(st)
    finally:
        e.free()


def test_state_of_another_fmu_is_rejected():
    """An FMI 2 state blob of one robot does not deserialize into the other robot's FMU."""
    if len(ROBOTS) < 2:
        pytest.skip("needs two robots")
    a, b = _started(2), Driver(ROBOTS[1], 2)
    try:
        st = a.fmu.getFMUState()
        blob = a.fmu.serializeFMUState(st)
        with pytest.raises(FMICallException):
            b.fmu.deSerializeFMUstate(blob)
        assert "fmi2DeSerializeFMUstate" in b.messages[-1][2]
        a.fmu.freeFMUState(st)
    finally:
        a.free()
        b.free()


# ---- bad input ------------------------------------------------------------------------

@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name,index,value", [("q", 2, np.nan), ("f", 0, np.inf), ("qd", 5, -np.inf)])
def test_non_finite_input_is_rejected_and_instance_survives(version, name, index, value):
    d = _started(version, lenient_errors=True)
    try:
        _run(d, 0, 3)
        before = d.get("tau")
        x = inputs_at(3, NQ, NX, Q0)[name].copy()
        good = d.get(name)
        x[index] = value
        with pytest.raises(FMICallException):
            d.set(name, x)
        msg = d.messages[-1]
        assert msg[0] == ERROR and msg[1] == "logStatusError"
        assert "not finite" in msg[2] and name in msg[2]
        np.testing.assert_array_equal(d.get(name), good)  # nothing changed
        np.testing.assert_array_equal(d.get("tau"), before)
        _run(d, 3, 3)  # still usable
        assert np.all(np.isfinite(d.get("tau")))
    finally:
        d.free()


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("setting,word", [
    ({"Mo": np.diag([1.0, 1.0, -1.0, 1.0, 1.0, 1.0])}, "Mo"),
    ({"Mo": np.eye(6) + np.eye(6, k=1) * 0.5}, "Mo"),   # not symmetric
    ({"task": 7}, "task"),
])
def test_invalid_parameter_fails_exit_initialization_with_message(version, setting, word):
    d = Driver(ROBOT, version)
    try:
        d.set("lenient_errors", True)
        d.enter_init()
        d.set("q", Q0)
        if version == 3 and "task" in setting:
            # an FMI 3 Enumeration refuses a value that is not an item at the set already
            # (test_fmi3_enumeration_rejects_a_value_that_is_no_item); Mo stays a check at exit
            setting = {"Mo": np.diag([1.0, 1.0, -1.0, 1.0, 1.0, 1.0])}
            word = "Mo"
        for k, v in setting.items():
            d.set(k, v)
        with pytest.raises(FMICallException):
            d.exit_init()
        errors = [m for s, c, m in d.messages if s == ERROR]
        assert any(word in m for m in errors), d.log_text()
        # still in initialization mode: correct the parameter and retry
        d.set("Mo", np.eye(6))
        d.set("task", 2)
        d.exit_init()
        _run(d, 0, 2)
    finally:
        d.free()


@pytest.mark.parametrize("version", VERSIONS)
def test_pinv_lambda_max_below_documented_bound_is_rejected(version):
    """law.h: the damped inverse stays <= 1 / pinv_sigma_min only for pinv_lambda_max >=
    pinv_sigma_min / sqrt(2); below it ExitInitializationMode and a tunable set fail."""
    sigma_min = 0.02
    bound = sigma_min / np.sqrt(2.0)
    d = Driver(ROBOT, version)
    try:
        d.enter_init()
        d.set("q", Q0)
        d.set("pinv_sigma_min", [sigma_min])
        d.set("pinv_lambda_max", [bound * (1 - 1e-9)])
        with pytest.raises(FMICallException):
            d.exit_init()
        assert any("pinv_lambda_max" in m and "sqrt(2)" in m for s, _, m in d.messages if s == ERROR), d.log_text()
    finally:
        d.free()
    d = _started(version, lenient_errors=True, pinv_sigma_min=[sigma_min], pinv_lambda_max=[bound])  # at the bound: ok
    try:
        _run(d, 0, 2)
        with pytest.raises(FMICallException):
            d.set("pinv_lambda_max", [0.5 * bound])  # tunable in step mode: rolled back
        assert "pinv_lambda_max" in d.log_text()
        assert d.get("pinv_lambda_max")[0] == bound
        _run(d, 2, 2)
    finally:
        d.free()


@pytest.mark.parametrize("version", VERSIONS)
def test_calls_in_wrong_state_fail_without_crash(version):
    d = Driver(ROBOT, version)
    try:
        d.set("lenient_errors", True)
        with pytest.raises(FMICallException):
            d.step(H)  # before initialization
        assert "DoStep" in d.messages[-1][2] and "state" in d.messages[-1][2]
        d.enter_init()
        with pytest.raises(FMICallException):
            d.enter_init()  # twice
        d.set("q", Q0)
        d.exit_init()
        with pytest.raises(FMICallException):
            d.set("tau", np.zeros(NQ))  # output
        assert "output" in d.messages[-1][2]
        with pytest.raises(FMICallException):
            d.set("task", 1)  # fixed parameter after initialization
        assert "fixed parameter" in d.messages[-1][2]
        _run(d, 0, 2)
        with pytest.raises(FMICallException):
            d.fmu.doStep(d.time + 1.0, H)  # wrong communication point
        with pytest.raises(FMICallException):
            d.fmu.doStep(d.time, -H)
        if version == 2:
            with pytest.raises(FMICallException):
                d.fmu.getReal([10 ** 6])
            with pytest.raises(FMICallException):
                d.fmu.getInteger(d.vr("q")[:1])  # wrong type
        else:
            with pytest.raises(FMICallException):
                d.fmu.getFloat64([10 ** 6])
            with pytest.raises(FMICallException):
                d.fmu.getFloat64(d.vr("q"), NQ - 1)  # wrong nValues
            with pytest.raises(FMICallException):
                d.fmu.getFloat64([d.vr("q")[0] + 1])  # an element VR is not an FMI 3 value reference
            with pytest.raises(FMICallException):
                d.fmu.setFloat64([0], [1.0])  # time
            assert d.fmu.getFloat64([0])[0] == pytest.approx(d.time)
        _run(d, 2, 2)  # all the above changed nothing
        d.fmu.terminate()
        with pytest.raises(FMICallException):
            d.step(H)
        d.get("tau")  # outputs readable after terminate
        d.fmu.reset()  # back to the start values: strict again
        d.init({"q": Q0})
        _run(d, 0, 1)
        with pytest.raises(FMICallException):
            d.fmu.doStep(d.time + 1.0, H)
        assert "error state" in d.messages[-1][2].lower()
    finally:
        d.free()


def _error_state_probe(d: Driver, version: int) -> None:
    """Assert what an instance in the Error state accepts (FMI 2.0.4 sec. 4.2.4, FMI 3.0 sec. 2.2.3)."""
    assert "error state" in d.messages[-1][2].lower(), d.log_text()
    tau = d.get("tau")  # get: allowed, for diagnostics
    assert tau.shape == (NQ,)
    d.fmu.setDebugLogging(True, ["logEvents"])  # allowed
    st = d.fmu.getFMUState()  # allowed
    d.fmu.freeFMUState(st)
    refused = [lambda: d.set("q", Q0), lambda: d.fmu.doStep(d.time, H), lambda: d.fmu.terminate(),
               lambda: d.enter_init(), lambda: d.fmu.exitInitializationMode()]
    for call in refused:
        n = len(d.messages)
        with pytest.raises(FMICallException):
            call()
        assert "must not be called in state 'error'" in d.messages[n][2].lower(), d.messages[n:]
        assert len(d.messages) == n + 1  # no second "now in the error state" message


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("fault", ["wrong_time", "nan_input", "output_set", "bad_vr", "unsupported"])
def test_error_status_enters_error_state_by_default(version, fault):
    d = _started(version)
    ref = _started(version)
    try:
        _run(d, 0, 3)
        _run(ref, 0, 3)
        saved = d.fmu.getFMUState()
        t_saved = d.time
        with pytest.raises(FMICallException):
            if fault == "wrong_time":
                d.fmu.doStep(d.time + 1.0, H)
            elif fault == "nan_input":
                d.set("q", np.full(NQ, np.nan))
            elif fault == "output_set":
                d.set("tau", np.zeros(NQ))
            elif fault == "bad_vr":
                d.fmu.getReal([10 ** 6]) if version == 2 else d.fmu.getFloat64([10 ** 6])
            elif version == 2:
                d.fmu.cancelStep()
            else:
                d.fmu.enterEventMode()
        _error_state_probe(d, version)
        # restoring a state saved before the error leaves the Error state (same trajectory)
        d.fmu.setFMUState(saved)
        d.fmu.freeFMUState(saved)
        d.time = t_saved
        np.testing.assert_array_equal(np.array(_run(d, 3, 3)), np.array(_run(ref, 3, 3)))
        # and so does reset
        with pytest.raises(FMICallException):
            d.fmu.doStep(d.time, -H)
        d.fmu.reset()
        d.init({"q": Q0})
        _run(d, 0, 2)
    finally:
        d.free()
        ref.free()


@pytest.mark.parametrize("version", VERSIONS)
def test_failed_exit_initialization_enters_error_state_by_default(version):
    d = Driver(ROBOT, version)
    try:
        d.enter_init()
        d.set("q", Q0)
        # FMI 2: an unknown task is refused at exit; FMI 3 refuses it at the set, so a
        # non-definite Mo makes the failing exit there
        word, value = ("task", 7) if version == 2 else ("Mo", np.diag([1.0, 1.0, -1.0, 1.0, 1.0, 1.0]))
        d.set(word, value)
        with pytest.raises(FMICallException):
            d.exit_init()
        assert any(word in m for _, _, m in d.messages)
        _error_state_probe(d, version)
        d.fmu.reset()
        d.init({"q": Q0})
        _run(d, 0, 2)
    finally:
        d.free()


@pytest.mark.parametrize("version", VERSIONS)
def test_lenient_errors_is_a_fixed_parameter_reset_restores_strict(version):
    d = _started(version, lenient_errors=True)
    try:
        assert d.get("lenient_errors")[0] == 1
        with pytest.raises(FMICallException):
            d.set("lenient_errors", False)  # fixed: only before ExitInitializationMode
        assert "fixed parameter" in d.messages[-1][2]
        _run(d, 0, 1)  # lenient: still usable
        d.fmu.reset()
        assert not any("error state" in m.lower() for _, _, m in d.messages)
        d.init({"q": Q0})
        assert d.get("lenient_errors")[0] == 0
    finally:
        d.free()


@pytest.mark.parametrize("version", VERSIONS)
def test_tunable_parameters_in_step_mode(version):
    d = _started(version, lenient_errors=True)
    e = _started(version)
    try:
        _run(d, 0, 5)
        _run(e, 0, 5)
        d.set("Bj", np.full(NQ, 5.0))  # tunable: accepted
        a, b = _run(d, 5, 1)[0], _run(e, 5, 1)[0]
        assert np.max(np.abs(a - b)) > 1e-6  # and it acts
        ref = _run(d, 6, 1)[0]
        with pytest.raises(FMICallException):
            d.set("Mo", -np.eye(6))  # tunable but invalid: rolled back
        assert "Mo" in d.log_text()
        np.testing.assert_array_equal(d.get("Mo"), np.eye(6).ravel())
        assert np.all(np.isfinite(ref))
        _run(d, 7, 1)
    finally:
        d.free()
        e.free()


def test_wrong_guid_is_refused():
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(unzipped(ROBOT, 2))
    fmu = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=unzipped(ROBOT, 2),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="x")
    with pytest.raises(Exception, match="instantiate"):
        fmu.instantiate()
    fmu.freeLibrary()


# ---- logging --------------------------------------------------------------------------

@pytest.mark.parametrize("version", VERSIONS)
def test_debug_logging_categories(version):
    d = _started(version, logging_on=False, lenient_errors=True)
    try:
        _run(d, 0, 2)
        assert not any(c == "logAll" for _, c, _ in d.messages)
        d.fmu.setDebugLogging(True, ["logAll"])
        _run(d, 2, 2)
        assert sum(c == "logAll" and "DoStep" in m for _, c, m in d.messages) == 2
        with pytest.raises(FMICallException):
            d.fmu.setDebugLogging(True, ["noSuchCategory"])
        assert "noSuchCategory" in d.messages[-1][2]
        d.fmu.setDebugLogging(True, ["logAll", "logEvents"])
        d.fmu.setDebugLogging(False, ["logAll"])  # switches off only logAll
        n = len(d.messages)
        _run(d, 4, 2)
        assert len(d.messages) == n
        d.fmu.setDebugLogging(False, [])
        d.fmu.setDebugLogging(True, ["logEvents"])
        d.fmu.setDebugLogging(False, [])
        _run(d, 6, 2)
        assert len(d.messages) == n
        with pytest.raises(FMICallException):  # errors are logged even with logging off
            d.set("tau", np.zeros(NQ))
        assert d.messages[-1][1] == "logStatusError"
        d.fmu.setDebugLogging(True, ["logEvents"])
        d.fmu.terminate()
        assert d.messages[-1][1] == "logEvents" and "terminated" in d.messages[-1][2]
    finally:
        d.free()


def test_logging_on_reports_events():
    d = _started(2, logging_on=True)
    try:
        cats = {c for _, c, _ in d.messages}
        assert "logEvents" in cats
    finally:
        d.free()


# ---- many instances, isolation ----------------------------------------------------------

@pytest.mark.parametrize("version", VERSIONS)
def test_many_instances_in_one_process(version):
    drivers = []
    for i in range(200):
        d = Driver(ROBOT, version, instance_name=f"c{i}")
        d.init({"q": Q0})
        _feed(d, 0)
        d.step(H)
        drivers.append(d)
        if i % 2:  # free half of them right away, keep the others alive
            drivers.pop().free()
    taus = np.array([d.get("tau") for d in drivers])
    assert len(drivers) == 100
    np.testing.assert_array_equal(taus, np.broadcast_to(taus[0], taus.shape))
    for d in drivers:
        d.free()


@pytest.mark.parametrize("version", VERSIONS)
def test_two_live_instances_do_not_share_state(version):
    def alone(bj):
        d = _started(version, Bj=np.full(NQ, bj))
        out = _run(d, 0, 10)
        d.free()
        return np.array(out)

    ref_a, ref_b = alone(20.0), alone(3.0)
    a, b = _started(version, Bj=np.full(NQ, 20.0)), _started(version, Bj=np.full(NQ, 3.0))
    try:
        out_a, out_b = [], []
        for k in range(10):  # interleaved
            out_a += _run(a, k, 1)
            out_b += _run(b, k, 1)
        np.testing.assert_array_equal(np.array(out_a), ref_a)
        np.testing.assert_array_equal(np.array(out_b), ref_b)
        assert np.max(np.abs(ref_a - ref_b)) > 1e-6
    finally:
        a.free()
        b.free()


# ---- abuse in a subprocess --------------------------------------------------------------

_ABUSE = textwrap.dedent(r"""
    import ctypes, json, sys
    import numpy as np
    from fmu_helpers import Driver, ROBOTS, start_pose, unzipped
    version = int(sys.argv[1])
    d = Driver(ROBOTS[0], version, unzipdir=sys.argv[2])  # the session's FMU, not rebuilt here
    dll, c = d.fmu.dll, d.fmu.component
    p = "fmi%d" % version
    res = {}
    def call(name, *args):
        f = getattr(dll, name)
        res[name + str(len(res))] = f(*args)
    vr = (ctypes.c_uint * 1)(d.vr("q")[0])
    val = (ctypes.c_double * 1)(0.0)
    n3 = () if version == 2 else (1,)
    call(p + "DoStep", None, 0.0, 0.001, 1, *(() if version == 2 else (None, None, None, None)))
    call(p + ("GetReal" if version == 2 else "GetFloat64"), None, vr, 1, val, *n3)
    call(p + ("SetReal" if version == 2 else "SetFloat64"), c, None, 3, None, *((3,) if version == 3 else ()))
    call(p + ("GetFMUstate" if version == 2 else "GetFMUState"), c, None)
    call(p + ("SetFMUstate" if version == 2 else "SetFMUState"), c, None)
    junk = (ctypes.c_double * 16)(*range(16))
    call(p + ("SetFMUstate" if version == 2 else "SetFMUState"), c, ctypes.cast(junk, ctypes.c_void_p))
    call(p + ("SerializedFMUstateSize" if version == 2 else "SerializedFMUStateSize"), c, None, None)
    call(p + "SetDebugLogging", c, 1, 2, None)
    call(p + "ExitInitializationMode", c)
    if version == 3:
        call("fmi3EnterEventMode", c)
        call("fmi3EnterStepMode", c)
        call("fmi3GetDirectionalDerivative", c, None, 0, None, 0, None, 0, None, 0)
    else:
        call("fmi2GetDirectionalDerivative", c, None, 0, None, 0, None, None)
        call("fmi2CancelStep", c)
    getattr(dll, p + "FreeInstance")(None)
    getattr(dll, p + "Reset")(c)  # leaves the Error state the calls above put it in
    d.init({"q": start_pose(ROBOTS[0], d.size("q"))})
    if version == 2:
        d.fmu.doStep(0.0, 0.0005)
    else:
        d.fmu.doStep(0.0, 0.0005)
    ok = bool(np.all(np.isfinite(d.get("tau"))))
    d.free()
    print(json.dumps({"statuses": res, "ok": ok}))
""")


@pytest.mark.parametrize("version", VERSIONS)
def test_null_and_garbage_arguments_do_not_crash(version, tmp_path):
    script = tmp_path / "abuse.py"
    script.write_text(_ABUSE)
    tests = Path(__file__).resolve().parent
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tests), str(tests.parent)]))
    res = subprocess.run([sys.executable, str(script), str(version), str(unzipped(ROBOT, version))],
                         capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode == 0, f"crashed or failed (rc {res.returncode}):\n{res.stderr[-2000:]}"
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["ok"]
    assert out["statuses"] and all(s == ERROR for s in out["statuses"].values()), out["statuses"]


# ---- no heap use in doStep, only libc/libm ------------------------------------------------

_ALLOC_DRIVER = r"""
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include "fmi2FunctionTypes.h"
/* count heap calls made while `counting` is set (the FMU's calls resolve to these) */
extern void *__libc_malloc(size_t), *__libc_calloc(size_t, size_t), *__libc_realloc(void *, size_t);
extern void __libc_free(void *);
static int counting = 0;
static long n_alloc = 0;
void *malloc(size_t n) { if (counting) n_alloc++; return __libc_malloc(n); }
void *calloc(size_t a, size_t b) { if (counting) n_alloc++; return __libc_calloc(a, b); }
void *realloc(void *p, size_t n) { if (counting) n_alloc++; return __libc_realloc(p, n); }
void free(void *p) { if (counting && p) n_alloc++; __libc_free(p); }
static void lg(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...) {
    (void)e; (void)n; (void)s; (void)c; fprintf(stderr, "%s\n", m);
}
static void *cb_calloc(size_t a, size_t b) { return calloc(a, b); }
static void cb_free(void *p) { free(p); }
int main(int argc, char **argv) {
    void *lib = dlopen(argv[1], RTLD_NOW);
    fmi2CallbackFunctions cb = {lg, cb_calloc, cb_free, NULL, NULL};
    fmi2InstantiateTYPE *inst_f; fmi2EnterInitializationModeTYPE *enter; fmi2ExitInitializationModeTYPE *exit_;
    fmi2DoStepTYPE *step; fmi2SetRealTYPE *setr; fmi2FreeInstanceTYPE *freei;
    fmi2ValueReference vr[2] = {(fmi2ValueReference)atoi(argv[3]), (fmi2ValueReference)atoi(argv[4])};
    double q[2] = {1.5707963267948966, 1.5707963267948966};
    fmi2Component c;
    int k, bad = 0;
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 1; }
    *(void **)&inst_f = dlsym(lib, "fmi2Instantiate");
    *(void **)&enter = dlsym(lib, "fmi2EnterInitializationMode");
    *(void **)&exit_ = dlsym(lib, "fmi2ExitInitializationMode");
    *(void **)&step = dlsym(lib, "fmi2DoStep");
    *(void **)&setr = dlsym(lib, "fmi2SetReal");
    *(void **)&freei = dlsym(lib, "fmi2FreeInstance");
    c = inst_f("a", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2False);
    if (!c) return 1;
    enter(c);
    setr(c, vr, 2, q);
    if (exit_(c) > fmi2Warning) return 1;
    counting = 1;
    for (k = 0; k < 200; k++) {
        q[0] = 1.5707963267948966 + 1e-3 * k;
        bad |= setr(c, vr, 1, q) > fmi2Warning;
        bad |= step(c, k * 0.0005, 0.0005, fmi2True) > fmi2Warning;
    }
    counting = 0;
    freei(c);
    printf("%ld %d\n", n_alloc, bad);
    return 0;
}
"""


def test_do_step_makes_no_heap_allocation_and_links_only_libc_libm(tmp_path):
    import shutil

    from fmpy import read_model_description

    from fmu_controller.build import fmi_include_dir
    from fmu_controller.package import platform_folder

    unz = unzipped(ROBOT, 2)
    md = read_model_description(unz)
    folder, ext = platform_folder(2)
    lib = Path(unz) / "binaries" / folder / (md.coSimulation.modelIdentifier + ext)
    readelf = shutil.which("readelf")
    if readelf:
        needed = subprocess.run([readelf, "-d", str(lib)], capture_output=True, text=True).stdout
        libs = {line.split("[")[1].split("]")[0] for line in needed.splitlines() if "NEEDED" in line}
        assert libs <= {"libc.so.6", "libm.so.6"}, libs
    src = tmp_path / "alloc.c"
    src.write_text(_ALLOC_DRIVER)
    exe = tmp_path / "alloc"
    cc = os.environ.get("CC") or shutil.which("cc") or "gcc"
    subprocess.run([cc, "-O1", "-I", str(fmi_include_dir(2)), str(src), "-o", str(exe), "-ldl"], check=True)
    vr_q = {v.name: v.valueReference for v in md.modelVariables}
    # q[4] and q[11]: the start pose of the two-arm robot (any regular pose does for other robots)
    names = ("q[4]", "q[11]") if ROBOT == "two_arm_humanoid" else ("q[1]", "q[2]")
    res = subprocess.run([str(exe), str(lib), md.guid, str(vr_q[names[0]]), str(vr_q[names[1]])],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    n_alloc, bad = map(int, res.stdout.split())
    assert bad == 0, res.stderr
    assert n_alloc == 0


@pytest.mark.parametrize("version", VERSIONS)
def test_only_fmi_functions_are_exported(version):
    import shutil

    from fmpy import read_model_description

    from fmu_controller.package import platform_folder

    nm = shutil.which("nm")
    if nm is None:
        pytest.skip("needs nm")
    unz = unzipped(ROBOT, version)
    folder, ext = platform_folder(version)
    lib = Path(unz) / "binaries" / folder / (read_model_description(unz).coSimulation.modelIdentifier + ext)
    out = subprocess.run([nm, "-D", "--defined-only", str(lib)], capture_output=True, text=True, check=True).stdout
    syms = [line.split()[-1] for line in out.splitlines() if line.strip()]
    assert syms and all(s.startswith(f"fmi{version}") for s in syms), [s for s in syms if not s.startswith("fmi")]
    assert {f"fmi{version}DoStep", f"fmi{version}FreeInstance"} <= set(syms)


# ---- enumerations (FMI 3: Enumeration via Int64; FMI 2: Integer) ------------------------

def _enum_run(version: int, name: str, value: int) -> np.ndarray:
    """Outputs of 6 steps with parameter ``name`` = ``value`` set through the version's API."""
    d = _started(version, **{name: value})
    try:
        assert d.vars[name][0] == ("Integer" if version == 2 else "Enumeration")
        assert int(d.get(name)[0]) == value  # read back: fmi2GetInteger / fmi3GetInt64
        return np.array(_run(d, 0, 6))
    finally:
        d.free()


@pytest.mark.parametrize("name", sorted(ENUMERATIONS))
def test_fmi3_enumeration_items_behave_like_the_fmi2_integers(name):
    """Every named value, set with fmi3SetInt64 on the FMI 3 FMU, gives the trajectory the
    same value gives through fmi2SetInteger on the FMI 2 FMU (an independent wrapper)."""
    runs = {}
    for item, value in ENUMERATIONS[name].items():
        r2, r3 = _enum_run(2, name, value), _enum_run(3, name, value)
        np.testing.assert_allclose(r3, r2, rtol=0, atol=1e-12, err_msg=f"{name} = {item}")
        runs[item] = r3
    # the items select different laws, except: custom with the default task_mask (all six
    # DOF) is the full pose, and the explicit and numeric annihilators E agree
    same = {("full_pose", "custom"), ("explicit", "numeric")}
    items = list(runs)
    for i, a in enumerate(items):
        for b in items[i + 1:]:
            diff = np.max(np.abs(runs[a] - runs[b]))
            if (a, b) in same:
                assert diff < 1e-9, f"{name}: {a} and {b} differ by {diff}"
            else:
                assert diff > 1e-9, f"{name}: {a} and {b} give the same outputs"


def test_fmi3_enumeration_takes_int64_only():
    d = Driver(ROBOT, 3, logging_on=True)
    try:
        d.set("lenient_errors", True)
        d.enter_init()
        vr = d.vr("task")
        for call in (lambda: d.fmu.setInt32(vr, [1]), lambda: d.fmu.getInt32(vr, 1)):
            with pytest.raises(FMICallException):
                call()
            assert "Enumeration" in d.messages[-1][2] and "fmi3SetInt64" in d.messages[-1][2], d.messages[-1]
        with pytest.raises(FMICallException):
            d.fmu.getInt64(d.vr("jhat_rank"), 1)  # an Int32, not an Enumeration
        assert "Int32" in d.messages[-1][2]
        with pytest.raises(FMICallException):
            d.fmu.setInt64(d.vr("q")[:1], [1])
        assert "Float64" in d.messages[-1][2]
        assert d.fmu.getInt64(vr, 1) == [2]  # the declared start, unchanged
    finally:
        d.free()


@pytest.mark.parametrize("lenient", [False, True])
@pytest.mark.parametrize("name,value", [("task", 7), ("task", 0), ("task", 2 ** 32 + 2), ("Mj_mode", 2),
                                        ("E_method", -1)])
def test_fmi3_enumeration_rejects_a_value_that_is_no_item(name, value, lenient):
    """Error status and a message naming the variable and its items; nothing set (2**32 + 2
    would truncate to the item 2 in an int)."""
    d = Driver(ROBOT, 3)
    try:
        d.set("lenient_errors", lenient)
        d.enter_init()
        before = d.fmu.getInt64(d.vr(name), 1)
        with pytest.raises(FMICallException):
            d.fmu.setInt64(d.vr(name), [value])
        errors = [m for s, c, m in d.messages if s == ERROR]
        assert any(f"{name} = {value} is not a value of its enumeration" in m for m in errors), d.log_text()
        items = ", ".join(str(v) for v in sorted(ENUMERATIONS[name].values()))
        assert any(f"items {items}" in m for m in errors), d.log_text()
        assert d.fmu.getInt64(d.vr(name), 1) == before
        if lenient:
            d.set("q", Q0)
            d.exit_init()
            _run(d, 0, 2)
        else:
            _error_state_probe(d, 3)
    finally:
        d.free()
