"""The closed loops of the linearized plant and controller, and the largest stable macro step.

Given a :class:`~cosim.analysis.plant_linearization.PlantLinearization` ``(A, B, C)`` and a
:class:`~cosim.analysis.controller_linearization.ControllerLinearization` (static gain ``D`` on the feedback
inputs, optional servo integrals ``z' = Ez u``, ``tau = D u + Cz z``), connected along the
connection table (plant output ``q[i]`` -> controller input ``q[i]``, ...):

continuous loop
    ``A_cl = [[A + B D C, B Cz], [Ez C, 0]]`` (also built with :func:`control.interconnect`).
discrete loop at macro step ``H``
    the plant with a zero-order hold over ``H`` (``Phi = e^{AH}``, ``Gamma``), sampled
    at ``t_k``.  *Gauss-Seidel*: ``tau_k`` is computed from ``y_k`` and drives the plant over
    ``[t_k, t_k + H)``: ``x+ = Phi x + Gamma (D C x + Cz z)``, ``z+ = z + H Ez C x``.
    *Jacobi*: the plant uses the previous output, one more state ``w`` per torque:
    ``x+ = Phi x + Gamma w``, ``w+ = D C x + Cz z``.

The largest stable macro step comes from a sweep of ``H`` and bisection on the growth rate
of the discrete loop, ``sigma(H) = max Re(log z_i) / H`` (the spectral radius as a rate):
the sampled loop counts as stable while ``sigma(H) <= max(0, sigma_c) + sigma_tol``,
``sigma_c`` the largest real part of the continuous loop (so marginal modes at ``s = 0``,
e.g. free null-space directions, do not count as instability).

See ``docs/stability.md``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
import scipy.linalg as sla

import control as ct

from ..scenario import ORDERS
from .controller_linearization import ControllerLinearization
from .numerics import phi1
from .plant_linearization import PlantLinearization
from .signals import labels

__all__ = ['LoopModel', 'closed_loop_matrix', 'continuous_closed_loop', 'discrete_closed_loop', 'growth_rate', 'max_stable_macro_step']


@dataclass
class LoopModel:
    """Plant and controller linearizations connected by signal names.

    Attributes
    ----------
    plant, ctrl
        The two linearizations.
    Cfb
        Rows of the plant's ``C`` feeding the controller's feedback inputs, (nfb, n).
    fb
        Controller input indices of those feedback inputs.
    tau_rows
        Controller output index of each plant input (``tau[i]``).
    selection
        Six flags (vx, vy, vz, wx, wy, wz): the object coordinates of the primary task.
    contact_rows
        Rows of ``f`` per contact: 6 (hands), 3 (fingers), 1 (line models).
    """

    plant: PlantLinearization
    ctrl: ControllerLinearization
    Cfb: np.ndarray
    fb: np.ndarray
    tau_rows: np.ndarray
    selection: np.ndarray = field(default_factory=lambda: np.ones(6, bool))
    contact_rows: int = 6
    info: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def connect(cls, plant: PlantLinearization, ctrl: ControllerLinearization,
                selection: Sequence[bool] | None = None, commands: dict[str, str] | None = None,
                contact_rows: int = 6) -> "LoopModel":
        """Connect by name: every plant output label that is a controller input label is fed back.

        ``commands`` maps controller output base names to plant input base names
        (default ``{"tau": "tau"}``).
        """
        commands = commands or {"tau": "tau"}
        p_out = list(plant.sys.output_labels)
        c_in = list(ctrl.sys.input_labels)
        fb, rows = [], []
        for j, lab in enumerate(c_in):
            if lab in p_out:
                fb.append(j)
                rows.append(p_out.index(lab))
        if not fb:
            raise ValueError("no plant output matches a controller input: check the connection table")
        c_out = list(ctrl.sys.output_labels)
        inv = {v: k for k, v in commands.items()}
        tau_rows = []
        for lab in plant.sys.input_labels:
            base, idx = lab.split("[", 1)
            src = f"{inv.get(base, base)}[{idx}"
            if src not in c_out:
                raise ValueError(f"plant input {lab!r} has no controller output {src!r}")
            tau_rows.append(c_out.index(src))
        sel = np.ones(6, bool) if selection is None else np.asarray(selection, bool)
        return cls(plant, ctrl, plant.sys.C[rows, :], np.array(fb), np.array(tau_rows), sel, int(contact_rows))

    # shapes
    @property
    def n(self) -> int:
        """Number of plant states."""
        return self.plant.sys.nstates

    @property
    def nz(self) -> int:
        """Number of controller states (servo integrals)."""
        return self.ctrl.Cz.shape[1]

    @property
    def m(self) -> int:
        """Number of plant inputs (torques)."""
        return self.plant.sys.ninputs

    def gains(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(K, Cz, Ez)``: torque per plant state ``tau = K x + Cz z``, ``z' = Ez C x``."""
        D = self.ctrl.D[self.tau_rows][:, self.fb]
        K = D @ self.Cfb
        Cz = self.ctrl.Cz[self.tau_rows]
        Ez = self.ctrl.Ez[:, self.fb] @ self.Cfb
        return K, Cz, Ez


