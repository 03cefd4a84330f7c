"""Tests of cosim.protocols: the Exudyn plant, the FMU wrapper and the test doubles satisfy the contracts.

Oracles: ``isinstance`` on the runtime-checkable protocols, and for :meth:`Plant.state_rate` the
plant's own time stepping (a forward difference of ``step`` over one tiny internal step).
"""
import numpy as np
import pytest

from linear_toys import ToyController, ToyGraspPlant

from cosim.protocols import CoSimFMU, FaultPlant, LeanPlant, Plant, SampledController


@pytest.fixture(scope="module")
def moving_plant():
    """The paper plant 20 ms after a torque step: contacts stressed, joints and object moving."""
    from plant_exudyn import build_plant
    p = build_plant("two_arm_humanoid", "two_hand")
    p.step(0.5 * np.ones(p.nq), 0.02)
    return p


def test_plants_satisfy_the_plant_protocol(moving_plant):
    assert isinstance(moving_plant, Plant)
    assert isinstance(ToyGraspPlant(), Plant)
    assert not isinstance(object(), Plant)


def test_the_exudyn_plant_is_lean_and_injects_faults(moving_plant):
    """The master takes the lean measurement path and accepts [[faults]] only for such plants."""
    assert isinstance(moving_plant, LeanPlant) and isinstance(moving_plant, FaultPlant)
    assert not isinstance(ToyGraspPlant(), LeanPlant)  # measured with measure() every step
    assert not isinstance(ToyGraspPlant(), FaultPlant)


def test_faults_need_a_fault_plant(tmp_path):
    """A scenario with [[faults]] on a plant that cannot inject them is a scenario error, not silence."""
    from cosim.master import CoSimulation
    from cosim.scenario import ScenarioError, load_scenario

    sc = load_scenario("object-push", {"simulation.t_end": 0.01,
                                       "faults": [{"kind": "torque_saturation"}]})

    def toy_factory(*args, **kwargs):
        return ToyGraspPlant()

    with pytest.raises(ScenarioError, match="FaultPlant"):
        CoSimulation(sc, plant_factory=toy_factory).run()


def test_fmu_wrappers_satisfy_their_protocols():
    from cosim.analysis.controller_linearization import FmuController
    from cosim.fmu_io import ControllerFMU
    from cosim.master import default_fmu_path
    f = ControllerFMU(default_fmu_path("two_arm_humanoid", 2), 2)
    try:
        assert isinstance(f, CoSimFMU)
        f.instantiate(0.0)
        assert isinstance(FmuController(f, {"q": np.zeros(f.size("q"))}, ["tau"]), SampledController)
    finally:
        f.close()
    assert isinstance(ToyController(), SampledController)


def test_state_vector_is_the_vector_of_get_state(moving_plant):
    from cosim.analysis.plant_state import StateCodec
    p = moving_plant
    s = p.get_state()
    assert np.array_equal(p.state_vector(), StateCodec(s).to_vector(s))


def test_state_rate_matches_a_step_and_leaves_the_state(moving_plant):
    """x' from Exudyn's equations vs (x(t + dt) - x(t)) / dt of the plant's own RK4 step, dt = 1 us."""
    p = moving_plant
    tau = 0.5 * np.ones(p.nq)
    s0 = p.get_state()
    x0 = p.state_vector()
    xd = p.state_rate(x0, tau)
    assert np.array_equal(p.state_vector(), x0)  # the state is left as it was
    dt = 1e-6
    p.step(tau, dt)
    fd = (p.state_vector() - x0) / dt
    p.set_state(s0)
    n = x0.size // 2
    err_c = np.max(np.abs(fd[:n] - xd[:n])) / np.max(np.abs(xd[:n]))
    err_v = np.max(np.abs(fd[n:] - xd[n:])) / np.max(np.abs(xd[n:]))
    print(f"state_rate vs forward difference of step (1 us): coordinates {err_c:.2e}, velocities {err_v:.2e}")
    assert err_c < 1e-3 and err_v < 1e-2  # forward difference: O(dt |x''|)
    # the object rotation coordinates move with Jr^-1 omega, not with omega
    obj = slice(p.nq + 3, p.nq + 6)
    assert np.allclose(fd[obj], xd[obj], rtol=0, atol=1e-3 * max(1e-6, np.max(np.abs(xd[obj]))) + 1e-9)


def test_state_rate_does_not_change_the_continuation(moving_plant):
    p = moving_plant
    tau = 0.5 * np.ones(p.nq)
    s0 = p.get_state()
    p.step(tau, 1e-3)
    ref = p.state_vector()
    p.set_state(s0)
    p.state_rate(p.state_vector() + 1e-3, -tau)
    p.step(tau, 1e-3)
    assert np.array_equal(p.state_vector(), ref)
    p.set_state(s0)


def test_state_rate_rejects_bad_sizes(moving_plant):
    p = moving_plant
    with pytest.raises(ValueError, match="state_rate"):
        p.state_rate(np.zeros(3), np.zeros(p.nq))
    with pytest.raises(ValueError, match="state_rate"):
        p.state_rate(p.state_vector(), np.zeros(p.nq + 1))
