"""Test fixtures: small analytic systems with the plant / controller contracts, for testing the linear analysis.

:class:`ToyGraspPlant`
    Two "hands" (point masses on a line, joint coordinates ``q``, torques ``tau``) hold an
    object (mass ``mo``) through spring-dampers ``f_i = k d_i + k3 d_i^3 + c d_i'`` with the
    deflection ``d_i = q_i - p - r_i``; ``f_i`` is the force contact ``i`` applies on the object.
    Classical RK4 with a fixed internal step; the same contract as the Exudyn plant
    (:class:`cosim.protocols.Plant`).
:class:`ToyController`
    A sampled PD joint controller with an internal-force servo (P + I) on the squeeze
    ``f_int = f_1 - f_2``, with the :class:`cosim.analysis.controller_linearization.SampledController`
    interface and the FMU's timing (outputs from the inputs set before ``do_step``; the
    integral advanced by ``h`` afterwards).
:func:`toy_cosim`
    A fixed-step master in Gauss-Seidel or Jacobi order, the oracle for the discrete
    stability predictions.
"""
from __future__ import annotations

import copy
from typing import Any

import numpy as np

__all__ = ["ToyGraspPlant", "ToyController", "toy_cosim"]


class ToyGraspPlant:
    """Two point-mass hands and an object on a line, joined by nonlinear spring-dampers.

    Parameters
    ----------
    m
        Hand masses, kg (2).
    mo
        Object mass, kg.
    k, k3, c
        Contact stiffness N/m, cubic stiffness N/m^3, damping N s/m.
    r
        Rest offsets of the contacts, m (2): ``d_i = q_i - p - r_i``.
    q0, p0
        Initial hand and object positions, m.
    internal_step
        RK4 step, s.
    """

    def __init__(self, m=(1.0, 1.5), mo=2.0, k=2.0e3, k3=1.0e6, c=20.0, r=(-0.1, 0.1),
                 q0=(-0.101, 0.099), p0=0.0, internal_step=1e-4) -> None:
        self.m = np.asarray(m, dtype=float)
        self.mo, self.k, self.k3, self.c = float(mo), float(k), float(k3), float(c)
        self.r = np.asarray(r, dtype=float)
        self.internal_step = float(internal_step)
        self.time = 0.0
        self._q = np.asarray(q0, dtype=float).copy()
        self._qd = np.zeros(2)
        self._p = float(p0)
        self._pd = 0.0

    # -- model -----------------------------------------------------------------------
    def forces(self, q, qd, p, pd):
        d = q - p - self.r
        dd = qd - pd
        return self.k * d + self.k3 * d ** 3 + self.c * dd

    def rhs(self, y: np.ndarray, tau: np.ndarray) -> np.ndarray:
        q, qd, p, pd = y[0:2], y[2:4], y[4], y[5]
        f = self.forces(q, qd, p, pd)
        qdd = (tau - f) / self.m
        pdd = np.sum(f) / self.mo
        return np.concatenate([qd, qdd, [pd, pdd]])

    # -- contract --------------------------------------------------------------------
    def get_state(self) -> dict:
        return {"time": self.time, "q": self._q.copy(), "qd": self._qd.copy(), "p": self._p, "pd": self._pd}

    def set_state(self, s: dict) -> None:
        self.time = float(s["time"])
        self._q = np.array(s["q"], dtype=float)
        self._qd = np.array(s["qd"], dtype=float)
        self._p = float(s["p"])
        self._pd = float(s["pd"])

    def state_vector(self) -> np.ndarray:
        """``x = (q, qd, p, pd)``, the order of :meth:`get_state`."""
        return np.concatenate([self._q, self._qd, [self._p, self._pd]])

    def state_rate(self, x, tau) -> np.ndarray:
        """The continuous rate :meth:`rhs` (the state is not changed)."""
        return self.rhs(np.asarray(x, dtype=float), np.asarray(tau, dtype=float))

    def measure(self) -> dict:
        f = self.forces(self._q, self._qd, self._p, self._pd)
        return {"q": self._q.copy(), "qd": self._qd.copy(), "f": f,
                "object_position": np.array([self._p, 0.0, 0.0]), "object_R": np.eye(3),
                "contact_deflection": self._q - self._p - self.r}

    def step(self, tau, dt: float) -> None:
        tau = np.asarray(tau, dtype=float)
        y = np.concatenate([self._q, self._qd, [self._p, self._pd]])
        n = max(1, int(round(dt / self.internal_step)))
        h = dt / n
        for _ in range(n):
            k1 = self.rhs(y, tau)
            k2 = self.rhs(y + 0.5 * h * k1, tau)
            k3 = self.rhs(y + 0.5 * h * k2, tau)
            k4 = self.rhs(y + h * k3, tau)
            y = y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            if not np.all(np.isfinite(y)) or np.max(np.abs(y)) > 1e6:
                raise RuntimeError(f"toy plant diverged at t = {self.time:.6g} s")
        self._q, self._qd, self._p, self._pd = y[0:2].copy(), y[2:4].copy(), float(y[4]), float(y[5])
        self.time += dt

    # -- analytic linearization (test oracle) --------------------------------------------
    def analytic_abcd(self):
        """Continuous (A, B, C) at the current state for x = (q, qd, p, pd), y = (q, qd, f)."""
        d = self._q - self._p - self.r
        ke = self.k + 3 * self.k3 * d ** 2
        A = np.zeros((6, 6))
        A[0, 2] = A[1, 3] = A[4, 5] = 1.0
        for i in range(2):
            # f_i = ke_i (q_i - p) + c (qd_i - pd)
            A[2 + i, i] = -ke[i] / self.m[i]
            A[2 + i, 4] = ke[i] / self.m[i]
            A[2 + i, 2 + i] = -self.c / self.m[i]
            A[2 + i, 5] = self.c / self.m[i]
            A[5, i] += ke[i] / self.mo
            A[5, 4] -= ke[i] / self.mo
            A[5, 2 + i] += self.c / self.mo
            A[5, 5] -= self.c / self.mo
        B = np.zeros((6, 2))
        B[2, 0] = 1 / self.m[0]
        B[3, 1] = 1 / self.m[1]
        C = np.zeros((6, 6))
        C[0, 0] = C[1, 1] = C[2, 2] = C[3, 3] = 1.0
        for i in range(2):
            C[4 + i, i] = ke[i]
            C[4 + i, 4] = -ke[i]
            C[4 + i, 2 + i] = self.c
            C[4 + i, 5] = -self.c
        return A, B, C


