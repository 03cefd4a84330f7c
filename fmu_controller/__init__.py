"""Multi-priority object impedance controller as an FMI 2.0 / 3.0 co-simulation FMU.

The C99 controller core lives in ``c/``; this package holds the single sources of truth
(robot URDFs, variable declaration) and the tooling that generates, compiles and packages
the FMUs.  Typical use::

    from fmu_controller import fmu_path
    fmu = fmu_path("two_arm_humanoid", 2)     # prebuilt FMU, or built on demand

Command line: ``python -m fmu_controller build --out DIR [--robot NAME|URDF ...]``.
"""
from .package import build_fmu, build_fmus, fmu_path

__all__ = ["fmu_path", "build_fmu", "build_fmus"]
