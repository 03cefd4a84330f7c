"""Contacts, disturbances and sensors of the Exudyn plant.

Oracles: statics of springs in parallel (deflection F / (n k)), Newton's law for the object
(sum of contact forces = -(m g + F)), the filter/noise recursions recomputed from a noise-free
twin plant.
"""
from __future__ import annotations

import numpy as np
import pytest

from plant_exudyn import build_plant

HOLD = (2e4, 60.0)  # stiff joint PD hold about q0 (stable with the automatic RK4 step)


def _settle(p, n):
    for _ in range(n):
        p.step(np.zeros(p.nq), 5e-4)
    return p.measure()


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_two_hand_static_deflection(axis):
    """Force F at the object COM, zero gravity, held arms: each hand spring deflects by F / (2 k)."""
    F = np.zeros(6)
    F[axis] = 20.0
    k = 1e4
    p = build_plant("two_arm_humanoid", "two_hand", gravity=[0, 0, 0], joint_pd=HOLD, disturbance=lambda t: F)
    m = _settle(p, 2000)
    f = m["f"].reshape(2, 6)
    dx = m["contact_deflection"].reshape(2, 6)
    np.testing.assert_allclose(f[0, :3] + f[1, :3], -F[:3], atol=1e-3)
    err = np.abs(dx[:, axis] - F[axis] / (2 * k)) / (F[axis] / (2 * k))
    print(f"axis {axis}: deflections {dx[:, axis]}, predicted {F[axis] / (2 * k)}, relative error {err}")
    assert np.all(err < 0.02)
    dv = m["contact_velocity"].reshape(2, 6)
    # the spring-damper law with the documented parameters (translation; rotation is small-angle)
    np.testing.assert_allclose(f[:, :3], -k * dx[:, :3] - 300.0 * dv[:, :3], atol=1e-9)
    np.testing.assert_allclose(f[:, 3:], -100.0 * dx[:, 3:] - 2.0 * dv[:, 3:], atol=1e-5)


def test_disturbance_schedule_piecewise_constant():
    """Nothing before t_start; after it the object accelerates as F / m_total would start."""
    sched = [(0.01, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]), (0.02, [0.0, 50.0, 0.0, 0.0, 0.0, 0.0])]
    p = build_plant("two_arm_humanoid", "two_hand", gravity=[0, 0, 0], disturbance=sched)
    for _ in range(40):  # to t = 0.02
        p.step(np.zeros(14), 5e-4)
    m = p.measure()
    np.testing.assert_allclose(m["object_velocity"], 0.0, atol=1e-12)
    p.step(np.zeros(14), 5e-4)
    p.step(np.zeros(14), 5e-4)
    v = p.measure()["object_velocity"]
    # 1 ms after the step the object moved along +y only (the hands have not reacted much yet)
    assert v[1] > 0.5 * 50.0 / 2.0 * 1e-3
    assert abs(v[0]) < 1e-6 * abs(v[1]) + 1e-12


class _CountingSolver:
    """The plant's Exudyn solver behind a proxy that counts SolveSteps calls."""

    def __init__(self, solver):
        self.solver, self.calls = solver, 0

    def __getattr__(self, name):
        return getattr(self.__dict__["solver"], name)

    def SolveSteps(self, *args):  # noqa: N802 - Exudyn's name
        self.calls += 1
        return self.solver.SolveSteps(*args)


def test_disturbance_runs_of_equal_wrench_share_one_solver_call():
    """A step profile over macro steps of two internal steps: one SolveSteps call per macro step
    except where the wrench changes inside it, and the states of the plant stepped one internal
    step per call (the wrench set at every internal step) to round-off."""
    F = np.array([0.0, 10.0, 0.0, 0.0, 0.0, 0.0])

    def push(t):
        return F if t >= 0.01025 - 1e-12 else np.zeros(6)

    a = build_plant("two_arm_humanoid", "two_hand", disturbance=push)
    b = build_plant("two_arm_humanoid", "two_hand", disturbance=push)
    h = a.step_size
    assert h == 2.5e-4
    a._solver = _CountingSolver(a._solver)
    tau = 0.3 * np.sin(np.arange(a.nq))
    for k in range(60):  # 30 ms; the push at 10.25 ms starts at the second internal step of macro step 20
        a.step(tau, 2 * h)
        b.step(tau, h)
        b.step(tau, h)
        if k == 19:
            a_at, b_at = a.state_vector(), b.state_vector()
    assert a._solver.calls == 61  # 60 macro steps, one of them split at the wrench change
    for x, y in ((a_at, b_at), (a.state_vector(), b.state_vector())):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-12 * np.max(np.abs(y)))
    assert a.time == pytest.approx(b.time, abs=1e-15)
    # the push moved the object: the comparison above is of a non-trivial motion
    assert abs(a.measure()["object_velocity"][1]) > 1e-3


