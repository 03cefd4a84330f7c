"""Scenario files as TOML text for the tests of ``cosim test``, the port check and the pytest plugin.

:func:`pushed_grasp` is the short run those tests share: the paper's two-hand grasp with the
position-only task and ``f*_12 = 20 N``, pushed by 10 N along z from ``push_time``.  Its drift
is known to be far below 0.5 m and far above 1 um over 0.1-0.3 s, so criteria set on either side
of it have a known outcome.
"""
from __future__ import annotations

__all__ = ["pushed_grasp"]


def pushed_grasp(name: str, *, t_end: float, push_time: float = 0.05, fmu: str | None = None,
                 expect: str = "") -> str:
    """The pushed two-hand grasp as scenario TOML text.

    Parameters
    ----------
    name
        the scenario's ``name``.
    t_end
        simulated time [s].
    push_time
        when the 10 N push along z starts [s].
    fmu
        the ``fmu`` key (a path relative to the file), or None for the built FMU.
    expect
        TOML text appended after the tables (``[[expect]]`` criteria).

    Returns
    -------
    str
        the file's text; each table header (``[controller]`` ...) is on a line of its own, so a
        test may insert keys after it.
    """
    fmu_line = f'fmu = "{fmu}"\n' if fmu is not None else ""
    return (f'name = "{name}"\n'
            'robot = "two_arm_humanoid"\n'
            f"{fmu_line}"
            "[simulation]\n"
            f"t_end = {t_end!r}\n"
            "record_interval = 0.002\n"
            "[controller]\n"
            'task = "position_only"\n'
            "[references.f_int_ref]\n"
            'kind = "constant"\n'
            "value = 20.0\n"
            "[disturbances.object_wrench]\n"
            'kind = "step"\n'
            f"time = {push_time!r}\n"
            "index = [2]\n"
            "after = [10.0]\n"
            f"{expect}")
