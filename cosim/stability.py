"""Closed-loop stability of the co-simulation from the linearized plant and controller.

Given a :class:`~cosim.linearize.PlantLinearization` ``(A, B, C)`` and a
:class:`~cosim.linearize.ControllerLinearization` (static gain ``D`` on the feedback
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

Modes are labelled from their eigenvectors, by the amplitudes they give the plant's
measurements (all in metres: rotations times a length scale): the selected object
coordinates, the free object coordinates, the contact deflections and the joints.
See ``docs/stability.md``.
"""
from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import scipy.linalg as sla

import control as ct

from .linearize import ControllerLinearization, PlantLinearization, labels, phi1

__all__ = [
    "LoopModel",
    "ORDERS",
    "continuous_closed_loop",
    "discrete_closed_loop",
    "closed_loop_matrix",
    "growth_rate",
    "max_stable_macro_step",
    "modes",
    "label_mode",
    "sensitivity_groups",
    "damping_sweep",
    "write_results",
    "plot_pole_map",
    "plot_damping_vs_H",
]

ORDERS = ("gauss-seidel", "jacobi")

#: Length scales (m) that turn rotations into displacements when comparing amplitudes.
L_OBJECT, L_CONTACT, L_JOINT = 0.2, 0.1, 0.4


# --------------------------------------------------------------------------------------
# the loop
# --------------------------------------------------------------------------------------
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
        return self.plant.sys.nstates

    @property
    def nz(self) -> int:
        return self.ctrl.Cz.shape[1]

    @property
    def m(self) -> int:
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


# --------------------------------------------------------------------------------------
# growth rate and the largest stable macro step
# --------------------------------------------------------------------------------------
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


# --------------------------------------------------------------------------------------
# modes
# --------------------------------------------------------------------------------------
def _amp(v: np.ndarray) -> float:
    return float(np.linalg.norm(np.abs(v)))


