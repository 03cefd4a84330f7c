"""Stateful fuzzing of the controller FMU's FMI 2 and FMI 3 interfaces (hypothesis).

A :class:`hypothesis.stateful.RuleBasedStateMachine` drives one FMU through fmpy's
low-level API, calling the raw C functions (``fmu._functions[name]``, the ctypes functions
fmpy wraps; its wrappers raise :class:`fmpy.fmi1.FMICallException` on an error status, the
raw ones return the status) in random orders: instantiate, set and get in any mode, enter
and exit initialization, doStep with odd steps (0, negative, NaN, huge, a wrong current
time), get / set / free / serialize the FMU state, deserialize truncated or corrupted bytes,
reset, terminate, free; random inputs and parameters.  The machine models the FMI state
(Instantiated, Initialization, Step, Terminated, Error, the ``lenient_errors`` option and
the time) and asserts the status of every call where the standard fixes it: fmi2Error /
fmi3Error for a call in the wrong state or with invalid arguments, OK for the calls that
must succeed.  Where the outcome depends on the model (a random parameter the model's
checks may refuse, a doStep the controller may refuse) it accepts OK, Warning or Error and
follows the state accordingly.  A crash of the FMU kills the test process, which fails.

Robots: the shipped ones (FMI 2 and 3) and the generated ones of
:data:`urdf_gen.FUZZ_SPECS` (2 to 5 contacts, point and rigid, 1 to 8 joints per chain; each
with one FMI version, alternating, to bound the build time).

Cost: ``FUZZ_EXAMPLES`` (default 25) sequences of up to 40 calls per robot and version;
derandomized, so CI runs the same sequences every time.  For a longer local run:
``FUZZ_EXAMPLES=500 python -m pytest tests/fmu_fuzz_test.py``.
"""
from __future__ import annotations

import ctypes
import math
import os
from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.stateful import Bundle, RuleBasedStateMachine, consumes, initialize, invariant, precondition, rule, \
    run_state_machine_as_test

import fmu_helpers
from fmu_controller.package import build_fmu
from fmu_controller.variables import ENUMERATIONS
from fmu_helpers import ROBOTS, Driver, unzipped
from urdf_gen import FUZZ_SPECS, write_urdf

OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3
# FMI 2 memory callbacks: calloc/free by global symbol lookup, so that a preloaded
# AddressSanitizer runtime (tests/sanitize.sh) guards the FMU's allocations.  fmpy's own
# callbacks are libc's functions looked up in libc itself, which bypass it.
_PROCESS = ctypes.CDLL(None)
_CALLOC, _FREE = _PROCESS.calloc, _PROCESS.free
_CALLOC.argtypes, _CALLOC.restype = [ctypes.c_size_t, ctypes.c_size_t], ctypes.c_void_p
_FREE.argtypes, _FREE.restype = [ctypes.c_void_p], None
INST, INIT, STEP, TERM, ERR = "instantiated", "init", "step", "terminated", "error"
EXAMPLES = int(os.environ.get("FUZZ_EXAMPLES", "25") or 25)
STEPS = 40
#: Parameters the fuzzer sets (base name -> kind); random values, some of which the model refuses.
PARAMS = {"kP": "nonneg", "kI": "nonneg", "Bj": "nonneg", "Kj": "nonneg", "object_mass": "nonneg",
          "pinv_sigma_min": "nonneg", "pinv_lambda_max": "nonneg", "tau_max": "nonneg", "Mo": "matrix",
          "Ko": "matrix", "Bo": "matrix", "object_com": "any", "task": "int", "Mj_mode": "int", "E_method": "int",
          "use_object_weight": "bool"}
INPUTS = ("q", "qd", "f", "q_ref", "y_ref", "F_ref", "f_int_ref")
OUTPUTS = ("tau", "qdd_cmd", "y_est", "yd_est", "F_est", "dy", "f_int", "jhat_cond", "jhat_sigma_min")

def _cases() -> list[tuple[str, int]]:
    cases = [(r, v) for r in ROBOTS for v in (2, 3)]
    cases += [(f"gen:{i}", 2 + i % 2) for i in range(len(FUZZ_SPECS))]
    return cases


