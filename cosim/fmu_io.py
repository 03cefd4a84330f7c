"""Low-level access to the controller FMU (FMI 2 or FMI 3 co-simulation) through fmpy.

:class:`ControllerFMU` reads the model description once, precomputes ctypes value-reference
arrays for the packed real input and output buffers of the connection table, and calls the
FMI C functions directly (the library's ctypes functions, not fmpy's Python wrappers) with
pointers into preallocated numpy buffers and argument tuples built once: no list is built per
macro step.  FMI error statuses raise :class:`FMUError`.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import re
import shutil
import tempfile
import threading
from pathlib import Path
from typing import Any, NamedTuple, Sequence

import numpy as np

__all__ = ["FMUError", "ControllerFMU", "RawExchange"]


class FMUError(RuntimeError):
    """An FMI call returned an error status (or the FMU does not fit the connection table)."""


class RawExchange(NamedTuple):
    """The bound exchange of a :class:`ControllerFMU` as raw addresses (:meth:`ControllerFMU.raw_exchange`).

    Attributes
    ----------
    fmi_version : int
        2 or 3: which prototypes the functions have.
    component : int
        The ``fmi2Component`` / ``fmi3Instance``.
    set_fn, step_fn, get_fn : int
        ``fmi2SetReal``, ``fmi2DoStep``, ``fmi2GetReal`` (FMI 3: ``fmi3SetFloat64``,
        ``fmi3DoStep``, ``fmi3GetFloat64``) as the wrapper calls them.
    in_vr, n_in_vr, out_vr, n_out_vr : int
        The value-reference arrays (32-bit unsigned) of the packed inputs and outputs and their lengths.
    in_buf, out_buf : numpy.ndarray
        The bound input and output buffers (float64, C-contiguous).
    event, terminate, early_return, last_time : int
        FMI 3: the buffers of ``fmi3DoStep``'s ``eventHandlingNeeded``, ``terminateSimulation``,
        ``earlyReturn`` (``fmi3Boolean``) and ``lastSuccessfulTime`` (``fmi3Float64``); 0 for FMI 2.
    """

    fmi_version: int
    component: int
    set_fn: int
    step_fn: int
    get_fn: int
    in_vr: int
    n_in_vr: int
    out_vr: int
    n_out_vr: int
    in_buf: np.ndarray
    out_buf: np.ndarray
    event: int
    terminate: int
    early_return: int
    last_time: int


_ELEM = re.compile(r"^(?P<base>[A-Za-z_][A-Za-z_0-9]*)(\[(?P<idx>[0-9, ]+)\])?$")


class _Unpacked:
    """One FMU file's model description and extracted directory, shared by this process's instances.

    Reading the model description and extracting the archive were 17-20 ms of the 30 ms that an
    instance took from construction to :meth:`ControllerFMU.close` (a study runs one per
    point). The FMU declares ``canBeInstantiatedOnlyOncePerProcess="false"`` and keeps no state
    outside its instances, so its instances may share one loaded library.
    """

    def __init__(self, md: Any, unzip: str) -> None:
        self.md, self.unzip, self.users, self.pid = md, unzip, 0, os.getpid()

    def remove(self) -> None:
        if os.getpid() == self.pid:  # never a forked child's inherited copy
            shutil.rmtree(self.unzip, ignore_errors=True)


#: (absolute path, SHA-1 of the file) -> its :class:`_Unpacked`, the most recently released last;
#: beyond :data:`_UNPACKED_KEEP` entries nobody uses, the least recently used are removed, and
#: all at the process's exit.
_UNPACKED: dict[tuple[str, str], _Unpacked] = {}
_UNPACKED_KEEP = 4
_UNPACKED_LOCK = threading.Lock()


def _after_fork_in_child() -> None:
    global _UNPACKED_LOCK
    _UNPACKED_LOCK = threading.Lock()  # a fork while another thread held it must not deadlock the child


os.register_at_fork(after_in_child=_after_fork_in_child)


def _acquire_unpacked(path: Path) -> tuple[tuple[str, str], _Unpacked]:
    from fmpy import extract, read_model_description

    global _cleanup_pid
    key = (str(path.absolute()), hashlib.sha1(path.read_bytes()).hexdigest())
    with _UNPACKED_LOCK:  # a thread pool's points share this process's table
        entry = _UNPACKED.get(key)
        if entry is None:
            if _cleanup_pid != os.getpid():
                # at this process's exit: a pool's worker process too, which skips atexit; a
                # forked child starts with an empty finalizer registry, so each registers its own
                from multiprocessing.util import Finalize

                Finalize(None, _remove_unpacked, exitpriority=10)
                _cleanup_pid = os.getpid()
            md = read_model_description(str(path))
            unzip = tempfile.mkdtemp(prefix="cosim-fmu-")
            try:
                extract(str(path), unzipdir=unzip)
            except BaseException:
                shutil.rmtree(unzip, ignore_errors=True)
                raise
            entry = _UNPACKED[key] = _Unpacked(md, unzip)
        entry.users += 1
    return key, entry


def _release_unpacked(key: tuple[str, str]) -> None:
    with _UNPACKED_LOCK:
        entry = _UNPACKED.get(key)
        if entry is None:
            return
        entry.users -= 1
        _UNPACKED[key] = _UNPACKED.pop(key)  # the most recently used last
        idle = [k for k, e in _UNPACKED.items() if e.users <= 0]
        for k in idle[: max(0, len(idle) - _UNPACKED_KEEP)]:  # the least recently used idle ones
            _UNPACKED.pop(k).remove()


def _remove_unpacked() -> None:
    with _UNPACKED_LOCK:
        for e in _UNPACKED.values():
            e.remove()
        _UNPACKED.clear()


_cleanup_pid: int | None = None  # the process that registered _remove_unpacked


class ControllerFMU:
    """One instance of the controller FMU.

    The instances of one FMU file (the same content) in a process share its model description
    (:attr:`md`, read-only) and its extracted directory, so they share one loaded library: the
    FMU allows many instances per process and keeps all state in its instances.

    Parameters
    ----------
    path
        The ``.fmu`` file.
    fmi_version
        2 or 3 (must match the FMU).
    instance_name
        FMI instance name.
    """

    def __init__(self, path: str | Path, fmi_version: int, instance_name: str = "controller") -> None:
        self.path = Path(path)
        self._key = None
        if not self.path.is_file():
            raise FMUError(f"controller FMU not found: {self.path} (build it with `python -m fmu_controller build --out DIR`)")
        self._key, unpacked = _acquire_unpacked(self.path)
        try:
            #: fmpy's model description, shared by the instances of this file (read it, do not change it)
            self.md = unpacked.md
            if str(self.md.fmiVersion)[0] != str(fmi_version):
                raise FMUError(f"{self.path} is an FMI {self.md.fmiVersion} FMU, but FMI {fmi_version} was requested")
            self.fmi_version = fmi_version
            self._unzip = unpacked.unzip
            cs = self.md.coSimulation
            if cs is None:
                raise FMUError(f"{self.path} has no co-simulation interface")
            kw = dict(guid=self.md.guid, unzipDirectory=self._unzip, modelIdentifier=cs.modelIdentifier,
                      instanceName=instance_name)
            if fmi_version == 2:
                from fmpy.fmi2 import FMU2Slave
                self.fmu = FMU2Slave(**kw)
            else:
                from fmpy.fmi3 import FMU3Slave
                self.fmu = FMU3Slave(**kw)
        except BaseException:
            self._release()
            raise
        # base name -> (type, causality, list of VRs in element order (FMI 2) or [vr] (FMI 3), n elements)
        self.vars: dict[str, dict[str, Any]] = {}
        for v in self.md.modelVariables:
            m = _ELEM.match(v.name)
            if not m:
                continue
            base = m.group("base")
            entry = self.vars.setdefault(base, {"type": v.type, "causality": v.causality, "vrs": [], "n": 0})
            if fmi_version == 2:
                entry["vrs"].append(v.valueReference)
                entry["n"] += 1
            else:
                n = int(np.prod(v.shape)) if getattr(v, "shape", None) else 1
                if v.dimensions and not getattr(v, "shape", None):
                    n = int(np.prod([int(d.start) for d in v.dimensions]))
                entry["vrs"].append(v.valueReference)
                entry["n"] += n
        self._instantiated = False
        # terminate is allowed only from step mode: after a successful exitInitializationMode
        # and before any call returned an error (strict FMI error states, docs/architecture.md)
        self._stepping = False
        self._in_ptr = self._out_ptr = None

    # ----------------------------------------------------------------- lifecycle
    def instantiate(self, start_time: float = 0.0) -> None:
        """Instantiate (and for FMI 2 set up the experiment)."""
        try:
            self.fmu.instantiate()
            self._instantiated = True
            if self.fmi_version == 2:
                self.fmu.setupExperiment(startTime=start_time)
        except Exception as exc:  # fmpy raises FMICallException or Exception
            raise FMUError(f"instantiating {self.path.name} failed: {exc}") from exc
        self._t0 = start_time

    def enter_initialization(self) -> None:
        """Enter initialization mode (FMI 3: at the start time given to :meth:`instantiate`)."""
        try:
            if self.fmi_version == 2:
                self.fmu.enterInitializationMode()
            else:
                self.fmu.enterInitializationMode(startTime=self._t0)
        except Exception as exc:
            raise FMUError(f"enterInitializationMode failed: {exc}") from exc

    def exit_initialization(self) -> None:
        """Exit initialization mode: the FMU checks its parameters and captures the grasp."""
        try:
            self.fmu.exitInitializationMode()
            self._stepping = True
        except Exception as exc:
            raise FMUError(f"exitInitializationMode failed (check the parameters; the FMU log says why): {exc}") from exc

    def _release(self) -> None:
        if self._key is not None:
            _release_unpacked(self._key)
            self._key = None

    def close(self) -> None:
        """Terminate (from step mode only) and free the instance; release the extracted files.

        The extracted files are shared by this process's instances of the same FMU file (the same
        content); the last few unused ones are kept for the next instance and removed at exit.
        """
        if self._instantiated:
            if self._stepping:
                try:
                    self.fmu.terminate()
                except Exception:
                    pass
            try:
                self.fmu.freeInstance()
            except Exception:
                pass
            self._instantiated = False
        self._release()

    # ----------------------------------------------------------------- variables
    def size(self, name: str) -> int:
        """Number of elements of the FMU variable ``name`` (base name, e.g. ``q``)."""
        if name not in self.vars:
            raise FMUError(f"{self.path.name} has no variable '{name}'")
        return self.vars[name]["n"]

    def set_values(self, name: str, values: Sequence[Any]) -> None:
        """Set one (scalar or array) variable with the friendly fmpy API (initialization only)."""
        e = self.vars.get(name)
        if e is None:
            raise FMUError(f"{self.path.name} has no variable '{name}'")
        vals = list(values)
        if len(vals) != e["n"]:
            raise FMUError(f"variable '{name}' has {e['n']} elements, got {len(vals)} values")
        t = e["type"]
        f = self.fmu
        try:
            if t in ("Real", "Float64"):
                (f.setReal if self.fmi_version == 2 else f.setFloat64)(e["vrs"], [float(x) for x in vals])
            elif t in ("Integer", "Int32"):
                (f.setInteger if self.fmi_version == 2 else f.setInt32)(e["vrs"], [int(x) for x in vals])
            elif t == "Enumeration":  # FMI 3 only (FMI 2 declares them Integer): Int64 API
                f.setInt64(e["vrs"], [int(x) for x in vals])
            elif t == "Boolean":
                f.setBoolean(e["vrs"], [bool(x) for x in vals])
            else:
                raise FMUError(f"variable '{name}' has unsupported type {t}")
        except FMUError:
            raise
        except Exception as exc:
            self._stepping = False
            raise FMUError(f"setting '{name}' = {vals} failed: {exc}") from exc

    def get_values(self, name: str) -> list:
        """Values of one (scalar or array) variable, in element order (the friendly fmpy API)."""
        e = self.vars.get(name)
        if e is None:
            raise FMUError(f"{self.path.name} has no variable '{name}'")
        t = e["type"]
        f = self.fmu
        if self.fmi_version == 2:
            g = {"Real": f.getReal, "Integer": f.getInteger, "Boolean": f.getBoolean}[t]
            return g(e["vrs"])
        g = {"Float64": f.getFloat64, "Int32": f.getInt32, "Enumeration": f.getInt64, "Boolean": f.getBoolean}[t]
        return g(e["vrs"], e["n"])

    # ----------------------------------------------------------------- fast exchange
    def _vr_array(self, names: Sequence[str], sizes: Sequence[int]):
        vrs: list[int] = []
        for name, n in zip(names, sizes):
            if self.size(name) != n:
                raise FMUError(f"FMU variable '{name}' has {self.size(name)} elements, the connection table expects {n}")
            vrs += self.vars[name]["vrs"]
        return (ctypes.c_uint * len(vrs))(*vrs), len(vrs)

    def bind(self, in_names: Sequence[str], in_sizes: Sequence[int], in_buf: np.ndarray,
             out_names: Sequence[str], out_sizes: Sequence[int], out_buf: np.ndarray) -> None:
        """Bind the packed real input/output buffers (float64, C-contiguous) to VR arrays."""
        for b in (in_buf, out_buf):
            if b.dtype != np.float64 or not b.flags.c_contiguous:
                raise FMUError("exchange buffers must be C-contiguous float64 arrays")
        self._in_vr, self._n_in_vr = self._vr_array(in_names, in_sizes)
        self._out_vr, self._n_out_vr = self._vr_array(out_names, out_sizes)
        self._in_buf, self._out_buf = in_buf, out_buf
        dp = ctypes.POINTER(ctypes.c_double)
        self._in_ptr = in_buf.ctypes.data_as(dp)
        self._out_ptr = out_buf.ctypes.data_as(dp)
        self._n_in, self._n_out = in_buf.size, out_buf.size
        # the FMU's own C functions (the ctypes objects fmpy loaded, argtypes set by fmpy), called
        # without fmpy's Python wrapper: pointers into the bound buffers, arguments prebuilt once
        f, dll = self.fmu, self.fmu.dll
        comp = f.component
        if self.fmi_version == 2:
            c_set, c_get, c_step = dll.fmi2SetReal, dll.fmi2GetReal, dll.fmi2DoStep
            self._set_args = (comp, self._in_vr, self._n_in_vr, self._in_ptr)
            self._get_args = (comp, self._out_vr, self._n_out_vr, self._out_ptr)
        else:
            c_set, c_get, c_step = dll.fmi3SetFloat64, dll.fmi3GetFloat64, dll.fmi3DoStep
            self._set_args = (comp, self._in_vr, self._n_in_vr, self._in_ptr, self._n_in)
            self._get_args = (comp, self._out_vr, self._n_out_vr, self._out_ptr, self._n_out)
        for fn in (c_set, c_get, c_step):
            if fn.restype is not ctypes.c_int:
                fn.restype = ctypes.c_int
        self._c_set, self._c_get, self._c_step, self._comp = c_set, c_get, c_step, comp
        if self.fmi_version == 3:
            from fmpy.fmi3 import fmi3Boolean, fmi3Float64
            self._ev, self._term, self._early = fmi3Boolean(), fmi3Boolean(), fmi3Boolean()
            self._last = fmi3Float64()
            self._refs = (ctypes.byref(self._ev), ctypes.byref(self._term), ctypes.byref(self._early),
                          ctypes.byref(self._last))
            self._no_set = fmi3Boolean(True)

    def raw_exchange(self) -> RawExchange:
        """The raw addresses of the bound exchange, for a compiled caller (:mod:`cosim.exchange`).

        The functions are those :meth:`set_inputs`, :meth:`do_step` and :meth:`get_outputs`
        call, the buffers those they pass, so a C caller does exactly what these methods do.  The
        addresses stay valid while this object is alive and bound (a later :meth:`bind` replaces
        them); the caller reports a failed call through :meth:`status_error` and
        :meth:`terminate_error`, which give the methods' own exceptions.

        Returns
        -------
        RawExchange
            Addresses of the component, the three C functions, the value-reference arrays, the
            bound input and output buffers and (FMI 3) the doStep flag buffers, with the counts.

        Raises
        ------
        FMUError
            If :meth:`bind` has not been called.
        """
        if self._in_ptr is None:
            raise FMUError("raw_exchange() needs bound exchange buffers: call bind() first")

        def addr(obj: Any) -> int:
            if obj is None or isinstance(obj, int):
                return obj or 0
            return ctypes.cast(obj, ctypes.c_void_p).value or 0

        flags = (0, 0, 0, 0)
        if self.fmi_version == 3:
            flags = tuple(ctypes.addressof(b) for b in (self._ev, self._term, self._early, self._last))
        return RawExchange(self.fmi_version, addr(self._comp),
                           addr(self._c_set), addr(self._c_step), addr(self._c_get),
                           ctypes.addressof(self._in_vr), self._n_in_vr, ctypes.addressof(self._out_vr),
                           self._n_out_vr, self._in_buf, self._out_buf, *flags)

    def status_error(self, call: str, status: int) -> FMUError:
        """The error of an FMI call ``fmi<version><call>`` that returned ``status`` (above Warning).

        The instance is then in the FMI Error state (no terminate at :meth:`close`).

        Parameters
        ----------
        call : str
            ``SetReal``, ``SetFloat64``, ``DoStep``, ``GetReal`` or ``GetFloat64``.
        status : int
            The FMI status the call returned.

        Returns
        -------
        FMUError
            The exception :meth:`set_inputs`, :meth:`do_step` and :meth:`get_outputs` raise.
        """
        names = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
        name = names[status] if 0 <= status < len(names) else str(status)
        self._stepping = False  # the instance is in the FMI Error state (or lenient: no terminate needed)
        return FMUError(f"fmi{self.fmi_version}{call} returned {name} (status {status}); the FMU log says why")

    @staticmethod
    def terminate_error(t: float) -> FMUError:
        """The error of an FMI 3 doStep at ``t`` that set ``terminateSimulation``.

        Parameters
        ----------
        t : float
            The communication point of the step.

        Returns
        -------
        FMUError
            The exception :meth:`do_step` raises.
        """
        return FMUError(f"the FMU asked to terminate the simulation at t = {t:.6g} s")

    @property
    def call_names(self) -> tuple[str, str, str]:
        """The exchange's FMI calls without the ``fmi<version>`` prefix: (set, doStep, get).

        ``("SetReal", "DoStep", "GetReal")`` for FMI 2, ``("SetFloat64", "DoStep", "GetFloat64")``
        for FMI 3, as :meth:`status_error` takes them.
        """
        return ("SetReal", "DoStep", "GetReal") if self.fmi_version == 2 else ("SetFloat64", "DoStep", "GetFloat64")

    def set_inputs(self) -> None:
        """Send the bound input buffer to the FMU (one C call; status above Warning raises FMUError)."""
        st = self._c_set(*self._set_args)
        if st > 1:
            raise self.status_error(self.call_names[0], st)

    def get_outputs(self) -> None:
        """Read the FMU outputs into the bound output buffer (one C call)."""
        st = self._c_get(*self._get_args)
        if st > 1:
            raise self.status_error(self.call_names[2], st)

    def do_step(self, t: float, h: float) -> None:
        """doStep(t, h); a status above Warning or an FMI 3 terminate request raises FMUError."""
        if self.fmi_version == 2:
            st = self._c_step(self._comp, t, h, 1)
        else:
            st = self._c_step(self._comp, t, h, self._no_set, *self._refs)
        if st > 1:
            raise self.status_error(self.call_names[1], st)
        if self.fmi_version == 3 and self._term.value:
            raise self.terminate_error(t)