def test_wrench_is_set_again_only_when_it_changes():
    """The loads are written when the wrench changes (a callable may return new arrays)."""
    calls = []
    p = build_plant("two_arm_humanoid", "two_hand", disturbance=lambda t: np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0]))
    mbs = p._mbs
    real = mbs.SetLoadParameter

    class Counting:
        def __getattr__(self, name):
            return getattr(mbs, name)

        def SetLoadParameter(self, *args):  # noqa: N802 - Exudyn's name
            calls.append(args[0])
            return real(*args)

    p._mbs = Counting()
    for _ in range(10):
        p.step(np.zeros(p.nq), 5e-4)
    assert len(calls) == 2  # force and torque once, at the first step


def test_torque_disturbance_rotates_the_object():
    p = build_plant("two_arm_humanoid", "two_hand", gravity=[0, 0, 0], joint_pd=HOLD,
                    disturbance=lambda t: np.array([0, 0, 0, 0.0, 0.0, 1.0]))
    m = _settle(p, 1200)
    f = m["f"].reshape(2, 6)
    c = m["object_position"]
    # the contact wrenches balance the torque about the COM
    from robot_model.urdf import load_robot
    from plant_exudyn.tree import contact_frames

    frames = contact_frames(load_robot("two_arm_humanoid"), m["q"])
    mom = sum(f[i, 3:] + np.cross(frames[i][1] + m["contact_deflection"][6 * i:6 * i + 3] - c, f[i, :3]) for i in range(2))
    np.testing.assert_allclose(mom, [0.0, 0.0, -1.0], atol=2e-3)


def test_bias_noise_filter_recomputed_from_twin():
    """The sensor model equals the documented recursion applied to a noise-free twin plant."""
    T, std, bias, seed = 0.003, 0.2, 0.5, 5
    clean = build_plant("two_arm_humanoid", "two_hand")
    noisy = build_plant("two_arm_humanoid", "two_hand", noise={"f": std}, bias={"f": bias, "q": 0.01},
                        filter_time_constant={"f": T}, seed=seed)
    rng = np.random.default_rng(seed)
    clean0 = clean.measure()["f"]
    y = clean0 + bias + std * rng.standard_normal(12)  # first sample at t = 0
    np.testing.assert_allclose(noisy.measure()["f"], y, atol=1e-12)
    a = 1 - np.exp(-5e-4 / T)
    for _ in range(30):
        clean.step(np.zeros(14), 5e-4)
        noisy.step(np.zeros(14), 5e-4)
        mc = clean.measure()
        raw = mc["f"] + bias + std * rng.standard_normal(12)
        y = y + a * (raw - y)
        mn = noisy.measure()
        np.testing.assert_allclose(mn["f"], y, atol=1e-9)
        np.testing.assert_allclose(mn["q"], mc["q"] + 0.01, atol=1e-12)
        np.testing.assert_allclose(mn["object_position"], mc["object_position"], atol=1e-12)  # truth untouched
    # a Generator is used as given
    g = build_plant("two_arm_humanoid", "two_hand", noise={"f": std}, seed=np.random.default_rng(seed))
    np.testing.assert_allclose(g.measure()["f"], clean0 + std * np.random.default_rng(seed).standard_normal(12), atol=1e-12)
    # measure() twice gives the same sample
    np.testing.assert_array_equal(noisy.measure()["f"], noisy.measure()["f"])


def test_contact_velocity_is_relative_motion():
    p = build_plant("two_arm_humanoid", "two_hand", gravity=[0, 0, 0], qd0=np.full(14, 0.2))
    m = p.measure()
    # at t = 0 the object is at rest and the hands move: relative velocity = -hand velocity
    import exudyn as exu

    for i, (_, m0, _) in enumerate(p._contacts):
        vh = p.mbs.GetMarkerOutput(m0, exu.OutputVariableType.Velocity)
        np.testing.assert_allclose(m["contact_velocity"][6 * i:6 * i + 3], -vh, atol=1e-12)
    # the damping force equals -d * relative velocity (no deflection yet)
    f = m["f"].reshape(2, 6)
    dv = m["contact_velocity"].reshape(2, 6)
    np.testing.assert_allclose(f[:, :3], -300.0 * dv[:, :3], atol=1e-9)
    np.testing.assert_allclose(f[:, 3:], -2.0 * dv[:, 3:], atol=1e-9)


# ---------------------------------------------------------------------------- three fingers

