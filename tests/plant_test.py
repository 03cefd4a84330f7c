"""Tests of the Exudyn plant (plant_exudyn): kinematics, inertia, energy, restore, API errors.

Oracles: Pinocchio (mass matrix, kinetic and potential energy of the arms, forward kinematics),
DESIGN.md sec. 2 (paper pose), physics (conservation of energy, static equilibrium).
"""
from __future__ import annotations

import numpy as np
import pytest

import pinocchio as pin

from robot_model.urdf import load_robot
from plant_exudyn import PlantError, build_plant
from plant_exudyn.tree import contact_frames

ROBOT = load_robot("two_arm_humanoid")


def _pin_model():
    model = pin.buildModelFromUrdf(str(ROBOT.urdf_path))
    # map our joint order (file order) to Pinocchio's velocity indices
    idx = [model.joints[model.getJointId(j.name)].idx_v for j in ROBOT.joints]
    return model, model.createData(), np.array(idx)


def _to_pin(q, idx, nv):
    qp = np.zeros(nv)
    qp[idx] = q
    return qp


def test_object_placed_from_forward_kinematics():
    p = build_plant("two_arm_humanoid", "two_hand")
    m = p.measure()
    np.testing.assert_allclose(p.q0, np.deg2rad([0, 0, 0, 90, 0, 0, 0, 0, 0, 0, 90, 0, 0, 0]), atol=1e-15)
    np.testing.assert_allclose(m["object_position"], [0.0, 0.5, -0.4], atol=1e-12)
    Rx90 = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], dtype=float)
    np.testing.assert_allclose(m["object_R"], Rx90, atol=1e-12)
    # contacts start unstressed
    np.testing.assert_allclose(m["f"], 0.0, atol=1e-9)
    np.testing.assert_allclose(m["contact_deflection"], 0.0, atol=1e-12)
    assert p.nq == 14 and p.nx == 12 and p.robot.name == "two_arm_humanoid"
    assert set(m) == {"q", "qd", "f", "object_position", "object_R", "object_velocity", "object_omega",
                      "contact_deflection", "contact_velocity"}


def test_exudyn_kinematics_matches_pinocchio_fk():
    """Contact markers of the Exudyn tree vs Pinocchio frames at random poses (axis mapping)."""
    import exudyn as exu

    model, data, idx = _pin_model()
    rng = np.random.default_rng(3)
    for _ in range(3):
        q = rng.uniform(-1.5, 1.5, ROBOT.nq)
        p = build_plant("two_arm_humanoid", "two_hand", q0=q, object="none")
        pin.framesForwardKinematics(model, data, _to_pin(q, idx, model.nv))
        ours = contact_frames(ROBOT, q)
        for c, (R, pos) in zip(ROBOT.contacts, ours):
            fid = model.getFrameId(c.name)
            np.testing.assert_allclose(pos, data.oMf[fid].translation, atol=1e-12)
            np.testing.assert_allclose(R, data.oMf[fid].rotation, atol=1e-12)
        # the Exudyn markers of a plant with object at that pose
        p2 = build_plant("two_arm_humanoid", "two_hand", q0=q, check_step_size=False)
        for (cs, m0, m1), (R, pos) in zip(p2._contacts, ours):
            np.testing.assert_allclose(p2.mbs.GetMarkerOutput(m0, exu.OutputVariableType.Position), pos, atol=1e-12)
            np.testing.assert_allclose(
                np.reshape(p2.mbs.GetMarkerOutput(m0, exu.OutputVariableType.RotationMatrix), (3, 3)), R, atol=1e-12)
        del p


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_mass_matrix_vs_pinocchio(seed):
    model, data, idx = _pin_model()
    q = np.zeros(ROBOT.nq) if seed == 0 else np.random.default_rng(seed).uniform(-np.pi, np.pi, ROBOT.nq)
    p = build_plant("two_arm_humanoid", "two_hand", q0=q, object="none")
    M = p.mass_matrix()
    Mp = pin.crba(model, data, _to_pin(q, idx, model.nv))
    Mp = np.triu(Mp) + np.triu(Mp, 1).T
    Mp = Mp[np.ix_(idx, idx)]
    err = np.max(np.abs(M - Mp))
    print(f"mass matrix max abs error vs Pinocchio (seed {seed}): {err:.3e}")
    assert err < 1e-10 * max(1.0, np.max(np.abs(Mp)))


