"""Time profiles for references and disturbances.

A profile fills selected elements of a signal vector (``q_ref``, ``y_ref``, ``F_ref``,
``f_int_ref``, ``object_wrench``) as a function of time.  Elements a profile does not
select keep the signal's *base* value (for ``q_ref`` and ``y_ref`` the start value
measured at initialization, zero for forces).

Kinds (the ``kind`` key of a profile table in a scenario file):

``constant``  ``value``                                    v(t) = value
``step``      ``time``, ``after`` [, ``before``]           before for t < time, after from then on
``ramp``      ``t0``, ``t1``, ``to`` [, ``from``]          linear from ``from`` at t0 to ``to`` at t1, held outside
``table``     ``t`` (increasing), ``values`` (one row per t) piecewise linear, held outside

``before`` / ``from`` default to the base value.  ``index`` (1-based element numbers, default:
all) selects the elements; values are given in ``unit`` (``"deg"`` multiplies by pi/180; any
other unit string is taken as SI).  Evaluation writes into a preallocated buffer, no lists
are built per step.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ["Profile", "KINDS", "parse_profile", "SignalProfile", "SignalSampler"]

#: Required and optional keys of each profile kind (besides ``kind``, ``index``, ``unit``).
KINDS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "constant": (("value",), ()),
    "step": (("time", "after"), ("before",)),
    "ramp": (("t0", "t1", "to"), ("from",)),
    "table": (("t", "values"), ()),
}
COMMON_KEYS = ("kind", "index", "unit", "description")


class ProfileError(ValueError):
    """A profile table is malformed; the message names the key."""


@dataclass
class Profile:
    """A parsed profile: piecewise-linear breakpoints over the selected elements.

    Every kind reduces to a table ``times`` (k,) and ``rows`` (k, m); ``None`` rows in
    ``before``/``from`` are resolved against the base value by :meth:`bind`.
    """

    kind: str
    index: np.ndarray  #: 0-based element indices into the signal vector
    times: np.ndarray
    rows: np.ndarray  #: (k, m); NaN entries mean "base value"
    step_at: float | None = None  #: for "step": the switching time (rows[0] before, rows[1] after)

    def __post_init__(self) -> None:
        self.spec = self.rows.copy()  # keeps the NaN placeholders, so bind() can be repeated
        self.bind(np.zeros(int(self.index.max()) + 1))

    def bind(self, base: np.ndarray) -> None:
        """Replace the "base value" placeholders with the signal's base (start) value."""
        b = base[self.index]
        mask = np.isnan(self.spec)
        self.rows = np.where(mask, np.broadcast_to(b, self.spec.shape), self.spec)

    def hold_until(self, t: float) -> float:
        """End of the interval ``[t, end)`` over which :meth:`evaluate_into` writes bitwise the same values.

        ``t`` itself when the profile changes right after ``t`` (inside a ramp or a table
        segment), ``inf`` once it holds for good.  Conservative: a segment with equal end values
        is not looked into.
        """
        if self.step_at is not None:
            return self.step_at if t < self.step_at else math.inf
        ts = self.times
        if t >= ts[-1]:
            return math.inf
        if t < ts[0]:
            return float(ts[0])
        return t

    def evaluate_into(self, t: float, out: np.ndarray) -> None:
        """Write the profile's value at time ``t`` into ``out[index]``."""
        if self.step_at is not None:
            out[self.index] = self.rows[0] if t < self.step_at else self.rows[1]
            return
        ts = self.times
        if t <= ts[0]:
            out[self.index] = self.rows[0]
        elif t >= ts[-1]:
            out[self.index] = self.rows[-1]
        else:
            k = int(np.searchsorted(ts, t, side="right")) - 1
            w = (t - ts[k]) / (ts[k + 1] - ts[k])
            out[self.index] = self.rows[k] + w * (self.rows[k + 1] - self.rows[k])


def _vector(value: Any, m: int, key: str, where: str, scale: float, allow_none: bool = False) -> np.ndarray:
    if value is None and allow_none:
        return np.full(m, np.nan)
    if isinstance(value, bool) or not isinstance(value, (int, float, list)):
        raise ProfileError(f"{where}: '{key}' must be a number or a list of {m} numbers, got {value!r}")
    if isinstance(value, (int, float)):
        v = np.full(m, float(value))
    else:
        if len(value) != m or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value):
            raise ProfileError(f"{where}: '{key}' must be a list of {m} numbers (one per selected element), got {value!r}")
        v = np.array(value, dtype=float)
    if not np.all(np.isfinite(v)):
        raise ProfileError(f"{where}: '{key}' has non-finite values")
    return v * scale


