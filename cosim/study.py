"""Study files: the points of a sweep or Monte-Carlo study, read from TOML.

A study names one scenario and the values its keys take at each point::

    scenario = "object-push"          # built-in name, or a path relative to this file
    samples = 20                      # number of random draws (with [random])
    seed = 1                          # seed of the random draws

    [overrides]                       # dotted keys common to all points
    "simulation.t_end" = 2.0

    [grid]                            # dotted keys -> lists of values (Cartesian product)
    "simulation.macro_step" = [0.00025, 0.0005, 0.001]

    [random]                          # dotted keys -> distributions
    "plant.object_mass" = { dist = "normal", mean = 2.0, std = 0.2, min = 0.5 }

    [[expect]]                        # pass criteria of every point (cosim.expect; `cosim test`)
    status = "ok"

Distributions: ``uniform`` (``min``, ``max``), ``normal`` (``mean``, ``std``, optional ``min`` /
``max`` bounds: the draw is clipped into them), ``log-uniform`` (``min`` > 0, ``max``).  With both
``[grid]`` and ``[random]`` the points are their product: every grid point is run with every
random sample.  The random draws depend only on ``seed``, ``samples`` and the ``[random]`` table
(keys in file order), so the same file gives the same points on every machine.

Each point has a stable identifier, :func:`point_id`, a hash of its swept values: the results
table is keyed by it, so a resumed study skips exactly the points already done.

Every error (:class:`StudyError`) names the key and the study file; every point is validated
against the scenario schema before any run starts, and the ``[[expect]]`` tables' syntax
(``cosim test`` checks every point's criteria, the scenario's own and the study's, against its
``t_end`` and the names it records).
"""
from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .scenario import ScenarioError, builtin_scenarios, load_scenario

__all__ = ["StudyError", "Study", "StudyPoint", "DISTRIBUTIONS", "load_study", "study_from_grid", "point_id",
           "study_points", "validate_study", "format_params"]

#: Distribution name -> (required keys, optional keys).
DISTRIBUTIONS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "uniform": (("min", "max"), ()),
    "normal": (("mean", "std"), ("min", "max")),
    "log-uniform": (("min", "max"), ()),
}

_TOP_KEYS = ("scenario", "description", "samples", "seed", "overrides", "grid", "random", "expect")


class StudyError(ScenarioError):
    """A study file is invalid; the message names the key and the file."""


@dataclass
class StudyPoint:
    """One point of a study.

    Attributes
    ----------
    index : int
        Position in the study (grid-major, then sample).
    params : dict
        The swept values of this point (grid keys, then random keys).
    overrides : dict
        ``[overrides]`` merged with ``params``: what the run applies to the scenario.
    id : str
        :func:`point_id` of ``params``.
    """

    index: int
    params: dict[str, Any]
    overrides: dict[str, Any]
    id: str


@dataclass
class Study:
    """A validated study (see the module docstring for the file format)."""

    source: str
    scenario: str
    overrides: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, list] = field(default_factory=dict)
    random: dict[str, dict[str, Any]] = field(default_factory=dict)
    samples: int = 0
    seed: int = 0
    description: str = ""
    cases: list[dict[str, Any]] = field(default_factory=list)
    #: the ``[[expect]]`` tables as written (parsed per point: :func:`cosim.expect.parse_expect`)
    expect: list[dict[str, Any]] = field(default_factory=list)

    @property
    def keys(self) -> list[str]:
        """Swept keys: case keys, grid keys, then random keys."""
        out: list[str] = []
        for c in self.cases:
            out += [k for k in c if k not in out]
        return out + [k for k in self.grid if k not in out] + list(self.random)

    def points(self) -> list[StudyPoint]:
        """All points (see :func:`study_points`)."""
        return study_points(self)


