"""Scenario files: loading, schema validation and ``--set`` overrides.

A scenario is a TOML file (the built-ins live in ``cosim/scenarios/*.toml``; see
``docs/scenarios.md`` for the format).  Every key is checked against the schema below; an
unknown key or a bad value raises :class:`ScenarioError` naming the dotted key and the file.

Top level::

    name, description, robot, grasp, contact_frames, contact_kind
    [simulation]   t_end, macro_step, fmi_version, order, record_interval, qd_max, object_drift_max
    [plant]        options passed to plant_exudyn.build_plant (checked against its signature)
    [controller]   FMU parameters by their FMI base name (fmu_controller/variables.py)
    [references.<signal>]     time profile(s) for q_ref, y_ref, F_ref, f_int_ref (cosim.profiles)
    [disturbances.<signal>]   time profile(s) for object_wrench (force, moment on the object COM)
    [[faults]]     injected faults: contact_break, sensor_dropout, torque_saturation
                   (passed to the plant's ``faults`` option, plant_exudyn.options.parse_faults)
    [contacts]     the contact model: model = "bonded" (default) or "friction" with mu, mu_dynamic,
                   stiffness, damping, patch, preload (plant_exudyn.contacts.parse_contact_options)
    [[expect]]     pass criteria of ``cosim test`` (:mod:`cosim.expect`, ``docs/testing.md``)
    fmu            the controller FMU to run (a path relative to the file; ``--fmu`` wins)

A signal takes one profile table or an array of tables (``[[references.q_ref]]``).
"""
from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from robot_model.urdf import GRASPS, RobotModel

from .errors import ScenarioError
from .profiles import Profile, ProfileError, parse_profile

__all__ = [
    "ScenarioError",
    "Scenario",
    "SIMULATION_DEFAULTS",
    "REFERENCE_SIGNALS",
    "DISTURBANCE_SIGNALS",
    "builtin_scenarios",
    "scenario_path",
    "file_stem",
    "load_scenario",
    "parse_override",
    "apply_overrides",
]

ORDERS = ("gauss-seidel", "jacobi")

#: Defaults of ``[simulation]``.
SIMULATION_DEFAULTS: dict[str, Any] = {
    "t_end": 20.0,  # s
    "macro_step": 0.0005,  # s, communication step H
    "fmi_version": 3,
    "order": "gauss-seidel",
    "record_interval": 0.005,  # s, decimated recording
    "qd_max": 20.0,  # rad/s, divergence check on |qd|
    "object_drift_max": 0.5,  # m, divergence check on the object position
}

#: Reference signals (FMU inputs) and their size keys.
REFERENCE_SIGNALS = {"q_ref": "nq", "y_ref": 6, "F_ref": 6, "f_int_ref": "npairs"}
#: Disturbance signals (plant inputs).
DISTURBANCE_SIGNALS = {"object_wrench": 6}

TOP_KEYS = ("name", "description", "robot", "grasp", "contact_frames", "contact_kind", "simulation", "plant",
            "controller", "references", "disturbances", "faults", "expect", "fmu", "contacts")


@dataclass
class Scenario:
    """A validated scenario.

    ``robot`` is a shipped robot name or the absolute path of the URDF (a relative path in
    the file is resolved against the scenario file's folder); ``robot_model`` is the robot
    loaded from it with the scenario's ``contact_frames``: the one model the FMU build, the
    plant and the master use.  ``controller`` maps FMU parameter names to flat value lists (already converted to the
    FMU's types: enums to integers, matrices row-major); ``references`` and ``disturbances``
    map signal names to parsed :class:`~cosim.profiles.Profile` lists; ``faults`` is the
    validated ``[[faults]]`` list (complete dicts, defaults filled in); ``expect`` the parsed
    ``[[expect]]`` criteria (:class:`cosim.expect.Criterion`); ``fmu`` the resolved path of the
    file's ``fmu`` key (None: the built FMU of the robot; not checked for existence here); ``contacts``
    the ``[contacts]`` table as written (validated; empty: bonded contacts).
    """

    name: str
    description: str
    source: str
    robot: str
    grasp: str
    simulation: dict[str, Any]
    plant: dict[str, Any]
    controller: dict[str, list]
    references: dict[str, list[Profile]]
    disturbances: dict[str, list[Profile]]
    raw: dict[str, Any] = field(repr=False, default_factory=dict)
    faults: list[dict[str, Any]] = field(default_factory=list)
    robot_model: RobotModel | None = field(repr=False, default=None)
    #: folder a relative URDF path in ``robot`` is resolved against (the scenario file's)
    base_dir: Path | None = field(repr=False, default=None)
    #: the ``[[expect]]`` pass criteria (:class:`cosim.expect.Criterion`)
    expect: list[Any] = field(default_factory=list)
    #: the controller FMU named by the file's ``fmu`` key (resolved against ``base_dir``), or None
    fmu: Path | None = None
    #: the ``[contacts]`` table as written (validated by the plant's checker; empty: bonded contacts)
    contacts: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.robot_model is None:
            from robot_model.urdf import load_robot

            self.robot_model = load_robot(self.robot)

    @property
    def friction(self) -> bool:
        """Whether the contacts are the friction model (``[contacts] model = "friction"``)."""
        return self.contacts.get("model") == "friction"

    @property
    def t_end(self) -> float:
        """End time of the run, s (``simulation.t_end``)."""
        return float(self.simulation["t_end"])

    @property
    def macro_step(self) -> float:
        """Communication step H, s (``simulation.macro_step``)."""
        return float(self.simulation["macro_step"])

    @property
    def fmi_version(self) -> int:
        """FMI version of the controller FMU, 2 or 3 (``simulation.fmi_version``)."""
        return int(self.simulation["fmi_version"])


