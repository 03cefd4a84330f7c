"""The recorded extras from the compiled contact kernel (``plant_kernel_extras``).

``Plant.measure_extras()`` / ``measure()`` take the object velocity and angular velocity and the
contact deflections and relative velocities of the rigid object from one kernel call.  Oracles:

* Exudyn's marker and node outputs (``Plant._exudyn_extras``, the flexible object's path and the
  plant's path before the kernel) along a moving trajectory with non-trivial torques, both
  robots (hands: rigid contacts, fingers: point contacts), to 1e-12 of each quantity's size;
* central finite differences of the kernel's own positions (the object pose of the per-step
  entry point, the deflections of the extras) along the integrated trajectory, for every
  velocity the extras report: the positions come from Exudyn's integration of the velocities,
  not from the kernel's velocity formulas;
* the relative rotation of a hand contact turned by a known angle about a known axis, up to
  pi - 1e-9 (analytic);
* the C log map (``mat3_rotvec``, which the kernel calls) against
  ``scipy.spatial.transform.Rotation.as_rotvec`` from 0 to pi - 1e-10.
"""
from __future__ import annotations

import ctypes

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from plant_exudyn import build_plant
from plant_exudyn.kernel import kernel_library

KEYS = ("object_velocity", "object_omega", "contact_deflection", "contact_velocity")
#: per robot: plant options (a joint hold keeps the motion bounded), torque amplitude (N m),
#: macro step (s)
CASES = {
    "two_arm_humanoid": ({"joint_pd": (200.0, 5.0)}, 6.0, 5e-4),
    "three_finger_hand": ({"joint_pd": (0.5, 0.005)}, 0.05, 5e-4),
}


def _torque(p, t, amp):
    """Smooth torques with a different frequency and phase per joint (non-trivial motion)."""
    j = np.arange(p.nq)
    return amp * np.sin(2 * np.pi * (2.0 + 0.7 * j) * t + 0.9 * j)


def _blocks(p):
    """Index blocks of an extras entry of the same physical kind: (name, key, index array)."""
    r, nx = p.robot.contact_rows, p.nx
    lin = np.concatenate([np.arange(i, i + 3) for i in range(0, nx, r)])
    out = [("v", "object_velocity", np.arange(3)), ("w", "object_omega", np.arange(3)),
           ("dx", "contact_deflection", lin), ("dv", "contact_velocity", lin)]
    if r == 6:
        ang = lin + 3
        out += [("dphi", "contact_deflection", ang), ("dw", "contact_velocity", ang)]
    return out


def _exudyn(p):
    return dict(zip(KEYS, (a.copy() for a in p._exudyn_extras())))


@pytest.mark.parametrize("robot", sorted(CASES))
def test_kernel_extras_equal_exudyn_outputs_along_a_trajectory(robot):
    """300 macro steps of torque-driven motion: kernel extras = Exudyn outputs to 1e-12 of each
    block's size over the trajectory (linear and angular parts separately: the largest entry of
    the block at any step; the grasp starts unstressed, so an instant's own deflection can be near
    0 while the round-off is that of the contact points' positions), and measure() =
    measure_extras() bitwise."""
    opts, amp, H = CASES[robot]
    p = build_plant(robot, **opts)
    assert p._kernel is not None
    blocks = _blocks(p)
    err = dict.fromkeys((b[0] for b in blocks), 0.0)
    size = dict.fromkeys((b[0] for b in blocks), 0.0)
    for k in range(300):
        p.step(_torque(p, p.time, amp), H)
        ex = p.measure_extras()
        ref = _exudyn(p)
        if k % 30 == 0:
            m = p.measure()
            for key in KEYS:
                assert np.array_equal(m[key], ex[key]), key
        for name, key, idx in blocks:
            size[name] = max(size[name], np.abs(ref[key][idx]).max())
            err[name] = max(err[name], np.abs(ex[key][idx] - ref[key][idx]).max())
    print(robot, "largest |kernel - Exudyn| / size:", {k: f"{err[k] / size[k]:.1e}" for k in err},
          "sizes:", {k: f"{v:.2g}" for k, v in size.items()})
    # the trajectory does move and load the grasp (the comparison is not at rest)
    assert size["v"] > 1e-2 and size["w"] > 1e-2 and size["dx"] > 1e-4 and size["dv"] > 1e-3, size
    for name in err:
        assert err[name] <= 1e-12 * size[name], (name, err[name], size[name])


