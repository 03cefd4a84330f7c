"""Signal names of the linear models: vector signals as scalar labels, and the connection table.

Vector signals are flattened to ``name[i]`` labels with 0-based indices, so :func:`control.interconnect`
connects the plant and the controller by name (the names of :mod:`cosim.connections`).
"""
from __future__ import annotations

__all__ = ['labels', 'default_connections']


def labels(name: str, n: int) -> list[str]:
    """Scalar signal labels ``name[0] .. name[n-1]`` of a vector signal.

    Parameters
    ----------
    name
        Base name of the signal.
    n
        Number of scalars.

    Returns
    -------
    list of str
    """
    return [f"{name}[{i}]" for i in range(n)]


def default_connections() -> tuple[dict[str, str], dict[str, str]]:
    """The connection table: (plant measurement -> FMU input, FMU output -> plant input).

    Returns
    -------
    tuple of dict
        ``PLANT_TO_FMU`` and ``FMU_TO_PLANT`` of :mod:`cosim.connections` as name maps.
    """
    from ..connections import FMU_TO_PLANT, PLANT_TO_FMU

    return {c.source: c.target for c in PLANT_TO_FMU}, {c.source: c.target for c in FMU_TO_PLANT}
