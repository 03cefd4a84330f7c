"""setuptools hook: build the controller FMUs at install time.

All metadata lives in pyproject.toml.  This file only extends ``build_py`` so that both

* ``pip install .``     -> the FMUs are built into ``<build_lib>/fmu_controller/fmus/`` and
                           shipped in the wheel as package data, and
* ``pip install -e .``  -> the FMUs are built into the source tree's ``fmu_controller/fmus/``
                           (which the editable install points to),

one ``<robot>_fmi2.fmu`` / ``<robot>_fmi3.fmu`` per shipped robot.  A C compiler and fmpy
(for the FMI headers; a build requirement in pyproject.toml) are needed.  If the build
fails the install fails with the compiler's message; set ``FMU_CONTROLLER_SKIP_FMUS=1`` to
install without prebuilt FMUs (``fmu_controller.fmu_path`` then builds them on first use).
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent


class build_py_with_fmus(build_py):
    """``build_py`` that also builds the FMUs of every shipped robot."""

    def run(self) -> None:
        super().run()
        if os.environ.get("FMU_CONTROLLER_SKIP_FMUS"):
            self.announce("FMU_CONTROLLER_SKIP_FMUS set: not building the FMUs", level=2)
            return
        if getattr(self, "editable_mode", False):
            out = ROOT / "fmu_controller" / "fmus"
        else:
            out = Path(self.build_lib) / "fmu_controller" / "fmus"
        sys.path.insert(0, str(ROOT))
        try:
            from fmu_controller.package import build_fmus  # noqa: PLC0415
        finally:
            sys.path.pop(0)
        for path in build_fmus(out):
            print(f"built {path}", flush=True)


setup(cmdclass={"build_py": build_py_with_fmus})
