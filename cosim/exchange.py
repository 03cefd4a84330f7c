"""The master's compiled per-macro-step exchange: copy, checks and FMU exchange in one C call.

Between the plant measurement and the plant step, :meth:`cosim.master.CoSimulation.run` copies
the measurement into the FMU input vector, runs the divergence checks and trackers and
exchanges with the controller FMU.  In Python that is ~20 numpy and ctypes calls per macro step;
:class:`CompiledExchange` does it in one call of ``c/exchange.c`` with prebuilt arguments, with
the formulas and the order of the Python loop (the results are bitwise identical,
``tests/exchange_test.py``).  The C code calls the FMU's own ``fmi2SetReal`` / ``fmi2DoStep`` /
``fmi2GetReal`` (FMI 3: ``fmi3SetFloat64`` / ``fmi3DoStep`` / ``fmi3GetFloat64``) through the
addresses :meth:`cosim.fmu_io.ControllerFMU.raw_exchange` hands out.

A call returns a code (:data:`OK`, :data:`NONFINITE_INPUT`, ...); the master turns a failure
code into the exception and message of the Python path.  :data:`NONFINITE_INPUT` stops before
anything else: the master applies the dropout hold and continues with :attr:`CompiledExchange.resume`.

Build: compiled on first use with :func:`robot_model.cbuild.compile_shared` (the compiler, the
flags and the sanitizer switch of every library of the project) into ``cosim_exchange/<hash>/``
of the build cache, keyed by the hash of the C file, the FMI headers it includes (those shipped
with fmpy, :func:`fmu_controller.build.fmi_include_dir`) and the flags; a concurrent builder
writes a private file and renames it into place.
"""
from __future__ import annotations

import ctypes
import functools
import operator
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from robot_model.cbuild import cached_shared

from .fmu_io import ControllerFMU

__all__ = ["CompiledExchange", "exchange_library", "pairwise_sum", "EXCHANGE_SOURCE", "OK", "NONFINITE_INPUT", "QD_MAX", "DRIFT",
           "SET_STATUS", "STEP_STATUS", "STEP_TERMINATE", "GET_STATUS", "NONFINITE_OUTPUT"]

#: The exchange's C file.
EXCHANGE_SOURCE = Path(__file__).resolve().parent / "c" / "exchange.c"
_HEADERS = ("fmi2FunctionTypes.h", "fmi2TypesPlatform.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")

#: Return codes of a call (``c/exchange.c``).
OK, NONFINITE_INPUT, QD_MAX, DRIFT, SET_STATUS, STEP_STATUS, STEP_TERMINATE, GET_STATUS, NONFINITE_OUTPUT = range(9)

_LIBS: dict[str, ctypes.CDLL] = {}

_P, _I, _D = ctypes.c_void_p, ctypes.c_int64, ctypes.c_double


class _Struct(ctypes.Structure):
    """Mirror of ``struct cexch`` (same fields, same order; checked against ``cexch_layout``)."""

    _fields_ = [
        ("u", _P), ("y", _P), ("f_last", _P), ("obj_pos", _P), ("obj_R", _P),
        ("copy_src", _P), ("copy_dst", _P), ("copy_len", _P), ("n_copy", _I),
        ("n_in", _I), ("n_out", _I), ("qd_off", _I), ("qd_len", _I), ("f_off", _I), ("f_len", _I),
        ("t0", _D), ("H", _D), ("qd_max", _D), ("drift_max", _D), ("p0", _D * 3), ("R0", _D * 9),
        ("fmi_version", _I), ("component", _P),
        ("set2", _P), ("step2", _P), ("get2", _P), ("set3", _P), ("step3", _P), ("get3", _P),
        ("in_vr", _P), ("n_in_vr", _I), ("out_vr", _P), ("n_out_vr", _I),
        ("ev", _P), ("term", _P), ("early", _P), ("last", _P),
        ("qdm", _D), ("drift", _D), ("rot", _D), ("max_qd", _D), ("max_drift", _D), ("max_rot", _D),
        ("status", _I), ("checked", _I), ("pos_last", _D * 3), ("R_last", _D * 9),
    ]


