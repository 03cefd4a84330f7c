"""Linearization of the plant sub-system at an operating point.

The plant is treated as a black box through its public contract (``docs/architecture.md``)
and linearized by central finite differences:

Plant
    ``get_state`` / ``set_state`` / ``step(tau, dt)`` / ``measure()``.  The plant state
    (whatever ``get_state`` returns: an array, a dict of arrays, ...) is flattened to a
    vector ``x`` by :class:`StateCodec`.  The one-step map over a short interval
    ``delta`` (one or a few of the plant's internal steps) is differentiated,
    ``Phi = d x(t+delta) / d x(t)`` and ``Gamma = d x(t+delta) / d tau``, and turned into
    the continuous system by the matrix logarithm, ``A = logm(Phi) / delta``, and
    ``B = phi1(A delta)^-1 Gamma / delta`` with ``phi1(M) = M^-1 (e^M - I)`` (exact for
    a zero-order-hold input over ``delta``).  With an exact integrator this is exact;
    with the plant's integrator it is the linear model *of the integrated plant*,
    whose accuracy is measured by repeating it with ``2 delta`` (see
    :attr:`PlantLinearization.eig_rel_change`).  Outputs ``y = C x`` are the central
    differences of ``measure()`` with respect to ``x``.  State components that the
    step does not change and that nothing depends on (time, held inputs, ...) are
    dropped.

    Second method, ``method="continuous"`` (:class:`ExudynODE2Rates`): central differences
    of the continuous state rate ``x' = f(x, tau)`` itself, not of a step.  For an Exudyn
    plant ``x = (q, v)`` (ODE2 coordinates and velocities), ``v' = M(q)^-1 r(q, v, tau)``
    from the Exudyn solver's ``ComputeMassMatrix`` / ``ComputeODE2RHS`` at the state set
    by ``set_state``, and ``q' = v`` except for the rotation coordinates of Lie-group
    nodes (``NodeRigidBodyRotVecLG``, rigid object and beam nodes), whose velocity
    coordinates are the local angular velocity: ``psi' = Jr(psi)^-1 omega`` with
    ``psi`` the total rotation vector (reference + coordinates).  No time integrator is
    involved, so this works for stiff plants integrated implicitly (generalized-alpha),
    whose one-step map has negative real eigenvalues (no real ``logm``).  It is the
    model of the *physical* plant, not of the plant as integrated; for the explicit RK4
    plants both methods agree to the integrator's error (tested).  ``method="auto"``
    (default) uses it for implicit-solver plants and when the one-step map fails.

The rotation helpers (:func:`rotation_vector`, :func:`skew`, :func:`right_jacobian_inverse`)
stand together at the top of the module.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
import scipy.linalg as sla

import control as ct

from .numerics import eig_rel_change
from .numerics import phi1
from .plant_state import StateCodec
from .signals import default_connections, labels

__all__ = ['PlantLinearization', 'ExudynODE2Rates', 'PLANT_METHODS', 'linearize_plant', 'rotation_vector', 'skew', 'right_jacobian_inverse']


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis times angle) of a rotation matrix, small-angle safe."""
    R = np.asarray(R, dtype=float).reshape(3, 3)
    c = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(c)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2.0
    s = np.sin(angle)
    if s < 1e-8:
        return w  # small angle: vee of the skew part
    return w * (angle / s)


