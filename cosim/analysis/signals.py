"""Signal names of the linear models: vector signals as scalar labels, and the connection table.

Vector signals are flattened to ``name[i]`` labels with 0-based indices, so :func:`control.interconnect`
connects the plant and the controller by name (the names of :mod:`cosim.connections`).
"""
from __future__ import annotations



__all__ = ['labels', 'default_connections']


def labels(name: str, n: int) -> list[str]:
    """Scalar signal labels ``name[0] .. name[n-1]`` of a vector signal."""
    return [f"{name}[{i}]" for i in range(n)]


def default_connections() -> tuple[dict[str, str], dict[str, str]]:
    """The connection table: (plant measurement -> FMU input, FMU output -> plant input).

    Read from :mod:`cosim.connections` (``PLANT_TO_FMU``, ``FMU_TO_PLANT``); the identity
    map on ``q, qd, f`` and ``tau`` if that module is missing.
    """
    try:  # the master's table, when it exists
        from .. import connections as _c  # type: ignore
        meas = {c.source: c.target for c in _c.PLANT_TO_FMU}
        cmd = {c.source: c.target for c in _c.FMU_TO_PLANT}
        if meas and cmd:
            return meas, cmd
    except (ImportError, AttributeError):  # pragma: no cover - until the master lands
        pass
    return {"q": "q", "qd": "qd", "f": "f"}, {"tau": "tau"}
