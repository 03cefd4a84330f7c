"""Numerical helpers of the linear analysis: the ``phi1`` matrix function and eigenvalue comparison.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla

__all__ = ['phi1', 'eig_rel_change']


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
