"""Which of Exudyn's compiled modules the plant runs on: the fast build unless told otherwise.

Exudyn ships two builds of its C++ core: ``exudynCPP`` (range-checked) and ``exudynCPPfast``
(no range checks, AVX2).  The module is chosen once per process, at the first
``import exudyn``.  The plant takes the fast build by default, because it halves the cost of
the integration that bounds every co-simulation (``docs/plant.md``, section Exudyn build):

* nothing said (no ``EXUDYN_MODULE`` in the environment, no ``sys.exudynFast``): fast;
* ``EXUDYN_MODULE=standard`` (any value other than ``fast``): the range-checked build, e.g. to
  find an indexing error in a new model;
* ``EXUDYN_MODULE=fast`` or ``sys.exudynFast`` set in code before the import: as asked.

Exudyn falls back to the range-checked build by itself where the fast one cannot load (no AVX2,
no fast module in the wheel); :func:`module_name` reports what was loaded, and every run's
``summary.json`` records it (``plant_engine``).
"""
from __future__ import annotations

import contextlib
import io
import os
import sys
from types import ModuleType

__all__ = ["ENV", "select_module", "load_exudyn", "module_name", "engine_description"]

#: The environment variable Exudyn reads (``fast`` or anything else for the standard build).
ENV = "EXUDYN_MODULE"


def select_module() -> None:
    """Ask for Exudyn's fast build, unless the user chose already or Exudyn is imported.

    Cheap and idempotent: sets ``sys.exudynFast = True`` only if ``exudyn`` is not imported yet,
    ``sys.exudynFast`` is not set and ``EXUDYN_MODULE`` is not in the environment.
    """
    if "exudyn" in sys.modules or hasattr(sys, "exudynFast") or ENV in os.environ:
        return
    sys.exudynFast = True


def load_exudyn() -> ModuleType:
    """Import Exudyn with the module choice of :func:`select_module` and return it.

    The note Exudyn prints on stdout when it loads the fast build is swallowed (a co-simulation
    command's output is its own); its note that a requested fast build could not be loaded is
    passed on to stderr.
    """
    if "exudyn" in sys.modules:
        return sys.modules["exudyn"]
    select_module()
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        import exudyn
    text = buf.getvalue()
    if "not loaded" in text:  # fast asked for, regular loaded: say why once
        print(text.strip(), file=sys.stderr)
    return exudyn


def module_name() -> str:
    """``"fast"`` or ``"standard"``: the compiled module of the imported Exudyn (imports it)."""
    exu = load_exudyn()
    return "fast" if getattr(exu, "_compiledModuleName", "") == "exudynCPPfast" else "standard"


def engine_description() -> str:
    """``"exudyn <version> (<module>)"``, e.g. ``"exudyn 1.13.6 (fast)"`` (for run summaries)."""
    exu = load_exudyn()
    return f"exudyn {exu.__version__} ({module_name()})"
