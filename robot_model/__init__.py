"""The robot model shared by the controller FMU, the Exudyn plant and the master.

* :mod:`robot_model.urdf`: the one URDF loader (:class:`~robot_model.urdf.RobotModel`,
  :func:`~robot_model.urdf.load_robot`, the shipped robots, the documented start pose).
* ``robot_model/robots/*.urdf``: the shipped robot descriptions, the single source of truth.
* :mod:`robot_model.so3`: the SO(3) helpers (rotation vector, xyz Euler angles, skew,
  fingertip-triangle frame), one implementation for the plant, the master and the analysis.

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