def test_three_finger_hand_holds_sphere():
    p = build_plant("three_finger_hand", "three_finger", joint_pd=(2.0, 0.01))
    assert p.nx == 9 and p.nq == 12
    np.testing.assert_allclose(p.q0, [0, -0.25, 0.45, 0.5485] * 3, atol=1e-12)  # documented in the URDF
    m0 = p.measure()
    np.testing.assert_allclose(m0["object_position"], [0.0, 0.0, 0.104729], atol=5e-7)  # as printed (docs/plant.md)
    np.testing.assert_allclose(m0["f"], 0.0, atol=1e-12)
    m = _settle(p, 3000)
    f = m["f"].reshape(3, 3)
    print("three-finger: sum of contact forces", f.sum(axis=0), "object velocity", m["object_velocity"])
    np.testing.assert_allclose(f.sum(axis=0), [0.0, 0.0, 0.15 * 9.81], atol=2e-3)
    dx = m["contact_deflection"].reshape(3, 3)
    dv = m["contact_velocity"].reshape(3, 3)
    np.testing.assert_allclose(f, -2e3 * dx - 10.0 * dv, atol=1e-9)


def test_three_finger_rejects_flexible_and_two_hand():
    with pytest.raises(ValueError, match="object"):
        build_plant("three_finger_hand", "three_finger", object="flexible")
    with pytest.raises(ValueError, match="grasp"):
        build_plant("three_finger_hand", "two_hand")


def _random_states(p, n, seed=1):
    """``n`` random states near the start state (coordinates +-1 cm/rad, rates +-0.1)."""
    st = p.get_state()
    rng = np.random.default_rng(seed)
    for _ in range(n):
        sysst = [a.copy() for a in st["system"]]
        sysst[0] = sysst[0] + rng.normal(0.0, 0.01, sysst[0].shape)
        sysst[1] = sysst[1] + rng.normal(0.0, 0.1, sysst[1].shape)
        p.set_state({**st, "system": sysst})
        yield


@pytest.mark.parametrize("robot", ["two_arm_humanoid", "three_finger_hand"])
def test_lean_measurement_equals_measure_and_the_spring_damper_law(robot):
    """measure_control/measure_extras (the master's per-step path) against measure() bitwise, and
    the wrenches against the spring-damper law on Exudyn's marker kinematics on random states,
    to 1e-12 of the largest wrench: fingertips f = -(k dx + d dv); hands force -(k dx + d dv),
    torque -(k_r A0 rotxyz(A0^T A1) + d_r (w1 - w0)) (xyz Tait-Bryan angles, the connector's
    relative angles); dx, dv object side minus robot side."""
    from exudyn.rigidBodyUtilities import RotationMatrix2RotXYZ

    p = build_plant(robot)
    mbs, OV, o, r = p.mbs, p._OV, p.options, p.robot.contact_rows
    g = mbs.GetMarkerOutput
    for _ in _random_states(p, 8):
        mc = {k: np.array(v) for k, v in p.measure_control().items()}
        ex = p.measure_extras()
        m = p.measure()
        for k in mc:
            assert np.array_equal(mc[k], m[k]), k
        for k in ex:
            assert np.array_equal(ex[k], m[k]), k
        f = mc["f"]
        law = np.zeros_like(f)
        for i, (cs, m0, m1) in enumerate(p._contacts):
            a = i * r
            dx = g(m1, OV.Position) - g(m0, OV.Position)
            dv = g(m1, OV.Velocity) - g(m0, OV.Velocity)
            law[a:a + 3] = -(o.contact_stiffness * dx + o.contact_damping * dv)
            if r == 6:
                A0, A1 = g(m0, OV.RotationMatrix).reshape(3, 3), g(m1, OV.RotationMatrix).reshape(3, 3)
                dw = g(m1, OV.AngularVelocity) - g(m0, OV.AngularVelocity)
                law[a + 3:a + 6] = -(o.contact_rot_stiffness * A0 @ RotationMatrix2RotXYZ(A0.T @ A1)
                                     + o.contact_rot_damping * dw)
            assert np.abs(dx).max() > 1e-4  # the random states do deflect the contacts
        np.testing.assert_allclose(f, law, rtol=0, atol=1e-12 * np.abs(law).max())


def test_deflection_check_still_fires():
    """The per-step deflection check (from the contact kernel for the rigid object) stops a torn grasp."""
    from plant_exudyn.errors import PlantError

    p = build_plant("three_finger_hand")
    st = p.get_state()
    sysst = [a.copy() for a in st["system"]]
    sysst[0][-6:-3] += 0.6  # move the object 0.6 m away from the fingertips
    p.set_state({**st, "system": sysst})
    with pytest.raises(PlantError, match="contact deflection"):
        p.step(np.zeros(p.nq), 1e-4)