# ---------------------------------------------------------------- built-ins and paths

def builtin_scenarios() -> dict[str, Path]:
    """Built-in scenario names -> file paths (package data ``cosim/scenarios``)."""
    root = resources.files("cosim") / "scenarios"
    return {Path(str(p)).stem: Path(str(p)) for p in sorted(root.iterdir(), key=lambda p: p.name) if p.name.endswith(".toml")}


def scenario_path(name_or_path: str | Path) -> Path:
    """Resolve a built-in scenario name or a path to a ``.toml`` file."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        if not p.is_file():
            raise ScenarioError(f"scenario file not found: {p}")
        return p
    builtins = builtin_scenarios()
    if str(name_or_path) not in builtins:
        raise ScenarioError(
            f"unknown scenario {str(name_or_path)!r}: use one of {', '.join(builtins)} (see `cosim scenarios`) "
            "or a path to a .toml file"
        )
    return builtins[str(name_or_path)]


def file_stem(path: str | Path) -> str:
    """A scenario file's default name: its stem, without a ``.cosim`` part (``my.cosim.toml``, a
    pytest item, is ``my``), as its ``name``, its ``cosim test`` case and its result folder."""
    return Path(path).stem.removesuffix(".cosim")


# ---------------------------------------------------------------- overrides

def parse_override(text: str) -> tuple[str, Any]:
    """Parse ``key=value`` (``value`` is a TOML value; a bare word is taken as a string)."""
    if "=" not in text:
        raise ScenarioError(f"override {text!r}: expected key=value, e.g. controller.kP=0.3")
    key, value = text.split("=", 1)
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise ScenarioError(f"override {text!r}: empty key")
    value = value.strip()
    try:
        parsed = tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value
    return key, parsed


def apply_overrides(raw: dict[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Return a deep copy of ``raw`` with dotted-key ``overrides`` applied."""
    out = copy.deepcopy(raw)
    for key, value in overrides.items():
        parts = key.split(".")
        node = out
        for i, part in enumerate(parts[:-1]):
            nxt = node.get(part)
            if nxt is None:
                nxt = node[part] = {}
            elif not isinstance(nxt, dict):
                raise ScenarioError(f"override {key}: '{'.'.join(parts[:i + 1])}' is not a table")
            node = nxt
        node[parts[-1]] = value
    return out


# ---------------------------------------------------------------- validation helpers