def _kernel_positions(p):
    """The kernel's own positions: object pose (per-step entry point), the deflections (extras)
    and, for hands, the contact-frame rotations A1 = R_obj R1 and A0 = exp(-dphi) A1 (the
    deflection's rotation part is log(A1 A0^T) in world axes)."""
    kern = p._kernel
    kern.evaluate_bound()
    kern.evaluate_extras_bound()
    out = {"p": kern.position.copy(), "R": kern.R.copy(), "dx": kern.deflection.copy()}
    if p.robot.contact_rows == 6:
        A1 = [kern.R @ R1 for R1, _ in p._marker_poses]  # rigid object: object frame = node frame
        dphi = [kern.deflection[6 * i + 3:6 * i + 6] for i in range(len(A1))]
        out["A1"] = A1
        out["A0"] = [Rotation.from_rotvec(-d).as_matrix() @ a for d, a in zip(dphi, A1)]
    return out


def _rate(Ra, Rb, eps):
    """World angular velocity from rotations eps before (Ra) and after (Rb): log(Rb Ra^T) / (2 eps)."""
    return Rotation.from_matrix(Rb @ Ra.T).as_rotvec() / (2 * eps)


@pytest.mark.parametrize("robot", sorted(CASES))
def test_kernel_velocities_equal_finite_differences_of_its_positions(robot):
    """At 5 instants of the trajectory: each velocity of the extras at t against the central
    difference of the kernel's positions at t -+ eps (eps = 1e-6 s, integrated by Exudyn), to
    1e-6 of the block's size."""
    opts, amp, H = CASES[robot]
    p = build_plant(robot, **opts)
    r, eps = p.robot.contact_rows, 1e-6
    lin = np.concatenate([np.arange(i, i + 3) for i in range(0, p.nx, r)])
    worst = {}
    for k in range(250):
        tau = _torque(p, p.time, amp)
        p.step(tau, H)
        if k % 50 != 49:
            continue
        st = p.get_state()
        pos = []
        for j in range(3):  # t - eps, t, t + eps (the torque held)
            if j:
                p.step(tau, eps)
            pos.append(_kernel_positions(p))
            if j == 1:
                ex = {key: a.copy() for key, a in zip(KEYS, p._extras())}
        p.set_state(st)
        a, b = pos[0], pos[2]
        fd = {"v": ((b["p"] - a["p"]) / (2 * eps), ex["object_velocity"]),
              "w": (_rate(a["R"], b["R"], eps), ex["object_omega"]),
              "dv": (((b["dx"] - a["dx"]) / (2 * eps))[lin], ex["contact_velocity"][lin])}
        if r == 6:
            dw = np.concatenate([_rate(a["A1"][i], b["A1"][i], eps) - _rate(a["A0"][i], b["A0"][i], eps)
                                 for i in range(len(a["A1"]))])
            fd["dw"] = (dw, ex["contact_velocity"][lin + 3])
        for name, (approx, got) in fd.items():
            mag = np.abs(got).max()
            assert mag > 1e-3, (name, k)
            err = np.abs(approx - got).max()
            assert err <= 1e-6 * mag, (name, k, err, mag)
            worst[name] = max(worst.get(name, 0.0), err / mag)
    print(robot, "largest |finite difference - kernel| / size:", {k: f"{v:.1e}" for k, v in worst.items()})


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-3, 1.0, 2.0, 2.5, 3.0, np.pi - 1e-6, np.pi - 1e-9])
def test_hand_deflection_rotation_of_a_known_turn(angle):
    """The object turned about its COM by ``angle`` about a fixed axis from the unstressed grasp:
    every hand's relative rotation is that angle about the axis, so the deflection's rotation part
    is ``angle * axis`` (world): kernel = analytic = Exudyn's path (so3.rotation_vector)."""
    p = build_plant("two_arm_humanoid")
    st = p.get_state()
    axis = np.array([0.3, -0.5, 0.8])
    axis /= np.linalg.norm(axis)
    io = int(p._kernel._ipar[0])
    ref = np.asarray(p.mbs.GetNode(p._obj_node)["referenceCoordinates"], dtype=float)
    R0 = Rotation.from_rotvec(ref[3:] + st["system"][0][io + 3:io + 6])
    sysst = [a.copy() for a in st["system"]]
    sysst[0][io + 3:io + 6] = (Rotation.from_rotvec(angle * axis) * R0).as_rotvec() - ref[3:]
    p.set_state({**st, "system": sysst})
    dx = p.measure_extras()["contact_deflection"]
    ref_dx = _exudyn(p)["contact_deflection"]
    for i in range(p.robot.n_contacts):
        got, ex = dx[6 * i + 3:6 * i + 6], ref_dx[6 * i + 3:6 * i + 6]
        np.testing.assert_allclose(got, angle * axis, rtol=0, atol=1e-13)
        np.testing.assert_allclose(got, ex, rtol=0, atol=1e-13)
        if angle > 0.0:
            assert abs(np.linalg.norm(got) - angle) <= 1e-13 and got @ axis > 0.0