def exchange_library() -> ctypes.CDLL:
    """The compiled exchange (built once into the cache, loaded once per process).

    Returns
    -------
    ctypes.CDLL
        with ``cexch_step``, ``cexch_resume``, ``cexch_pairwise_sum`` and ``cexch_layout``, whose
        structure layout has been checked against the ctypes mirror.

    Raises
    ------
    robot_model.cbuild.BuildError
        if there is no C compiler, the compilation fails (the message has its output) or fmpy's
        FMI headers are missing.
    RuntimeError
        if the compiled structure's layout differs from the mirror's (a bug).
    """
    from fmu_controller.build import fmi_include_dir

    inc = fmi_include_dir(3)
    out = cached_shared("cosim_exchange", EXCHANGE_SOURCE.parent, [EXCHANGE_SOURCE.name],
                        [EXCHANGE_SOURCE, *(inc / name for name in _HEADERS)], extra_flags=("-I", str(inc)))
    if str(out) in _LIBS:
        return _LIBS[str(out)]
    lib = ctypes.CDLL(str(out))
    for fn in (lib.cexch_step, lib.cexch_resume):
        fn.argtypes = (_P, _I)
        fn.restype = ctypes.c_int
    lib.cexch_pairwise_sum.argtypes = (_P, _I)
    lib.cexch_pairwise_sum.restype = _D
    lib.cexch_layout.argtypes = (_P, ctypes.c_int)
    lib.cexch_layout.restype = ctypes.c_int
    nf = len(_Struct._fields_)
    lay = np.zeros(nf + 1, dtype=np.int64)
    got = lib.cexch_layout(lay.ctypes.data, nf)
    want = [getattr(_Struct, name).offset for name, _ in _Struct._fields_] + [ctypes.sizeof(_Struct)]
    if got != nf or lay.tolist() != want:
        raise RuntimeError(f"cosim/c/exchange.c: struct cexch has {got} fields at {lay.tolist()}, "
                           f"the ctypes mirror {nf} at {want}")
    _LIBS[str(out)] = lib
    return lib


def _vector(a: object, n: int) -> np.ndarray | None:
    """``a`` if it is a C-contiguous float64 array of ``n`` elements, else None."""
    if isinstance(a, np.ndarray) and a.dtype == np.float64 and a.flags.c_contiguous and a.size == n:
        return a
    return None