def _time(value: Any, key: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
        raise ProfileError(f"{where}: '{key}' must be a time >= 0 in s, got {value!r}")
    return float(value)


def parse_profile(table: Mapping[str, Any], size: int, where: str) -> Profile:
    """Parse one profile table for a signal of ``size`` elements.

    Parameters
    ----------
    table
        The TOML table (``kind``, ``index``, ``unit`` and the kind's keys).
    size
        Number of elements of the signal.
    where
        Location for error messages, e.g. ``"paper.toml: references.q_ref"``.

    Raises
    ------
    ProfileError
        Naming the offending key and ``where``.
    """
    if not isinstance(table, Mapping):
        raise ProfileError(f"{where}: must be a table with a 'kind' key")
    kind = table.get("kind")
    if kind not in KINDS:
        raise ProfileError(f"{where}: 'kind' must be one of {', '.join(KINDS)}, got {kind!r}")
    required, optional = KINDS[kind]
    allowed = set(required) | set(optional) | set(COMMON_KEYS)
    for key in table:
        if key not in allowed:
            raise ProfileError(f"{where}: unknown key '{key}' for kind '{kind}' (allowed: {', '.join(sorted(allowed))})")
    for key in required:
        if key not in table:
            raise ProfileError(f"{where}: kind '{kind}' needs key '{key}'")
    idx = table.get("index")
    if idx is None:
        index = np.arange(size)
    else:
        if isinstance(idx, int) and not isinstance(idx, bool):
            idx = [idx]
        if not isinstance(idx, list) or not idx or not all(isinstance(i, int) and not isinstance(i, bool) for i in idx):
            raise ProfileError(f"{where}: 'index' must be a list of 1-based element numbers, got {idx!r}")
        if any(i < 1 or i > size for i in idx) or len(set(idx)) != len(idx):
            raise ProfileError(f"{where}: 'index' entries must be distinct and within 1..{size}, got {idx!r}")
        index = np.array(idx, dtype=int) - 1
    unit = table.get("unit", "")
    if not isinstance(unit, str):
        raise ProfileError(f"{where}: 'unit' must be a string, got {unit!r}")
    scale = math.pi / 180.0 if unit == "deg" else 1.0
    m = len(index)
    if kind == "constant":
        v = _vector(table["value"], m, "value", where, scale)
        return Profile(kind, index, np.array([0.0]), v[None, :])
    if kind == "step":
        ts = _time(table["time"], "time", where)
        before = _vector(table.get("before"), m, "before", where, scale, allow_none=True)
        after = _vector(table["after"], m, "after", where, scale)
        return Profile(kind, index, np.array([ts, ts]), np.vstack([before, after]), step_at=ts)
    if kind == "ramp":
        t0, t1 = _time(table["t0"], "t0", where), _time(table["t1"], "t1", where)
        if t1 <= t0:
            raise ProfileError(f"{where}: 't1' must be greater than 't0' (got t0={t0}, t1={t1})")
        a = _vector(table.get("from"), m, "from", where, scale, allow_none=True)
        b = _vector(table["to"], m, "to", where, scale)
        return Profile(kind, index, np.array([t0, t1]), np.vstack([a, b]))
    # table
    t = table["t"]
    if not isinstance(t, list) or len(t) < 1:
        raise ProfileError(f"{where}: 't' must be a non-empty list of times")
    times = np.array([_time(x, "t", where) for x in t])
    if np.any(np.diff(times) <= 0):
        raise ProfileError(f"{where}: 't' must be strictly increasing, got {t!r}")
    vals = table["values"]
    if not isinstance(vals, list) or len(vals) != len(times):
        raise ProfileError(f"{where}: 'values' must have one row per entry of 't' ({len(times)} rows)")
    rows = np.vstack([_vector(r, m, "values", where, scale) for r in vals])
    return Profile(kind, index, times, rows)


class SignalProfile:
    """A signal vector with a base value and profiles writing into a preallocated buffer."""

    def __init__(self, name: str, size: int, profiles: Sequence[Profile] = ()) -> None:
        self.name = name
        self.size = size
        self.profiles = list(profiles)
        self.base = np.zeros(size)
        self.value = np.zeros(size)

    def bind(self, base: np.ndarray) -> None:
        """Set the base value (e.g. the start pose) and resolve placeholders."""
        self.base[:] = base
        for p in self.profiles:
            p.bind(self.base)

    @property
    def constant(self) -> bool:
        """True when the signal never changes (lets the master skip re-evaluation)."""
        return all(p.kind == "constant" for p in self.profiles)

    def hold_until(self, t: float) -> float:
        """End of the interval ``[t, end)`` over which :meth:`evaluate` gives bitwise the same value.

        The earliest :meth:`Profile.hold_until` of the profiles (``inf`` without any); the plant
        uses it to evaluate a disturbance once per run of internal steps
        (:class:`plant_exudyn.disturbance.HeldDisturbance`).
        """
        end = math.inf
        for p in self.profiles:
            e = p.hold_until(t)
            if e < end:
                end = e
        return end

    def evaluate(self, t: float) -> np.ndarray:
        """Value at ``t`` (the internal buffer ``self.value``, overwritten on each call)."""
        self.value[:] = self.base
        for p in self.profiles:
            p.evaluate_into(t, self.value)
        return self.value

    def sampler(self) -> "SignalSampler":
        """This signal as a function of time returning copies, with :meth:`hold_until` (the plant's disturbance)."""
        return SignalSampler(self)


class SignalSampler:
    """``t -> copy of signal.evaluate(t)``, with the signal's ``hold_until``.

    It is a :class:`plant_exudyn.disturbance.HeldDisturbance`: the plant evaluates it once per run
    of internal steps over which it holds.
    """

    __slots__ = ("signal",)

    def __init__(self, signal: SignalProfile) -> None:
        self.signal = signal

    def __call__(self, t: float) -> np.ndarray:
        """A copy of the signal's value at ``t``."""
        return self.signal.evaluate(t).copy()

    def hold_until(self, t: float) -> float:
        """See :meth:`SignalProfile.hold_until`."""
        return self.signal.hold_until(t)