def skew(w: np.ndarray) -> np.ndarray:
    """Cross-product matrix ``[w]x``."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def right_jacobian_inverse(psi: np.ndarray) -> np.ndarray:
    """Inverse right Jacobian of SO(3) at the rotation vector ``psi``.

    For ``R = exp([psi]x)`` and ``R' = R [omega]x`` (body-frame angular velocity),
    ``psi' = Jr(psi)^-1 omega`` with
    ``Jr^-1 = I + [psi]x / 2 + (1/th^2 - sin th / (2 th (1 - cos th))) [psi]x^2``, ``th = |psi|``
    (finite for ``th < 2 pi``).
    """
    psi = np.asarray(psi, dtype=float).ravel()
    th = float(np.linalg.norm(psi))
    S = skew(psi)
    if th < 1e-4:
        c = 1.0 / 12.0 + th ** 2 / 720.0
    else:
        if th > 2 * np.pi - 1e-6:
            raise ArithmeticError(f"rotation vector of norm {th:.6g} at the 2 pi singularity")
        c = 1.0 / th ** 2 - np.sin(th) / (2.0 * th * (1.0 - np.cos(th)))
    return np.eye(3) + 0.5 * S + c * (S @ S)


def _measure_vector(m: Mapping[str, np.ndarray], spec: Sequence[tuple[str, int]],
                    R0: np.ndarray | None) -> np.ndarray:
    parts = []
    for key, n in spec:
        if key == "object_rotation":
            R = np.asarray(m["object_R"], dtype=float).reshape(3, 3)
            parts.append(rotation_vector(R @ R0.T))
        else:
            parts.append(np.asarray(m[key], dtype=float).ravel())
    return np.concatenate(parts)


@dataclass
class PlantLinearization:
    """A linearized plant.

    Attributes
    ----------
    sys
        Continuous ``control.StateSpace``; inputs ``tau[i]``, outputs the measurements named
        as the FMU inputs they connect to (``q[i]``, ``qd[i]``, ``f[i]``) followed by the
        extra outputs (``object_position[i]``, ``object_rotation[i]`` (rotation vector of
        ``R R0^T``), ``contact_deflection[i]``, ... as available).
    x0, u0, y0
        Operating point: state vector, torque, outputs.
    state_names
        Names of the kept state components (see :class:`StateCodec`).
    Phi, Gamma, delta
        The differentiated one-step map over ``delta``.
    eig_rel_change
        Largest relative change of an eigenvalue of ``A`` when ``delta`` is doubled
        (``nan`` if not checked): the accuracy of the linearization.
    output_groups
        Output name -> slice into ``sys.outputs``.
    xdot0
        State rate at the operating point with ``tau0`` held (zero at an equilibrium), from
        one step of ``delta`` (one-step method) or the rate itself (continuous method).
    method
        ``"one-step"`` or ``"continuous"``: how ``A, B`` were obtained (see
        :func:`linearize_plant`); for ``"continuous"``, ``Phi, Gamma`` are the exact
        zero-order-hold discretization of ``A, B`` over ``delta``.
    """

    sys: ct.StateSpace
    x0: np.ndarray
    u0: np.ndarray
    y0: np.ndarray
    state_names: list[str]
    kept: np.ndarray
    Phi: np.ndarray
    Gamma: np.ndarray
    delta: float
    eig_rel_change: float = float("nan")
    output_groups: dict[str, slice] = field(default_factory=dict)
    xdot0: np.ndarray | None = None
    method: str = "one-step"


def _plant_fd(plant: Any, codec: StateCodec, s0: Any, x0: np.ndarray, u0: np.ndarray,
              delta: float, eps_x: np.ndarray, eps_u: np.ndarray,
              spec: Sequence[tuple[str, int]], R0: np.ndarray | None, with_outputs: bool):
    n, m = x0.size, u0.size
    ny = sum(k for _, k in spec)
    Phi = np.zeros((n, n))
    Gam = np.zeros((n, m))
    C = np.zeros((ny, n))

    def run(x, u):
        plant.set_state(codec.from_vector(x))
        y = _measure_vector(plant.measure(), spec, R0) if with_outputs else None
        plant.step(np.asarray(u, dtype=float), delta)
        return codec.to_vector(plant.get_state()), y

    try:
        for i in range(n):
            dx = np.zeros(n)
            dx[i] = eps_x[i]
            xp, yp = run(x0 + dx, u0)
            xm, ym = run(x0 - dx, u0)
            Phi[:, i] = (xp - xm) / (2 * eps_x[i])
            if with_outputs:
                C[:, i] = (yp - ym) / (2 * eps_x[i])
        for j in range(m):
            du = np.zeros(m)
            du[j] = eps_u[j]
            xp, _ = run(x0, u0 + du)
            xm, _ = run(x0, u0 - du)
            Gam[:, j] = (xp - xm) / (2 * eps_u[j])
    finally:
        plant.set_state(s0)
    return Phi, Gam, C


def _continuous_from_step(Phi: np.ndarray, Gam: np.ndarray, delta: float) -> tuple[np.ndarray, np.ndarray]:
    L = sla.logm(Phi)
    if np.iscomplexobj(L):
        if np.max(np.abs(L.imag)) > 1e-6 * max(1.0, np.max(np.abs(L.real))):
            raise ArithmeticError(
                "the one-step map has eigenvalues on the negative real axis: reduce delta "
                "(the plant's fastest mode is faster than 1/delta)")
        L = L.real
    A = L / delta
    B = np.linalg.solve(phi1(A * delta), Gam) / delta
    return A, B


#: Plant linearization methods of :func:`linearize_plant`.
PLANT_METHODS = ("auto", "one-step", "continuous")

def linearize_plant(plant: Any, tau0: Sequence[float] | np.ndarray, *, delta: float | None = None,
                    eps_x: float = 1e-6, eps_u: float | None = None,
                    measurements: Mapping[str, str] | None = None,
                    extra_outputs: Sequence[str] = ("object_position", "object_rotation", "object_velocity",
                                                    "object_omega", "contact_deflection", "contact_velocity"),
                    check: bool = True, name: str = "plant", method: str = "auto") -> PlantLinearization:
    """Linearize a plant at its current state and the torque ``tau0``.

    Parameters
    ----------
    plant
        Object with ``get_state()``, ``set_state(s)``, ``step(tau, dt)`` and ``measure()``
        (``docs/architecture.md``).  Its state is restored on return.
    tau0
        Joint torques of the operating point, N m.
    delta
        Differentiation interval, s; default the plant's ``internal_step`` attribute (or
        ``options["internal_step"]``), else 1e-4 s.  It must resolve the fastest mode.
    eps_x
        Relative state perturbation: ``eps_x * max(1, |x_i|)``.
    eps_u
        Torque perturbation, N m; default ``1e-4 * max(1, |tau0|_inf)``.
    measurements
        Plant measurement -> FMU input name (the connection table); default
        :func:`default_connections`.
    extra_outputs
        Further plant measurements appended to the outputs when ``measure()`` has them
        (``object_rotation`` is derived from ``object_R``).
    check
        Repeat with ``2 delta`` (one-step method) or with 10x the finite-difference steps
        (continuous method) and record the largest relative eigenvalue change.
    name
        System name for :func:`control.interconnect`.
    method
        ``"one-step"``: differences of the one-step map, ``A = logm(Phi) / delta``;
        ``"continuous"``: differences of the continuous rate (:class:`ExudynODE2Rates`,
        plant_exudyn only); ``"auto"`` (default): continuous for plants with an implicit
        solver, else one-step, falling back to continuous when ``logm`` has no real solution.

    Returns
    -------
    PlantLinearization
    """
    u0 = np.asarray(tau0, dtype=float).ravel()
    if measurements is None:
        measurements = default_connections()[0]
    if delta is None:
        delta = getattr(plant, "internal_step", None)
        if delta is None and isinstance(getattr(plant, "options", None), Mapping):
            delta = plant.options.get("internal_step")
        delta = float(delta) if delta else 1e-4
    if not delta > 0:
        raise ValueError(f"delta must be positive, got {delta}")
    s0 = plant.get_state()
    codec = StateCodec(s0)
    x0 = codec.to_vector(s0)
    m0 = plant.measure()
    for key in measurements:
        if key not in m0:
            raise KeyError(f"plant measurement {key!r} of the connection table is not in plant.measure() "
                           f"(has {sorted(m0)})")
    spec: list[tuple[str, int]] = [(k, int(np.size(m0[k]))) for k in measurements]
    out_names: list[str] = []
    groups: dict[str, slice] = {}
    for k, n in spec:
        groups[measurements[k]] = slice(len(out_names), len(out_names) + n)
        out_names += labels(measurements[k], n)
    R0 = None
    for k in extra_outputs:
        if k == "object_rotation":
            if "object_R" not in m0:
                continue
            R0 = np.asarray(m0["object_R"], dtype=float).reshape(3, 3)
            n = 3
        elif k in m0:
            n = int(np.size(m0[k]))
        else:
            continue
        spec.append((k, n))
        groups[k] = slice(len(out_names), len(out_names) + n)
        out_names += labels(k, n)
    y0 = _measure_vector(m0, spec, R0)

    ex = eps_x * np.maximum(1.0, np.abs(x0))
    if eps_u is None:
        eps_u = 1e-4 * max(1.0, float(np.max(np.abs(u0))) if u0.size else 1.0)
    eu = np.full(u0.size, float(eps_u))
    if method not in PLANT_METHODS:
        raise ValueError(f"method must be one of {PLANT_METHODS}, got {method!r}")
    use_rates = method == "continuous" or (method == "auto" and _implicit_solver(plant))
    lin = None
    if not use_rates:
        try:
            lin = _linearize_one_step(plant, codec, s0, x0, u0, float(delta), ex, eu, spec, R0, check)
        except ArithmeticError:
            if method != "auto" or not ExudynODE2Rates.supports(plant):
                raise
            use_rates = True  # the one-step map has no real logarithm: use the continuous rates
    if use_rates:
        lin = _linearize_rates(plant, codec, s0, x0, u0, float(delta), ex, eu, spec, R0, check)
    A, B, Ck, Pk, Gk, kept, xdot0, rel, used = lin
    snames = [codec.names[i] for i in kept]
    sys = ct.ss(A, B, Ck, np.zeros((Ck.shape[0], u0.size)), inputs=labels("tau", u0.size),
                outputs=out_names, states=[f"{name}.{s}" for s in snames], name=name)
    return PlantLinearization(sys=sys, x0=x0, u0=u0, y0=y0, state_names=snames, kept=kept, Phi=Pk,
                              Gamma=Gk, delta=float(delta), eig_rel_change=rel, output_groups=groups,
                              xdot0=xdot0[kept], method=used)


def _static_components(P: np.ndarray, G: np.ndarray, C: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Components ``i`` whose row/column of ``P`` equal those of ``ref`` and that have no input or output."""
    n = P.shape[0]
    return np.array([np.allclose(P[:, i], ref[:, i], atol=1e-12) and np.allclose(P[i, :], ref[i, :], atol=1e-12)
                     and np.allclose(G[i, :], 0.0, atol=1e-12) and np.allclose(C[:, i], 0.0, atol=1e-12)
                     for i in range(n)], dtype=bool).reshape(n)


