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

    Second method, ``method="continuous"``: central differences of the continuous state
    rate ``x' = f(x, tau)`` itself, not of a step, from the plant's public
    :meth:`~cosim.protocols.Plant.state_rate` (for plant_exudyn: Exudyn's mass matrix and
    ODE2 right-hand side, and the rotation-vector rates of its Lie-group nodes; see
    ``plant_exudyn.Plant.state_rate``).  No time integrator is involved, so this works for
    stiff plants integrated implicitly (generalized-alpha), whose one-step map has negative
    real eigenvalues (no real ``logm``).  It is the model of the *physical* plant, not of
    the plant as integrated; for the explicit RK4 plants both methods agree to the
    integrator's error (tested).  ``method="auto"`` (default) uses it for implicit-solver
    plants and when the one-step map fails.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
import scipy.linalg as sla

import control as ct
from robot_model.so3 import rotation_vector

from ..protocols import Plant
from .numerics import central_differences, eig_rel_change, phi1
from .plant_state import StateCodec
from .signals import default_connections, labels

__all__ = ["PlantLinearization", "PLANT_METHODS", "linearize_plant"]


# ---------------------------------------------------------------------------------- plant linearization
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
    """Central differences of the one-step map over ``delta``: ``Phi``, ``Gamma`` and ``C``."""
    ny = sum(k for _, k in spec)

    def run(x, u, outputs):
        plant.set_state(codec.from_vector(x))
        y = _measure_vector(plant.measure(), spec, R0) if outputs else None
        plant.step(np.asarray(u, dtype=float), delta)
        return (codec.to_vector(plant.get_state()), y) if outputs else (codec.to_vector(plant.get_state()),)

    try:
        Jx = central_differences(lambda x: run(x, u0, with_outputs), x0, eps_x)
        Jx = Jx or [np.zeros((x0.size, 0)), np.zeros((ny, 0))]
        Gam, = central_differences(lambda u: run(x0, u, False), u0, eps_u) or [np.zeros((x0.size, 0))]
    finally:
        plant.set_state(s0)
    C = Jx[1] if with_outputs else np.zeros((ny, x0.size))
    return Jx[0], Gam, C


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


def linearize_plant(plant: Plant, tau0: Sequence[float] | np.ndarray, *, delta: float | None = None,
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
        ``"continuous"``: differences of the continuous rate (:meth:`~cosim.protocols.Plant.state_rate`);
        ``"auto"`` (default): continuous for plants with an implicit solver, else one-step, falling back to continuous when ``logm`` has no real solution.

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
            if method != "auto" or not _has_rates(plant):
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


def _linearize_rates(plant: Plant, codec, s0, x0, u0, delta, ex, eu, spec, R0, check):
    """The continuous method: central differences of ``x' = f(x, tau)`` (:meth:`Plant.state_rate`)."""
    if not _has_rates(plant):
        raise TypeError("continuous linearization needs a plant with state_vector() and state_rate(x, tau) "
                        "(cosim.protocols.Plant)")
    xv = np.asarray(plant.state_vector(), dtype=float)
    if xv.shape != x0.shape or not np.array_equal(xv, x0):
        raise TypeError("plant.state_vector() is not the vector of plant.get_state(): "
                        f"{xv.size} vs {x0.size} entries")

    def measured(x):
        plant.set_state(codec.from_vector(x))
        return (_measure_vector(plant.measure(), spec, R0),)

    try:
        xdot0 = np.asarray(plant.state_rate(x0, u0), dtype=float)
        Af, = central_differences(lambda x: (plant.state_rate(x, u0),), x0, ex)
        Bf, = central_differences(lambda u: (plant.state_rate(x0, u),), u0, eu)
        C, = central_differences(measured, x0, ex)
        kept = np.flatnonzero(~_static_components(Af, Bf, C, np.zeros_like(Af)))
        A, B, Ck = Af[np.ix_(kept, kept)], Bf[kept, :], C[:, kept]
        rel = float("nan")
        if check:  # FD step x10: truncation and rounding of the differences
            A2, = central_differences(lambda x: (plant.state_rate(x, u0),), x0, 10 * ex)
            rel = eig_rel_change(np.linalg.eigvals(A), np.linalg.eigvals(A2[np.ix_(kept, kept)]))
    finally:
        plant.set_state(s0)
    Pk = sla.expm(A * delta)
    Gk = delta * phi1(A * delta) @ B
    return A, B, Ck, Pk, Gk, kept, xdot0, rel, "continuous"


def _has_rates(plant: Any) -> bool:
    """Whether ``plant`` has the state-rate part of :class:`cosim.protocols.Plant`."""
    return callable(getattr(plant, "state_rate", None)) and callable(getattr(plant, "state_vector", None))


def _implicit_solver(plant: Any) -> bool:
    """True for a plant integrated by an implicit solver (plant_exudyn ``solver="generalized_alpha"``)."""
    return getattr(getattr(plant, "options", None), "solver", None) == "generalized_alpha"