def label_mode(loop: LoopModel, vx: np.ndarray, vrest: np.ndarray, marginal: bool) -> tuple[str, dict[str, float]]:
    """Label one mode from its eigenvector (plant part ``vx``, other states ``vrest``).

    Amplitudes (m): ``object_selected`` / ``object_free`` (object position, rotation times
    0.2 m, split by the task selection), ``contacts`` (deflections, rotations times 0.1 m),
    ``joints`` (joint motion times 0.4 m); ``squeeze`` is the fraction of the contact force
    change that is interaction force (0..1).  With ``loop.info["energy"]`` (arm mass matrix
    ``M``, ``object_mass``, ``object_inertia`` (world), contact stiffnesses ``k``, ``k_rot``)
    also the shares of the modal peak energy: arms and object kinetic, contact springs.

    Rules, in order (a fallback for :func:`sensitivity_groups`, which is more reliable):
    contact amplitude above 0.2 of the largest other amplitude -> ``squeeze`` if the
    interaction force share exceeds 0.7, else ``contacts``; selected object coordinates move
    more than 0.1 of the joint amplitude -> ``object impedance``; free object coordinates
    do -> ``null-space joints (free object DOF)``; else ``null-space joints``.
    """
    P = loop.plant
    C = P.sys.C
    g = P.output_groups
    px = _amp(vx)
    pr = _amp(vrest)
    if px < 1e-6 * max(pr, 1e-300):
        name = "squeeze integral" if loop.nz and pr > 0 else "coupling delay"
        return name + (" (marginal)" if marginal else ""), {}
    y = C @ vx
    amp: dict[str, float] = {}
    if "q" in g:
        amp["joints"] = L_JOINT * _amp(y[g["q"]])
    sel = loop.selection
    obj = np.zeros(6, complex)
    have_obj = False
    if "object_position" in g:
        obj[:3] = y[g["object_position"]]
        have_obj = True
    if "object_rotation" in g:
        obj[3:] = L_OBJECT * y[g["object_rotation"]]
        have_obj = True
    if have_obj:
        amp["object_selected"] = _amp(obj[sel])
        amp["object_free"] = _amp(obj[~sel])
    if "contact_deflection" in g:
        d = y[g["contact_deflection"]].copy()
        if loop.contact_rows == 6:
            for c in range(len(d) // 6):
                d[6 * c + 3:6 * c + 6] *= L_CONTACT
        amp["contacts"] = _amp(d)
    # squeeze: interaction-force share of the translational contact-force change
    if "f" in g and "f_int" in loop.ctrl.extra:
        f = y[g["f"]]
        rows = loop.contact_rows
        ftr = np.concatenate([f[i:i + min(rows, 3)] for i in range(0, len(f), rows)])
        Xf = loop.ctrl.extra["f_int"][:, loop.fb] @ loop.Cfb
        fint = Xf @ vx
        amp["squeeze"] = min(1.0, _amp(fint) / (math.sqrt(2.0) * max(_amp(ftr), 1e-300)))
    en = loop.info.get("energy")
    if en is not None and "qd" in g:
        # peak modal energies: arm and object kinetic energy, contact spring energy
        qd = y[g["qd"]]
        T_arm = 0.5 * float(np.real(np.conj(qd) @ en["M"] @ qd))
        T_obj = 0.0
        if "object_velocity" in g:
            T_obj += 0.5 * en["object_mass"] * float(np.real(np.vdot(y[g["object_velocity"]], y[g["object_velocity"]])))
        if "object_omega" in g:
            w = y[g["object_omega"]]
            T_obj += 0.5 * float(np.real(np.conj(w) @ en["object_inertia"] @ w))
        V = 0.0
        if "contact_deflection" in g:
            d = y[g["contact_deflection"]]
            r = loop.contact_rows
            for c in range(len(d) // r):
                V += 0.5 * en["k"] * float(np.real(np.vdot(d[r * c:r * c + 3], d[r * c:r * c + 3])))
                if r == 6:
                    V += 0.5 * en["k_rot"] * float(np.real(np.vdot(d[r * c + 3:r * c + 6], d[r * c + 3:r * c + 6])))
        E = T_arm + T_obj + V
        amp["energy_arms"], amp["energy_object"], amp["energy_contacts"] = (T_arm / E, T_obj / E, V / E) if E > 0 else (0, 0, 0)
    big = max(amp.get("joints", 0.0), amp.get("object_selected", 0.0), amp.get("object_free", 0.0))
    if amp.get("contacts", 0.0) > 0.2 * big:
        name = "squeeze" if amp.get("squeeze", 0.0) > 0.7 else "contacts"
    elif amp.get("object_selected", 0.0) > 0.1 * amp.get("joints", 0.0):
        name = "object impedance"
    elif amp.get("object_free", 0.0) > 0.1 * amp.get("joints", 0.0):
        name = "null-space joints (free object DOF)"
    else:
        name = "null-space joints"
    return name + (" (marginal)" if marginal else ""), amp


def sensitivity_groups(loop: LoopModel, perturbed: dict[str, LoopModel], rel: float,
                       threshold: float = 0.05) -> None:
    """Label the continuous modes by the parameter group their eigenvalue is most sensitive to.

    ``perturbed`` maps a group name (``object impedance``, ``null-space joints``, ``squeeze``,
    ``contacts``) to the loop linearized with that group's parameters scaled by ``1 + rel``.
    Eigenvalues are matched by a minimum-cost assignment; the sensitivity of mode ``i`` to a
    group is ``|lambda_i' - lambda_i| / (rel max(|lambda_i|, 1))``.  Modes whose largest
    sensitivity is below ``threshold`` keep the geometric label.  Stores the result in
    ``loop.info["groups"]``; :func:`modes` then uses it.
    """
    from scipy.optimize import linear_sum_assignment

    w0, V0 = np.linalg.eig(closed_loop_matrix(loop))
    names = list(perturbed)
    S = np.zeros((w0.size, len(names)))
    for j, name in enumerate(names):
        w1 = np.linalg.eigvals(closed_loop_matrix(perturbed[name]))
        if w1.size != w0.size:
            raise ValueError(f"perturbed loop {name!r} has {w1.size} modes, expected {w0.size}")
        cost = np.abs(w0[:, None] - w1[None, :])
        r, c = linear_sum_assignment(cost)
        S[r, j] = cost[r, c] / (rel * np.maximum(np.abs(w0[r]), 1.0))
    labels_ = [names[int(np.argmax(S[i]))] if S[i].max() >= threshold else None for i in range(w0.size)]
    loop.info["groups"] = {"w": w0, "V": V0, "names": names, "sensitivity": S, "labels": labels_}


def _group_of(loop: LoopModel, lam: complex, v: np.ndarray, H: float | None) -> tuple[str | None, dict]:
    g = loop.info.get("groups")
    if g is None:
        return None, {}
    n = loop.n
    if H is None:
        i = int(np.argmin(np.abs(g["w"] - lam)))
    else:  # sampled loop: the continuous mode with the most similar plant-state shape
        Vc = g["V"][:n]
        num = np.abs(Vc.conj().T @ v[:n])
        den = np.linalg.norm(Vc, axis=0) * max(np.linalg.norm(v[:n]), 1e-300)
        i = int(np.argmax(num / den))
    return g["labels"][i], {f"sensitivity_{k}": float(x) for k, x in zip(g["names"], g["sensitivity"][i])}


def modes(loop: LoopModel, H: float | None = None, order: str = "gauss-seidel",
          marginal_tol: float = 1e-3) -> list[dict[str, Any]]:
    """Eigenvalues of the continuous (``H=None``) or sampled loop with damping, frequency and label.

    Each entry: ``pole`` ([re, im], s-plane for continuous, z-plane for discrete),
    ``s`` (the continuous equivalent ``log(z)/H`` for discrete), ``wn_rad_s``,
    ``damping_ratio``, ``label``, ``amplitudes`` (and the parameter sensitivities).  The
    label is the parameter group of :func:`sensitivity_groups` when that ran and identified
    one, else the geometric label of :func:`label_mode`.  Sorted by real part of ``s``,
    descending.
    """
    M = closed_loop_matrix(loop, H, order)
    w, V = np.linalg.eig(M)
    n = loop.n
    out = []
    for i in range(w.size):
        lam = complex(w[i])
        s = lam if H is None else complex(np.log(lam)) / H if lam != 0 else complex(-np.inf)
        wn = abs(s)
        zeta = (-s.real / wn) if wn > marginal_tol else None
        label, amp = label_mode(loop, V[:n, i], V[n:, i], wn <= marginal_tol)
        grp, sens = _group_of(loop, lam, V[:, i], H)
        if grp is not None:
            label = grp + (" (marginal)" if wn <= marginal_tol else "")
        amp.update(sens)
        e = {"pole": [lam.real, lam.imag], "s": [s.real, s.imag], "wn_rad_s": wn,
             "damping_ratio": zeta, "label": label, "amplitudes": amp}
        out.append(e)
    out.sort(key=lambda e: (-e["s"][0], e["s"][1]))
    return out


def _clean(o: Any) -> Any:
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, (np.floating, float)):
        f = float(o)
        return f if math.isfinite(f) else None
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.ndarray):
        return _clean(o.tolist())
    return o