@lru_cache(maxsize=None)
def _generated_unzipped(root: str) -> dict[str, str]:
    """Build the generated robots' FMUs (two compilers at a time) and extract them."""
    root_p = Path(root)

    def one(i: int) -> tuple[str, str]:
        spec = FUZZ_SPECS[i]
        urdf = write_urdf(spec, root_p / f"{spec.name}.urdf")
        fmu = build_fmu(urdf, 2 + i % 2, root_p / "fmus")
        return f"gen:{i}", extract(str(fmu), unzipdir=str(root_p / f"x_{spec.name}"))

    with ThreadPoolExecutor(max_workers=2) as ex:
        return dict(ex.map(one, range(len(FUZZ_SPECS))))


@pytest.fixture(scope="module")
def gen_root(tmp_path_factory) -> str:
    return str(tmp_path_factory.mktemp("fuzz_robots"))


class FmuMachine(RuleBasedStateMachine):
    """One FMU instance (or none) under random FMI calls; see the module docstring."""

    robot: str = ""
    version: int = 2
    unzipdir: str = ""

    states = Bundle("states")
    blobs = Bundle("blobs")

    def __init__(self):
        super().__init__()
        self.d: Driver | None = None
        self.mode: str | None = None
        self.time = 0.0
        self.lenient = False
        self.live_states: dict[int, object] = {}
        self.n_calls = 0

    # ---- helpers --------------------------------------------------------------------
    def fn(self, name: str):
        return self.d.fmu._functions[f"fmi{self.version}{name}"]

    @property
    def c(self):
        return self.d.fmu.component

    def expect(self, status: int, allowed, what: str) -> int:
        self.n_calls += 1
        allowed = (allowed,) if isinstance(allowed, int) else tuple(allowed)
        assert status in allowed, (f"{what}: status {status}, expected {allowed} in mode {self.mode} "
                                   f"(lenient {self.lenient})\n" + self.d.log_text()[-3000:])
        if status == ERROR and not self.lenient:
            self.mode = ERR
        return status

    def must(self, ok: bool, status: int, what: str, maybe_error: bool = False) -> int:
        """ok: the call is legal here (OK expected, or Error too if maybe_error); else Error."""
        if not ok:
            return self.expect(status, ERROR, what)
        return self.expect(status, (OK, WARNING, ERROR) if maybe_error else (OK, WARNING), what)

    def _vr_array(self, vrs):
        return (ctypes.c_uint * len(vrs))(*vrs)

    def raw_set(self, name: str, values) -> int:
        t, vrs, n = self.d.vars[name]
        vals = list(np.ravel(values))
        if t in ("Real", "Float64"):
            buf = (ctypes.c_double * n)(*[float(x) for x in vals])
            f = "SetReal" if self.version == 2 else "SetFloat64"
        elif t in ("Integer", "Int32"):
            buf = (ctypes.c_int * n)(*[int(x) for x in vals])
            f = "SetInteger" if self.version == 2 else "SetInt32"
        elif t == "Enumeration":  # FMI 3 only: the Int64 API
            buf = (ctypes.c_int64 * n)(*[int(x) for x in vals])
            f = "SetInt64"
        else:
            buf = ((ctypes.c_int if self.version == 2 else ctypes.c_bool) * n)(*[int(bool(x)) for x in vals])
            f = "SetBoolean"
        args = (self.c, self._vr_array(vrs), len(vrs), buf) + (() if self.version == 2 else (n,))
        return self.fn(f)(*args)

    def raw_get(self, name: str) -> tuple[int, np.ndarray]:
        t, vrs, n = self.d.vars[name]
        if t in ("Real", "Float64"):
            buf = (ctypes.c_double * n)()
            f = "GetReal" if self.version == 2 else "GetFloat64"
        elif t in ("Integer", "Int32"):
            buf = (ctypes.c_int * n)()
            f = "GetInteger" if self.version == 2 else "GetInt32"
        elif t == "Enumeration":  # FMI 3 only: the Int64 API
            buf = (ctypes.c_int64 * n)()
            f = "GetInt64"
        else:
            buf = ((ctypes.c_int if self.version == 2 else ctypes.c_bool) * n)()
            f = "GetBoolean"
        args = (self.c, self._vr_array(vrs), len(vrs), buf) + (() if self.version == 2 else (n,))
        return self.fn(f)(*args), np.array(list(buf), dtype=float)

    def snapshot(self) -> tuple:
        return (self.mode, self.time, self.lenient)

    def can_set(self) -> bool:
        return self.mode in (INST, INIT, STEP)

    # ---- life cycle -----------------------------------------------------------------
    @initialize()
    def start(self):
        self.instantiate()

    def instantiate(self):
        saved = fmu_helpers.fmpy_calloc, fmu_helpers.fmpy_free
        fmu_helpers.fmpy_calloc, fmu_helpers.fmpy_free = _CALLOC, _FREE
        try:
            self.d = Driver(self.robot, self.version, unzipdir=self.unzipdir)
        finally:
            fmu_helpers.fmpy_calloc, fmu_helpers.fmpy_free = saved
        self.mode, self.time, self.lenient = INST, 0.0, False
        self.live_states = {}

    @precondition(lambda self: self.d is None)
    @rule()
    def re_instantiate(self):
        self.instantiate()

    @precondition(lambda self: self.d is not None)
    @rule()
    def free_instance(self):
        for h in list(self.live_states.values()):  # the master frees its states first
            p = ctypes.c_void_p(h)
            assert self.fn("FreeFMUstate" if self.version == 2 else "FreeFMUState")(self.c, ctypes.byref(p)) == OK
        self.live_states = {}
        self.d.free()
        self.d, self.mode = None, None

    def teardown(self):
        if self.d is not None:
            self.free_instance()

    @precondition(lambda self: self.d is not None)
    @rule(lenient=st.booleans())
    def set_lenient(self, lenient):
        s = self.raw_set("lenient_errors", [lenient])
        self.must(self.mode in (INST, INIT), s, "set lenient_errors")
        if s == OK:
            self.lenient = lenient

    @precondition(lambda self: self.d is not None and self.version == 2)
    @rule(start=st.one_of(st.floats(-10, 10), st.just(math.nan), st.just(math.inf)))
    def setup_experiment(self, start):
        s = self.fn("SetupExperiment")(self.c, 0, 0.0, start, 0, 0.0)
        self.must(self.mode == INST and math.isfinite(start), s, "SetupExperiment")
        if s == OK:
            self.time = start

    @precondition(lambda self: self.d is not None)
    @rule(start=st.one_of(st.floats(-10, 10), st.just(math.nan)))
    def enter_initialization(self, start):
        if self.version == 2:
            s = self.fn("EnterInitializationMode")(self.c)
            self.must(self.mode == INST, s, "EnterInitializationMode")
        else:
            s = self.fn("EnterInitializationMode")(self.c, 0, 0.0, start, 0, 0.0)
            self.must(self.mode == INST and math.isfinite(start), s, "EnterInitializationMode")
            if s == OK:
                self.time = start
        if s == OK:
            self.mode = INIT

    @precondition(lambda self: self.d is not None)
    @rule()
    def exit_initialization(self):
        s = self.fn("ExitInitializationMode")(self.c)
        self.must(self.mode == INIT, s, "ExitInitializationMode", maybe_error=True)  # the parameters may be refused
        if s in (OK, WARNING):
            self.mode = STEP

    @precondition(lambda self: self.d is not None)
    @rule()
    def terminate(self):
        s = self.fn("Terminate")(self.c)
        self.must(self.mode == STEP, s, "Terminate")
        if s == OK:
            self.mode = TERM

    @precondition(lambda self: self.d is not None)
    @rule()
    def reset(self):
        self.expect(self.fn("Reset")(self.c), OK, "Reset")
        self.mode, self.time, self.lenient = INST, 0.0, False

    # ---- variables ------------------------------------------------------------------
    @precondition(lambda self: self.d is not None)
    @rule(name=st.sampled_from(INPUTS), data=st.data(),
          special=st.sampled_from([None, None, None, math.nan, math.inf, 1e300]))
    def set_input(self, name, data, special):
        n = self.d.size(name)
        vals = data.draw(st.lists(st.floats(-3, 3), min_size=n, max_size=n))
        if special is not None:
            vals[data.draw(st.integers(0, n - 1))] = special
        s = self.raw_set(name, vals)
        # 1e300 is finite: accepted at set; the step may refuse it
        self.must(self.can_set() and all(math.isfinite(v) for v in vals), s, f"set {name}")

    @precondition(lambda self: self.d is not None)
    @rule(name=st.sampled_from(sorted(PARAMS)), data=st.data())
    def set_parameter(self, name, data):
        kind = PARAMS[name]
        t, vrs, n = self.d.vars[name]
        if kind == "matrix":
            a = np.array(data.draw(st.lists(st.floats(-2, 2), min_size=36, max_size=36))).reshape(6, 6)
            vals = (a @ a.T + np.eye(6) * data.draw(st.floats(-1, 3))).ravel()  # sometimes not definite
            if data.draw(st.booleans()):
                vals = a.ravel()  # not even symmetric
        elif kind == "int" and t == "Enumeration":  # FMI 3 Int64: also a value that truncates to an item
            vals = [data.draw(st.one_of(st.integers(-1, 5), st.just(2 ** 32 + 2)))] * n
        elif kind == "int":
            vals = [data.draw(st.integers(-1, 5))] * n
        elif kind == "bool":
            vals = [data.draw(st.booleans())] * n
        else:
            lo = -1.0 if kind == "nonneg" else -5.0
            vals = data.draw(st.lists(st.one_of(st.floats(lo, 50), st.just(math.nan)), min_size=n, max_size=n))
        s = self.raw_set(name, vals)
        finite = all(math.isfinite(float(v)) for v in np.ravel(vals))
        fixed = name in ("task", "Mj_mode", "E_method", "use_object_weight")
        # an FMI 3 Enumeration refuses a value that is not one of its items at once
        item = t != "Enumeration" or all(int(v) in ENUMERATIONS[name].values() for v in vals)
        legal = self.can_set() and finite and item and not (fixed and self.mode == STEP)
        # tunable in Step Mode: checked at once (may be refused); before: checked at exit
        self.must(legal, s, f"set parameter {name}", maybe_error=self.mode == STEP)

    @precondition(lambda self: self.d is not None)
    @rule(name=st.sampled_from(OUTPUTS))
    def set_output(self, name):
        self.must(False, self.raw_set(name, np.zeros(self.d.size(name))), f"set output {name}")

    @precondition(lambda self: self.d is not None)
    @rule(name=st.sampled_from(OUTPUTS + INPUTS + ("jhat_rank", "task", "lenient_errors")))
    def get_value(self, name):
        s, vals = self.raw_get(name)
        self.must(self.mode in (INIT, STEP, TERM, ERR), s, f"get {name}")
        if s == OK and self.mode in (STEP, TERM) and name in OUTPUTS:
            assert np.all(np.isfinite(vals)), (name, vals)

    @precondition(lambda self: self.d is not None)
    @rule(vr=st.sampled_from([10 ** 6, 2 ** 32 - 1]))
    def get_unknown_vr(self, vr):
        buf = (ctypes.c_double * 1)()
        args = (self.c, self._vr_array([vr]), 1, buf) + (() if self.version == 2 else (1,))
        self.must(False, self.fn("GetReal" if self.version == 2 else "GetFloat64")(*args), "get unknown vr")

    # ---- stepping -------------------------------------------------------------------
    @precondition(lambda self: self.d is not None)
    @rule(kind=st.sampled_from(["ok", "ok", "ok", "zero", "negative", "nan", "inf", "huge", "wrong_time"]),
          h=st.floats(1e-4, 1e-2))
    def do_step(self, kind, h):
        t = self.time
        if kind == "zero":
            h = 0.0
        elif kind == "negative":
            h = -h
        elif kind == "nan":
            h = math.nan
        elif kind == "inf":
            h = math.inf
        elif kind == "huge":
            h = 1e6
        elif kind == "wrong_time":
            t = self.time + 1.0
        if self.version == 2:
            s = self.fn("DoStep")(self.c, t, h, 1)
        else:
            b1, b2, b3, last = ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double()
            s = self.fn("DoStep")(self.c, t, h, 1, ctypes.byref(b1), ctypes.byref(b2), ctypes.byref(b3),
                                  ctypes.byref(last))
        legal = self.mode == STEP and kind in ("ok", "huge")
        self.must(legal, s, f"DoStep({kind}, t={t}, h={h})", maybe_error=True)  # the model may refuse a step
        if s in (OK, WARNING):
            self.time = t + h

    @precondition(lambda self: self.d is not None)
    @rule()
    def unsupported_call(self):
        if self.version == 2:
            s = self.fn("CancelStep")(self.c)
        else:
            s = self.fn("EnterEventMode")(self.c)
        self.must(False, s, "unsupported call")

    @precondition(lambda self: self.d is not None)
    @rule(good=st.booleans())
    def set_debug_logging(self, good):
        cats = (ctypes.c_char_p * 1)(b"logEvents" if good else b"noSuchCategory")
        s = self.fn("SetDebugLogging")(self.c, 1, 1, cats)
        self.must(good, s, "SetDebugLogging")

    # ---- FMU state ------------------------------------------------------------------
    @property
    def byte(self):
        return ctypes.c_char if self.version == 2 else ctypes.c_uint8

    def _state_fn(self, name: str):
        return self.fn(name if self.version == 2 else name.replace("FMUstate", "FMUState")
                       .replace("DeSerialize", "Deserialize"))

    @precondition(lambda self: self.d is not None and len(self.live_states) < 4)
    @rule(target=states)
    def get_state(self):
        p = ctypes.c_void_p()
        self.expect(self._state_fn("GetFMUstate")(self.c, ctypes.byref(p)), OK, "GetFMUstate")
        key = len(self.live_states) + 1000 * self.n_calls
        self.live_states[key] = p.value
        return (key, self.snapshot())

    @precondition(lambda self: self.d is not None)
    @rule(state=states)
    def set_state(self, state):
        key, snap = state
        if key not in self.live_states:
            return  # freed, or of an instance that no longer exists
        self.expect(self._state_fn("SetFMUstate")(self.c, ctypes.c_void_p(self.live_states[key])), OK, "SetFMUstate")
        self.mode, self.time, self.lenient = snap

    @precondition(lambda self: self.d is not None)
    @rule(state=consumes(states))
    def free_state(self, state):
        key, _ = state
        if key not in self.live_states:
            return
        p = ctypes.c_void_p(self.live_states.pop(key))
        self.expect(self._state_fn("FreeFMUstate")(self.c, ctypes.byref(p)), OK, "FreeFMUstate")
        assert p.value is None

    @precondition(lambda self: self.d is not None)
    @rule(target=blobs, state=states)
    def serialize(self, state):
        key, snap = state
        if key not in self.live_states:
            return (b"", snap)
        h = ctypes.c_void_p(self.live_states[key])
        size = ctypes.c_size_t()
        self.expect(self._state_fn("SerializedFMUstateSize")(self.c, h, ctypes.byref(size)), OK, "size")
        buf = (self.byte * size.value)()
        self.expect(self._state_fn("SerializeFMUstate")(self.c, h, buf, size.value), OK, "serialize")
        return (bytes(buf), snap)

    @precondition(lambda self: self.d is not None and len(self.live_states) < 4)
    @rule(target=states, blob=blobs, damage=st.sampled_from(["none", "none", "truncate", "flip", "extend", "garbage"]),
          where=st.floats(0, 1))
    def deserialize(self, blob, damage, where):
        data, snap = blob
        if not data:
            return ("dead", snap)
        if damage == "truncate":
            data = data[:int(where * (len(data) - 1))]
        elif damage == "flip":
            i = int(where * (len(data) - 1))
            data = data[:i] + bytes([data[i] ^ 0x5A]) + data[i + 1:]
        elif damage == "extend":
            data = data + b"\0"
        elif damage == "garbage":
            data = bytes((7 * i + 3) % 256 for i in range(len(data)))
        buf = (self.byte * max(len(data), 1)).from_buffer_copy(data or b"\0")
        p = ctypes.c_void_p()
        s = self._state_fn("DeSerializeFMUstate")(self.c, buf, len(data), ctypes.byref(p))
        self.must(damage == "none", s, f"deserialize ({damage})")
        if s != OK:
            return ("dead", snap)
        key = len(self.live_states) + 1000 * self.n_calls + 500
        self.live_states[key] = p.value
        return (key, snap)

    @invariant()
    def time_is_finite(self):
        if self.d is not None and self.mode in (STEP, TERM):
            assert math.isfinite(self.time)


@pytest.mark.parametrize("robot,version", _cases(), ids=lambda x: str(x))
def test_fmi_call_sequences(robot, version, gen_root):
    if robot.startswith("gen:"):
        unz = _generated_unzipped(gen_root)[robot]
        name = FUZZ_SPECS[int(robot[4:])].name
    else:
        unz, name = unzipped(robot, version), robot
    machine = type(f"Fuzz_{name}_fmi{version}", (FmuMachine,),
                   {"robot": name if not robot.startswith("gen:") else robot, "version": version, "unzipdir": unz})
    run_state_machine_as_test(machine, settings=settings(
        max_examples=EXAMPLES, stateful_step_count=STEPS, derandomize=True, database=None, deadline=None,
        suppress_health_check=list(HealthCheck), print_blob=False))
