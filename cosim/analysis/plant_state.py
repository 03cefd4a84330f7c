"""The plant state as a float vector: :class:`StateCodec` (``get_state()`` <-> ``x``).
"""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

__all__ = ['StateCodec']


#: dict entries that are not part of the dynamic state (time keeping, held inputs, sizes).
_SKIP_KEYS = ("time", "t", "clock", "tau", "nq")

#: Indices of an Exudyn ``GetSystemState()`` list that are states of the ODE: ODE2
#: coordinates, their velocities, ODE1 coordinates (accelerations, algebraic and data
#: coordinates are carried through unchanged).
_EXUDYN_SYSTEM_STATE = (0, 1, 2)


class StateCodec:
    """Flatten a plant state (as returned by ``get_state``) to a float vector and back.

    Supported layouts: a 1-D array; a dict (or an object with ``__dict__``) of floats
    and arrays, in key order (entries ``time``, ``t``, ``clock``, ``tau``, ``nq``, integers and
    non-numeric entries are carried through unchanged); a tuple/list of arrays.  A dict
    entry ``system`` holding an Exudyn ``GetSystemState()`` list (the plant_exudyn
    layout) contributes its ODE2 coordinates, ODE2 velocities and ODE1 coordinates.

    Parameters
    ----------
    template
        A state as returned by the plant's ``get_state()``.
    """

    def __init__(self, template: Any) -> None:
        self.template = template
        self.kind, self.fields = self._layout(template)
        self.size = int(sum(n for _, _, n in self.fields))
        self.names: list[str] = []
        sysnames = {0: "ode2", 1: "ode2_t", 2: "ode1"}
        for key, shape, n in self.fields:
            base = "x" if key is None else (sysnames[key[1]] if isinstance(key, tuple) else str(key))
            self.names += [f"{base}[{i}]" for i in range(n)] if shape != () else [base]

    @staticmethod
    def _layout(s: Any) -> tuple[str, list[tuple[Any, tuple, int]]]:
        if isinstance(s, np.ndarray):
            if not np.issubdtype(s.dtype, np.number):
                raise TypeError("plant state array must be numeric")
            return "array", [(None, s.shape, int(s.size))]
        if isinstance(s, Mapping) or hasattr(s, "__dict__"):
            d = s if isinstance(s, Mapping) else vars(s)
            fields = []
            for k, v in d.items():
                if k in _SKIP_KEYS or isinstance(v, (bool, int, np.integer)):
                    continue
                if k == "system" and isinstance(v, (list, tuple)):
                    for i in _EXUDYN_SYSTEM_STATE:
                        if i < len(v) and np.size(v[i]) > 0:
                            fields.append(((k, i), np.shape(v[i]), int(np.size(v[i]))))
                    continue
                a = np.asarray(v) if isinstance(v, (float, np.floating, np.ndarray, list, tuple)) else None
                if a is not None and a.dtype != object and np.issubdtype(a.dtype, np.floating):
                    fields.append((k, a.shape, int(a.size)))
            return ("dict" if isinstance(s, Mapping) else "object"), fields
        if isinstance(s, (tuple, list)):
            return "sequence", [(i, np.asarray(v).shape, int(np.asarray(v).size)) for i, v in enumerate(s)]
        raise TypeError(
            f"cannot linearize a plant whose get_state() returns {type(s).__name__}: "
            "return an array or a dict of arrays")

    def to_vector(self, s: Any) -> np.ndarray:
        """State -> flat vector (copies)."""
        if self.kind == "array":
            return np.asarray(s, dtype=float).ravel().copy()
        if self.kind in ("dict", "object"):
            d = s if self.kind == "dict" else vars(s)
            parts = [np.asarray(d[k[0]][k[1]] if isinstance(k, tuple) else d[k], dtype=float).ravel()
                     for k, _, _ in self.fields]
        else:
            parts = [np.asarray(s[i], dtype=float).ravel() for i, _, _ in self.fields]
        return np.concatenate(parts) if parts else np.zeros(0)

    def from_vector(self, x: np.ndarray) -> Any:
        """Flat vector -> a new state object shaped like the template."""
        x = np.asarray(x, dtype=float)
        if x.size != self.size:
            raise ValueError(f"state vector has {x.size} entries, expected {self.size}")
        if self.kind == "array":
            return x.reshape(self.fields[0][1]).astype(self.template.dtype, copy=True)
        chunks, i = [], 0
        for _, shape, n in self.fields:
            chunks.append(x[i:i + n].reshape(shape) if shape != () else float(x[i]))
            i += n
        if self.kind == "sequence":
            out = list(self.template)
            for (k, _, _), c in zip(self.fields, chunks):
                out[k] = np.array(c) if np.ndim(c) else c
            return type(self.template)(out) if isinstance(self.template, tuple) else out
        import copy
        new = copy.deepcopy(self.template)
        d = new if self.kind == "dict" else vars(new)
        for (k, _, _), c in zip(self.fields, chunks):
            if isinstance(k, tuple):
                d[k[0]][k[1]] = np.array(c, dtype=float)
            else:
                d[k] = np.array(c) if np.ndim(c) else c
        return new
