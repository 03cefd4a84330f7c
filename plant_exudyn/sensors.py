"""Sensor model for the plant measurements q, qd and f: bias, seeded noise, first-order low-pass.

For a channel ``y`` (true value ``x``): ``y_raw = x + bias + std * n``, ``n`` standard normal from a
seeded ``numpy.random.Generator``; then, if a time constant ``T > 0`` is set, the filter
``y_k = y_{k-1} + a (y_raw - y_{k-1})`` with ``a = 1 - exp(-dt / T)`` is updated once per macro
step (``dt`` the macro step); the filter starts at the first raw sample.  Noise is drawn once per
macro step, so ``measure()`` called twice in a row returns the same value.

Sensor dropouts (the plant option ``faults``, kind ``sensor_dropout``): during
``[time, time + duration)`` the measured wrench ``f`` is NaN (every row, every contact); the
true state and the other channels are unaffected.  What a controller sees then is the master's
decision (``docs/scenarios.md``).
"""
from __future__ import annotations

import copy
from typing import Mapping

import numpy as np

__all__ = ["CHANNELS", "SensorModel"]

CHANNELS = ("q", "qd", "f")


def _vec(name: str, key: str, val, n: int) -> np.ndarray:
    v = np.broadcast_to(np.asarray(val, dtype=float), (n,)).copy() if np.ndim(val) == 0 else np.asarray(val, dtype=float)
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise ValueError(f"option {name!r}[{key!r}]: need a finite scalar or {n} values, got {val!r}")
    return v


class SensorModel:
    """Noise, bias and low-pass filter on the measured channels."""

    def __init__(self, sizes: Mapping[str, int], noise: Mapping | None, bias: Mapping | None,
                 filter_time_constant: Mapping | None, seed, dropouts=()) -> None:
        self.sizes = dict(sizes)
        #: ``[(t_start, t_stop), ...]`` windows in which the measured ``f`` is NaN (see :meth:`drop`)
        self.dropouts = [(float(a), float(b)) for a, b in dropouts]
        self.std, self.bias, self.T = {}, {}, {}
        for opt, src, dst in (("noise", noise, self.std), ("bias", bias, self.bias),
                              ("filter_time_constant", filter_time_constant, self.T)):
            if src is None:
                continue
            if not isinstance(src, Mapping):
                raise ValueError(f"option {opt!r}: give a dict with keys among {CHANNELS}, e.g. {{'f': 0.1}}")
            for k, v in src.items():
                if k not in CHANNELS:
                    raise ValueError(f"option {opt!r}: unknown channel {k!r}; use one of {CHANNELS}")
                vv = _vec(opt, k, v, self.sizes[k])
                if opt != "bias" and np.any(vv < 0):
                    raise ValueError(f"option {opt!r}[{k!r}] must be >= 0, got {v!r}")
                dst[k] = vv
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        self.active = bool(self.std or self.bias or self.T)
        self.state: dict[str, np.ndarray] = {}

    def update(self, true: Mapping[str, np.ndarray], dt: float) -> None:
        """Draw new noise and advance the filters with the true values at the end of a macro step."""
        for k in CHANNELS:
            if k not in self.std and k not in self.bias and k not in self.T:
                continue
            y = np.array(true[k], dtype=float)
            if k in self.bias:
                y += self.bias[k]
            if k in self.std:
                y += self.std[k] * self.rng.standard_normal(y.shape)
            if k in self.T and k in self.state and dt > 0:
                T = self.T[k]
                a = np.where(T > 0, -np.expm1(-dt / np.where(T > 0, T, 1.0)), 1.0)
                y = self.state[k] + a * (y - self.state[k])
            self.state[k] = y

    def apply(self, true: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Measured channels (copies): the sensor state where active, else the true values."""
        if self.active and not self.state:
            self.update(true, 0.0)
        out = {}
        for k in CHANNELS:
            out[k] = self.state[k].copy() if k in self.state else np.array(true[k], dtype=float)
        return out

    def drop(self, meas: dict[str, np.ndarray], t: float) -> int | None:
        """Blank ``meas["f"]`` (to NaN, in place where it is a float array) if ``t`` lies in a dropout window.

        A window ``(a, b)`` covers ``a <= t < b`` with a 1e-9 s tolerance on both ends, so
        the macro-step times ``t_k = k H`` inside it are covered exactly once whatever the
        rounding (a 10 ms dropout at H = 0.5 ms blanks 20 samples).

        Returns
        -------
        int or None
            the index of the window that blanked ``f``, or None.
        """
        for i, (a, b) in enumerate(self.dropouts):
            if a - 1e-9 <= t < b - 1e-9:
                f = meas["f"]
                if isinstance(f, np.ndarray) and f.dtype == float and f.flags.writeable:
                    f.fill(np.nan)  # in place: the plant's per-step buffer stays the same array
                else:
                    meas["f"] = np.full(np.shape(f), np.nan)
                return i
        return None

    def get_state(self) -> dict:
        """The noise generator and filter states (a copy), for an exact continuation."""
        return {"rng": copy.deepcopy(self.rng.bit_generator.state), "state": {k: v.copy() for k, v in self.state.items()}}

    def set_state(self, s: Mapping) -> None:
        """Restore a state returned by :meth:`get_state`."""
        self.rng.bit_generator.state = copy.deepcopy(s["rng"])
        self.state = {k: np.array(v, dtype=float) for k, v in s["state"].items()}
