"""Files and plots of the linear analysis: ``poles.json``, ``stability.json``, the pole map and the
damping against the macro step.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..results import _jsonable
from .loops import LoopModel, max_stable_macro_step
from .modes import damping_sweep, modes

__all__ = ['write_results', 'plot_pole_map', 'plot_damping_vs_H', 'UNSTABLE_LIMIT']

#: Real part (1/s) above which ``poles.json`` lists a continuous mode as unstable and ``cosim linearize`` names it.
UNSTABLE_LIMIT = 0.5


def plot_pole_map(path: Path, cont: list[dict], disc: list[dict], H: float, title: str = "") -> None:
    """Pole map: continuous poles and the continuous equivalents of the sampled loop's poles."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(12, 5))
    cats = sorted({e["label"] for e in cont} | {e["label"] for e in disc})
    colors = {c: f"C{i % 10}" for i, c in enumerate(cats)}
    for e in cont:
        ax[0].plot(e["s"][0], e["s"][1], "x", color=colors[e["label"]], ms=8)
    for e in disc:
        ax[0].plot(e["s"][0], e["s"][1], "o", mfc="none", color=colors[e["label"]], ms=7)
    for c in cats:
        ax[0].plot([], [], "s", color=colors[c], label=c)
    ax[0].plot([], [], "kx", label="continuous loop")
    ax[0].plot([], [], "ko", mfc="none", label=f"sampled, log(z)/H, H = {H * 1e3:g} ms")
    ax[0].set_xscale("symlog", linthresh=1.0)
    ax[0].axvline(0.0, color="k", lw=0.5)
    ax[0].set_xlabel("Re s [1/s]")
    ax[0].set_ylabel("Im s [rad/s]")
    ax[0].legend(fontsize=7, loc="best")
    ax[0].set_title("s-plane " + title)
    th = np.linspace(0, 2 * np.pi, 400)
    ax[1].plot(np.cos(th), np.sin(th), "k-", lw=0.5)
    for e in disc:
        ax[1].plot(e["pole"][0], e["pole"][1], "o", mfc="none", color=colors[e["label"]])
    ax[1].set_aspect("equal")
    ax[1].set_xlabel("Re z")
    ax[1].set_ylabel("Im z")
    ax[1].set_title(f"z-plane, H = {H * 1e3:g} ms")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_damping_vs_H(path: Path, Hs: Sequence[float], sweep: dict[str, list], stab: dict[str, Any]) -> None:
    """Smallest damping ratio per mode group against the macro step, and the spectral radius."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for k, v in sorted(sweep.items()):
        y = np.array([np.nan if x is None else x for x in v], float)
        ax[0].semilogx(np.asarray(Hs) * 1e3, y, ".-", label=k)
    ax[0].axhline(0.0, color="k", lw=0.5)
    ax[0].set_ylabel("smallest damping ratio")
    ax[0].set_title("not shown: modes slower than 2 rad/s and modes unstable in the continuous loop", fontsize=9)
    ax[0].set_ylim(-1.05, 1.05)
    ax[0].legend(fontsize=7)
    Hsw = np.asarray(stab["sweep_H_s"]) * 1e3
    ax[1].loglog(Hsw, stab["sweep_spectral_radius"], ".-")
    ax[1].axhline(1.0, color="k", lw=0.5)
    if stab.get("max_stable_macro_step_s"):
        for a in ax:
            a.axvline(stab["max_stable_macro_step_s"] * 1e3, color="r", ls="--", lw=1)
    ax[1].set_xlabel("macro step H [ms]")
    ax[1].set_ylabel("spectral radius of the sampled loop")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_results(out_dir: str | Path, loop: LoopModel, H: float, order: str = "gauss-seidel",
                  meta: dict[str, Any] | None = None, plots: bool = True,
                  sweep_kwargs: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write ``poles.json``, ``stability.json`` and the plots to ``out_dir``; return both dicts."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cont = modes(loop)
    disc = modes(loop, H, order)
    poles = {
        **(meta or {}),
        "macro_step_s": H,
        "order": order,
        "n_states_plant": loop.n,
        "n_states_controller": loop.nz,
        "plant_eig_rel_change_2delta": loop.plant.eig_rel_change,
        "plant_delta_s": loop.plant.delta,
        "continuous_poles": [e["s"] for e in cont],
        "discrete_poles": [e["pole"] for e in disc],
        "discrete_poles_continuous_equivalent": [e["s"] for e in disc],
        "continuous_modes": cont,
        "discrete_modes": disc,
        "label_counts": _counts(cont),
        "max_real_part_1_s": max(e["s"][0] for e in cont),
        "unstable_limit_1_s": UNSTABLE_LIMIT,
        "modes_above_unstable_limit": [{"label": e["label"], "s": e["s"], "wn_rad_s": e["wn_rad_s"]}
                                       for e in cont if e["s"][0] > UNSTABLE_LIMIT],
    }
    stab = max_stable_macro_step(loop, order, **(sweep_kwargs or {}))
    stab = {**(meta or {}), **stab, "spectral_radius_at_macro_step": float(np.max(np.abs([complex(*p) for p in poles["discrete_poles"]]))),
            "macro_step_s": H}
    other = "jacobi" if order == "gauss-seidel" else "gauss-seidel"
    o2 = max_stable_macro_step(loop, other, **(sweep_kwargs or {}))
    stab[f"max_stable_macro_step_s_{other.replace('-', '_')}"] = o2["max_stable_macro_step_s"]
    (out / "poles.json").write_text(json.dumps(_jsonable(poles), indent=1))
    (out / "stability.json").write_text(json.dumps(_jsonable(stab), indent=1))
    if plots:
        plot_pole_map(out / "pole_map.png", cont, disc, H, (meta or {}).get("scenario", ""))
        Hs = np.geomspace(max(1e-5, H / 20), (stab["max_stable_macro_step_s"] or H) * 1.5, 25)
        plot_damping_vs_H(out / "damping_vs_macro_step.png", Hs, damping_sweep(loop, Hs, order), stab)
    return {"poles": poles, "stability": stab}


def _counts(ms: list[dict]) -> dict[str, int]:
    c: dict[str, int] = {}
    for e in ms:
        c[e["label"]] = c.get(e["label"], 0) + 1
    return c