class _Held:
    """A push with ``hold_until`` that counts its evaluations (a HeldDisturbance)."""

    def __init__(self, t_push, F):
        self.t_push, self.F, self.calls = t_push, np.asarray(F, dtype=float), 0

    def __call__(self, t):
        self.calls += 1
        return self.F.copy() if t >= self.t_push else np.zeros(6)

    def hold_until(self, t):
        return self.t_push if t < self.t_push else float("inf")


@pytest.mark.parametrize("t_push", [0.01025, 0.0105])  # inside a macro step / on its boundary
def test_held_disturbance_is_evaluated_once_per_hold_and_gives_bitwise_the_same_states(t_push):
    """A disturbance that says how long it holds is evaluated once per hold interval (and at the
    macro step where it changes), and the plant's states are bitwise those of the same
    disturbance without ``hold_until`` (evaluated at every internal step)."""
    F = [0.0, 10.0, 0.0, 0.0, 0.5, 0.0]
    held = _Held(t_push, F)
    plain_calls = []

    def plain(t):
        plain_calls.append(t)
        return np.asarray(F, dtype=float) if t >= t_push else np.zeros(6)

    a = build_plant("two_arm_humanoid", "two_hand", disturbance=held)
    b = build_plant("two_arm_humanoid", "two_hand", disturbance=plain)
    a._solver = _CountingSolver(a._solver)
    b._solver = _CountingSolver(b._solver)
    h = a.step_size
    tau = 0.3 * np.sin(np.arange(a.nq))
    for k in range(60):  # 30 ms, two internal steps per macro step
        a.step(tau, 2 * h)
        b.step(tau, 2 * h)
        assert np.array_equal(a.state_vector(), b.state_vector()), f"macro step {k}"
    assert len(plain_calls) == 1 + 120  # the validation call of make_disturbance, then every internal step
    # held: the validation call, once before the push; at a push inside a macro step that
    # step's two internal steps (the chunked path), then once for good
    assert held.calls == 1 + (1 + 2 + 1 if t_push == 0.01025 else 1 + 1)
    assert a._solver.calls == b._solver.calls
    assert abs(a.measure()["object_velocity"][1]) > 1e-3


def test_schedule_disturbance_holds_until_the_next_entry():
    """``make_disturbance`` of a schedule says where each entry ends; a callable's hold passes through."""
    from plant_exudyn.disturbance import HeldDisturbance, make_disturbance

    d = make_disturbance([(0.1, [1.0] * 6), (0.3, [2.0] * 6)])
    assert isinstance(d, HeldDisturbance)
    assert [d.hold_until(t) for t in (0.0, 0.1, 0.2, 0.3, 5.0)] == [0.1, 0.3, 0.3, float("inf"), float("inf")]
    for t, end in ((0.0, 0.1), (0.1, 0.3), (0.3, 1.0)):
        ts = np.linspace(t, end, 7, endpoint=False)
        assert all(np.array_equal(d(s), d(t)) for s in ts)
    assert not np.array_equal(d(0.3), d(0.2999999))
    held = _Held(0.5, [1.0] * 6)
    wrapped = make_disturbance(held)
    assert wrapped.hold_until(0.2) == 0.5 and wrapped.hold_until(0.6) == float("inf")
    assert not isinstance(make_disturbance(lambda t: np.zeros(6)), HeldDisturbance)


@pytest.mark.parametrize("robot, opts", [("two_arm_humanoid", {}), ("two_arm_humanoid", {"solver": "generalized_alpha"}),
                                         ("two_arm_humanoid", {"object": "flexible"}), ("three_finger_hand", {})],
                         ids=["arms-rk4", "arms-galpha", "arms-flexible", "hand-rk4"])
def test_solver_time_is_left_at_the_end_time_and_skipping_its_set_changes_nothing(robot, opts):
    """A successful SolveSteps leaves the solver's currentTime bitwise at the endTime it was given
    (the plant then skips setting it); a plant whose solver time is set before every step (the
    ``solver`` property forgets the known time) gives bitwise the same states."""
    a = build_plant(robot, None, **opts)
    b = build_plant(robot, None, **opts)
    tau = 0.2 * np.cos(np.arange(a.nq))
    it = a._it
    skipped = 0
    n = 400 if not opts else 120
    for k in range(n):
        H = 1.25e-4 if k < n // 2 else 5e-4  # both splits: one internal step, two (RK4)
        skipped += a.time == a._exu_time
        a.step(tau, H)
        assert it.currentTime == it.endTime == a._exu_time
        b.solver  # noqa: B018 - the property read makes the next step set the time
        b.step(tau, H)
        assert np.array_equal(a.state_vector(), b.state_vector()), f"step {k}"
    assert a.time == b.time
    assert skipped > n // 4  # the skip is taken (the clock's t_k = k H often equals t_(k-1) + H bitwise)