def damping_sweep(loop: LoopModel, Hs: Sequence[float], order: str = "gauss-seidel",
                  slow: float = 2.0) -> dict[str, list]:
    """Smallest damping ratio per mode label at each ``H`` (continuous equivalents ``log(z)/H``).

    Left out: modes slower than ``slow`` (rad/s; the null-space drifts, whose eigenvalues are
    ill-conditioned clusters near 0 and do not depend on H) and modes already unstable in the
    continuous loop: the sweep shows what the macro step does to the others.
    """
    sc = np.linalg.eigvals(closed_loop_matrix(loop))
    bad = sc[sc.real >= 0]
    res: dict[str, list] = {}
    for j, H in enumerate(Hs):
        for e in modes(loop, H, order):
            s = complex(*e["s"])
            if e["damping_ratio"] is None or abs(s) < slow or (bad.size and np.min(np.abs(bad - s)) < 0.05 * abs(s) + 0.1):
                continue
            key = e["label"]
            res.setdefault(key, [None] * len(Hs))
            cur = res[key][j]
            res[key][j] = e["damping_ratio"] if cur is None else min(cur, e["damping_ratio"])
    return res


# --------------------------------------------------------------------------------------
# files and plots
# --------------------------------------------------------------------------------------
def plot_pole_map(path: Path, cont: list[dict], disc: list[dict], H: float, title: str = "") -> None:
    """Pole map: continuous poles and the continuous equivalents of the sampled loop's poles."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(12, 5))
    cats = sorted({e["label"] for e in cont} | {e["label"] for e in disc})
    colors = {c: f"C{i % 10}" for i, c in enumerate(cats)}
    for e in cont:
        ax[0].plot(e["s"][0], e["s"][1], "x", color=colors[e["label"]], ms=8)
    for e in disc:
        ax[0].plot(e["s"][0], e["s"][1], "o", mfc="none", color=colors[e["label"]], ms=7)
    for c in cats:
        ax[0].plot([], [], "s", color=colors[c], label=c)
    ax[0].plot([], [], "kx", label="continuous loop")
    ax[0].plot([], [], "ko", mfc="none", label=f"sampled, log(z)/H, H = {H * 1e3:g} ms")
    ax[0].set_xscale("symlog", linthresh=1.0)
    ax[0].axvline(0.0, color="k", lw=0.5)
    ax[0].set_xlabel("Re s [1/s]")
    ax[0].set_ylabel("Im s [rad/s]")
    ax[0].legend(fontsize=7, loc="best")
    ax[0].set_title("s-plane " + title)
    th = np.linspace(0, 2 * np.pi, 400)
    ax[1].plot(np.cos(th), np.sin(th), "k-", lw=0.5)
    for e in disc:
        ax[1].plot(e["pole"][0], e["pole"][1], "o", mfc="none", color=colors[e["label"]])
    ax[1].set_aspect("equal")
    ax[1].set_xlabel("Re z")
    ax[1].set_ylabel("Im z")
    ax[1].set_title(f"z-plane, H = {H * 1e3:g} ms")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_damping_vs_H(path: Path, Hs: Sequence[float], sweep: dict[str, list], stab: dict[str, Any]) -> None:
    """Smallest damping ratio per mode group against the macro step, and the spectral radius."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for k, v in sorted(sweep.items()):
        y = np.array([np.nan if x is None else x for x in v], float)
        ax[0].semilogx(np.asarray(Hs) * 1e3, y, ".-", label=k)
    ax[0].axhline(0.0, color="k", lw=0.5)
    ax[0].set_ylabel("smallest damping ratio")
    ax[0].set_title("not shown: modes slower than 2 rad/s and modes unstable in the continuous loop", fontsize=9)
    ax[0].set_ylim(-1.05, 1.05)
    ax[0].legend(fontsize=7)
    Hsw = np.asarray(stab["sweep_H_s"]) * 1e3
    ax[1].loglog(Hsw, stab["sweep_spectral_radius"], ".-")
    ax[1].axhline(1.0, color="k", lw=0.5)
    if stab.get("max_stable_macro_step_s"):
        for a in ax:
            a.axvline(stab["max_stable_macro_step_s"] * 1e3, color="r", ls="--", lw=1)
    ax[1].set_xlabel("macro step H [ms]")
    ax[1].set_ylabel("spectral radius of the sampled loop")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_results(out_dir: str | Path, loop: LoopModel, H: float, order: str = "gauss-seidel",
                  meta: dict[str, Any] | None = None, plots: bool = True,
                  sweep_kwargs: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write ``poles.json``, ``stability.json`` and the plots to ``out_dir``; return both dicts."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cont = modes(loop)
    disc = modes(loop, H, order)
    poles = {
        **(meta or {}),
        "macro_step_s": H,
        "order": order,
        "n_states_plant": loop.n,
        "n_states_controller": loop.nz,
        "plant_eig_rel_change_2delta": loop.plant.eig_rel_change,
        "plant_delta_s": loop.plant.delta,
        "continuous_poles": [e["s"] for e in cont],
        "discrete_poles": [e["pole"] for e in disc],
        "discrete_poles_continuous_equivalent": [e["s"] for e in disc],
        "continuous_modes": cont,
        "discrete_modes": disc,
        "label_counts": _counts(cont),
    }
    stab = max_stable_macro_step(loop, order, **(sweep_kwargs or {}))
    stab = {**(meta or {}), **stab, "spectral_radius_at_macro_step": float(np.max(np.abs([complex(*p) for p in poles["discrete_poles"]]))),
            "macro_step_s": H}
    other = "jacobi" if order == "gauss-seidel" else "gauss-seidel"
    o2 = max_stable_macro_step(loop, other, **(sweep_kwargs or {}))
    stab[f"max_stable_macro_step_s_{other.replace('-', '_')}"] = o2["max_stable_macro_step_s"]
    (out / "poles.json").write_text(json.dumps(_clean(poles), indent=1))
    (out / "stability.json").write_text(json.dumps(_clean(stab), indent=1))
    if plots:
        plot_pole_map(out / "pole_map.png", cont, disc, H, (meta or {}).get("scenario", ""))
        Hs = np.geomspace(max(1e-5, H / 20), (stab["max_stable_macro_step_s"] or H) * 1.5, 25)
        plot_damping_vs_H(out / "damping_vs_macro_step.png", Hs, damping_sweep(loop, Hs, order), stab)
    return {"poles": poles, "stability": stab}


def _counts(ms: list[dict]) -> dict[str, int]:
    c: dict[str, int] = {}
    for e in ms:
        c[e["label"]] = c.get(e["label"], 0) + 1
    return c
