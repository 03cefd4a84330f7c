"""Step-size check of the explicit integrator from the linearized plant.

The plant is linearized at its initial state (``mbs.ComputeLinearizedSystem``: M, K, D) and the
eigenvalues of ``[[0, I], [-M^-1 K, -M^-1 D]]`` are computed.  The classical RK4 method is stable
for ``h * |lambda| <~ 2.78`` on the negative real axis and ``2.83`` on the imaginary axis; the plant
requires ``h * max|lambda| <= RK4_LIMIT`` (a margin of about 10 %) for a user-given step, and
the automatic step (``step_size=None``) keeps ``h * max|lambda| <= AUTO_HLAMBDA``: the eigenvalues
move with the pose (paper pose 3.7e3 1/s, end of the paper experiment 6.8e3 1/s, random poses up
to ~2.5e4 1/s), so the margin covers the motion away from ``q0``.
"""
from __future__ import annotations

import numpy as np

__all__ = ["RK4_LIMIT", "AUTO_HLAMBDA", "BASE_STEP", "max_eigenvalue"]

#: accepted ``h * max|lambda|`` for a user-given RK4 step
RK4_LIMIT = 2.5
#: target ``h * max|lambda|`` of the automatic step (margin ~2.8 for poses that stiffen the plant)
AUTO_HLAMBDA = 1.0
#: the automatic step is BASE_STEP / k, k = 1, 2, ... (so a 0.5 ms macro step holds whole steps)
BASE_STEP = 2.5e-4


def max_eigenvalue(mbs) -> float:
    """Largest eigenvalue magnitude of the plant linearized at the current state (1/s)."""
    M, K, D = mbs.ComputeLinearizedSystem(autoAssemble=False)
    M, K, D = np.asarray(M), np.asarray(K), np.asarray(D)
    n = M.shape[0]
    MiK = np.linalg.solve(M, K)
    MiD = np.linalg.solve(M, D)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-MiK, -MiD]])
    return float(np.max(np.abs(np.linalg.eigvals(A))))