def _num(v: Any, key: str, where: str, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ScenarioError(f"{where}: '{key}' must be a finite number, got {v!r}")
    if positive and v <= 0:
        raise ScenarioError(f"{where}: '{key}' must be > 0, got {v!r}")
    if nonneg and v < 0:
        raise ScenarioError(f"{where}: '{key}' must be >= 0, got {v!r}")
    return float(v)


def _validate_simulation(tab: Any, where: str) -> dict[str, Any]:
    if not isinstance(tab, dict):
        raise ScenarioError(f"{where}: 'simulation' must be a table")
    sim = dict(SIMULATION_DEFAULTS)
    for key, v in tab.items():
        k = f"simulation.{key}"
        if key not in SIMULATION_DEFAULTS:
            raise ScenarioError(f"{where}: unknown key '{k}' (allowed: {', '.join(SIMULATION_DEFAULTS)})")
        if key == "fmi_version":
            if v not in (2, 3) or isinstance(v, bool):
                raise ScenarioError(f"{where}: '{k}' must be 2 or 3, got {v!r}")
            sim[key] = int(v)
        elif key == "order":
            if v not in ORDERS:
                raise ScenarioError(f"{where}: '{k}' must be one of {', '.join(ORDERS)}, got {v!r}")
            sim[key] = v
        else:
            sim[key] = _num(v, k, where, positive=True)
    if sim["record_interval"] < sim["macro_step"]:
        sim["record_interval"] = sim["macro_step"]
    return sim


def _param_value(var: Any, value: Any, robot: Any, key: str, where: str) -> list:
    """Convert a scenario value for FMU parameter ``var`` to a flat list of the FMU type."""
    from fmu_controller.variables import E_METHODS, MJ_MODES, TASKS, resolve_shape, start_values

    shape = resolve_shape(var, robot)
    n = int(np.prod(shape)) if shape else 1
    enums = {"task": TASKS, "Mj_mode": MJ_MODES, "E_method": E_METHODS}.get(var.name)

    def scalar(x: Any, k: str) -> Any:
        if var.type == "Boolean":
            if not isinstance(x, bool):
                raise ScenarioError(f"{where}: '{k}' must be true or false, got {x!r}")
            return x
        if var.type == "Integer":
            if enums is not None and isinstance(x, str):
                if x not in enums:
                    raise ScenarioError(f"{where}: '{k}' must be one of {', '.join(enums)}, got {x!r}")
                return enums[x]
            if isinstance(x, bool) or not isinstance(x, int):
                allowed = f" or one of {', '.join(enums)}" if enums else ""
                raise ScenarioError(f"{where}: '{k}' must be an integer{allowed}, got {x!r}")
        else:
            x = _num(x, k, where)
        if var.min is not None and x < var.min:
            raise ScenarioError(f"{where}: '{k}' must be >= {var.min}, got {x!r}")
        if var.max is not None and x > var.max:
            raise ScenarioError(f"{where}: '{k}' must be <= {var.max}, got {x!r}")
        return x

    if not shape:
        return [scalar(value, key)]
    if isinstance(value, dict):
        # sparse form for joint vectors: {q1 = 600, q9 = 600}; other joints keep the FMU start value
        if shape != (robot.nq,):
            raise ScenarioError(f"{where}: '{key}' accepts the table form {{q1 = ...}} only for joint vectors")
        vals = list(start_values(var, robot))
        for jk, jv in value.items():
            if not (jk.startswith("q") and jk[1:].isdigit() and 1 <= int(jk[1:]) <= robot.nq):
                raise ScenarioError(f"{where}: unknown key '{key}.{jk}' (joints are q1..q{robot.nq})")
            vals[int(jk[1:]) - 1] = scalar(jv, f"{key}.{jk}")
        return vals
    if not isinstance(value, list):
        return [scalar(value, key)] * n
    if len(shape) == 2 and len(value) == shape[0] and all(isinstance(r, list) for r in value):
        if any(len(r) != shape[1] for r in value):
            raise ScenarioError(f"{where}: '{key}' rows must have {shape[1]} entries")
        return [scalar(x, key) for r in value for x in r]
    if len(shape) == 2 and shape[0] == shape[1] and len(value) == shape[0]:
        flat = [0.0] * n  # a list of the diagonal
        for i, x in enumerate(value):
            flat[i * shape[1] + i] = scalar(x, key)
        return flat
    if len(value) != n:
        dims = "x".join(str(d) for d in shape)
        hint = " (a list of the diagonal, a list of rows, or all entries row-major)" if len(shape) == 2 else ""
        raise ScenarioError(f"{where}: '{key}' must have {n} entries ({dims}){hint}, got {len(value)}")
    return [scalar(x, key) for x in value]


def _validate_controller(tab: Any, robot: Any, where: str) -> dict[str, list]:
    from fmu_controller.variables import VARIABLES

    if not isinstance(tab, dict):
        raise ScenarioError(f"{where}: 'controller' must be a table")
    params = {v.name: v for v in VARIABLES if v.causality == "parameter"}
    out: dict[str, list] = {}
    for key, value in tab.items():
        if key not in params:
            raise ScenarioError(
                f"{where}: unknown key 'controller.{key}' (FMU parameters: {', '.join(params)})"
            )
        out[key] = _param_value(params[key], value, robot, f"controller.{key}", where)
    return out


def _validate_signals(tab: Any, section: str, signals: dict, sizes: dict, where: str) -> dict[str, list[Profile]]:
    if not isinstance(tab, dict):
        raise ScenarioError(f"{where}: '{section}' must be a table of signals ({', '.join(signals)})")
    out: dict[str, list[Profile]] = {}
    for sig, spec in tab.items():
        if sig not in signals:
            raise ScenarioError(f"{where}: unknown key '{section}.{sig}' (signals: {', '.join(signals)})")
        size = signals[sig] if isinstance(signals[sig], int) else sizes[signals[sig]]
        specs = spec if isinstance(spec, list) else [spec]
        profs = []
        for i, s in enumerate(specs):
            loc = f"{where}: {section}.{sig}" + (f"[{i}]" if isinstance(spec, list) else "")
            try:
                profs.append(parse_profile(s, size, loc))
            except ProfileError as exc:
                raise ScenarioError(str(exc)) from None
        out[sig] = profs
    return out


def _validate_faults(tab: Any, robot: Any, where: str) -> list[dict[str, Any]]:
    from plant_exudyn.options import parse_faults

    if not isinstance(tab, list):
        raise ScenarioError(f"{where}: 'faults' must be an array of tables ([[faults]] with kind = ...)")
    try:
        return parse_faults(robot, tab)
    except ValueError as exc:
        raise ScenarioError(f"{where}: {str(exc).replace('option ', '', 1)}") from None


def _validate_contacts(tab: Any, robot: Any, grasp: str, plant: dict[str, Any], where: str) -> dict[str, Any]:
    """The ``[contacts]`` table, checked by the plant's own validator (``plant_exudyn.contacts``)."""
    from plant_exudyn.contacts import parse_contact_options

    if tab is None:
        return {}
    if not isinstance(tab, dict):
        raise ScenarioError(f"{where}: 'contacts' must be a table ([contacts] with model = 'bonded' or 'friction')")
    if "contacts" in plant:
        raise ScenarioError(f"{where}: 'plant.contacts' is set by the master: declare the contact model as [contacts]")
    checked = dict(tab)
    if checked.get("preload") == "auto":  # the master's default: the normal forces of f_int_ref at the start
        checked.pop("preload")
    try:
        parse_contact_options(checked, robot, grasp, str(plant.get("object", "rigid")))
    except ValueError as exc:
        raise ScenarioError(f"{where}: [{str(exc).replace('contacts.', 'contacts] ', 1)}") from None
    return dict(tab)


def _validate_fmu(value: Any, where: str, base_dir: Path | None) -> Path | None:
    """The ``fmu`` key: a path to a ``.fmu`` file, relative to the scenario file's folder (existence is checked by the run)."""
    if value is None:
        return None
    if not isinstance(value, str) or not value.lower().endswith(".fmu"):
        raise ScenarioError(f"{where}: 'fmu' must be the path of a .fmu file (relative to the scenario file), "
                            f"got {value!r}")
    p = Path(value).expanduser()
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    return p


_GRASP_KIND = {"two_hand": "rigid", "three_finger": "point"}


def _load_scenario_robot(raw: dict[str, Any], where: str, base_dir: Path | None) -> tuple[str, RobotModel]:
    """``(robot, model)``: the robot name or resolved URDF path, loaded with the contact frames."""
    from robot_model.urdf import CONTACT_KINDS, load_robot

    robot_name = raw.get("robot", "two_arm_humanoid")
    if not isinstance(robot_name, str) or not robot_name:
        raise ScenarioError(f"{where}: 'robot' must be a robot name or a URDF path")
    if robot_name.lower().endswith(".urdf"):
        p = Path(robot_name).expanduser()
        if not p.is_absolute() and base_dir is not None:
            p = base_dir / p
        robot_name = str(p.resolve())
    frames = raw.get("contact_frames")
    if frames is not None and (not isinstance(frames, list) or not all(isinstance(f, str) for f in frames)
                               or not frames):
        raise ScenarioError(f"{where}: 'contact_frames' must be a non-empty list of link names, "
                            f"e.g. [\"tool0\", \"tool1\"], got {frames!r}")
    kind = raw.get("contact_kind")
    if kind is not None and kind not in CONTACT_KINDS:
        raise ScenarioError(f"{where}: 'contact_kind' must be one of {', '.join(CONTACT_KINDS)}, got {kind!r}")
    if kind is not None and frames is None:
        raise ScenarioError(f"{where}: 'contact_kind' applies to 'contact_frames', which is not set")
    if kind is None and frames is not None:
        kind = _GRASP_KIND.get(raw.get("grasp"), "rigid")
    try:
        return robot_name, load_robot(robot_name, frames, kind)
    except (ValueError, FileNotFoundError) as exc:
        raise ScenarioError(f"{where}: 'robot': {exc}") from None


def validate(raw: dict[str, Any], source: str, base_dir: Path | None = None) -> Scenario:
    """Validate a raw scenario dictionary (from TOML) into a :class:`Scenario`.

    ``base_dir``: folder a relative URDF path in ``robot`` is resolved against (the scenario
    file's folder; default: the working directory).
    """

    where = source
    for key in raw:
        if key not in TOP_KEYS:
            raise ScenarioError(f"{where}: unknown key '{key}' (allowed: {', '.join(TOP_KEYS)})")
    name = raw.get("name", file_stem(source))
    desc = raw.get("description", "")
    if not isinstance(name, str) or not isinstance(desc, str):
        raise ScenarioError(f"{where}: 'name' and 'description' must be strings")
    robot_name, robot = _load_scenario_robot(raw, where, base_dir)
    grasp = raw.get("grasp", robot.grasp)
    if grasp not in GRASPS:
        raise ScenarioError(f"{where}: 'grasp' must be one of {', '.join(GRASPS)}, got {grasp!r}")
    if robot.n_contacts == 0:
        raise ScenarioError(f"{where}: 'robot': {robot.urdf_path} has no contact frames: name its contact links "
                            "rigid_contact_*/point_contact_* or set contact_frames = [\"link\", ...]")
    if grasp != robot.grasp:
        raise ScenarioError(f"{where}: 'grasp' = {grasp!r} does not match the robot's {robot.contact_kind} contacts "
                            f"(use grasp = {robot.grasp!r}" + (", or contact_kind" if robot.contact_frames else "") + ")")
    sim = _validate_simulation(raw.get("simulation", {}), where)
    plant = raw.get("plant", {})
    if not isinstance(plant, dict):
        raise ScenarioError(f"{where}: 'plant' must be a table of plant options")
    if "faults" in plant:
        raise ScenarioError(f"{where}: 'plant.faults' is set by the master: declare the faults as [[faults]] tables")
    controller = _validate_controller(raw.get("controller", {}), robot, where)
    sizes = robot.sizes
    refs = _validate_signals(raw.get("references", {}), "references", REFERENCE_SIGNALS, sizes, where)
    dist = _validate_signals(raw.get("disturbances", {}), "disturbances", DISTURBANCE_SIGNALS, sizes, where)
    faults = _validate_faults(raw.get("faults", []), robot, where)
    contacts = _validate_contacts(raw.get("contacts"), robot, grasp, plant, where)
    from .expect import parse_expect

    expect = parse_expect(raw.get("expect", []), where, sim, base_dir, windows=False)  # windows: cosim test
    fmu = _validate_fmu(raw.get("fmu"), where, base_dir)
    return Scenario(name, desc, source, robot_name, grasp, sim, dict(plant), controller, refs, dist, raw, faults, robot,
                    base_dir, expect, fmu, contacts)


def load_scenario(scenario: str | Path | Mapping[str, Any] | Scenario, overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Load and validate a scenario.

    Parameters
    ----------
    scenario
        A built-in name (``cosim scenarios``), a path to a ``.toml`` file, a raw dictionary
        with the file's structure, or an already loaded :class:`Scenario` (overrides are
        then applied to its raw form).
    overrides
        Dotted keys to values, e.g. ``{"controller.kP": 0.3, "simulation.t_end": 2.0}``.

    Raises
    ------
    ScenarioError
        Naming the key and the file for unknown keys and bad values.
    """
    base_dir = None
    if isinstance(scenario, Scenario):
        raw, source = scenario.raw, scenario.source
        base_dir = scenario.base_dir
    elif isinstance(scenario, Mapping):
        raw, source = dict(scenario), "<dict>"
    else:
        path = scenario_path(scenario)
        source = str(path)
        base_dir = path.resolve().parent
        try:
            raw = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    if overrides:
        raw = apply_overrides(raw, overrides)
        source = f"{source} (with --set {', '.join(f'{k}={v!r}' for k, v in overrides.items())})"
    return validate(raw, source, base_dir)
