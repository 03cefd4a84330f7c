"""`cosim converge`: differences between macro-step levels, observed order, Richardson estimate."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim.converge import analyze_convergence, convergence_study, run_convergence

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("p", [1.0, 2.0])
def test_known_order_and_richardson_on_synthetic_series(p):
    # x_H(t) = x*(t) + C H^p g(t): the successive differences halve (p = 1) or quarter (p = 2) exactly
    Hs = [0.004 / 2 ** k for k in range(4)]
    t = np.arange(0, 1.0 + 1e-12, 0.004)
    cols = ["t", "q1", "q2", "object_position_x", "f_int_12"]
    C = 3.0
    series = []
    for H in Hs:
        g = np.sin(3 * t)
        e = C * H ** p
        data = np.column_stack([t, 0.1 * t + e * g, np.cos(t), 0.5 + e * g, 20 + e * 1e3 * g])
        series.append((data, cols))
    a = analyze_convergence(series, Hs, commanded=[0], at=[0.5])
    cmd = a["groups"]["commanded joints"]
    assert cmd["elements"] == ["q1"] and a["groups"]["free joints"]["elements"] == ["q2"]
    for g, scale in (("commanded joints", 180 / math.pi), ("object position", 1e3), ("f_int", 1e3)):
        r = a["groups"][g]
        assert r["observed_order"] == pytest.approx([p, p], abs=1e-6)
        gmax = np.max(np.abs(np.sin(3 * t)))
        # Richardson from the two coarsest levels recovers the true error at H
        assert r["richardson_error_at_H"] == pytest.approx(scale * C * Hs[0] ** p * gmax, rel=1e-6)
        assert r["diff_vs_finest"][0] == pytest.approx(scale * C * (Hs[0] ** p - Hs[-1] ** p) * gmax, rel=1e-6)
    # the free joint does not change with H: no difference, no order
    fr = a["groups"]["free joints"]
    assert fr["diff_vs_finest"] == [0.0, 0.0, 0.0] and fr["observed_order"] == [None, None]
    assert fr["richardson_order_assumed"] and not cmd["richardson_order_assumed"]
    at = cmd["at"]["0.5"]["q1"]
    assert at[0] == pytest.approx(180 / math.pi * C * (Hs[0] ** p - Hs[-1] ** p) * abs(math.sin(1.5)), rel=1e-6)


def test_levels_scale_the_plant_step_alike():
    st, info = convergence_study("paper-position-only-mj-identity", 3, {"simulation.t_end": 0.01})
    assert info["macro_steps_s"] == [0.0005, 0.00025, 0.000125]
    assert info["substeps"] == 2  # the automatic RK4 step at the start pose is 0.25 ms (docs/plant.md)
    assert [pt.params for pt in st.points()] == [
        {"simulation.macro_step": h, "plant.step_size": h / 2} for h in info["macro_steps_s"]]
    assert info["commanded_joints"] == [0, 8]  # q1 and q9
    # H = 0.125 ms is below the automatic plant step: one plant step per macro step, at every level
    _, info = convergence_study("paper-position-only", 2, {"simulation.t_end": 0.01})
    assert info["substeps"] == 1 and info["plant_steps_s"] == [0.000125, 0.0000625]


def test_gauss_seidel_coupling_is_first_order_and_the_documented_q14_figures(tmp_path):
    """A short real run: the zero-order-hold coupling error of a Gauss-Seidel co-simulation is O(H).

    The run is causal, so the first 0.1 s of the documented 5 s study (docs/studies.md) are these
    runs: q14 differs from H = 0.0625 ms by 0.099/0.045/0.015 deg at t = 0.1 s (asserted to 5e-4 deg).
    """
    res = run_convergence("paper-position-only-mj-identity", tmp_path, levels=4,
                          overrides={"simulation.t_end": 0.1}, at=[0.1], progress=False)
    assert all(r["status"] == "ok" for r in res["runs"])
    assert res["macro_steps_s"] == [0.0005, 0.00025, 0.000125, 0.0000625]
    for g in ("free joints", "commanded joints", "object position", "f_int"):
        for p in res["groups"][g]["observed_order"]:
            assert 0.75 < p < 1.6, (g, res["groups"][g]["observed_order"])
    q14 = res["groups"]["free joints"]["at"]["0.1"]["q14"]
    assert q14 == pytest.approx([0.099, 0.045, 0.015], abs=5e-4)
    s = json.loads((tmp_path / "converge.json").read_text())
    assert s["groups"]["free joints"]["largest_element"] == "q14"
    assert (tmp_path / "converge.png").stat().st_size > 10_000
    for r in res["runs"]:
        run = json.loads((tmp_path / "runs" / r["point_id"] / "summary.json").read_text())
        assert run["macro_step"] == r["simulation.macro_step"]


def test_cli_converge_rejects_one_level(tmp_path):
    r = subprocess.run([sys.executable, "-m", "cosim", "converge", "object-push", "--out", str(tmp_path),
                        "--levels", "1"], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 1 and "--levels" in r.stderr
