"""Build the controller's C core as a shared library and load it with ctypes (tests only).

Libraries are cached per (robot, sources) for the test session in a temporary folder.
"""
from __future__ import annotations

import ctypes
import tempfile
from functools import lru_cache
from pathlib import Path

import numpy as np

from fmu_controller.build import CORE_SOURCES, compile_library

_TMP = Path(tempfile.mkdtemp(prefix="clib_"))

DOUBLE_P = ctypes.POINTER(ctypes.c_double)


@lru_cache(maxsize=None)
def core_library(robot: str, sources: tuple[str, ...] = CORE_SOURCES) -> ctypes.CDLL:
    """Compile ``sources`` (plus the generated robot/variable files) for ``robot`` and load it.

    With the law among the sources, the test hooks (``TEST_SOURCES``) are compiled in too.
    """
    tag = "_".join(Path(s).stem for s in sources)
    out = _TMP / f"lib_{Path(robot).stem}_{tag}.so"
    compile_library(robot, out, fmi_version=None, sources=list(sources), test_hooks="law.c" in sources)
    return ctypes.CDLL(str(out))


def ptr(a: np.ndarray) -> "ctypes._Pointer":
    """Pointer to the data of a C-contiguous float64 array."""
    assert a.dtype == np.float64 and a.flags["C_CONTIGUOUS"]
    return a.ctypes.data_as(DOUBLE_P)
