"""Mode labels of the closed loops: damping, frequency and which part of the system moves.

Modes are labelled from their eigenvectors, by the amplitudes they give the plant's
measurements (all in metres: rotations times a length scale): the selected object
coordinates, the free object coordinates, the contact deflections and the joints.
See ``docs/stability.md``.
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from .loops import LoopModel, closed_loop_matrix

__all__ = ['modes', 'label_mode', 'sensitivity_groups', 'damping_sweep', 'L_OBJECT', 'L_CONTACT', 'L_JOINT']


#: Length scales (m) that turn rotations into displacements when comparing amplitudes.
L_OBJECT, L_CONTACT, L_JOINT = 0.2, 0.1, 0.4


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
