"""External wrench on the object as a function of time.

A disturbance is given either as a callable ``t -> (fx, fy, fz, tx, ty, tz)`` (world frame, force
at the object's centre of mass, torque about it) or as a piecewise-constant schedule: a sequence
of ``(t_start, wrench)`` pairs with increasing ``t_start``; the wrench is zero before the first
``t_start`` and each entry holds until the next one starts.

A callable may also say where it holds still: one with a method ``hold_until(t)`` (see
:class:`HeldDisturbance`) returning the end of the interval ``[t, end)`` over which it returns
bitwise the same wrench lets the plant evaluate it once per run of internal steps instead of at
every internal step.  A schedule has one built in; the master's scenario profiles have one
(:meth:`cosim.profiles.SignalProfile.hold_until`).
"""
from __future__ import annotations

import math
from typing import Callable, Protocol, Sequence, Union, runtime_checkable

import numpy as np

__all__ = ["DisturbanceSpec", "HeldDisturbance", "make_disturbance"]

DisturbanceSpec = Union[None, Callable[[float], Sequence[float]], Sequence[tuple[float, Sequence[float]]]]


@runtime_checkable
class HeldDisturbance(Protocol):
    """A disturbance ``t -> wrench (6,)`` that also says how long its value holds."""

    def __call__(self, t: float) -> np.ndarray:
        """The wrench at ``t``."""
        ...

    def hold_until(self, t: float) -> float:
        """End of ``[t, end)`` over which ``self(t')`` is bitwise ``self(t)``; ``t`` if none, ``inf`` for good."""
        ...


def make_disturbance(spec: DisturbanceSpec) -> Callable[[float], np.ndarray] | None:
    """Validate ``spec`` and return a function ``t -> wrench (6,)``, or ``None`` for no disturbance.

    Raises
    ------
    ValueError
        naming the option ``disturbance`` if the spec is malformed.
    """
    if spec is None:
        return None
    if callable(spec):
        w = np.asarray(spec(0.0), dtype=float)
        if w.shape != (6,):
            raise ValueError(f"option 'disturbance': the callable must return 6 values (force, torque), got shape {w.shape}")

        def f(t: float) -> np.ndarray:
            v = np.asarray(spec(t), dtype=float)
            # one dot product instead of an isfinite array; the exact test only if it is not finite
            if v.shape != (6,) or (not math.isfinite(v.dot(v)) and not np.all(np.isfinite(v))):
                raise ValueError(f"option 'disturbance': callable returned {v!r} at t={t}; need 6 finite values")
            return v

        if isinstance(spec, HeldDisturbance):
            f.hold_until = spec.hold_until  # type: ignore[attr-defined]
        return f
    try:
        entries = [(float(t), np.asarray(w, dtype=float)) for t, w in spec]
    except (TypeError, ValueError) as exc:
        raise ValueError("option 'disturbance': give a callable t -> 6-vector or a list of (t_start, 6-vector)") from exc
    if not entries:
        return None
    times = np.array([t for t, _ in entries])
    if np.any(np.diff(times) <= 0) or not np.all(np.isfinite(times)):
        raise ValueError("option 'disturbance': schedule start times must be finite and strictly increasing")
    for t, w in entries:
        if w.shape != (6,) or not np.all(np.isfinite(w)):
            raise ValueError(f"option 'disturbance': wrench at t={t} must be 6 finite values, got {w!r}")
    wrenches = np.array([w for _, w in entries])

    def pc(t: float) -> np.ndarray:
        i = int(np.searchsorted(times, t, side="right")) - 1
        return np.zeros(6) if i < 0 else wrenches[i].copy()

    def hold_until(t: float) -> float:
        i = int(np.searchsorted(times, t, side="right"))
        return float(times[i]) if i < times.size else math.inf

    pc.hold_until = hold_until  # type: ignore[attr-defined]
    return pc