def _linearize_one_step(plant, codec, s0, x0, u0, delta, ex, eu, spec, R0, check):
    """The one-step-map method: ``A = logm(Phi) / delta`` (raises ArithmeticError without a real log)."""
    Phi, Gam, C = _plant_fd(plant, codec, s0, x0, u0, delta, ex, eu, spec, R0, True)
    try:  # the state rate at the operating point (zero at an equilibrium)
        plant.step(u0, delta)
        xdot0 = (codec.to_vector(plant.get_state()) - x0) / delta
    finally:
        plant.set_state(s0)
    # drop components that neither move nor influence anything (time, held inputs, ...)
    kept = np.flatnonzero(~_static_components(Phi, Gam, C, np.eye(x0.size)))
    Pk, Gk, Ck = Phi[np.ix_(kept, kept)], Gam[kept, :], C[:, kept]
    A, B = _continuous_from_step(Pk, Gk, delta)
    rel = float("nan")
    if check:
        Phi2, Gam2, _ = _plant_fd(plant, codec, s0, x0, u0, 2 * delta, ex, eu, spec, R0, False)
        A2, _ = _continuous_from_step(Phi2[np.ix_(kept, kept)], Gam2[kept, :], 2 * delta)
        rel = eig_rel_change(np.linalg.eigvals(A), np.linalg.eigvals(A2))
    return A, B, Ck, Pk, Gk, kept, xdot0, rel, "one-step"


