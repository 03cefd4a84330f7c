"""Linearize a scenario: the real Exudyn plant and the real controller FMU at an operating point.

The operating point is set up exactly as the master (:mod:`cosim.master`) starts a run:
plant built from ``[plant]``, FMU parameters from ``[controller]``, inputs from the first
measurement and the reference profiles at ``t0`` (``q_ref`` and ``y_ref`` bound to the
start values), ``exitInitializationMode``.  Optionally the loop is then run in
Gauss-Seidel order up to ``t_op`` and linearized there.

Also the ``linearize`` sub-command: :func:`add_linearize_parser`, :func:`linearize_command`,
:func:`main_linearize`.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .linearize import ControllerLinearization, PlantLinearization, linearize_controller, linearize_plant
from .stability import LoopModel, write_results

__all__ = ["FmuController", "OperatingPoint", "operating_point", "linearize_scenario",
           "add_linearize_parser", "linearize_command", "main_linearize"]

_SEL = {1: [1] * 6, 2: [1, 1, 1, 0, 0, 0], 3: [0, 0, 0, 1, 1, 1]}


class FmuController:
    """:class:`cosim.linearize.SampledController` over a :class:`cosim.fmu_io.ControllerFMU`.

    FMU state save/restore with fmpy's ``getFMUstate`` / ``setFMUstate`` (FMI 2) or
    ``getFMUState`` / ``setFMUState`` (FMI 3).
    """

    def __init__(self, fmu: Any, inputs: Mapping[str, np.ndarray], outputs: Sequence[str]) -> None:
        self.fmu = fmu
        self._u = {k: np.array(v, dtype=float) for k, v in inputs.items()}
        self.inputs = {k: v.size for k, v in self._u.items()}
        self.outputs = {k: fmu.size(k) for k in outputs}
        self._states: list[Any] = []
        f = fmu.fmu  # fmpy: getFMUstate (FMI 2) / getFMUState (FMI 3)
        self._get = getattr(f, "getFMUstate", None) or f.getFMUState
        self._set = getattr(f, "setFMUstate", None) or f.setFMUState
        self._free = getattr(f, "freeFMUstate", None) or f.freeFMUState

    def set_input(self, name: str, values: np.ndarray) -> None:
        v = np.asarray(values, dtype=float).ravel()
        self.fmu.set_values(name, v)
        self._u[name] = v.copy()

    def get_input(self, name: str) -> np.ndarray:
        return self._u[name].copy()

    def get_output(self, name: str) -> np.ndarray:
        return np.array(self.fmu.get_values(name), dtype=float)

    def do_step(self, t: float, h: float) -> None:
        self.fmu.do_step(t, h)

    def get_state(self) -> Any:
        s = self._get()
        self._states.append(s)
        return (s, {k: v.copy() for k, v in self._u.items()})

    def set_state(self, token: Any) -> None:
        s, u = token
        self._set(s)
        self._u = {k: v.copy() for k, v in u.items()}

    def free_states(self) -> None:
        for s in self._states:
            try:
                self._free(s)
            except Exception:  # noqa: BLE001
                pass
        self._states.clear()


class OperatingPoint:
    """Plant, FMU and exchange buffers of a scenario at ``t`` (see :func:`operating_point`)."""

    def __init__(self, scenario, plant, fmu, table, u, y, refs, t) -> None:
        self.scenario, self.plant, self.fmu, self.table = scenario, plant, fmu, table
        self.u, self.y, self.refs, self.t = u, y, refs, t

    def inputs(self) -> dict[str, np.ndarray]:
        return {c.target: self.u[s].copy() for c, s in self.table.inputs}

    def close(self) -> None:
        self.fmu.close()


def operating_point(scenario: Any, overrides: Mapping[str, Any] | None = None, *, fmu: str | Path | None = None,
                    t_op: float = 0.0, plant_factory: Any = None) -> OperatingPoint:
    """Set up plant and FMU as the master does, and (optionally) run to ``t_op`` (Gauss-Seidel)."""
    from .connections import MASTER_TO_FMU
    from .fmu_io import ControllerFMU
    from .master import CoSimulation, initialize_controller
    from .profiles import SignalProfile
    from .scenario import load_scenario

    sc = load_scenario(scenario, overrides)
    sim = CoSimulation(sc, fmu=fmu, plant_factory=plant_factory)
    tb = sim.table
    plant = sim.plant_factory(sc.robot, sc.grasp, **dict(sc.plant))
    f = ControllerFMU(sim.fmu_file, sc.fmi_version, instance_name="linearize")
    u, y = np.zeros(tb.n_in), np.zeros(tb.n_out)
    refs = {c.target: SignalProfile(c.target, tb.size(c), sc.references.get(c.target, ())) for c in MASTER_TO_FMU}
    t0 = float(plant.time)
    m = plant.measure()
    initialize_controller(f, sc, tb, refs, m, u, y, t0)
    H = sc.macro_step
    t = t0
    for _ in range(int(round(t_op / H))):
        m = plant.measure()
        tb.copy_measurements(m, u)
        for c in MASTER_TO_FMU:
            u[tb.input_slice[c.target]] = refs[c.target].evaluate(t)
        f.set_inputs()
        f.do_step(t, H)
        f.get_outputs()
        plant.step(y[tb.output_slice["tau"]], H)
        t += H
    m = plant.measure()
    tb.copy_measurements(m, u)
    for c in MASTER_TO_FMU:
        u[tb.input_slice[c.target]] = refs[c.target].evaluate(t)
    f.set_inputs()
    return OperatingPoint(sc, plant, f, tb, u, y, refs, t)


def _energy_data(plant: Any) -> dict[str, Any] | None:
    """Mass matrix, object inertia and contact stiffnesses of a plant_exudyn plant (for mode labels)."""
    try:
        o = plant.options
        R = np.asarray(plant.measure()["object_R"], dtype=float)
        I_body = np.asarray(o.object_inertia, dtype=float).reshape(3, 3)
        return {"M": np.asarray(plant.mass_matrix(), dtype=float), "object_mass": float(plant.object_mass),
                "object_inertia": R @ I_body @ R.T, "k": float(o.contact_stiffness),
                "k_rot": float(getattr(o, "contact_rot_stiffness", 0.0))}
    except (AttributeError, KeyError, TypeError, ValueError):
        return None


def _selection(sc: Any) -> list[int]:
    task = int(np.ravel(sc.controller.get("task", [2]))[0])
    if task == 4:
        return [int(v) for v in np.ravel(sc.controller.get("task_mask", [1] * 6))]
    return _SEL[task]


#: Parameter groups for the mode labels: controller parameters and plant options.
GROUPS = {
    "object impedance": ("controller", ("Mo", "Bo", "Ko")),
    "null-space joints": ("controller", ("Bj", "Kj", "Mj_diag")),
    "squeeze": ("controller", ("kP", "kI")),
    "contacts": ("plant", ("contact_stiffness", "contact_damping", "contact_rot_stiffness", "contact_rot_damping")),
}


def _group_overrides(sc: Any, plant: Any, params: tuple[str, tuple[str, ...]], rel: float) -> dict[str, Any]:
    from fmu_controller.variables import VARIABLES, start_values
    from robot_model.urdf import load_robot

    section, names = params
    ov: dict[str, Any] = {}
    if section == "plant":
        for k in names:
            v = getattr(plant.options, k, None)
            if v is not None:
                ov[f"plant.{k}"] = float(v) * (1 + rel)
        return ov
    robot = load_robot(sc.robot)
    var = {v.name: v for v in VARIABLES}
    for k in names:
        if k not in var:
            continue
        if k == "Mj_diag" and int(np.ravel(sc.controller.get("Mj_mode", [0]))[0]) != 1:
            continue
        vals = np.array(sc.controller.get(k, start_values(var[k], robot)), dtype=float) * (1 + rel)
        ov[f"controller.{k}"] = vals.reshape(6, 6).tolist() if vals.size == 36 else (
            float(vals[0]) if vals.size == 1 and not var[k].shape else vals.tolist())
    return ov


def linearize_scenario(scenario: Any, overrides: Mapping[str, Any] | None = None, *, fmu: str | Path | None = None,
                       t_op: float = 0.0, plant_factory: Any = None, plant_kwargs: Mapping[str, Any] | None = None,
                       label_modes: bool = False, rel: float = 0.05) -> tuple[LoopModel, Any]:
    """Linearize plant and FMU of a scenario at its initial state (or at ``t_op``).

    Parameters
    ----------
    label_modes
        Also linearize with each parameter group of :data:`GROUPS` scaled by ``1 + rel``
        and label the modes by their sensitivity (:func:`cosim.stability.sensitivity_groups`);
        four more linearizations.

    Returns
    -------
    (LoopModel, Scenario)
    """
    op = operating_point(scenario, overrides, fmu=fmu, t_op=t_op, plant_factory=plant_factory)
    sc = op.scenario
    try:
        ctrl = FmuController(op.fmu, op.inputs(), ["tau", "f_int", "y_est", "yd_est"])
        try:
            lc: ControllerLinearization = linearize_controller(ctrl, op.t, sc.macro_step)
        finally:
            ctrl.free_states()
        lp: PlantLinearization = linearize_plant(op.plant, lc.tau0, **dict(plant_kwargs or {}))
        energy = _energy_data(op.plant)
    finally:
        op.close()
    loop = LoopModel.connect(lp, lc, selection=[bool(v) for v in _selection(sc)],
                             contact_rows=int(op.table.robot.contact_rows))
    loop.info.update(scenario=sc.name, t_op=op.t, fmi_version=sc.fmi_version)
    if energy is not None:
        loop.info["energy"] = energy
    if label_modes:
        from .stability import sensitivity_groups

        perturbed = {}
        for name, params in GROUPS.items():
            grp = _group_overrides(sc, op.plant, params, rel)  # op.plant: the options actually used
            if not grp:
                continue
            perturbed[name], _ = linearize_scenario(scenario, {**dict(overrides or {}), **grp}, fmu=fmu, t_op=t_op,
                                                    plant_factory=plant_factory, plant_kwargs=plant_kwargs)
        sensitivity_groups(loop, perturbed, rel)
    return loop, sc


# --------------------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------------------
def add_linearize_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``linearize SCENARIO --out DIR [--macro-step H] ...`` to an argparse sub-parser set."""
    p = subparsers.add_parser("linearize", help="linearized closed-loop poles and the largest stable macro step")
    p.add_argument("scenario", help="built-in scenario name (see `cosim scenarios`) or path to a .toml file")
    p.add_argument("--out", required=True, type=Path, help="output directory (poles.json, stability.json, plots)")
    p.add_argument("--macro-step", type=float, help="macro step H [s] of the discrete loop (default: the scenario's)")
    p.add_argument("--order", choices=("gauss-seidel", "jacobi"), help="coupling order (default: the scenario's)")
    p.add_argument("--fmi", type=int, choices=(2, 3), help="FMI version of the controller FMU")
    p.add_argument("--fmu", type=Path, help="controller FMU file")
    p.add_argument("--t-op", type=float, default=0.0, help="linearize at this time of a Gauss-Seidel run [s] (default 0)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scenario key (TOML value)")
    p.add_argument("--no-labels", action="store_true",
                   help="skip the parameter-sensitivity mode labels (4 fewer linearizations; geometric labels only)")
    p.add_argument("--no-plots", action="store_true", help="do not write the PNG plots")
    p.add_argument("--plant-method", choices=("auto", "one-step", "continuous"), default="auto",
                   help="plant linearization: differences of the one-step map (explicit plants), of the continuous "
                        "rate (implicit/stiff plants), or auto (default: continuous for implicit-solver plants)")
    return p


