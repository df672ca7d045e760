"""Assembly and constraints: sparse sums, supports, ties and rigid links against closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse.linalg import spsolve

from bridge_solver.assembly import (
    ModelBuilder,
    assemble_matrix,
    element_dof_map,
    number_dofs,
)
from bridge_solver.elements.beam3d import FrameSection
from bridge_solver.errors import ConstraintError, ModelError

E, G, A, I, J = 2.1e11, 8.1e10, 0.01, 2.0e-5, 1.0e-5
SECTION = FrameSection(E=E, G=G, A=A, Iy=I, Iz=I, J=J, rho=7850.0)


def test_number_dofs_mixed_nodes() -> None:
    node_dofs, n = number_dofs([6, 3, 6])
    assert n == 15
    np.testing.assert_array_equal(node_dofs[1], [6, 7, 8, -1, -1, -1])
    np.testing.assert_array_equal(node_dofs[2], np.arange(9, 15))


def test_assembly_sums_overlapping_entries() -> None:
    # Two 2x2 "springs" [[1,-1],[-1,1]] in series: the shared DOF gets 1 + 1 = 2.
    ke = np.array([[[1.0, -1.0], [-1.0, 1.0]]] * 2)
    K = assemble_matrix(np.array([[0, 1], [1, 2]]), ke, 3).toarray()
    np.testing.assert_array_equal(K, [[1, -1, 0], [-1, 2, -1], [0, -1, 1]])


def test_element_dof_map_names_missing_component() -> None:
    node_dofs, _ = number_dofs([6, 3])
    with pytest.raises(ModelError, match="node 1 has no DOF rx"):
        element_dof_map(node_dofs, [[0, 1]], range(6))


def _cantilever(n: int, L: float, offset: float | None = None):
    """Cantilever along x clamped at x = 0; with ``offset`` the elements lie at z = offset and
    are rigidly linked to master nodes on z = 0 (an eccentric member)."""
    b = ModelBuilder()
    x = np.linspace(0, L, n + 1)
    masters = b.add_nodes(np.c_[x, 0 * x, 0 * x])
    if offset is None:
        beam = masters
    else:
        beam = b.add_nodes(np.c_[x, 0 * x, 0 * x + offset])
        b.constraints.rigid_link(masters, beam)
    b.add_frame_elements(beam[:-1], beam[1:], SECTION)
    b.constraints.fix(masters[0])
    return b.assemble(), masters


def test_cantilever_tip_deflection_closed_form() -> None:
    # w = P L^3 / (3 E I) (Euler-Bernoulli cantilever; Hermite elements are exact at nodes).
    L, P = 5.0, 2.0e3
    sys, nodes = _cantilever(4, L)
    f = np.zeros(sys.n_free)
    f[sys.node_dofs[nodes[-1], 2]] = P
    q = spsolve(sys.K.tocsc(), f)
    assert q[sys.node_dofs[nodes[-1], 2]] == pytest.approx(P * L**3 / (3 * E * I), rel=1e-10)


def test_rigid_link_reproduces_an_eccentric_member() -> None:
    # Axial load P on the master line, member offset by d: the member carries P and the moment
    # P d, so u = P L / (E A) + P d^2 L / (E I) and |w| = P d L^2 / (2 E I) (statics of an
    # eccentrically loaded cantilever, Timoshenko & Gere).
    L, P, d = 4.0, 1.0e4, 0.3
    sys, masters = _cantilever(4, L, offset=d)
    f = np.zeros(sys.n_free)
    f[sys.node_dofs[masters[-1], 0]] = P
    q = spsolve(sys.K.tocsc(), f)
    u = sys.full_displacement(q)[masters[-1]]
    assert u[0] == pytest.approx(P * L / (E * A) + P * d**2 * L / (E * I), rel=1e-10)
    assert abs(u[2]) == pytest.approx(P * d * L**2 / (2 * E * I), rel=1e-10)
    # a vertical tip load through the offset gives the plain cantilever answer
    f = np.zeros(sys.n_free)
    f[sys.node_dofs[masters[-1], 2]] = P
    q = spsolve(sys.K.tocsc(), f)
    assert sys.full_displacement(q)[masters[-1], 2] == pytest.approx(P * L**3 / (3 * E * I))


def test_pin_by_tied_duplicate_nodes_is_a_hinge() -> None:
    # Two cantilevers of length a joined by a pin (translations tied, rotations free), the far
    # end simply supported: a propped cantilever with an internal hinge is statically determinate
    # -> the right member is a simply supported link, load P at the pin gives
    # w = P a^3 / (3 E I) from the left cantilever alone.
    a, P = 3.0, 1.0e3
    b = ModelBuilder()
    x = np.linspace(0, a, 4)
    left = b.add_nodes(np.c_[x, 0 * x, 0 * x])
    right = b.add_nodes(np.c_[x + a, 0 * x, 0 * x])
    b.add_frame_elements(left[:-1], left[1:], SECTION)
    b.add_frame_elements(right[:-1], right[1:], SECTION)
    b.constraints.fix(left[0])
    b.constraints.fix(right[-1], (0, 1, 2, 3))
    b.constraints.tie(right[0], left[-1], (0, 1, 2))
    sys = b.assemble()
    f = np.zeros(sys.n_free)
    f[sys.node_dofs[left[-1], 2]] = P
    q = spsolve(sys.K.tocsc(), f)
    u = sys.full_displacement(q)
    assert u[left[-1], 2] == pytest.approx(P * a**3 / (3 * E * I), rel=1e-10)
    assert u[right[0], 2] == pytest.approx(u[left[-1], 2], rel=1e-12)
    assert sys.node_dofs[right[0], 2] == -1  # the slave DOF is not free


def test_chained_constraints_and_gravity_load() -> None:
    # A slave tied to a rigid-link slave resolves through both; the dead load of a member equals
    # its weight rho A L g (the rigid vertical translation is exact under the constraints).
    b = ModelBuilder()
    n = b.add_nodes([[0, 0, 0], [0, 0, 1.0], [0, 0, 1.0], [2.0, 0, 1.0]])
    b.constraints.rigid_link([n[0]], [n[1]])
    b.constraints.tie([n[2]], [n[1]], range(6))
    b.add_frame_elements([n[2]], [n[3]], SECTION)
    sys = b.assemble()
    assert sys.n_free == 12
    assert sys.gravity_load().sum() == pytest.approx(-9.81 * 7850.0 * A * 2.0, rel=1e-12)


def test_constraint_errors_name_the_dof() -> None:
    b = ModelBuilder()
    n = b.add_nodes([[0, 0, 0], [1, 0, 0]])
    b.constraints.fix(n[1], (2,))
    b.constraints.tie([n[1]], [n[0]], (2,))
    with pytest.raises(ConstraintError, match=r"node 1 uz is constrained twice \(fix and tie\)"):
        b.assemble()
    b = ModelBuilder()
    n = b.add_nodes([[0, 0, 0], [1, 0, 0]])
    b.constraints.tie([n[1]], [n[0]], (2,))
    b.constraints.tie([n[0]], [n[1]], (2,))
    with pytest.raises(ConstraintError, match="cyclic"):
        b.assemble()
    b = ModelBuilder()
    n = b.add_nodes([[0, 0, 0], [1, 0, 0]], n_dof=3)
    b.constraints.rigid_link([n[0]], [n[1]])
    with pytest.raises(ConstraintError, match="rigid_link master: node 0 has no DOF rx"):
        b.assemble()