def _linearize_rates(plant, codec, s0, x0, u0, delta, ex, eu, spec, R0, check):
    """The continuous method: central differences of ``x' = f(x, tau)`` (:class:`ExudynODE2Rates`)."""
    rates = ExudynODE2Rates(plant, codec)
    try:
        xdot0 = rates.rate(x0, u0)
        Af, Bf, C = rates.jacobians(x0, u0, ex, eu, spec, R0)
        kept = np.flatnonzero(~_static_components(Af, Bf, C, np.zeros_like(Af)))
        A, B, Ck = Af[np.ix_(kept, kept)], Bf[kept, :], C[:, kept]
        rel = float("nan")
        if check:  # FD step x10: truncation and rounding of the differences
            A2, _, _ = rates.jacobians(x0, u0, 10 * ex, 10 * eu, spec, R0, outputs=False)
            rel = eig_rel_change(np.linalg.eigvals(A), np.linalg.eigvals(A2[np.ix_(kept, kept)]))
    finally:
        plant.set_state(s0)
    Pk = sla.expm(A * delta)
    Gk = delta * phi1(A * delta) @ B
    return A, B, Ck, Pk, Gk, kept, xdot0, rel, "continuous"


def _implicit_solver(plant: Any) -> bool:
    """True for a plant integrated by an implicit Exudyn solver (plant_exudyn ``solver="generalized_alpha"``)."""
    opts = getattr(plant, "options", None)
    if getattr(opts, "solver", None) == "generalized_alpha":
        return True
    return "Implicit" in type(getattr(plant, "solver", None)).__name__