def linearize_command(args: argparse.Namespace) -> int:
    """Run the ``linearize`` sub-command; returns the exit code."""
    from .scenario import ScenarioError, parse_override

    try:
        ov = dict(parse_override(s) for s in args.set)
        for key, val in (("macro_step", args.macro_step), ("fmi_version", args.fmi), ("order", args.order)):
            if val is not None:
                ov[f"simulation.{key}"] = val
        if args.t_op < 0:
            raise ScenarioError(f"--t-op must be >= 0, got {args.t_op}")
        loop, sc = linearize_scenario(args.scenario, ov, fmu=args.fmu, t_op=args.t_op,
                                      label_modes=not args.no_labels,
                                      plant_kwargs={"method": getattr(args, "plant_method", "auto")})
        H, order = sc.macro_step, sc.simulation["order"]
        res = write_results(args.out, loop, H, order, meta=_meta(loop, sc), plots=not args.no_plots)
    except ScenarioError as exc:
        print(f"cosim linearize: scenario error: {exc}", file=sys.stderr)
        return 1
    except (FileNotFoundError, KeyError, ValueError) as exc:
        print(f"cosim linearize: {exc}", file=sys.stderr)
        return 1
    except (ArithmeticError, NotImplementedError, TypeError) as exc:
        print(f"cosim linearize: the plant could not be linearized: {exc} "
              "(--plant-method one-step needs a one-step map without negative real eigenvalues: "
              "use --plant-method auto or continuous)", file=sys.stderr)
        return 1
    st = res["stability"]
    hmax = st["max_stable_macro_step_s"]
    print(f"{sc.name}: {len(res['poles']['continuous_poles'])} poles; spectral radius at H = {H * 1e3:g} ms: "
          f"{st['spectral_radius_at_macro_step']:.6f}; largest stable macro step ({order}): "
          f"{'none' if hmax is None else f'{hmax * 1e3:.4g} ms'}; results in {args.out}")
    return 0


