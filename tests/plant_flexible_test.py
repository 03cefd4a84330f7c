"""Flexible object of the plant: the beam model against beam theory, and the held beam.

Oracle: Timoshenko cantilever, tip load F: w = F L^3 / (3 E I) + F L / (k G A), axial u = F L / (E A).
"""
from __future__ import annotations

import numpy as np
import pytest

from plant_exudyn import build_plant
from plant_exudyn.flexible import BeamParameters, add_beam


def _cantilever(bp: BeamParameters, L: float, load: np.ndarray) -> np.ndarray:
    import exudyn as exu
    from exudyn.itemInterface import GenericJoint, LoadForceVector, MarkerBodyRigid, MarkerNodePosition, MarkerNodeRigid, ObjectGround

    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    nodes, _ = add_beam(mbs, [0, 0, 0], [L, 0, 0], np.eye(3), bp, np.zeros(3))
    g = mbs.AddObject(ObjectGround())
    mg = mbs.AddMarker(MarkerBodyRigid(bodyNumber=g))
    m0 = mbs.AddMarker(MarkerNodeRigid(nodeNumber=nodes[0]))
    mbs.AddObject(GenericJoint(markerNumbers=[mg, m0], constrainedAxes=[1] * 6))
    mt = mbs.AddMarker(MarkerNodePosition(nodeNumber=nodes[-1]))
    mbs.AddLoad(LoadForceVector(markerNumber=mt, loadVector=list(map(float, load))))
    mbs.Assemble()
    s = exu.SimulationSettings()
    s.solution.file.write = False
    s.show.statistics = False
    s.staticSolver.verboseMode = 0
    mbs.SolveStatic(s)
    return np.array(mbs.GetNodeOutput(nodes[-1], exu.OutputVariableType.Displacement))


@pytest.mark.parametrize("direction", ["axial", "y", "z"])
def test_cantilever_matches_beam_theory(direction):
    bp = BeamParameters(n_elements=8)
    L, F = 0.4, 1.0
    kGA = 5.0 / 6.0 * bp.G * bp.area
    if direction == "axial":
        u = _cantilever(bp, L, np.array([F * 100, 0, 0]))[0]
        ref = 100 * F * L / (bp.E * bp.area)
    elif direction == "y":
        u = _cantilever(bp, L, np.array([0, F, 0]))[1]
        ref = F * L**3 / (3 * bp.E * bp.Iz) + F * L / kGA
    else:
        u = _cantilever(bp, L, np.array([0, 0, F]))[2]
        ref = F * L**3 / (3 * bp.E * bp.Iy) + F * L / kGA
    err = abs(u - ref) / ref
    print(f"cantilever {direction}: {u:.6e} m vs theory {ref:.6e} m, relative error {err:.2e}")
    assert err < 0.02


def test_flexible_object_held_under_gravity():
    p = build_plant("two_arm_humanoid", "two_hand", object="flexible", joint_pd=(2e4, 60.0))
    assert p.options.solver == "generalized_alpha"  # auto choice for the stiff beam modes
    m = p.measure()
    np.testing.assert_allclose(m["object_position"], [0.0, 0.5, -0.4], atol=1e-12)
    np.testing.assert_allclose(m["object_R"], [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-12)
    for _ in range(2000):
        p.step(np.zeros(14), 5e-4)
    m = p.measure()
    f = m["f"].reshape(2, 6)
    print("flexible: sum of contact forces", f[0, :3] + f[1, :3], "mid-node sag", m["object_position"][2] + 0.4)
    np.testing.assert_allclose(f[0, :3] + f[1, :3], [0.0, 0.0, 2.0 * 9.81], atol=5e-3)
    assert m["object_position"][2] < -0.4  # it sags
    nodes = p.object_node_positions()
    assert nodes.shape == (5, 3)
    np.testing.assert_allclose(nodes[2], m["object_position"], atol=1e-15)
    # the beam bends: the centre sits below the straight line through the end nodes
    assert nodes[2, 2] < 0.5 * (nodes[0, 2] + nodes[4, 2]) - 1e-5


def test_flexible_option_validation():
    with pytest.raises(ValueError, match="object_length"):
        build_plant("two_arm_humanoid", "two_hand", object="flexible", object_length=0.5)
    with pytest.raises(ValueError, match="n_elements"):
        build_plant("two_arm_humanoid", "two_hand", object="flexible", beam={"n_elements": 3})
