"""Flexible object: a straight chain of geometrically exact (Simo-Reissner) beam elements.

The beam has a rectangular solid cross section ``width x height`` (local y and z), Young's
modulus ``E``, Poisson ratio ``nu`` and density ``rho``; shear correction factor 5/6.  The
Exudyn element ``ObjectBeamGeometricallyExact`` interpolates on SE(3) and needs rigid-body nodes
with rotation vector parameters (``NodeRigidBodyRotVecLG``), which both the explicit Lie-group
integrators and the implicit generalized-alpha solver of Exudyn handle.

The section stiffness matrix (strain order: axial, shear y, shear z, torsion, bending y, bending
z) is ``diag(E A, k G A, k G A, G J, E I_y, E I_z)`` with ``I_y = w h^3/12``, ``I_z = h w^3/12`` and
the Saint-Venant torsion constant of a rectangle (series approximation).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["BeamParameters", "section_stiffness", "add_beam"]


@dataclass(frozen=True)
class BeamParameters:
    """Material and cross-section data of the flexible object."""

    E: float = 2.0e7  #: Young's modulus, Pa
    nu: float = 0.3  #: Poisson ratio
    rho: float = 1250.0  #: density, kg/m^3 (2 kg over 0.4 m with a 0.04 x 0.1 m section)
    width: float = 0.04  #: cross-section size along the local y axis, m
    height: float = 0.1  #: cross-section size along the local z axis, m
    n_elements: int = 4  #: number of beam elements (even: a node sits at the centre)
    damping: float = 0.0  #: stiffness-proportional (Rayleigh) section damping factor, s

    @property
    def area(self) -> float:
        """Cross-section area, m^2 (width times height)."""
        return self.width * self.height

    @property
    def Iy(self) -> float:
        """Second moment of area for bending about local y (deflection along z)."""
        return self.width * self.height**3 / 12.0

    @property
    def Iz(self) -> float:
        """Second moment of area for bending about local z (deflection along y)."""
        return self.height * self.width**3 / 12.0

    @property
    def G(self) -> float:
        """Shear modulus, Pa: E / (2 (1 + nu))."""
        return self.E / (2.0 * (1.0 + self.nu))

    @property
    def J(self) -> float:
        """Saint-Venant torsion constant of the rectangle."""
        a, b = max(self.width, self.height), min(self.width, self.height)
        return a * b**3 * (1.0 / 3.0 - 0.21 * b / a * (1.0 - b**4 / (12.0 * a**4)))


def section_stiffness(bp: BeamParameters) -> np.ndarray:
    """6x6 section stiffness ``diag(EA, kGA, kGA, GJ, EIy, EIz)``."""
    k = 5.0 / 6.0
    A = bp.area
    return np.diag([bp.E * A, k * bp.G * A, k * bp.G * A, bp.G * bp.J, bp.E * bp.Iy, bp.E * bp.Iz])


def add_beam(mbs, p_start: np.ndarray, p_end: np.ndarray, R_section: np.ndarray, bp: BeamParameters,
             gravity: np.ndarray) -> tuple[list[int], list[int]]:
    """Add a straight beam from ``p_start`` to ``p_end`` to ``mbs``.

    Parameters
    ----------
    mbs : exudyn MainSystem
    p_start, p_end : (3,) world positions of the first and last node.
    R_section : (3, 3) node orientation (columns: local x along the beam, y, z in world frame).
    bp : BeamParameters
    gravity : (3,) gravity vector; applied as a mass-proportional load on every element.

    Returns
    -------
    nodes, elements : Exudyn node and object indices, first to last.
    """
    import exudyn as exu
    from exudyn.itemInterface import (LoadMassProportional, MarkerBodyMass, NodeRigidBodyRotVecLG,
                                      ObjectBeamGeometricallyExact)
    from exudyn.rigidBodyUtilities import RotationMatrix2RotationVector

    p_start, p_end = np.asarray(p_start, float), np.asarray(p_end, float)
    L = float(np.linalg.norm(p_end - p_start))
    n = int(bp.n_elements)
    rv = list(RotationMatrix2RotationVector(np.asarray(R_section, float)))
    sec = exu.BeamSection()
    K = section_stiffness(bp)
    sec.stiffnessMatrix = K
    sec.dampingMatrix = bp.damping * K
    sec.massPerLength = bp.rho * bp.area
    # cross-section inertia rho * (polar, Iy, Iz) about the beam axis, local y, local z
    sec.inertia = bp.rho * np.diag([bp.Iy + bp.Iz, bp.Iy, bp.Iz])
    nodes = []
    for i in range(n + 1):
        p = p_start + (p_end - p_start) * (i / n)
        nodes.append(mbs.AddNode(NodeRigidBodyRotVecLG(referenceCoordinates=list(p) + rv)))
    elems = []
    for i in range(n):
        e = mbs.AddObject(ObjectBeamGeometricallyExact(nodeNumbers=[nodes[i], nodes[i + 1]], length=L / n,
                                                       sectionData=sec))
        elems.append(e)
        if np.any(np.asarray(gravity) != 0.0):
            m = mbs.AddMarker(MarkerBodyMass(bodyNumber=e))
            mbs.AddLoad(LoadMassProportional(markerNumber=m, loadVector=list(map(float, gravity))))
    return nodes, elems