def _meta(loop: LoopModel, sc: Any) -> dict[str, Any]:
    """Scenario and operating-point information written into poles.json / stability.json."""
    xd = loop.plant.xdot0
    n2 = xd.size // 2 if xd is not None else 0
    return {
        "scenario": sc.name,
        "source": sc.source,
        "t_op_s": loop.info["t_op"],
        "fmi_version": sc.fmi_version,
        "operating_point_max_acceleration": None if xd is None else float(np.max(np.abs(xd[n2:]))),
        "operating_point_note": ("linearized at the scenario's initial state, which is in general not an equilibrium "
                                 "(contacts unstressed, references not met): use --t-op to linearize later in the run"
                                 if loop.info["t_op"] == 0.0 else "linearized on the Gauss-Seidel trajectory at t_op"),
        "labels": "parameter sensitivity" if "groups" in loop.info else "geometric (eigenvector amplitudes)",
        "plant_linearization_method": loop.plant.method,
    }


def main_linearize(argv: Sequence[str] | None = None) -> int:
    """Stand-alone entry point: ``python -m cosim.linear_scenario SCENARIO --out DIR ...``."""
    parser = argparse.ArgumentParser(prog="cosim")
    sub = parser.add_subparsers(dest="command", required=True)
    add_linearize_parser(sub)
    args = parser.parse_args(["linearize", *(sys.argv[1:] if argv is None else argv)])
    return linearize_command(args)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main_linearize())