def point_id(params: Mapping[str, Any]) -> str:
    """Stable identifier of a point: 16 hex digits of the SHA-256 of its swept values.

    The values are serialized as canonical JSON (sorted keys, ``repr`` of floats), so the same
    values give the same id on every machine and in every Python session.
    """
    text = json.dumps({k: params[k] for k in sorted(params)}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _finite(v: Any, key: str, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise StudyError(f"{where}: '{key}' must be a finite number, got {v!r}")
    return float(v)


def _check_dist(key: str, spec: Any, where: str) -> dict[str, Any]:
    k = f"random.\"{key}\""
    if not isinstance(spec, dict):
        raise StudyError(f"{where}: '{k}' must be a table like {{ dist = \"normal\", mean = 2.0, std = 0.2 }}")
    dist = spec.get("dist")
    if dist not in DISTRIBUTIONS:
        raise StudyError(f"{where}: '{k}.dist' must be one of {', '.join(DISTRIBUTIONS)}, got {dist!r}")
    req, opt = DISTRIBUTIONS[dist]
    for name in spec:
        if name != "dist" and name not in req + opt:
            raise StudyError(f"{where}: unknown key '{k}.{name}' ({dist} takes {', '.join(req + opt)})")
    for name in req:
        if name not in spec:
            raise StudyError(f"{where}: '{k}' ({dist}) needs '{name}'")
    out: dict[str, Any] = {"dist": dist}
    for name in req + opt:
        if name in spec:
            out[name] = _finite(spec[name], f"{k}.{name}", where)
    lo, hi = out.get("min"), out.get("max")
    if lo is not None and hi is not None and not lo < hi:
        raise StudyError(f"{where}: '{k}': min = {lo} must be < max = {hi}")
    if dist == "normal" and out["std"] <= 0:
        raise StudyError(f"{where}: '{k}.std' must be > 0, got {out['std']}")
    if dist == "log-uniform" and out["min"] <= 0:
        raise StudyError(f"{where}: '{k}.min' must be > 0 for log-uniform, got {out['min']}")
    return out


def _resolve_scenario(name: Any, base: Path | None, where: str) -> str:
    if not isinstance(name, str) or not name:
        raise StudyError(f"{where}: 'scenario' must be a built-in scenario name or a path to a .toml file")
    if name in builtin_scenarios() and not name.endswith(".toml"):
        return name
    p = Path(name)
    if base is not None and not p.is_absolute():
        p = base / p
    if not p.is_file():
        raise StudyError(f"{where}: 'scenario' = {name!r}: neither a built-in scenario (see `cosim scenarios`) "
                         f"nor a file ({p} not found)")
    return str(p)


def validate_study(study: Study, validate: bool = True) -> Study:
    """Check a study's tables (and, with ``validate``, every point against the scenario); returns it.

    Raises
    ------
    StudyError
        Naming the key and the study's source.
    """
    where = study.source
    for key, vals in study.grid.items():
        if not isinstance(vals, list) or not vals:
            raise StudyError(f"{where}: 'grid.\"{key}\"' must be a non-empty list of values")
        if len({json.dumps(v, sort_keys=True) for v in vals}) != len(vals):
            raise StudyError(f"{where}: 'grid.\"{key}\"' repeats a value")
    dup = set(study.grid) & set(study.random)
    if dup:
        raise StudyError(f"{where}: key '{sorted(dup)[0]}' is both in [grid] and in [random]")
    if study.random and study.samples < 1:
        raise StudyError(f"{where}: 'samples' must be an integer >= 1 when [random] is given")
    if not study.grid and not study.random and not study.cases:
        raise StudyError(f"{where}: a study needs a [grid] or a [random] table")
    if study.cases and study.grid:
        raise StudyError(f"{where}: a study has either explicit cases or a [grid], not both")
    if validate:
        from .expect import parse_expect

        base = Path(where).resolve().parent if Path(where).is_file() else None
        for pt in study_points(study):
            try:
                sc = load_scenario(study.scenario, pt.overrides)
            except StudyError:
                raise
            except ScenarioError as exc:
                raise StudyError(f"{where}: point {pt.index} ({format_params(pt.params)}): {exc}") from None
            try:
                parse_expect(study.expect, f"{where} (point {pt.index}: {format_params(pt.params)})", sc.simulation, base,
                             windows=False)
            except ScenarioError as exc:
                raise StudyError(str(exc)) from None
    return study


def format_params(params: Mapping[str, Any]) -> str:
    """A point's swept values as its messages name it: ``controller.kP = 0.2, contacts.mu = 0.5``."""
    return ", ".join(f"{k} = {v!r}" for k, v in params.items())


def load_study(path: str | Path, validate: bool = True, overrides: Mapping[str, Any] | None = None) -> Study:
    """Read and validate a study file.

    Parameters
    ----------
    path
        The ``.toml`` study file.
    validate
        Also check every point against the scenario schema (default).
    overrides
        Dotted keys applied on top of the file's ``[overrides]`` (the command line's ``--set``,
        ``--t-end`` ...).

    Raises
    ------
    StudyError
        Naming the key and the file.
    """
    p = Path(path)
    where = str(p)
    if not p.is_file():
        raise StudyError(f"study file not found: {p}")
    try:
        raw = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"{where}: not valid TOML: {exc}") from None
    for key in raw:
        if key not in _TOP_KEYS:
            raise StudyError(f"{where}: unknown key '{key}' (allowed: {', '.join(_TOP_KEYS)})")
    if "scenario" not in raw:
        raise StudyError(f"{where}: missing key 'scenario' (a built-in name or a path relative to the study file)")
    scenario = _resolve_scenario(raw["scenario"], p.parent, where)
    for tab in ("overrides", "grid", "random"):
        if tab in raw and not isinstance(raw[tab], dict):
            raise StudyError(f"{where}: '{tab}' must be a table of quoted dotted keys, e.g. \"controller.kP\" = ...")
    for tab in ("overrides", "grid", "random"):
        for key, val in raw.get(tab, {}).items():
            if isinstance(val, dict) and tab != "random":
                raise StudyError(f"{where}: '{tab}.{key}' is a table: quote dotted keys, e.g. \"{key}.x\" = ...")
    samples = raw.get("samples", 0)
    seed = raw.get("seed", 0)
    for name, v in (("samples", samples), ("seed", seed)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise StudyError(f"{where}: '{name}' must be an integer >= 0, got {v!r}")
    if samples and "random" not in raw:
        raise StudyError(f"{where}: 'samples' = {samples} needs a [random] table")
    desc = raw.get("description", "")
    if not isinstance(desc, str):
        raise StudyError(f"{where}: 'description' must be a string")
    rnd = {k: _check_dist(k, v, where) for k, v in raw.get("random", {}).items()}
    expect = raw.get("expect", [])
    if not isinstance(expect, list) or not all(isinstance(t, dict) for t in expect):
        raise StudyError(f"{where}: 'expect' must be an array of tables ([[expect]] with metric, signal, status "
                         "or baseline = ...)")
    study = Study(where, scenario, {**raw.get("overrides", {}), **dict(overrides or {})}, {k: list(v) if isinstance(v, list) else v
                                                                    for k, v in raw.get("grid", {}).items()},
                  rnd, int(samples), int(seed), desc, expect=[dict(t) for t in expect])
    return validate_study(study, validate)


def study_from_grid(scenario: str | Path, grid: Mapping[str, Sequence[Any]], overrides: Mapping[str, Any] | None = None,
                    source: str = "<command line>", validate: bool = True) -> Study:
    """A grid study built in code or from ``--param KEY=V1,V2`` (no file).

    Raises
    ------
    StudyError
        For an empty or repeated value list, or a point the scenario rejects.
    """
    study = Study(source, str(scenario), dict(overrides or {}), {k: list(v) for k, v in grid.items()})
    return validate_study(study, validate)


def _draw(rng: np.random.Generator, spec: Mapping[str, Any], n: int) -> np.ndarray:
    d = spec["dist"]
    if d == "uniform":
        x = rng.uniform(spec["min"], spec["max"], n)
    elif d == "log-uniform":
        x = np.exp(rng.uniform(math.log(spec["min"]), math.log(spec["max"]), n))
    else:
        x = rng.normal(spec["mean"], spec["std"], n)
        x = np.clip(x, spec.get("min", -np.inf), spec.get("max", np.inf))
    return x


def study_points(study: Study) -> list[StudyPoint]:
    """The points of a study: the grid's Cartesian product (or the explicit cases) times the random samples.

    Random values come from ``numpy.random.default_rng(seed)``, drawn key after key (file
    order), ``samples`` values each, so they depend on nothing but the file.
    """
    import itertools

    gkeys = list(study.grid)
    grid_pts = [dict(zip(gkeys, vals)) for vals in itertools.product(*(study.grid[k] for k in gkeys))] or [{}]
    if study.cases:  # explicit points (keys varied together, e.g. a macro step and the plant step)
        grid_pts = [dict(c) for c in study.cases]
    if study.random:
        rng = np.random.default_rng(study.seed)
        draws = {k: _draw(rng, spec, study.samples) for k, spec in study.random.items()}
        rnd_pts = [{k: float(draws[k][i]) for k in study.random} for i in range(study.samples)]
    else:
        rnd_pts = [{}]
    out = []
    for g in grid_pts:
        for r in rnd_pts:
            params = {**g, **r}
            out.append(StudyPoint(len(out), params, {**study.overrides, **params}, point_id(params)))
    return out