def test_mass_matrix_numeric_accelerations():
    """Independent of ComputeMassMatrix: unit torques at rest, zero gravity -> columns of M^-1."""
    model, data, idx = _pin_model()
    q = np.random.default_rng(7).uniform(-1, 1, ROBOT.nq)
    p = build_plant("two_arm_humanoid", "two_hand", q0=q, object="none", gravity=[0, 0, 0], step_size=1e-6)
    Minv = np.zeros((ROBOT.nq, ROBOT.nq))
    h = 2e-6
    s0 = p.get_state()
    for i in range(ROBOT.nq):
        p.set_state(s0)
        tau = np.zeros(ROBOT.nq)
        tau[i] = 1.0
        p.step(tau, h)
        Minv[:, i] = p.measure()["qd"] / h
    Mp = pin.crba(model, data, _to_pin(q, idx, model.nv))
    Mp = (np.triu(Mp) + np.triu(Mp, 1).T)[np.ix_(idx, idx)]
    rel = np.max(np.abs(Minv - np.linalg.inv(Mp))) / np.max(np.abs(np.linalg.inv(Mp)))
    print(f"numeric M^-1 relative error: {rel:.2e}")
    assert rel < 1e-4


def _energy_pin(p, model, data, idx):
    """Total energy from Pinocchio (arms) + plant state (object, springs)."""
    m = p.measure()
    qp, vp = _to_pin(m["q"], idx, model.nv), _to_pin(m["qd"], idx, model.nv)
    E = pin.computeKineticEnergy(model, data, qp, vp) + pin.computePotentialEnergy(model, data, qp)
    if p.options.object == "rigid":
        mo, I, g = p.object_mass, p.options.object_inertia, p.options.gravity
        wb = m["object_R"].T @ m["object_omega"]
        E += 0.5 * mo * m["object_velocity"] @ m["object_velocity"] + 0.5 * wb @ I @ wb - mo * g @ m["object_position"]
        dx = m["contact_deflection"].reshape(2, 6)
        E += 0.5 * p.options.contact_stiffness * np.sum(dx[:, :3] ** 2)
        E += 0.5 * p.options.contact_rot_stiffness * np.sum(dx[:, 3:] ** 2)
    return E, pin.computeKineticEnergy(model, data, qp, vp)


@pytest.mark.parametrize("obj", ["none", "rigid"])
def test_energy_conservation_free_swing(obj):
    """No damping, no torques: total energy drift < 0.5 % of the kinetic energy reached, over 2 s.

    With the object the swing starts at rest (it falls from the paper pose), which keeps the relative
    rotations in the contacts small: Exudyn's RigidBodySpringDamper acts on the xyz Euler angles of
    the relative rotation and is only conservative for small angles (see docs/plant.md).
    """
    model, data, idx = _pin_model()
    qd0 = 0.3 * np.ones(ROBOT.nq) if obj == "none" else np.zeros(ROBOT.nq)
    p = build_plant("two_arm_humanoid", "two_hand", object=obj, contact_damping=0.0, contact_rot_damping=0.0,
                    qd0=qd0)
    E0, _ = _energy_pin(p, model, data, idx)
    assert abs(p.energy() - E0) < 1e-9 * max(1.0, abs(E0))  # the plant's own energy() agrees
    drift, kmax, rot = 0.0, 0.0, 0.0
    for k in range(40):
        for _ in range(100):
            p.step(np.zeros(ROBOT.nq), 5e-4)
        E, K = _energy_pin(p, model, data, idx)
        drift = max(drift, abs(E - E0))
        kmax = max(kmax, K)
        rot = max(rot, float(np.max(np.abs(p.measure()["contact_deflection"].reshape(2, 6)[:, 3:]))))
    print(f"energy drift over 2 s ({obj}): {drift:.3e} J, max kinetic energy {kmax:.2f} J, relative {drift / kmax:.2e}, "
          f"max contact rotation {rot:.3g} rad")
    assert kmax > 1.0  # it did swing
    assert drift < 5e-3 * kmax


