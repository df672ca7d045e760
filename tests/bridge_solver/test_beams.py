"""Built-in beam bridges against Euler-Bernoulli closed forms."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse.linalg as sla

from bridge_solver.errors import ModelError
from bridge_solver.models.beams import continuous_beam, simply_supported_beam
from bridge_solver.models.rail import RailSpec

EI, MASS, SPAN = 2.0e10, 1.5e4, 25.0


def _freqs(model, k: int) -> np.ndarray:
    w2 = sla.eigsh(model.K, k, model.M, sigma=-1.0, which="LM")[0]
    return np.sort(np.sqrt(w2)) / (2 * np.pi)


def test_simply_supported_first_three_frequencies() -> None:
    # f_n = (n pi)^2 / (2 pi L^2) sqrt(EI / m) (Euler-Bernoulli, pinned-pinned; Clough & Penzien,
    # Dynamics of Structures, 1993, sec. 18-3).
    model = simply_supported_beam(SPAN, EI, MASS, n_elements=20)
    n = np.arange(1, 4)
    closed = (n * np.pi) ** 2 / (2 * np.pi * SPAN**2) * np.sqrt(EI / MASS)
    np.testing.assert_allclose(_freqs(model, 3), closed, rtol=5e-3)


def test_two_equal_spans_frequencies() -> None:
    # Two equal continuous spans: mode 1 is each span pinned-pinned (antisymmetric about the
    # middle support), mode 2 each span clamped-pinned, beta L = 3.9266 (Blevins, Formulas for
    # Natural Frequency and Mode Shape, 1979, table 8-1).
    model = continuous_beam([SPAN, SPAN], EI, MASS, n_elements=40)
    c = np.sqrt(EI / MASS) / (2 * np.pi * SPAN**2)
    f = _freqs(model, 2)
    assert f[0] == pytest.approx(np.pi**2 * c, rel=5e-3)
    assert f[1] == pytest.approx(3.9266**2 * c, rel=5e-3)


def test_rails_map_onto_beam_dofs_and_dead_load() -> None:
    model = simply_supported_beam(SPAN, EI, MASS, n_elements=10, observation_x={"mid": 12.5})
    left, right = model.rails
    assert (left.y, right.y) == (0.7, -0.7)
    np.testing.assert_array_equal(left.w_dof, right.w_dof)
    assert left.w_dof[0] == -1 and left.w_dof[-1] == -1  # supports fixed
    assert model.observation_points[0].w_dof == left.w_dof[5]
    # The dead load of the free DOFs plus the share of the consistent mass sitting on the two
    # fixed support DOFs equals the weight m L g. Support share: each end element puts
    # m h/2 of its consistent translational mass row sum on its end (h = element length).
    h = SPAN / 10
    assert model.gravity_load.sum() == pytest.approx(-9.81 * MASS * (SPAN - h), rel=1e-12)


def test_static_midspan_deflection_under_rail_load() -> None:
    # A point load P at midspan: w = P L^3 / (48 EI) (Roark's Formulas for Stress and Strain).
    model = simply_supported_beam(SPAN, EI, MASS, n_elements=10)
    P = -1.0e5
    f = np.zeros(model.n_dof)
    f[model.rails[0].w_dof[5]] = P
    u = sla.spsolve(model.K.tocsc(), f)
    assert u[model.rails[0].w_dof[5]] == pytest.approx(P * SPAN**3 / (48 * EI), rel=1e-10)


def test_transition_extends_rails_to_fixed_far_ends() -> None:
    spec = RailSpec(transition_length=10.0, spacing=0.5)
    model = simply_supported_beam(SPAN, EI, MASS, n_elements=10, transition=spec)
    rail = model.rails[0]
    assert rail.x[0] == pytest.approx(-10.0) and rail.x[-1] == pytest.approx(SPAN + 10.0)
    assert rail.w_dof[0] == -1 and rail.w_dof[-1] == -1
    assert np.all(rail.w_dof[1:20] >= 0)  # embankment nodes are free on their springs
    assert rail.w_dof[20] == -1  # the support at x = 0


def test_bad_input_names_the_field() -> None:
    with pytest.raises(ModelError, match=r"spans = \[10.0, -1.0\]"):
        continuous_beam([10.0, -1.0], EI, MASS)
    with pytest.raises(ModelError, match="EI = 0"):
        simply_supported_beam(SPAN, 0, MASS)
    with pytest.raises(ModelError, match="observation point 'far'"):
        simply_supported_beam(SPAN, EI, MASS, observation_x={"far": 30.0})