def closed_loop_matrix(loop: LoopModel, H: float | None = None, order: str = "gauss-seidel") -> np.ndarray:
    """State matrix of the continuous loop (``H=None``) or of the sampled loop at ``H``.

    States: plant ``x``, servo integrals ``z``, and for Jacobi the held torques ``w``.
    """
    A, B = loop.plant.sys.A, loop.plant.sys.B
    K, Cz, Ez = loop.gains()
    n, nz, m = loop.n, loop.nz, loop.m
    if H is None:
        return np.block([[A + B @ K, B @ Cz], [Ez, np.zeros((nz, nz))]])
    if order not in ORDERS:
        raise ValueError(f"order must be one of {ORDERS}, got {order!r}")
    if not H > 0:
        raise ValueError(f"macro step H must be positive, got {H}")
    Phi = sla.expm(A * H)
    Gam = H * phi1(A * H) @ B
    if order == "gauss-seidel":
        return np.block([[Phi + Gam @ K, Gam @ Cz], [H * Ez, np.eye(nz)]])
    return np.block([[Phi, np.zeros((n, nz)), Gam],
                     [H * Ez, np.eye(nz), np.zeros((nz, m))],
                     [K, Cz, np.zeros((m, m))]])


def continuous_closed_loop(loop: LoopModel, inputs: Sequence[str] | None = None,
                           outputs: Sequence[str] | None = None) -> ct.StateSpace:
    """The continuous closed loop with :func:`control.interconnect` (connection by name).

    ``inputs`` are controller inputs left open (default: every reference input),
    ``outputs`` any plant outputs / ``tau`` labels (default: all plant outputs).
    """
    P, C = loop.plant.sys, loop.ctrl.sys
    fb = set(C.input_labels[i] for i in loop.fb)
    if inputs is None:
        inputs = [lab for lab in C.input_labels if lab not in fb]
    if outputs is None:
        outputs = list(P.output_labels)
    return ct.interconnect([P, C], inplist=list(inputs), outlist=list(outputs), inputs=list(inputs),
                           outputs=list(outputs), name="closed_loop", check_unused=False)