@pytest.mark.parametrize("solver", ["rk4", "generalized_alpha"])
def test_restore_reproduces_trajectory(solver):
    p = build_plant("two_arm_humanoid", "two_hand", noise={"f": 0.5, "q": 1e-4}, seed=11,
                    filter_time_constant={"f": 0.002}, solver=solver)
    rng = np.random.default_rng(0)
    taus = rng.normal(0, 5, (80, ROBOT.nq))
    for t in taus[:20]:
        p.step(t, 5e-4)
    s = p.get_state()
    ref = []
    for t in taus[20:]:
        p.step(t, 5e-4)
        ref.append(np.concatenate([p.measure()[k].ravel() for k in ("q", "qd", "f", "object_position", "object_R")]))
    t_end = p.time
    p.set_state(s)
    err = 0.0
    for t, r in zip(taus[20:], ref):
        p.step(t, 5e-4)
        v = np.concatenate([p.measure()[k].ravel() for k in ("q", "qd", "f", "object_position", "object_R")])
        err = max(err, float(np.max(np.abs(v - r))))
    print(f"restore max abs error ({solver}): {err:.3e}")
    assert err <= 1e-12
    assert p.time == t_end
    # the state is a copy: stepping does not change it
    p.set_state(s)
    assert p.time == s["time"]


def test_time_is_k_times_dt():
    p = build_plant("two_arm_humanoid", "two_hand", object="none")
    for k in range(1, 2001):
        p.step(np.zeros(14), 5e-4)
    assert p.time == 2000 * 5e-4
    p.step(np.zeros(14), 1e-3)
    assert p.time == 2000 * 5e-4 + 1e-3


def test_restore_to_another_plant_at_later_time():
    """A second plant restored at t > 0 continues exactly like the first (steps cover only dt)."""
    a = build_plant("two_arm_humanoid", "two_hand")
    b = build_plant("two_arm_humanoid", "two_hand")
    for _ in range(100):
        a.step(np.ones(14), 5e-4)
    b.set_state(a.get_state())
    for _ in range(50):
        a.step(np.ones(14), 5e-4)
        b.step(np.ones(14), 5e-4)
    assert a.time == b.time
    np.testing.assert_array_equal(a.measure()["q"], b.measure()["q"])
    # and against a plant that never restored: same trajectory as a
    c = build_plant("two_arm_humanoid", "two_hand")
    for _ in range(150):
        c.step(np.ones(14), 5e-4)
    np.testing.assert_array_equal(a.measure()["qd"], c.measure()["qd"])


def test_weight_sign_convention():
    """Object hanging in held hands: the contacts push it up with +m g in total."""
    p = build_plant("two_arm_humanoid", "two_hand", joint_pd=(2e4, 60.0))
    for _ in range(2000):
        p.step(np.zeros(ROBOT.nq), 5e-4)
    m = p.measure()
    f = m["f"].reshape(2, 6)
    total = f[0, :3] + f[1, :3]
    print("sum of contact forces on the object:", total)
    np.testing.assert_allclose(total, [0.0, 0.0, 2.0 * 9.81], atol=2e-3)
    assert np.max(np.abs(m["object_velocity"])) < 1e-3
    # moment balance about the COM with the object-side contact points
    c = m["object_position"]
    ours = contact_frames(ROBOT, m["q"])
    mom = np.zeros(3)
    for i in range(2):
        pc = ours[i][1] + m["contact_deflection"][6 * i:6 * i + 3]
        mom += f[i, 3:] + np.cross(pc - c, f[i, :3])
    np.testing.assert_allclose(mom, 0.0, atol=2e-3)
    # the springs obey the parameters: force = -k * deflection at rest
    dx = m["contact_deflection"].reshape(2, 6)
    np.testing.assert_allclose(f[:, :3], -1e4 * dx[:, :3], atol=2e-3)
    np.testing.assert_allclose(f[:, 3:], -100.0 * dx[:, 3:], rtol=2e-2, atol=2e-3)


def test_object_twist_is_world_frame_by_finite_differences():
    p = build_plant("two_arm_humanoid", "two_hand", qd0=np.linspace(-0.5, 0.5, 14), object_inertia=[0.004, 0.008, 0.012])
    for _ in range(100):
        p.step(np.zeros(14), 5e-4)
    m0 = p.measure()
    h = 1e-6
    p.step(np.zeros(14), h)
    m1 = p.measure()
    W = (m1["object_R"] - m0["object_R"]) @ m0["object_R"].T / h
    np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], 0.5 * (m0["object_omega"] + m1["object_omega"]), atol=1e-5)
    np.testing.assert_allclose((m1["object_position"] - m0["object_position"]) / h,
                               0.5 * (m0["object_velocity"] + m1["object_velocity"]), atol=1e-6)
    np.testing.assert_allclose((m1["q"] - m0["q"]) / h, 0.5 * (m0["qd"] + m1["qd"]), atol=1e-6)
    # contact deflection rate = relative velocity
    np.testing.assert_allclose((m1["contact_deflection"][:3] - m0["contact_deflection"][:3]) / h,
                               0.5 * (m0["contact_velocity"][:3] + m1["contact_velocity"][:3]), atol=1e-6)


