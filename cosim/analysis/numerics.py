"""Numerical helpers of the linear analysis: central differences, the ``phi1`` matrix function and
eigenvalue comparison.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from typing import Callable, Sequence

__all__ = ["central_differences", "phi1", "eig_rel_change"]


def central_differences(f: Callable[[np.ndarray], Sequence[np.ndarray]], x0: np.ndarray,
                        eps: np.ndarray) -> list[np.ndarray]:
    """Jacobians of a vector function by central differences, one component of ``x0`` at a time.

    Parameters
    ----------
    f
        ``f(x) -> (y_1, y_2, ...)``: one or more 1-D arrays, all differentiated from the same
        evaluations (``f(x0 + e_i eps_i)`` then ``f(x0 - e_i eps_i)`` for ``i = 0, 1, ...``).
    x0
        The point, 1-D.
    eps
        Step per component (same size as ``x0``).

    Returns
    -------
    list of ndarray
        ``J_k[:, i] = (y_k(x0 + e_i eps_i) - y_k(x0 - e_i eps_i)) / (2 eps_i)``; with an empty
        ``x0`` the list is empty.
    """
    x0 = np.asarray(x0, dtype=float)
    J: list[np.ndarray] = []
    for i in range(x0.size):
        dx = np.zeros(x0.size)
        dx[i] = eps[i]
        yp, ym = f(x0 + dx), f(x0 - dx)
        if not J:
            J = [np.zeros((np.size(a), x0.size)) for a in yp]
        for Jk, a, b in zip(J, yp, ym):
            Jk[:, i] = (np.asarray(a, dtype=float).ravel() - np.asarray(b, dtype=float).ravel()) / (2 * eps[i])
    return J


def phi1(M: np.ndarray) -> np.ndarray:
    """``phi1(M) = sum_k M^k / (k+1)! = M^-1 (e^M - I)``, computed without inverting ``M``."""
    n = M.shape[0]
    big = np.zeros((2 * n, 2 * n))
    big[:n, :n] = M
    big[:n, n:] = np.eye(n)
    return sla.expm(big)[:n, n:]


def eig_rel_change(e1: np.ndarray, e2: np.ndarray) -> float:
    """Largest distance from each eigenvalue of e1 to its nearest in e2, relative for |lam| > 1 s^-1."""
    e2 = np.asarray(e2)
    worst = 0.0
    for lam in e1:
        d = np.min(np.abs(e2 - lam))
        worst = max(worst, d / max(abs(lam), 1.0))
    return float(worst)