class ToyController:
    """Sampled PD joint control plus a P+I squeeze servo, with the FMU's timing.

    ``tau_i = Kp (q_ref_i - q_i) - Kd qd_i + f_i + s_i (kP e + kI z)``, ``s = (+1, -1)``
    (more squeeze moves the hands toward each other), ``e = f_int_ref - f_int``,
    ``f_int = (f_1 - f_2) . u_12 = f_1 - f_2``; after computing ``tau``, ``z += h e``.
    """

    def __init__(self, Kp=400.0, Kd=40.0, kP=2.0, kI=20.0) -> None:
        self.Kp, self.Kd, self.kP, self.kI = float(Kp), float(Kd), float(kP), float(kI)
        self.inputs = {"q": 2, "qd": 2, "f": 2, "q_ref": 2, "f_int_ref": 1}
        self.outputs = {"tau": 2, "f_int": 1}
        self._u = {k: np.zeros(n) for k, n in self.inputs.items()}
        self._z = 0.0
        self._tau = np.zeros(2)
        self._fint = np.zeros(1)

    def set_input(self, name, values):
        self._u[name] = np.array(values, dtype=float).reshape(self.inputs[name])

    def get_input(self, name):
        return self._u[name].copy()

    def get_output(self, name):
        return {"tau": self._tau, "f_int": self._fint}[name].copy()

    def do_step(self, t, h):
        u = self._u
        f_int = u["f"][0] - u["f"][1]
        e = u["f_int_ref"][0] - f_int
        s = np.array([1.0, -1.0])
        self._tau = self.Kp * (u["q_ref"] - u["q"]) - self.Kd * u["qd"] + u["f"] + s * (self.kP * e + self.kI * self._z)
        self._fint = np.array([f_int])
        self._z += h * e

    def get_state(self) -> Any:
        return (self._z, self._tau.copy(), self._fint.copy(), copy.deepcopy(self._u))

    def set_state(self, token) -> None:
        self._z, tau, fint, u = token
        self._tau, self._fint, self._u = tau.copy(), fint.copy(), copy.deepcopy(u)


def toy_cosim(plant, ctrl, H: float, t_end: float, order: str = "gauss-seidel", refs=None, partial: bool = False):
    """Run a fixed-step co-simulation; returns (t, Y) with Y rows (q, qd, f) at the macro steps.

    The plant raises ``RuntimeError`` on divergence (a state entry beyond 1e6); with ``partial``
    the run stops there and returns the rows up to the last finite measurement instead.
    ``refs`` maps reference input names to constant values (set once).
    """
    if order not in ("gauss-seidel", "jacobi"):
        raise ValueError(f"order must be 'gauss-seidel' or 'jacobi', got {order!r}")
    for k, v in (refs or {}).items():
        ctrl.set_input(k, v)
    n = int(round(t_end / H))
    ts = np.arange(n + 1) * H
    Y = np.zeros((n + 1, 6))
    tau_prev = None
    for k in range(n + 1):
        m = plant.measure()
        Y[k] = np.concatenate([m["q"], m["qd"], m["f"]])
        if k == n:
            break
        for key in ("q", "qd", "f"):
            ctrl.set_input(key, m[key])
        ctrl.do_step(ts[k], H)
        tau = ctrl.get_output("tau")
        if order == "jacobi":
            tau_use = tau_prev if tau_prev is not None else tau
            tau_prev = tau
        else:
            tau_use = tau
        try:
            plant.step(tau_use, H)
        except RuntimeError:
            if not partial:
                raise
            return ts[:k + 1], Y[:k + 1]
    return ts, Y