def test_c_log_map_against_scipy_from_0_to_pi():
    """mat3_rotvec (the kernel's log map) against scipy's as_rotvec, 0 .. pi - 1e-10, random axes:
    within 4e-15 of the angle (exactly 0 at 0)."""
    lib = kernel_library(build_plant("two_arm_humanoid").robot)
    lib.mat3_rotvec.argtypes = (ctypes.c_void_p, ctypes.c_void_p)
    lib.mat3_rotvec.restype = None
    rng = np.random.default_rng(11)
    angles = np.concatenate([[0.0, 1e-300, 1e-15, 1e-12, 1e-9, 1e-6, 1e-4], np.linspace(0.0, np.pi, 61)[1:-1],
                             [2 * np.pi / 3, np.pi / 2, np.pi - 1e-4, np.pi - 1e-6, np.pi - 1e-8, np.pi - 1e-10]])
    worst = 0.0
    out = np.zeros(3)
    for angle in angles:
        for _ in range(20):
            a = rng.normal(size=3)
            a /= np.linalg.norm(a)
            R = np.ascontiguousarray(Rotation.from_rotvec(angle * a).as_matrix())
            lib.mat3_rotvec(R.ctypes.data, out.ctypes.data)
            ref = Rotation.from_matrix(R).as_rotvec()
            err = np.abs(out - ref).max()
            assert err <= 4e-15 * angle, (angle, out, ref)
            if angle > 0.0:
                worst = max(worst, err / angle)
    print(f"log map: largest |C - scipy| / angle {worst:.1e}")


def test_flexible_object_and_arms_alone_keep_the_exudyn_path():
    """No kernel: the extras are Exudyn's marker and node outputs (mid node) / NaN and zeros."""
    p = build_plant("two_arm_humanoid", "two_hand", object="flexible")
    assert p._kernel is None
    p.step(np.ones(p.nq), 5e-4)
    ex = p.measure_extras()
    mbs, OV, nd = p.mbs, p._OV, p._obj_node
    np.testing.assert_array_equal(ex["object_velocity"], mbs.GetNodeOutput(nd, OV.Velocity))
    np.testing.assert_array_equal(ex["object_omega"], mbs.GetNodeOutput(nd, OV.AngularVelocity))
    _, m0, m1 = p._contacts[1]
    np.testing.assert_array_equal(ex["contact_deflection"][6:9],
                                  np.asarray(mbs.GetMarkerOutput(m1, OV.Position)) - mbs.GetMarkerOutput(m0, OV.Position))
    for key in KEYS:
        assert np.array_equal(ex[key], p.measure()[key])
    q = build_plant("two_arm_humanoid", "two_hand", object="none")
    ex = q.measure_extras()
    assert np.all(np.isnan(ex["object_velocity"])) and np.all(np.isnan(ex["object_omega"]))
    assert not ex["contact_deflection"].any() and not ex["contact_velocity"].any()
