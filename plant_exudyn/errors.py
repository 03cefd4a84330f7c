"""Exception raised by the plant when the simulation cannot continue."""
from __future__ import annotations

__all__ = ["PlantError"]


class PlantError(RuntimeError):
    """Solver failure or divergence of the plant; the message names the time and the cause."""

    def __init__(self, time: float, cause: str) -> None:
        self.time = float(time)
        self.cause = cause
        super().__init__(f"plant failed at t = {self.time:.6g} s: {cause}")
