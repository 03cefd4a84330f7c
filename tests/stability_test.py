"""Tests of cosim.analysis (loops, modes, report, scenario linearization) and `cosim linearize`.

Oracles: python-control's interconnect of the same blocks; co-simulation runs of the toy
systems (tests/linear_toys.py) and of the real Exudyn plant + controller FMU (cosim.master);
the analytic object impedance 3 s^2 + 30 s + 200 = 0 (DESIGN.md sec. 3); a finite
difference of the real sampled loop (measure -> FMU doStep -> plant step) as a whole.
"""
import json

import numpy as np
import pytest

import control as ct

from linear_toys import ToyController, ToyGraspPlant, toy_cosim
from cosim.analysis.controller_linearization import linearize_controller
from cosim.analysis.plant_linearization import linearize_plant
from cosim.analysis.plant_state import StateCodec
from cosim.analysis.loops import (LoopModel, closed_loop_matrix, continuous_closed_loop, discrete_closed_loop,
                                 growth_rate, max_stable_macro_step)
from cosim.analysis.modes import modes
from cosim.analysis.report import write_results
from cosim.scenario import ORDERS


def _toy(fref=1.0):
    p, c = ToyGraspPlant(), ToyController()
    m = p.measure()
    for k in ("q", "qd", "f"):
        c.set_input(k, m[k])
    c.set_input("q_ref", m["q"])
    c.set_input("f_int_ref", [fref])
    return p, c


@pytest.fixture(scope="module")
def toy_loop():
    p, c = _toy()
    lc = linearize_controller(c, 0.0, 1e-3)
    lp = linearize_plant(p, lc.tau0)
    return LoopModel.connect(lp, lc, selection=[1, 0, 0, 0, 0, 0], contact_rows=1)


def _sorted(e):
    return np.array(sorted(e, key=lambda z: (round(z.real, 6), z.imag)))


def test_interconnect_matches_closed_loop_matrix(toy_loop):
    cl = continuous_closed_loop(toy_loop)
    assert np.allclose(_sorted(cl.poles()), _sorted(np.linalg.eigvals(closed_loop_matrix(toy_loop))), atol=1e-8)
    for order in ORDERS:
        d = discrete_closed_loop(toy_loop, 2e-3, order)
        assert d.dt == 2e-3
        ref = np.linalg.eigvals(closed_loop_matrix(toy_loop, 2e-3, order))
        assert np.allclose(_sorted(d.poles()), _sorted(ref), atol=1e-10)
    # Jacobi carries one held torque per joint
    assert closed_loop_matrix(toy_loop, 1e-3, "jacobi").shape[0] == toy_loop.n + toy_loop.nz + toy_loop.m


def test_sampled_loop_tends_to_continuous(toy_loop):
    sc = np.max(np.linalg.eigvals(closed_loop_matrix(toy_loop)).real)
    assert growth_rate(toy_loop, 1e-5) == pytest.approx(sc, rel=1e-2)


def _hf(qd):
    """Amplitude of the step-to-step (second difference) content of the joint velocities, per step."""
    return np.max(np.abs(qd[2:] - 2 * qd[1:-1] + qd[:-2]), axis=1)


#: A run "grows" when its step-to-step amplitude at the end is at least this many times the one at the start.
GROWTH = 2.0


