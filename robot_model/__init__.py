"""The robot model shared by the controller FMU, the Exudyn plant and the master.

* :mod:`robot_model.urdf`: the one URDF loader (:class:`~robot_model.urdf.RobotModel`,
  :func:`~robot_model.urdf.load_robot`, the shipped robots, the documented start pose).
* ``robot_model/robots/*.urdf``: the shipped robot descriptions, the single source of truth.
* :mod:`robot_model.so3`: the SO(3) helpers (rotation vector, xyz Euler angles, skew,
  fingertip-triangle frame), one implementation for the plant, the master and the analysis.
* ``robot_model/c`` (``mat3.[ch]``, ``rbd.[ch]``): the robot's C rigid-body model, compiled
  into the controller FMU and into the plant's contact kernel; :mod:`robot_model.codegen`
  generates its tables (``robot_data.[ch]``) from the URDF and :mod:`robot_model.cbuild`
  compiles it (the one compiler lookup and ``CFLAGS``).

This package depends on numpy only; ``fmu_controller``, ``plant_exudyn`` and ``cosim`` import
from it and never from each other for anything about the robot.
"""
from __future__ import annotations

from .urdf import (
    GRASPS,
    SHIPPED_ROBOTS,
    Contact,
    Joint,
    RobotModel,
    documented_q0,
    load_robot,
    robot_urdf_path,
)

__all__ = [
    "GRASPS",
    "SHIPPED_ROBOTS",
    "Contact",
    "Joint",
    "RobotModel",
    "documented_q0",
    "load_robot",
    "robot_urdf_path",
]
