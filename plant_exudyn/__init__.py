"""Exudyn plant of the object impedance project: arms (kinematic tree), object, compliant contacts.

Public API (see ``docs/architecture.md``, section Plant, and ``docs/plant.md``)::

    from plant_exudyn import build_plant
    plant = build_plant("two_arm_humanoid", "two_hand", **options)
    plant.step(tau, 0.0005); m = plant.measure()
"""
from .engine import select_module

select_module()  # before any import of exudyn: the fast build unless the user chose (engine.py)

from .errors import PlantError  # noqa: E402
from .plant import GRASPS, Plant, build_plant  # noqa: E402

__all__ = ["build_plant", "Plant", "PlantError", "GRASPS"]
