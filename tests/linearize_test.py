"""Tests of cosim.linearize: finite-difference linearization of plant and controller.

Oracles: the analytic Jacobians of the toy plant/controller (cosim.linear_toys), the
nonlinear Exudyn plant itself (one-step prediction), and the structure of the servo
integral of the real FMU (d tau / d z = (kI / kP) d tau / d f_int_ref).
"""
import numpy as np
import pytest

from cosim.linear_toys import ToyController, ToyGraspPlant
from cosim.linearize import StateCodec, linearize_controller, linearize_plant, phi1, rotation_vector


def _toy():
    p, c = ToyGraspPlant(), ToyController()
    m = p.measure()
    for k in ("q", "qd", "f"):
        c.set_input(k, m[k])
    c.set_input("q_ref", m["q"])
    c.set_input("f_int_ref", [1.0])
    return p, c


@pytest.mark.parametrize("delta", [1e-4, 5e-4])
def test_toy_plant_matches_analytic_jacobians(delta):
    p, _ = _toy()
    lp = linearize_plant(p, [0.3, -0.2], delta=delta)
    A, B, C = p.analytic_abcd()
    assert lp.state_names == ["q[0]", "q[1]", "qd[0]", "qd[1]", "p", "pd"]
    assert np.allclose(lp.sys.A, A, rtol=0, atol=1e-6 * np.abs(A).max())
    assert np.allclose(lp.sys.B, B, atol=1e-8)
    assert np.allclose(lp.sys.C[:6], C, atol=1e-6 * np.abs(C).max())
    assert lp.sys.input_labels == ["tau[0]", "tau[1]"]
    assert lp.sys.output_labels[:6] == ["q[0]", "q[1]", "qd[0]", "qd[1]", "f[0]", "f[1]"]
    assert p.get_state()["time"] == 0.0  # state restored


def test_toy_controller_gains_and_integral():
    _, c = _toy()
    lc = linearize_controller(c, 0.0, 1e-3)
    # analytic: tau = Kp (q_ref - q) - Kd qd + f + s (kP e + kI z), e = f_int_ref - (f0 - f1)
    s = np.array([1.0, -1.0])
    D = np.zeros((2, 9))
    D[:, 0:2] = -c.Kp * np.eye(2)
    D[:, 2:4] = -c.Kd * np.eye(2)
    D[:, 4:6] = np.eye(2) - c.kP * np.outer(s, [1.0, -1.0])
    D[:, 6:8] = c.Kp * np.eye(2)
    D[:, 8] = c.kP * s
    assert np.allclose(lc.D, D, atol=1e-6)
    assert np.allclose(lc.Cz[:, 0], c.kI * s, rtol=1e-6)
    Ez = np.zeros(9)
    Ez[4:6] = [-1.0, 1.0]
    Ez[8] = 1.0
    assert np.allclose(lc.Ez[0], Ez, atol=1e-8)


def test_no_integral_states_when_kI_zero():
    p, c = _toy()
    c.kI = 0.0
    lc = linearize_controller(c, 0.0, 1e-3)
    assert lc.sys.nstates == 0 and lc.Cz.shape == (2, 0)


@pytest.mark.parametrize("state", [np.arange(4.0), {"time": 1.0, "a": np.ones(2), "b": 3.0, "nq": 2, "tau": np.zeros(2)},
                                   {"time": 0.0, "system": [np.ones(3), np.zeros(3), np.zeros(0), np.zeros(0), np.ones(1)]}])
def test_state_codec_roundtrip(state):
    c = StateCodec(state)
    x = c.to_vector(state)
    s2 = c.from_vector(x + 1.0)
    assert np.allclose(c.to_vector(s2), x + 1.0)
    if isinstance(state, dict):
        assert "nq" not in c.names and "tau" not in c.names and s2["time"] == state["time"]


def test_state_codec_errors():
    with pytest.raises(TypeError, match="get_state"):
        StateCodec("not a state")
    with pytest.raises(ValueError, match="expected 4"):
        StateCodec(np.zeros(4)).from_vector(np.zeros(3))


