"""Which C files make up the controller: the one list the build and the FMU description share.

:mod:`fmu_controller.build` compiles these files and :mod:`fmu_controller.model_description`
lists them in the FMU's ``SourceFiles`` / ``buildDescription.xml``; both import this module,
which imports neither, so the dependency runs one way (``build`` -> ``model_description`` ->
``sources``).
"""
from __future__ import annotations

__all__ = ["CORE_SOURCES", "GENERATED_SOURCES", "TEST_SOURCES", "TEST_FILES", "CMAKE_FILE", "fmi_wrapper_sources",
           "source_files"]

#: Hand-written sources of the controller core (no FMI dependency).
CORE_SOURCES: tuple[str, ...] = ("linalg.c", "mat3.c", "rbd.c", "eig_extremes.c", "tree_ltl.c", "law_pinv.c",
                                 "law.c", "model.c")
#: Sources generated for each robot (:mod:`fmu_controller.codegen`).
GENERATED_SOURCES: tuple[str, ...] = ("robot_data.c", "model_vars.c")
#: Test-only C files (entry points for the ctypes tests): compiled into the core library of
#: the tests when asked for (``test_hooks=True``), never into an FMU nor copied into its sources.
TEST_SOURCES: tuple[str, ...] = ("test_hooks.c",)
TEST_FILES: tuple[str, ...] = ("test_hooks.c", "test_hooks.h")
#: The CMake build of the core and the FMI libraries (copied next to the sources and
#: shipped in an FMU's sources/; docs/architecture.md "Building the C code without Python").
CMAKE_FILE = "CMakeLists.txt"


def fmi_wrapper_sources(fmi_version: int) -> list[str]:
    """Hand-written sources of the FMI ``fmi_version`` wrapper.

    Parameters
    ----------
    fmi_version : int
        2 or 3.

    Returns
    -------
    list of str
        The version-independent core ``fmu_common.c``, its directional derivatives
        ``fmu_derivative.c``, and the thin API layer ``fmi2.c`` / ``fmi3.c``.
    """
    if fmi_version not in (2, 3):
        raise ValueError(f"fmi_version must be 2 or 3, got {fmi_version!r}")
    return ["fmu_common.c", "fmu_derivative.c", f"fmi{fmi_version}.c"]


def source_files(fmi_version: int) -> list[str]:
    """C files in the FMU's ``sources/`` that are compiled to rebuild the binary.

    Parameters
    ----------
    fmi_version : int
        2 or 3.

    Returns
    -------
    list of str
        Core, generated and FMI wrapper sources, in compile order.
    """
    return [*CORE_SOURCES, *GENERATED_SOURCES, *fmi_wrapper_sources(fmi_version)]