class CompiledExchange:
    """One run's compiled exchange, bound to the plant's measurement arrays and the FMU's buffers.

    Parameters
    ----------
    fmu : ControllerFMU
        The bound controller FMU (:meth:`~cosim.fmu_io.ControllerFMU.bind` done, initialized).
    measured : sequence of (str, slice)
        The copy plan's rows: measurement key and its slice of ``u``
        (:attr:`cosim.connections.ConnectionTable.measured`).
    measurement : mapping
        The plant's ``measure_control()`` result whose arrays every call reads: the measured
        keys, ``object_position`` (3) and ``object_R`` (3x3).
    u, y : numpy.ndarray
        The FMU's bound input and output buffers.
    qd_slice, f_slice : slice
        ``qd`` and ``f`` in ``u``.
    f_last : numpy.ndarray or None
        The dropout hold's last valid wrench (written every step), None without a hold.
    t0, H : float
        Start time and macro step: the call at step ``k`` steps the FMU at ``t0 + k * H``.
    qd_max, drift_max : float
        The divergence limits.
    p0, R0 : array_like
        The object's start position and rotation.

    Raises
    ------
    ValueError
        If an array does not fit (not float64, not C-contiguous, wrong size, buffers not the
        FMU's): the master then takes the Python path.
    robot_model.cbuild.BuildError
        If the library cannot be built.

    Attributes
    ----------
    step : callable
        ``step(k) -> int``: copy, checks and FMU exchange at step ``k`` (one ctypes call).
    resume : callable
        ``resume(k) -> int``: the rest of the step after the dropout hold (after :data:`NONFINITE_INPUT`).
    sources : tuple of numpy.ndarray
        The measurement arrays the calls read (measured keys, then object position and rotation).
    position, R : numpy.ndarray
        Copies (3 and 3x3, views of the C structure) of the object pose measured at the last call,
        taken before its checks: the master's ``R_last`` once :attr:`checked`, and the pose of a
        failure row (a live plant's arrays already show the state a failed plant step left).
    """

    def __init__(self, fmu: ControllerFMU, measured: Sequence[tuple[str, slice]], measurement: Mapping[str, np.ndarray],
                 u: np.ndarray, y: np.ndarray, qd_slice: slice, f_slice: slice, f_last: np.ndarray | None,
                 t0: float, H: float, qd_max: float, drift_max: float, p0: np.ndarray, R0: np.ndarray) -> None:
        raw = fmu.raw_exchange()
        if raw.in_buf is not u or raw.out_buf is not y:
            raise ValueError("the exchange buffers are not the ones bound to the FMU")
        if raw.fmi_version not in (2, 3):
            raise ValueError(f"FMI version {raw.fmi_version}")
        names = [name for name, _ in measured] + ["object_position", "object_R"]
        sizes = [s.stop - s.start for _, s in measured] + [3, 9]
        src = []
        for name, n in zip(names, sizes):
            a = _vector(measurement.get(name), n)
            if a is None:
                raise ValueError(f"measurement '{name}' is not a C-contiguous float64 array of {n} elements")
            src.append(a)
        if f_last is not None and _vector(f_last, f_slice.stop - f_slice.start) is None:
            raise ValueError("f_last does not fit the f slice")
        lib = exchange_library()
        self._names = tuple(names)
        self.sources = tuple(src)
        n_copy = len(measured)
        self._src = (ctypes.c_void_p * max(1, n_copy))(*[a.ctypes.data for a in src[:n_copy]])
        self._dst = np.array([s.start for _, s in measured] or [0], dtype=np.int64)
        self._len = np.array(sizes[:n_copy] or [0], dtype=np.int64)
        self._keep = (fmu, u, y, f_last, raw)  # everything the structure points into
        x = _Struct()
        x.u, x.y = u.ctypes.data, y.ctypes.data
        x.f_last = f_last.ctypes.data if f_last is not None else None
        x.obj_pos, x.obj_R = src[-2].ctypes.data, src[-1].ctypes.data
        x.copy_src, x.copy_dst, x.copy_len = ctypes.addressof(self._src), self._dst.ctypes.data, self._len.ctypes.data
        x.n_copy, x.n_in, x.n_out = n_copy, u.size, y.size
        x.qd_off, x.qd_len = qd_slice.start, qd_slice.stop - qd_slice.start
        x.f_off, x.f_len = f_slice.start, f_slice.stop - f_slice.start
        x.t0, x.H, x.qd_max, x.drift_max = float(t0), float(H), float(qd_max), float(drift_max)
        x.p0[:] = [float(v) for v in np.asarray(p0, dtype=float).ravel()]
        x.R0[:] = [float(v) for v in np.asarray(R0, dtype=float).ravel()]
        x.fmi_version, x.component = raw.fmi_version, raw.component
        if raw.fmi_version == 2:
            x.set2, x.step2, x.get2 = raw.set_fn, raw.step_fn, raw.get_fn
        else:
            x.set3, x.step3, x.get3 = raw.set_fn, raw.step_fn, raw.get_fn
            x.ev, x.term, x.early, x.last = raw.event, raw.terminate, raw.early_return, raw.last_time
        x.in_vr, x.n_in_vr, x.out_vr, x.n_out_vr = raw.in_vr, raw.n_in_vr, raw.out_vr, raw.n_out_vr
        self._x = x
        self.position = np.ctypeslib.as_array(x.pos_last)
        self.R = np.ctypeslib.as_array(x.R_last).reshape(3, 3)
        ref = ctypes.c_void_p(ctypes.addressof(x))
        self.step = functools.partial(lib.cexch_step, ref)
        self.resume = functools.partial(lib.cexch_resume, ref)

    def same_measurement(self, measurement: Mapping[str, np.ndarray]) -> bool:
        """True if ``measurement`` holds the very arrays the calls read (not copies, not new arrays).

        Parameters
        ----------
        measurement : mapping
            A later ``measure_control()`` result.

        Returns
        -------
        bool
        """
        try:
            return all(map(operator.is_, map(measurement.__getitem__, self._names), self.sources))
        except KeyError:
            return False

    @property
    def qdm(self) -> float:
        """``max |qd|`` of the last call (the qd_max message)."""
        return self._x.qdm

    @property
    def drift(self) -> float:
        """Object drift of the last call, m (the drift message)."""
        return self._x.drift

    @property
    def status(self) -> int:
        """FMI status of the call that failed (codes :data:`SET_STATUS`, :data:`STEP_STATUS`, :data:`GET_STATUS`)."""
        return int(self._x.status)

    @property
    def checked(self) -> int:
        """Number of calls that passed the rotation check (the master's ``R_last`` is set after one)."""
        return int(self._x.checked)

    def trackers(self) -> tuple[float, float, float]:
        """The run's maxima so far.

        Returns
        -------
        tuple of float
            ``(max |qd|, max drift, max rotation angle)`` (rad/s, m, rad), 0 at the start.
        """
        x = self._x
        return x.max_qd, x.max_drift, x.max_rot


def pairwise_sum(a: np.ndarray) -> float:
    """The C file's sum of a contiguous float64 array (numpy's pairwise summation; tests).

    Parameters
    ----------
    a : numpy.ndarray

    Returns
    -------
    float
    """
    a = np.ascontiguousarray(a, dtype=np.float64)
    return exchange_library().cexch_pairwise_sum(a.ctypes.data, a.size)