def test_joint_friction_dissipates():
    p = build_plant("two_arm_humanoid", "two_hand", object="none", joint_friction=2.0, qd0=np.ones(ROBOT.nq),
                    gravity=[0, 0, 0])
    e0 = p.energy()
    for _ in range(200):
        p.step(np.zeros(ROBOT.nq), 5e-4)
    assert p.energy() < e0 * 0.999


@pytest.mark.parametrize("kwargs, match", [
    (dict(contact_stiffness=-1.0), "contact_stiffness"),
    (dict(contact_damping=float("nan")), "contact_damping"),
    (dict(bogus=1), "bogus"),
    (dict(q0=np.zeros(3)), "q0"),
    (dict(step_size=0.0), "step_size"),
    (dict(solver="euler"), "solver"),
    (dict(object="cube"), "object"),
    (dict(object_mass=-2), "object_mass"),
    (dict(object_inertia=[1, -1, 1]), "object_inertia"),
    (dict(noise={"x": 1.0}), "noise"),
    (dict(noise={"f": -1.0}), "noise"),
    (dict(disturbance=[(0.0, [1, 2, 3])]), "disturbance"),
    (dict(beam={"E": -1}), "beam.E"),
    (dict(beam={"foo": 1}), "beam"),
    (dict(joint_pd=5.0), "joint_pd"),
    (dict(gravity=[0, 0]), "gravity"),
    (dict(object_length=0.3), "object_length"),
    (dict(seed=-1), "seed"),
    (dict(solver_settings={"timeIntegration.nonsense": 1}), "solver_settings"),
])
def test_bad_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        build_plant("two_arm_humanoid", "two_hand", **kwargs)


def test_bad_robot_grasp_and_inputs():
    with pytest.raises(ValueError, match="unknown robot"):
        build_plant("octopus", "two_hand")
    with pytest.raises(ValueError, match="grasp"):
        build_plant("two_arm_humanoid", "five_finger")
    with pytest.raises(ValueError, match="grasp"):
        build_plant("two_arm_humanoid", "three_finger")
    p = build_plant("two_arm_humanoid", "two_hand", object="none")
    with pytest.raises(ValueError, match="tau"):
        p.step(np.zeros(13), 5e-4)
    bad = np.zeros(14)
    bad[3] = np.nan
    with pytest.raises(ValueError, match="tau"):
        p.step(bad, 5e-4)
    with pytest.raises(ValueError, match="dt"):
        p.step(np.zeros(14), -1.0)
    with pytest.raises(ValueError, match="state"):
        p.set_state({"x": 1})
    assert p.time == 0.0  # nothing advanced


def test_automatic_step_at_the_paper_pose():
    # docs/plant.md / docs/cosim.md: the automatic internal step is 0.25 ms at the paper pose
    assert build_plant("two_arm_humanoid", "two_hand").step_size == 0.00025


def test_step_size_beyond_rk4_limit_is_rejected():
    with pytest.raises(ValueError, match="step_size"):
        build_plant("two_arm_humanoid", "two_hand", step_size=2e-3)


def test_divergence_raises_plant_error():
    # RK4 at 5 ms is beyond its stability limit (|lambda| h >> 2.8): the velocity must grow, then stop the plant
    p = build_plant("two_arm_humanoid", "two_hand", step_size=5e-3, check_step_size=False)
    qd = []
    with pytest.raises(PlantError, match=r"t = .*s:.*velocity (\S+) exceeds 1e4") as err:
        for _ in range(2000):
            p.step(np.full(14, 50.0), 5e-3)
            qd.append(float(np.max(np.abs(p.measure()["qd"]))))
    v_fail = float(err.value.cause.split("velocity ")[1].split(" ")[0])
    assert qd and v_fail > 1e4 and v_fail > 100.0 * max(qd)  # growth by orders of magnitude, not any failure
    assert issubclass(PlantError, RuntimeError)


def test_diagnostics_do_not_disturb_the_trajectory():
    a = build_plant("two_arm_humanoid", "two_hand")
    b = build_plant("two_arm_humanoid", "two_hand")
    for _ in range(100):
        a.step(np.ones(14), 5e-4)
        b.step(np.ones(14), 5e-4)
        b.energy()
        b.mass_matrix()
        b.measure()
    np.testing.assert_array_equal(a.measure()["q"], b.measure()["q"])
