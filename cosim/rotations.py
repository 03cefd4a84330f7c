"""Small rotation helpers for the master's outputs (xyz Euler angles, rotation angles)."""
from __future__ import annotations

import numpy as np

__all__ = ["euler_xyz", "rotation_angle"]


def euler_xyz(R: np.ndarray) -> np.ndarray:
    """xyz Euler angles (a, b, c) with ``R = Rx(a) @ Ry(b) @ Rz(c)`` (the paper's convention), rad."""
    b = np.arcsin(np.clip(R[0, 2], -1.0, 1.0))
    a = np.arctan2(-R[1, 2], R[2, 2])
    c = np.arctan2(-R[0, 1], R[0, 0])
    return np.array([a, b, c])


def rotation_angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Angle (rad) of the relative rotation ``Ra Rb^T``, in [0, pi]."""
    c = (np.trace(Ra @ Rb.T) - 1.0) * 0.5
    return float(np.arccos(min(1.0, max(-1.0, c))))