def discrete_closed_loop(loop: LoopModel, H: float, order: str = "gauss-seidel",
                         inputs: Sequence[str] | None = None, outputs: Sequence[str] | None = None) -> ct.StateSpace:
    """The sampled closed loop at macro step ``H`` with :func:`control.interconnect`.

    The plant is discretised with ``control.sample_system(..., method='zoh')``; the
    controller is sampled as the FMU computes (``z_{k+1} = z_k + H e_k``); Jacobi adds a
    one-step delay on every torque.
    """
    if order not in ORDERS:
        raise ValueError(f"order must be one of {ORDERS}, got {order!r}")
    Pd = ct.sample_system(loop.plant.sys, H, method="zoh", name="plant_d")
    Cd = loop.ctrl.discrete(H, name="ctrl_d")
    fb = set(Cd.input_labels[i] for i in loop.fb)
    if inputs is None:
        inputs = [lab for lab in Cd.input_labels if lab not in fb]
    if outputs is None:
        outputs = list(Pd.output_labels)
    systems = [Pd]
    if order == "jacobi":
        m = loop.m
        tau_cmd = labels("tau_cmd", m)
        Cd = ct.ss(Cd.A, Cd.B, Cd.C, Cd.D, H, inputs=Cd.input_labels, outputs=tau_cmd,
                   states=Cd.state_labels, name="ctrl_d")
        delay = ct.ss(np.zeros((m, m)), np.eye(m), np.eye(m), np.zeros((m, m)), H, inputs=tau_cmd,
                      outputs=list(Pd.input_labels), states=labels("w", m), name="delay")
        systems.append(delay)
    systems.append(Cd)
    return ct.interconnect(systems, inplist=list(inputs), outlist=list(outputs), inputs=list(inputs),
                           outputs=list(outputs), name=f"closed_loop_{order}", check_unused=False)


def growth_rate(loop: LoopModel, H: float, order: str = "gauss-seidel") -> float:
    """``max Re(log z_i) / H`` over the eigenvalues ``z_i`` of the sampled loop, 1/s.

    ``inf`` when the sampled plant overflows (``e^{AH}`` not finite).
    """
    with np.errstate(all="ignore"):
        M = closed_loop_matrix(loop, H, order)
    if not np.all(np.isfinite(M)):
        return math.inf
    z = np.linalg.eigvals(M)
    r = np.max(np.abs(z))
    return math.log(max(r, 1e-300)) / H


def max_stable_macro_step(loop: LoopModel, order: str = "gauss-seidel", H_min: float = 1e-5,
                          H_max: float = 0.05, n_grid: int = 40, sigma_tol: float = 0.01,
                          rel_tol: float = 1e-3) -> dict[str, Any]:
    """Largest macro step for which the sampled loop is stable (sweep, then bisection).

    Parameters
    ----------
    loop
        The connected linearization.
    order
        ``gauss-seidel`` or ``jacobi``.
    H_min, H_max, n_grid
        Log-spaced sweep of ``H`` (s).
    sigma_tol
        Growth-rate tolerance (1/s) above the continuous loop's own largest real part.
    rel_tol
        Relative width of the bisection bracket.

    Returns
    -------
    dict
        ``max_stable_macro_step_s`` (None if unstable at ``H_min``; ``H_max`` if stable
        over the whole sweep), ``sweep_H_s``, ``sweep_spectral_radius``,
        ``sweep_growth_rate_1_s``, ``continuous_max_real_1_s``, ``criterion``.
    """
    sc = float(np.max(np.linalg.eigvals(closed_loop_matrix(loop)).real))
    limit = max(sc, 0.0) + sigma_tol
    Hs = np.geomspace(H_min, H_max, n_grid)
    g = np.array([growth_rate(loop, H, order) for H in Hs])
    bad = np.flatnonzero(g > limit)
    out: dict[str, Any] = {
        "order": order,
        "continuous_max_real_1_s": sc,
        "criterion": f"max Re(log z)/H <= max(0, max Re(s_continuous)) + {sigma_tol} 1/s",
        "sweep_H_s": Hs.tolist(),
        "sweep_growth_rate_1_s": g.tolist(),
        "sweep_spectral_radius": np.exp(np.minimum(g * Hs, 700.0)).tolist(),
    }
    if bad.size == 0:
        out["max_stable_macro_step_s"] = float(H_max)
        out["note"] = "stable over the whole sweep"
        return out
    i = int(bad[0])
    if i == 0:
        out["max_stable_macro_step_s"] = None
        out["note"] = f"unstable already at H_min = {H_min} s"
        return out
    lo, hi = Hs[i - 1], Hs[i]
    while hi - lo > rel_tol * lo:
        mid = math.sqrt(lo * hi)
        if growth_rate(loop, mid, order) > limit:
            hi = mid
        else:
            lo = mid
    out["max_stable_macro_step_s"] = float(lo)
    out["first_unstable_macro_step_s"] = float(hi)
    return out