def test_phi1_and_rotation_vector():
    M = np.array([[0.0, 1.0], [-4.0, -0.4]])
    ref = np.linalg.solve(M, __import__("scipy.linalg").linalg.expm(M) - np.eye(2))
    assert np.allclose(phi1(M), ref)
    from scipy.spatial.transform import Rotation
    v = np.array([0.3, -0.2, 0.5])
    assert np.allclose(rotation_vector(Rotation.from_rotvec(v).as_matrix()), v)


# ---------------------------------------------------------------- the real plant and FMU
@pytest.fixture(scope="module")
def exudyn_plant():
    pytest.importorskip("exudyn")
    from plant_exudyn import build_plant
    return build_plant("two_arm_humanoid", "two_hand")


def test_exudyn_plant_linearization_predicts_a_step(exudyn_plant):
    """The linear model's one-step prediction matches the nonlinear plant for a small perturbation."""
    import scipy.linalg as sla
    p = exudyn_plant
    tau0 = np.zeros(p.nq)
    lp = linearize_plant(p, tau0)
    assert lp.sys.nstates == 40  # 14 joints + 6 object coordinates, positions and velocities
    assert lp.eig_rel_change < 0.05  # doubling delta moves no eigenvalue by more than 5 %
    s0 = p.get_state()
    codec = StateCodec(s0)
    x0 = codec.to_vector(s0)
    rng = np.random.default_rng(1)
    dx = np.zeros_like(x0)
    dx[lp.kept] = 1e-5 * rng.standard_normal(lp.kept.size)
    du = 1e-2 * rng.standard_normal(p.nq)
    H = 2e-3
    p.step(tau0, H)
    xn = codec.to_vector(p.get_state())
    p.set_state(codec.from_vector(x0 + dx))
    p.step(tau0 + du, H)
    xp = codec.to_vector(p.get_state())
    p.set_state(s0)
    A, B = lp.sys.A, lp.sys.B
    Phi = sla.expm(A * H)
    Gam = H * phi1(A * H) @ B
    pred = Phi @ dx[lp.kept] + Gam @ du
    actual = (xp - xn)[lp.kept]
    assert np.linalg.norm(pred - actual) < 0.02 * np.linalg.norm(actual)


@pytest.fixture(scope="module")
def fmu_op():
    from cosim.linear_scenario import FmuController, operating_point
    try:
        op = operating_point("paper-position-only", {"simulation.fmi_version": 2, "controller.kI": 0.5})
    except Exception as exc:  # pragma: no cover - FMU not buildable here
        pytest.skip(f"controller FMU not available: {exc}")
    yield op, FmuController(op.fmu, op.inputs(), ["tau", "f_int", "y_est", "yd_est"])
    op.close()


def test_fmu_linearization_gain_and_integral(fmu_op):
    op, ctrl = fmu_op
    H = op.scenario.macro_step
    a = linearize_controller(ctrl, 0.0, H, eps=1e-6)
    b = linearize_controller(ctrl, 0.0, H, eps=1e-5)
    scale = np.abs(a.D).max()
    assert np.allclose(a.D, b.D, atol=1e-4 * scale)  # FD converged
    assert a.Cz.shape[1] == 1  # one pair, kI > 0
    sl = a.input_groups["f_int_ref"]
    dtau_dref = a.D[:, sl][:, 0]
    # the servo acts through kP e + kI z: d tau / d z = (kI / kP) d tau / d f_int_ref
    assert np.allclose(a.Cz[:, 0], (0.5 / 0.2) * dtau_dref, atol=1e-4 * np.abs(dtau_dref).max())
    # z' = f_int_ref - f_int: unit gain on the reference
    assert a.Ez[0, sl.start] == pytest.approx(1.0)
    ctrl.free_states()


def test_fmi2_and_fmi3_linearizations_agree():
    from cosim.linear_scenario import FmuController, operating_point
    D = {}
    for v in (2, 3):
        try:
            op = operating_point("paper-position-only", {"simulation.fmi_version": v})
        except Exception as exc:  # pragma: no cover - FMU not buildable here
            pytest.skip(f"FMI {v} FMU not available: {exc}")
        try:
            ctrl = FmuController(op.fmu, op.inputs(), ["tau", "f_int"])
            D[v] = linearize_controller(ctrl, 0.0, op.scenario.macro_step).D
            ctrl.free_states()
        finally:
            op.close()
    assert np.allclose(D[2], D[3], rtol=0, atol=1e-9 * np.abs(D[2]).max())
