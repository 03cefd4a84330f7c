"""SSP 1.0 export of a scenario's controller: ``python -m cosim export-ssp SCENARIO --out DIR``.

``DIR/<scenario>.ssp`` is a zip archive (SSP 1.0, System Structure and Parameterization) with

``SystemStructure.ssd``
    One system holding one component, ``controller``: the controller FMU, with a connector
    per FMI scalar input and output (its ports, in ``variables.py`` order, units declared in
    ``ssd:Units``); a ``DefaultExperiment`` with the scenario's start and stop time and, as a
    ``com.opensimulationplatform`` annotation, its macro step (libcosim reads its fixed step
    from there); and a ``ParameterBinding`` whose ``source`` is the SSV below, so a master
    applies the parameters when it loads the system.
``resources/<model>.fmu``
    The controller FMU (``fmu_controller.fmu_path`` unless another one is given).
``resources/<scenario>.ssv``
    The scenario's ``[controller]`` parameters as an SSV parameter set, one parameter per
    FMI 2 scalar, names relative to the component (no ``prefix``).

Decisions (see ``docs/cosim.md``, "The FMU in other masters"):

* Only the FMI 2 FMU is exported.  SSP 1.0 parameter values are scalars, while the FMI 3
  FMU has array variables (``Kj``, ``Mo``), and the SSP masters at hand (libcosim, fmpy.ssp)
  load FMI 1/2 components only.
* Only the controller is in the system: the Exudyn plant is not an FMU.  The ports are there
  for the user to connect their own plant.
* Enumeration parameters (``task``, ``Mj_mode``, ``E_method``) are written as ``ssv:Integer``:
  libcosim's SSP reader takes Real, Integer, Boolean and String values only, and FMI 2
  enumerations are set as integers anyway.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Any, Mapping, Sequence

__all__ = ["NS", "COMPONENT", "export_ssp", "system_structure", "parameter_values"]

#: XML namespaces (SSP 1.0 and the OSP annotation libcosim reads); the prefixes are part of
#: the contract, libcosim's reader matches them literally.
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
#: Name of the controller component in the SSD.
COMPONENT = "controller"

for _p, _u in NS.items():
    ET.register_namespace(_p, _u)

_ZIP_DATE = (2020, 1, 1, 0, 0, 0)
_FMI2_SSC = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean"}


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _text(root: ET.Element) -> str:
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _literal(var_type: str, value: Any) -> str:
    if var_type == "Boolean":
        return "true" if bool(value) else "false"
    if var_type == "Integer":
        return str(int(value))
    return repr(float(value))


def parameter_values(controller: Mapping[str, Sequence[Any]], robot: Any, name: str) -> str:
    """SSV 1.0 document of the parameters ``controller`` (FMU base name -> flat values).

    Parameters
    ----------
    controller
        Parameters as :attr:`cosim.scenario.Scenario.controller` holds them.
    robot
        The :class:`~robot_model.urdf.RobotModel` (FMI 2 scalar names).
    name
        Name of the parameter set.
    """
    from fmu_controller.model_description import scalar_names
    from fmu_controller.variables import VARIABLES

    by_name = {v.name: v for v in VARIABLES}
    root = ET.Element(_q("ssv", "ParameterSet"), version="1.0", name=name)
    params = ET.SubElement(root, _q("ssv", "Parameters"))
    for base, values in controller.items():
        var = by_name[base]
        names = scalar_names(var, robot)
        values = list(values)
        if len(values) != len(names):
            raise ValueError(f"parameter {base!r} has {len(values)} values, the FMU has {len(names)} elements")
        for n, v in zip(names, values):
            p = ET.SubElement(params, _q("ssv", "Parameter"), name=n)
            attrs = {"value": _literal(var.type, v)}
            if var.type == "Real" and var.unit:
                attrs["unit"] = var.unit
            ET.SubElement(p, _q("ssv", _FMI2_SSC[var.type]), attrs)
    used = sorted({by_name[b].unit for b in controller if by_name[b].type == "Real" and by_name[b].unit})
    _units(root, "ssv", used)
    return _text(root)


def _units(root: ET.Element, prefix: str, used: Sequence[str]) -> None:
    from fmu_controller.model_description import UNITS

    if not used:
        return
    units = ET.SubElement(root, _q(prefix, "Units"))
    for u in used:
        el = ET.SubElement(units, _q("ssc", "Unit"), name=u)
        ET.SubElement(el, _q("ssc", "BaseUnit"), {k: str(e) for k, e in UNITS[u].items()})


def system_structure(robot: Any, name: str, fmu_source: str, ssv_source: str | None, start_time: float,
                     stop_time: float, step_size: float, description: str = "") -> str:
    """SSD 1.0 document: the controller component, its ports, the parameter binding, the experiment.

    Parameters
    ----------
    robot
        The :class:`~robot_model.urdf.RobotModel` of the FMU.
    name
        System (and SSD) name.
    fmu_source, ssv_source
        Paths of the FMU and the SSV inside the archive (``ssv_source=None``: no binding).
    start_time, stop_time, step_size
        The ``DefaultExperiment`` and its fixed step (OSP annotation).
    description
        System description.
    """
    from fmu_controller.model_description import scalar_names
    from fmu_controller.variables import VARIABLES

    root = ET.Element(_q("ssd", "SystemStructureDescription"), version="1.0", name=name,
                      generationTool="cosim export-ssp")
    system = ET.SubElement(root, _q("ssd", "System"), {"name": name, **({"description": description} if description else {})})
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    comp = ET.SubElement(elements, _q("ssd", "Component"), name=COMPONENT, type="application/x-fmu-sharedlibrary",
                         source=fmu_source)
    conns = ET.SubElement(comp, _q("ssd", "Connectors"))
    used: set[str] = set()
    for var in VARIABLES:
        if var.causality not in ("input", "output"):
            continue
        for n in scalar_names(var, robot):
            c = ET.SubElement(conns, _q("ssd", "Connector"), name=n, kind=var.causality)
            attrs = {}
            if var.type == "Real" and var.unit:
                attrs["unit"] = var.unit
                used.add(var.unit)
            ET.SubElement(c, _q("ssc", _FMI2_SSC[var.type]), attrs)
    if ssv_source is not None:
        pbs = ET.SubElement(comp, _q("ssd", "ParameterBindings"))
        ET.SubElement(pbs, _q("ssd", "ParameterBinding"), type="application/x-ssp-parameter-set", source=ssv_source)
    _units(root, "ssd", sorted(used))
    de = ET.SubElement(root, _q("ssd", "DefaultExperiment"), startTime=repr(float(start_time)),
                       stopTime=repr(float(stop_time)))
    ann = ET.SubElement(ET.SubElement(de, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                        type="com.opensimulationplatform")
    alg = ET.SubElement(ann, _q("osp", "Algorithm"))
    ET.SubElement(alg, _q("osp", "FixedStepAlgorithm"), baseStepSize=repr(float(step_size)))
    return _text(root)


def _add(zf: zipfile.ZipFile, arcname: str, data: bytes) -> None:
    info = zipfile.ZipInfo(arcname, date_time=_ZIP_DATE)
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = 0o644 << 16
    zf.writestr(info, data)


def export_ssp(scenario: Any, out_dir: str | Path, *, fmu: str | Path | None = None,
               overrides: Mapping[str, Any] | None = None, fmi_version: int = 2) -> Path:
    """Write ``out_dir/<scenario name>.ssp`` and return its path.

    Parameters
    ----------
    scenario
        Built-in scenario name, ``.toml`` path, dictionary or :class:`~cosim.scenario.Scenario`.
    out_dir
        Output directory (created).
    fmu
        Controller FMU to ship (default: the built FMI 2 FMU of the scenario's robot).
    overrides
        Dotted-key overrides (``--set``), e.g. ``{"controller.kP": 0.3}``.
    fmi_version
        Must be 2 (see the module docstring).

    Raises
    ------
    cosim.scenario.ScenarioError
        Bad scenario, or an FMI version other than 2.
    FileNotFoundError
        ``fmu`` does not exist.
    """
    from fmu_controller.model_description import model_identifier

    from .master import default_fmu_path
    from .scenario import ScenarioError, load_scenario

    sc = load_scenario(scenario, overrides)
    if fmi_version != 2:
        raise ScenarioError(f"{sc.source}: export-ssp writes SSP 1.0 with the FMI 2 FMU (SSP 1.0 parameter "
                            f"values are scalars; the FMI 3 FMU has arrays), got FMI {fmi_version}")
    robot = sc.robot_model
    fmu_file = Path(fmu) if fmu is not None else default_fmu_path(sc.robot_model, 2)
    if not fmu_file.is_file():
        raise FileNotFoundError(f"controller FMU not found: {fmu_file}")
    from fmpy import read_model_description

    md = read_model_description(str(fmu_file), validate=False)
    if md.fmiVersion != "2.0":
        raise ScenarioError(f"{fmu_file}: export-ssp needs the FMI 2 controller FMU, this one is FMI {md.fmiVersion}")
    model = model_identifier(robot, 2)
    fmu_arc, ssv_arc = f"resources/{model}.fmu", f"resources/{sc.name}.ssv"
    ssd = system_structure(robot, sc.name, fmu_arc, ssv_arc if sc.controller else None, 0.0, sc.t_end,
                           sc.macro_step, sc.description)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    target = out / f"{sc.name}.ssp"
    part = target.with_name(target.name + ".part")
    try:
        with zipfile.ZipFile(part, "w") as zf:
            _add(zf, "SystemStructure.ssd", ssd.encode())
            _add(zf, fmu_arc, fmu_file.read_bytes())
            if sc.controller:
                _add(zf, ssv_arc, parameter_values(sc.controller, robot, f"{sc.name} [controller]").encode())
        part.replace(target)
    finally:
        part.unlink(missing_ok=True)
    return target