def _growth(a, w):
    """Mean of ``a`` over the last ``w`` steps over its mean over steps 5 .. 5 + w (shorter for a run cut short)."""
    k = min(w, (len(a) - 5) // 2)
    assert k >= 5, f"only {len(a)} steps recorded"
    return float(a[-k:].mean() / a[5:5 + k].mean())


def _run_growth(r, w=30):
    """Growth of a co-simulation result: a failed run must have failed by divergence, and it counts by its data."""
    if r.summary["status"] != "ok":
        assert r.summary["failure"].startswith("diverged"), r.summary["failure"]
    return _growth(_hf(r["qd"]), w)


@pytest.mark.parametrize("order", ORDERS)
def test_toy_max_stable_macro_step_matches_cosim(toy_loop, order):
    Hs = max_stable_macro_step(toy_loop, order)["max_stable_macro_step_s"]
    assert Hs is not None and 1e-4 < Hs < 0.05
    for f, stable in ((0.8, True), (1.2, False)):
        p, c = _toy()
        n = 150
        _, Y = toy_cosim(p, c, f * Hs, n * f * Hs, order, partial=True)
        g = _growth(_hf(Y[:, 2:4]), 20)
        print(f"toy {order}, H = {f} x predicted: growth {g:.3g}")
        assert (g < 1.0) if stable else (g > GROWTH), f"H = {f} x predicted: growth {g:.3g}"


def test_toy_step_response_overlays_cosim(toy_loop):
    """Linear response to a squeeze-reference step vs the (nonlinear) toy co-simulation."""
    H, n, A = 1e-3, 400, 0.2
    p, c = _toy()
    _, Y0 = toy_cosim(p, c, H, n * H, "gauss-seidel")
    p, c = _toy(1.0 + A)
    _, Y1 = toy_cosim(p, c, H, n * H, "gauss-seidel")
    sysd = discrete_closed_loop(toy_loop, H, inputs=["f_int_ref[0]"], outputs=["f[0]", "q[0]"])
    r = ct.forced_response(sysd, T=np.arange(n + 1) * H, U=A * np.ones((1, n + 1)))
    for j, col in ((0, 4), (1, 0)):
        d = Y1[:, col] - Y0[:, col]
        lin = r.outputs[j]
        assert np.sqrt(np.mean((d - lin) ** 2)) / np.ptp(lin) < 0.05


def test_modes_have_damping_and_labels(toy_loop):
    ms = modes(toy_loop)
    assert len(ms) == toy_loop.n + toy_loop.nz
    for e in ms:
        s = complex(*e["s"])
        assert e["wn_rad_s"] == pytest.approx(abs(s))
        if e["damping_ratio"] is not None:
            assert e["damping_ratio"] == pytest.approx(-s.real / abs(s))
    assert any(e["label"].startswith("squeeze") for e in ms)
    d = modes(toy_loop, 1e-3)
    for e in d:  # continuous equivalents are log(z)/H
        z = complex(*e["pole"])
        assert complex(*e["s"]) == pytest.approx(np.log(z) / 1e-3)


def test_bad_arguments(toy_loop):
    with pytest.raises(ValueError, match="order"):
        closed_loop_matrix(toy_loop, 1e-3, "gauss")
    with pytest.raises(ValueError, match="macro step"):
        closed_loop_matrix(toy_loop, -1.0)


def test_write_results(toy_loop, tmp_path):
    res = write_results(tmp_path, toy_loop, 1e-3, meta={"scenario": "toy"})
    poles = json.loads((tmp_path / "poles.json").read_text())
    stab = json.loads((tmp_path / "stability.json").read_text())
    assert len(poles["continuous_poles"]) == len(poles["discrete_poles"]) == toy_loop.n + toy_loop.nz
    assert all(len(p) == 2 for p in poles["discrete_poles"])
    assert stab["max_stable_macro_step_s"] == pytest.approx(res["stability"]["max_stable_macro_step_s"])
    assert (tmp_path / "pole_map.png").stat().st_size > 1000
    assert (tmp_path / "damping_vs_macro_step.png").stat().st_size > 1000


# ---------------------------------------------------------------- the real plant and FMU
#: Linearize the paper experiment at an equilibrium-like start: references at the start values, no squeeze.
EQ = {"simulation.fmi_version": 2, "references.q_ref.value": [0.0, 0.0], "references.f_int_ref.value": 0.0}


@pytest.fixture(scope="module")
def paper_loop():
    from cosim.analysis.scenario_linearization import linearize_scenario
    return linearize_scenario("paper-position-only", EQ)


def test_paper_object_poles_match_analytic(paper_loop):
    loop, _ = paper_loop
    analytic = np.roots([3.0, 30.0, 200.0])  # -5 +- 6.455j (DESIGN.md prints 5.77j: a slip)
    ms = [e for e in modes(loop) if e["label"].startswith("object impedance")]
    s = np.array([complex(*e["s"]) for e in ms])
    for a in analytic:
        close = np.abs(s - a) / abs(a) < 0.05
        assert close.sum() >= 3, f"expected the x, y, z object modes near {a:.3f}, got {np.round(s, 3)}"


def test_sampled_real_loop_matches_fd_of_the_cosim_step(paper_loop):
    """Spectral radius of the model vs a finite difference of measure -> doStep -> plant step."""
    from cosim.analysis.controller_linearization import FmuController
    from cosim.analysis.operating_point import operating_point
    loop, sc = paper_loop
    H = sc.macro_step
    op = operating_point("paper-position-only", EQ)
    try:
        tb, u, y, p, f = op.table, op.u, op.y, op.plant, op.fmu
        ctrl = FmuController(f, op.inputs(), ["tau"])
        tok = ctrl.get_state()
        s0 = p.get_state()
        codec = StateCodec(s0)
        x0 = codec.to_vector(s0)

        def F(x):
            p.set_state(codec.from_vector(x))
            ctrl.set_state(tok)
            tb.copy_measurements(p.measure(), u)
            f.set_inputs()
            f.do_step(0.0, H)
            f.get_outputs()
            p.step(y[tb.output_slice["tau"]].copy(), H)
            return codec.to_vector(p.get_state())

        n = x0.size
        M = np.zeros((n, n))
        for i in range(n):
            e = np.zeros(n)
            e[i] = 1e-6 * max(1.0, abs(x0[i]))
            M[:, i] = (F(x0 + e) - F(x0 - e)) / (2 * e[i])
        ctrl.free_states()
    finally:
        op.close()
    Md = closed_loop_matrix(loop, H, "gauss-seidel")
    assert np.max(np.abs(M - Md)) < 0.01 * np.max(np.abs(M))
    assert np.max(np.abs(np.linalg.eigvals(Md))) == pytest.approx(np.max(np.abs(np.linalg.eigvals(M))), abs=2e-3)


def test_paper_step_response_overlays_cosim(paper_loop):
    """Object response to a 0.5 N step of F_ref[x]: linear model vs co-simulation difference."""
    from cosim.master import run_scenario
    loop, _ = paper_loop
    H, T, A = 5e-4, 0.5, 0.5
    ov = {**EQ, "simulation.record_interval": H}
    kw = dict(t_end=T, macro_step=H, plots=False)
    nom = run_scenario("paper-position-only", overrides=ov, **kw)
    per = run_scenario("paper-position-only", overrides={**ov, "references.F_ref": {"kind": "constant", "index": [1], "value": [A]}}, **kw)
    assert nom.summary["status"] == per.summary["status"] == "ok"
    d = per["object_position"][:, 0] - nom["object_position"][:, 0]
    sysd = discrete_closed_loop(loop, H, inputs=["F_ref[0]"], outputs=["object_position[0]"])
    nT = len(nom.time)
    lin = ct.forced_response(sysd, T=np.arange(nT) * H, U=A * np.ones((1, nT))).outputs.ravel()
    nrms = np.sqrt(np.mean((d - lin) ** 2)) / np.ptp(lin)
    print(f"NRMS linear vs co-simulation (object x, F_ref step): {nrms:.4f}")
    assert np.ptp(lin) > 1e-3  # a visible response (2.5 mm expected)
    assert nrms < 0.05


@pytest.mark.parametrize("order", ORDERS)
def test_paper_max_stable_macro_step_matches_cosim(paper_loop, order):
    from cosim.master import run_scenario
    loop, _ = paper_loop
    Hs = max_stable_macro_step(loop, order)["max_stable_macro_step_s"]
    print(f"predicted largest stable macro step ({order}): {Hs * 1e3:.4f} ms")
    for f, stable in ((0.8, True), (1.2, False)):
        H = f * Hs
        n = 240
        r = run_scenario("paper-position-only", overrides={**EQ, "simulation.record_interval": H, "simulation.order": order},
                         t_end=n * H, macro_step=H, plots=False)
        g = _run_growth(r)
        print(f"paper {order}, H = {f} x predicted: growth {g:.3g} ({r.summary['status']})")
        assert (g < 1.0 and r.summary["status"] == "ok") if stable else (g > GROWTH), \
            f"{order}, H = {f} x {Hs:.3g} s: growth {g:.3g} ({r.summary.get('failure')})"


def test_linearize_command_writes_files(tmp_path):
    from cosim.cli import main
    args_argv = ["linearize", "paper-position-only", "--out", str(tmp_path), "--fmi", "2", "--no-plots",
                 "--no-labels", "--macro-step", "5e-4"]
    assert main(args_argv) == 0
    poles = json.loads((tmp_path / "poles.json").read_text())
    stab = json.loads((tmp_path / "stability.json").read_text())
    assert len(poles["continuous_poles"]) == 40 and poles["macro_step_s"] == 5e-4
    assert 5e-4 < stab["max_stable_macro_step_s"] < 2e-3  # the default 0.5 ms sits inside, 1 ms outside
    op = poles["operating_point"]  # no --t-op: where the run settles
    assert op["converged"] and op["residual_acceleration_inf"] <= op["bound"] and op["t"] > 0.5
    assert poles["t_op_s"] == op["t"]
    assert main(args_argv + ["--t-op", "0.25"]) == 0  # an explicit choice still works
    poles = json.loads((tmp_path / "poles.json").read_text())
    assert poles["t_op_s"] == 0.25 and poles["operating_point"]["method"] == "explicit t_op"
    bad_argv = ["linearize", "paper-position-only", "--out", str(tmp_path), "--set", "controller.nokey=1"]
    assert main(bad_argv) == 1


@pytest.fixture(scope="module")
def paper_loop_settled():
    """The paper experiment as specified, linearized at t = 0.5 s (object weight on the contacts)."""
    from cosim.analysis.scenario_linearization import linearize_scenario
    return linearize_scenario("paper-position-only", {"simulation.fmi_version": 2}, t_op=0.5, label_modes=True)


def test_paper_object_poles_on_the_trajectory(paper_loop_settled):
    loop, _ = paper_loop_settled
    ms = modes(loop)
    obj = np.array([complex(*e["s"]) for e in ms if e["label"] == "object impedance"])
    analytic = np.roots([3.0, 30.0, 200.0])
    assert obj.size == 6  # x, y, z: three pairs, identified by their sensitivity to Mo, Bo, Ko
    for a in analytic:
        assert np.sum(np.abs(obj - a) / abs(a) < 0.05) == 3
    sq = [complex(*e["s"]) for e in ms if e["label"] == "squeeze"]
    assert len(sq) == 2 and all(-70 < z.real < -50 for z in sq)  # ~ s^2 + kP d s + kP k (DESIGN.md sec. 5)
    fast = [complex(*e["s"]) for e in ms if e["label"] == "null-space joints" and complex(*e["s"]).real < -1000]
    assert fast  # the fast null-space damping modes Bj M^-1 (DESIGN.md sec. 6)


# ---------------------------------------------------------------- the continuous plant linearization
def test_paper_closed_loop_continuous_and_one_step_methods_agree(paper_loop):
    """Closed-loop poles with the plant linearized from its rates vs from its RK4 one-step map."""
    from cosim.analysis.scenario_linearization import linearize_scenario
    loop, _ = paper_loop
    assert loop.plant.method == "one-step"  # auto: explicit RK4 plant
    cont, _ = linearize_scenario("paper-position-only", EQ, plant_kwargs={"method": "continuous"})
    assert cont.plant.method == "continuous"
    ea = np.linalg.eigvals(closed_loop_matrix(loop))
    eb = np.linalg.eigvals(closed_loop_matrix(cont))
    # poles faster than 10 rad/s: relative; the slow cluster (drift of the non-equilibrium start, near-defective)
    # moves with the RK4 error of the one-step model (0.6 1/s at h = 0.25 ms, 0.18 1/s at 31 us): absolute
    fast = max(max(np.min(np.abs(y - s)) / abs(s) for s in x if abs(s) >= 10.0) for x, y in ((ea, eb), (eb, ea)))
    slow = max(max(np.min(np.abs(y - s)) for s in x if abs(s) < 10.0) for x, y in ((ea, eb), (eb, ea)))
    h1 = max_stable_macro_step(loop)["max_stable_macro_step_s"]
    h2 = max_stable_macro_step(cont)["max_stable_macro_step_s"]
    print(f"paper closed loop, one-step vs continuous: poles |s| >= 10 rad/s max rel. difference {fast:.4f}, "
          f"slow poles max abs. difference {slow:.3f} 1/s; largest stable macro step {h1 * 1e3:.4f} vs {h2 * 1e3:.4f} ms")
    assert fast < 0.02
    assert slow < 1.5
    assert h2 == pytest.approx(h1, rel=0.02)


@pytest.fixture(scope="module")
def flexible_loop():
    """flexible-squeeze (generalized-alpha plant, stiff beam) linearized at t = 0.5 s (squeeze established)."""
    from cosim.analysis.scenario_linearization import linearize_scenario
    return linearize_scenario("flexible-squeeze", t_op=0.5)


def test_flexible_squeeze_continuous_loop_is_stable(flexible_loop):
    loop, _ = flexible_loop
    assert loop.plant.method == "continuous" and loop.n == 88
    s = np.linalg.eigvals(closed_loop_matrix(loop))
    fast = s[np.abs(s) > 10.0]
    print(f"flexible-squeeze continuous loop: {s.size} poles, fastest |s| {np.max(np.abs(s)):.4g} 1/s, "
          f"max Re (|s| > 10 rad/s) {fast.real.max():.3f}, max Re overall {s.real.max():.3f} 1/s")
    assert np.max(np.abs(s)) > 5e4  # the stiff beam / contact modes are in the model
    assert fast.real.max() < 0.0  # every mode faster than 10 rad/s is damped
    assert s.real.max() < 0.5  # slow drift of the free null-space / object DOFs (Kj = 0, position-only) only
    assert growth_rate(loop, 5e-4) <= max(0.0, s.real.max()) + 0.01  # the default 0.5 ms is stable


def test_flexible_squeeze_max_stable_macro_step_matches_cosim(flexible_loop):
    """0.5 ms and 0.8 x predicted: stable co-simulation; 1.2 x predicted: grows by GROWTH (plant at a 50 us step).

    With the scenario's 0.25 ms generalized-alpha step the co-simulation stays stable at 1.2 x:
    the integrator's numerical damping of the fast arm modes; at 50 us it follows the
    continuous plant that the model describes.
    """
    from cosim.master import run_scenario
    loop, _ = flexible_loop
    Hs = max_stable_macro_step(loop)["max_stable_macro_step_s"]
    print(f"flexible-squeeze predicted largest stable macro step (gauss-seidel): {Hs * 1e3:.4f} ms")
    assert 5e-4 < Hs < 2e-3
    for H, stable, ov in ((5e-4, True, {}), (0.8 * Hs, True, {}), (1.2 * Hs, False, {"plant.step_size": 5e-5})):
        n = 240
        r = run_scenario("flexible-squeeze", overrides={"simulation.record_interval": H, **ov}, t_end=n * H,
                         macro_step=H, plots=False)
        g = _run_growth(r)
        print(f"flexible-squeeze, H = {H:.4g} s: growth {g:.3g} ({r.summary['status']})")
        assert (g < 1.0 and r.summary["status"] == "ok") if stable else (g > GROWTH), \
            f"H = {H:.4g} s: growth {g:.3g} ({r.summary.get('failure')})"


@pytest.mark.filterwarnings("ignore:logm result may be inaccurate")
def test_linearize_command_flexible_squeeze(tmp_path):
    from cosim.cli import main
    # --t-op 0: the settled default costs ~3 min for this plant (its figures: docs/stability.md)
    args_argv = ["linearize", "flexible-squeeze", "--out", str(tmp_path), "--no-plots", "--no-labels", "--t-op", "0"]
    assert main(args_argv) == 0
    poles = json.loads((tmp_path / "poles.json").read_text())
    stab = json.loads((tmp_path / "stability.json").read_text())
    assert poles["plant_linearization_method"] == "continuous" and len(poles["continuous_poles"]) == 88
    assert 5e-4 < stab["max_stable_macro_step_s"] < 2e-3
    forced_argv = ["linearize", "flexible-squeeze", "--out", str(tmp_path), "--no-plots", "--no-labels",
                   "--plant-method", "one-step", "--t-op", "0"]
    assert main(forced_argv) == 1  # no real logm: a clear error, not a crash
