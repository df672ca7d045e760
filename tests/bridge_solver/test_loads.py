"""Rail point loads: cubic Hermite interpolation and consistent nodal loads.

Closed forms: the Hermite cubics reproduce any cubic w(x) exactly (they span the cubics); a
point load P at distance a from node i of an element of length L = a + b has the fixed-end
reactions R_i = P b^2 (3a + b)/L^3, M_i = P a b^2/L^2, R_j = P a^2 (a + 3b)/L^3,
M_j = -P a^2 b/L^2 (Przemieniecki, *Theory of Matrix Structural Analysis*, 1968, table 5.1),
which are the consistent nodal loads N^T P of the beam element.
"""

from __future__ import annotations

import numpy as np
import pytest

from bridge_solver.errors import LoadError
from bridge_solver.loads import RailInterpolator
from bridge_solver.model import RailLine


def _rail(x: np.ndarray, first_dof: int, name: str = "r", sign: float = -1.0) -> RailLine:
    w_dof = first_dof + 2 * np.arange(x.size)
    return RailLine(name, 0.0, x, w_dof, w_dof + 1, sign)


def _cubic(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c = (0.3, -0.7, 0.11, -0.013)
    w = c[0] + c[1] * x + c[2] * x**2 + c[3] * x**3
    return w, c[1] + 2 * c[2] * x + 3 * c[3] * x**2


@pytest.mark.parametrize("sign", [-1.0, 1.0])
def test_hermite_reproduces_a_cubic_on_two_rails(sign: float) -> None:
    xa = np.array([-3.0, -1.0, 0.0, 0.5, 2.0, 4.5, 7.0])  # uneven spacing
    xb = np.linspace(-2.0, 6.0, 9)
    rails = [_rail(xa, 0, "a", sign), _rail(xb, 2 * xa.size, "b", sign)]
    n_dof = 2 * (xa.size + xb.size)
    u = np.zeros(n_dof)
    for line in rails:
        w, dw = _cubic(line.x)
        u[line.w_dof], u[line.slope_dof] = w, dw / sign
    rng = np.random.default_rng(7)
    x = np.concatenate([rng.uniform(-3, 7, 50), xa, xb])
    rail = np.concatenate([rng.integers(0, 2, 50), np.zeros(xa.size, int), np.ones(xb.size, int)])
    interp = RailInterpolator(rails, n_dof)
    where = interp.locate(x, rail)
    lo = np.where(rail == 0, xa[0], xb[0])
    hi = np.where(rail == 0, xa[-1], xb[-1])
    inside = (x >= lo) & (x <= hi)
    np.testing.assert_array_equal(where.inside, inside)
    expected = np.where(inside, _cubic(x)[0], 0.0)
    np.testing.assert_allclose(interp.interpolate(where, u), expected, rtol=0, atol=1e-13)
    np.testing.assert_allclose(interp.matrix(x, rail) @ u, expected, rtol=0, atol=1e-13)


def test_point_load_gives_fixed_end_reactions() -> None:
    L, a, P = 2.0, 0.5, -1000.0
    b = L - a
    interp = RailInterpolator([_rail(np.array([0.0, L, 2 * L]), 0, sign=1.0)], 6)
    F = interp.load_vector(interp.locate(np.array([a]), np.array([0])), np.array([P]))
    expected = [
        P * b**2 * (3 * a + b) / L**3,
        P * a * b**2 / L**2,
        P * a**2 * (a + 3 * b) / L**3,
        -P * a**2 * b / L**2,
        0.0,
        0.0,
    ]
    np.testing.assert_allclose(F, expected, rtol=1e-14, atol=1e-10)


def test_load_vector_is_the_transpose_of_the_interpolation() -> None:
    rails = [_rail(np.linspace(0, 10, 11), 0)]
    interp = RailInterpolator(rails, 22)
    x = np.array([0.0, 2.3, 5.0, 9.99, 10.0, 11.0, -0.1])
    f = np.arange(1.0, 8.0)
    N = interp.matrix(x, np.zeros(7, int)).toarray()
    F = interp.load_vector(interp.locate(x, np.zeros(7, int)), f)
    np.testing.assert_allclose(F, N.T @ f, rtol=1e-14, atol=1e-14)
    assert not N[5].any() and not N[6].any()  # outside the rail: zero rows


def test_fixed_dofs_get_no_weight() -> None:
    line = RailLine("r", 0.0, np.array([0.0, 1.0, 2.0]), np.array([-1, 0, -1]), np.array([1, 2, 3]))
    interp = RailInterpolator([line], 4)
    N = interp.matrix(np.array([0.0, 0.4, 1.0, 2.0]), np.zeros(4, int)).toarray()
    # a contact on a fixed w DOF (support) carries nothing into the model at that node
    assert N[0, 0] == 0.0 and N[3, 0] == 0.0
    assert N[2, 0] == pytest.approx(1.0)  # at node 1 only its w DOF (index 0) counts


@pytest.mark.parametrize(
    ("x", "rail", "force", "match"),
    [
        (np.zeros(3), np.zeros(2, int), None, r"x \(3,\) and rail \(2,\) must be 1-D"),
        (np.zeros(2), np.array([0, 2]), None, r"rail index in \[0, 2\], model has 1"),
        (np.array([0.0, np.nan]), np.zeros(2, int), None, "must be finite"),
        (np.zeros(2), np.zeros(2, int), np.zeros(3), r"force \(3,\) must have the shape of x"),
    ],
)
def test_bad_contacts_are_rejected(
    x: np.ndarray, rail: np.ndarray, force: object, match: str
) -> None:
    interp = RailInterpolator([_rail(np.linspace(0, 1, 3), 0)], 6)
    with pytest.raises(LoadError, match=match):
        interp.check(x, rail, force)  # type: ignore[arg-type]


def test_bad_rail_is_rejected_with_its_name() -> None:
    line = _rail(np.array([0.0, 2.0, 1.0]), 0, name="left")
    msg = r"rail 0 \('left'\): node positions x must be finite and increasing"
    with pytest.raises(LoadError, match=msg):
        RailInterpolator([line], 6)
    with pytest.raises(LoadError, match=r"rail 0 \('left'\): w_dof outside \[-1, 3\]"):
        RailInterpolator([_rail(np.array([0.0, 1.0, 2.0]), 0, name="left")], 4)