class ExudynODE2Rates:
    """Continuous state rate ``x' = f(x, tau)`` of a plant_exudyn plant, from Exudyn's solver.

    Coupling (plant_exudyn has no public rate method): uses ``plant.mbs`` (public, read
    access), ``plant.solver`` (the initialized Exudyn ``MainSolverExplicit`` /
    ``MainSolverImplicitSecondOrder``: ``ComputeMassMatrix``, ``ComputeODE2RHS``,
    ``GetSystemMassMatrix``, ``GetSystemResidual``, ``GetODE2size``) and the public
    ``get_state`` / ``set_state`` / ``measure`` (the torque is set through the state's
    ``tau`` entry).  A plant method ``ode2_rates(tau) -> (q', v')`` would remove the
    underscore access.

    The state vector is the :class:`StateCodec` vector of ``get_state()``; its ODE2
    coordinates ``q`` and velocities ``v`` move, other components have zero rate.
    ``v' = M^-1 r`` (Exudyn's ODE2 right-hand side, no algebraic equations);
    ``q' = v``, except the rotation coordinates of ``NodeRigidBodyRotVecLG`` nodes, whose
    velocity coordinates are the body-frame angular velocity:
    ``psi' = Jr(psi_ref + psi)^-1 omega`` (:func:`right_jacobian_inverse`).

    Parameters
    ----------
    plant
        A plant_exudyn ``Plant``.
    codec
        The :class:`StateCodec` of its ``get_state()``.
    """

    def __init__(self, plant: Any, codec: StateCodec) -> None:
        if not self.supports(plant):
            raise TypeError("continuous linearization needs a plant_exudyn plant (attributes 'mbs' and 'solver')")
        self.plant, self.codec = plant, codec
        self.mbs, self.solver = plant.mbs, plant.solver
        s = self.solver
        self.n = int(s.GetODE2size())
        if s.GetAEsize() or s.GetODE1size():
            raise NotImplementedError("continuous linearization covers ODE2 systems without algebraic/ODE1 equations")
        off, i = {}, 0
        for key, _, k in codec.fields:
            off[key] = (i, k)
            i += k
        if ("system", 0) not in off or ("system", 1) not in off:
            raise TypeError("plant state has no Exudyn 'system' entry with ODE2 coordinates and velocities")
        (iq, nq), (iv, nv) = off[("system", 0)], off[("system", 1)]
        if nq != self.n or nv != self.n:
            raise ValueError(f"state has {nq}/{nv} ODE2 coordinates/velocities, the solver {self.n}")
        self.iq, self.iv = np.arange(iq, iq + nq), np.arange(iv, iv + nv)
        self.lie: list[tuple[np.ndarray, np.ndarray]] = []  # (ODE2 indices of psi, reference psi)
        sd = self.mbs.systemData
        for nd in range(sd.NumberOfNodes()):
            d = self.mbs.GetNode(nd)
            typ = str(d.get("nodeType", ""))
            if "LG" not in typ:
                continue
            if typ != "RigidBodyRotVecLG":
                raise NotImplementedError(f"Lie-group node type {typ!r} (node {nd}) is not supported")
            ltg = np.asarray(sd.GetNodeLTGODE2(nd), dtype=int)
            ref = np.asarray(d["referenceCoordinates"], dtype=float)
            self.lie.append((ltg[3:6], ref[3:6]))

    @staticmethod
    def supports(plant: Any) -> bool:
        """Whether ``plant`` exposes the Exudyn system and solver this class needs."""
        s = getattr(plant, "solver", None)
        return hasattr(plant, "mbs") and all(hasattr(s, f) for f in ("ComputeMassMatrix", "ComputeODE2RHS"))

    def _set(self, x: np.ndarray, u: np.ndarray) -> None:
        st = self.codec.from_vector(x)
        if isinstance(st, dict) and "tau" in st:
            st["tau"] = np.array(u, dtype=float)
        else:  # pragma: no cover - plant_exudyn states always carry tau
            raise TypeError("plant state has no 'tau' entry")
        self.plant.set_state(st)

    def rate(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``x'`` at state vector ``x`` and torque ``u`` (leaves the plant at that state)."""
        self._set(x, u)
        s, mbs = self.solver, self.mbs
        s.ComputeMassMatrix(mbs)
        M = np.array(s.GetSystemMassMatrix(), dtype=float)
        s.ComputeODE2RHS(mbs)
        r = np.array(s.GetSystemResidual(), dtype=float)[: self.n]
        q, v = x[self.iq], x[self.iv]
        qd = v.copy()
        for idx, ref in self.lie:
            qd[idx] = right_jacobian_inverse(ref + q[idx]) @ v[idx]
        xd = np.zeros_like(x)
        xd[self.iq] = qd
        xd[self.iv] = np.linalg.solve(M, r)
        return xd

    def jacobians(self, x0: np.ndarray, u0: np.ndarray, ex: np.ndarray, eu: np.ndarray,
                  spec: Sequence[tuple[str, int]], R0: np.ndarray | None,
                  outputs: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Central differences: ``A = df/dx``, ``B = df/du``, ``C = d measure / dx``."""
        n, m = x0.size, u0.size
        ny = sum(k for _, k in spec)
        A, B, C = np.zeros((n, n)), np.zeros((n, m)), np.zeros((ny, n))
        for i in range(n):
            dx = np.zeros(n)
            dx[i] = ex[i]
            fp = self.rate(x0 + dx, u0)
            yp = _measure_vector(self.plant.measure(), spec, R0) if outputs else None
            fm = self.rate(x0 - dx, u0)
            ym = _measure_vector(self.plant.measure(), spec, R0) if outputs else None
            A[:, i] = (fp - fm) / (2 * ex[i])
            if outputs:
                C[:, i] = (yp - ym) / (2 * ex[i])
        for j in range(m):
            du = np.zeros(m)
            du[j] = eu[j]
            B[:, j] = (self.rate(x0, u0 + du) - self.rate(x0, u0 - du)) / (2 * eu[j])
        return A, B, C
