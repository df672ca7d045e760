"""Rails: beam on elastic foundation and the rigid rail-deck link."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse.linalg as sla

from bridge_solver.assembly import ModelBuilder
from bridge_solver.elements.beam3d import FrameSection
from bridge_solver.errors import ConstraintError, ModelError
from bridge_solver.models.rail import RailSpec, add_embankment, add_rail, rail_line


def _solve(system, dofs, loads) -> np.ndarray:
    f = np.zeros(system.n_free)
    np.add.at(f, dofs, loads)
    return sla.spsolve(system.K.tocsc(), f)


def test_point_load_on_rail_on_elastic_foundation_hetenyi() -> None:
    # Infinite beam on a Winkler foundation under P: w0 = P beta / (2 k), beta = (k/(4EI))^(1/4)
    # (Hetenyi, Beams on Elastic Foundation, 1946, ch. 2). 20 m each side is ~28/beta, so the
    # fixed far ends do not matter; 0.1 m elements (beta h = 0.14) resolve the decay.
    spec = RailSpec(transition_length=20.0, spacing=0.1)
    b = ModelBuilder()
    centre = b.add_nodes([[0.0, 0.0, 0.0]])
    b.constraints.fix(centre, (0, 1, 3, 5))
    add_embankment(b, int(centre[0]), -1.0, spec)
    add_embankment(b, int(centre[0]), 1.0, spec)
    sys = b.assemble()
    P = -1.0e5
    w_dof = sys.node_dofs[centre[0], 2]
    q = _solve(sys, [w_dof], [P])
    k, EI = spec.foundation_modulus, spec.E * spec.I
    beta = (k / (4 * EI)) ** 0.25
    assert q[w_dof] == pytest.approx(P * beta / (2 * k), rel=5e-3)
    assert abs(q[sys.node_dofs[centre[0], 4]]) < 1e-9 * abs(q[w_dof])  # symmetric: no slope


def _spine_with_rails(L: float = 6.0, n: int = 6):
    """A cantilever spine beam (fixed at x = 0) carrying two rails at y = +/- 0.7.

    The rails are made almost flexless so that the spine alone carries the loads.
    """
    sec = FrameSection(E=3.0e10, G=1.25e10, A=2.0, Iy=0.5, Iz=2.0, J=0.8, rho=2500.0)
    b = ModelBuilder()
    x = np.linspace(0, L, n + 1)
    spine = b.add_nodes(np.c_[x, 0 * x, 0 * x])
    b.add_frame_elements(spine[:-1], spine[1:], sec)
    b.constraints.fix(spine[0])
    spec = RailSpec(I=1e-12, I_lateral=1e-12, J=1e-12, area=1e-8, transition_length=0.0)
    left = add_rail(b, "left", 0.7, spine, spec, z_offset=0.2)
    right = add_rail(b, "right", -0.7, spine, spec, z_offset=0.2)
    sys = b.assemble()
    return sys, sec, spine, rail_line(sys, left), rail_line(sys, right)


def test_rigid_rail_link_carries_torsion_and_bending_to_the_deck() -> None:
    # Opposite loads +/-P on the two tip rail nodes: torque T = 2 * 0.7 * P on the spine,
    # theta = T L / (G J), rail deflection +/- 0.7 theta (rigid cross arm). Equal loads: spine
    # tip deflection 2 P L^3 / (3 E I) (cantilever, Timoshenko & Gere). The near-flexless rails
    # still add 2 E A e^2 = 168 N m^2 (e = 0.2 m) to EI = 1.5e10: a relative 1e-8, hence rel=1e-6.
    L, P = 6.0, 1.0e4
    sys, sec, spine, left, right = _spine_with_rails(L)
    q = _solve(sys, [left.w_dof[-1], right.w_dof[-1]], [P, -P])
    theta = 2 * 0.7 * P * L / (sec.G * sec.J)
    assert q[left.w_dof[-1]] == pytest.approx(0.7 * theta, rel=1e-8)
    assert q[right.w_dof[-1]] == pytest.approx(-0.7 * theta, rel=1e-8)
    q = _solve(sys, [left.w_dof[-1], right.w_dof[-1]], [P, P])
    w = 2 * P * L**3 / (3 * sec.E * sec.Iy)
    assert q[left.w_dof[-1]] == pytest.approx(w, rel=1e-6)
    assert sys.full_displacement(q)[spine[-1], 2] == pytest.approx(w, rel=1e-6)
    # rail slope is the deck's: dw/dx = -ry = P L^2 / (E I) at the tip (two loads P)
    assert -q[left.slope_dof[-1]] == pytest.approx(2 * P * L**2 / (2 * sec.E * sec.Iy), rel=1e-6)
    assert left.w_dof[0] == -1 and left.slope_dof[0] == -1  # above the clamped spine node


def test_rail_link_errors() -> None:
    b = ModelBuilder()
    deck = b.add_nodes([[0, 0, 0], [1, 0, 0]])
    rails = b.add_nodes([[0, 0.7, 0], [1, 0.7, 0], [0, 0.7, 0.1], [1, 0.7, 0.1]])
    b.constraints.rail_link(deck, rails[:2])
    b.constraints.rail_link(deck, rails[2:])
    with pytest.raises(ConstraintError, match="the two rails on deck node 0 are at the same y"):
        b.assemble()
    with pytest.raises(ModelError, match="strictly increasing x"):
        add_rail(b, "r", 0.7, [deck[1], deck[0]])
    with pytest.raises(ModelError, match=r"rail.spacing = 0"):
        RailSpec(spacing=0)
