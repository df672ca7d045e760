"""Damage regions of the viaduct: which elements, how much, when; the damaged modes."""

from __future__ import annotations

import numpy as np
import pytest

from bridge_solver.damage import Damage, region_names, schedule, viaduct_builder
from bridge_solver.errors import ModelError
from bridge_solver.modal import compute_modes
from bridge_solver.models.viaduct_design import ViaductDesign, block_origin, column_rows_x

D = ViaductDesign()
KW = {"element_size": 1.0, "column_elements": 4}


@pytest.fixture(scope="module")
def build1():
    return viaduct_builder(D, 1, **KW)


@pytest.fixture(scope="module")
def build3():
    return viaduct_builder(D, 3, **KW)


def _touched_nodes(model, dK):
    rows = np.unique(dK.tocoo().row[np.abs(dK.tocoo().data) > 0])
    nodes = np.unique(np.nonzero(np.isin(model.node_dofs, rows))[0])
    return nodes


def _assert_same_matrices(model, plain):
    assert (model.K != plain.K).nnz == 0
    assert (model.M != plain.M).nnz == 0


def _column_change(build):
    """The intact and damaged (column ``block1.row2.left`` at 0.9) models, the change of K
    (not empty) and the x of that column's row."""
    intact, damaged = build({}), build({"block1.row2.left": 0.9})
    dK = damaged.K - intact.K
    assert dK.nnz > 0
    return intact, damaged, dK, block_origin(D, 0) + column_rows_x(D)[1]


def _assert_linear_in_the_loss(build, intact, dK):
    """Stiffness scales linearly with the factor kept: dK(0.8) = 2 dK(0.9) for the column
    ``block1.row2.left`` (``dK`` is its change at 0.9)."""
    dK2 = build({"block1.row2.left": 0.8}).K - intact.K
    assert abs(dK2 - 2 * dK).max() <= 1e-9 * abs(dK).max()


def _assert_softens(build, region, seed):
    """Softening: -dK is positive semi-definite (energy lost for any displacement), checked
    on four random displacements."""
    intact = build({})
    dK = build({region: 0.5}).K - intact.K
    assert dK.nnz > 0
    x = np.random.default_rng(seed).standard_normal((intact.n_dof, 4))
    assert np.all(np.einsum("ij,ij->j", x, dK @ x) <= 1e-9 * abs(dK).max())


def _assert_first_order_frequency_shift(build):
    """Rayleigh perturbation (e.g. Chopra, Dynamics of Structures, 10.14): for a small
    stiffness change dK, d(omega^2) = phi^T dK phi (phi mass-normalised); the eigen solution of
    the damaged model agrees to second order in the loss."""
    intact, damaged = build({}), build({"block1.row2": 0.98})
    b0 = compute_modes(intact, max_modes=6)
    b1 = compute_modes(damaged, max_modes=6)
    dK = damaged.K - intact.K
    checked = 0
    for i in range(6):
        phi = b0.phi[:, i]
        predicted = phi @ (dK @ phi)
        actual = b1.omega[i] ** 2 - b0.omega[i] ** 2
        assert actual <= 1e-9 * b0.omega[i] ** 2  # a stiffness loss never raises a frequency
        if abs(predicted) > 1e-4 * b0.omega[i] ** 2:  # modes the row matters to
            assert actual == pytest.approx(predicted, rel=0.05)
            checked += 1
    assert checked >= 2


def test_intact_build_is_the_plain_model(build1, block_model):
    _assert_same_matrices(build1({}), block_model)


def test_one_column_touches_only_its_own_nodes(build1):
    intact, damaged, dK, xr = _column_change(build1)
    # stiffness only: the Timoshenko mass depends on E/G, unchanged up to round-off
    assert abs(damaged.M - intact.M).max() <= 1e-14 * abs(intact.M).max()
    xyz = intact.node_xyz[_touched_nodes(intact, dK)]
    # the column's own nodes and the deck node its top is rigidly linked to
    np.testing.assert_allclose(xyz[:, 0], xr, atol=1e-9)
    np.testing.assert_allclose(xyz[:, 1], D.column_line_y, atol=1e-9)
    _assert_linear_in_the_loss(build1, intact, dK)


def test_first_order_frequency_shift(build1):
    _assert_first_order_frequency_shift(build1)


@pytest.mark.parametrize("region", ["block2.span1", "block3.span2.right", "pin1", "pin2",
                                    "block1.row1", "block3.row3.right"])  # fmt: skip
def test_every_kind_of_region_softens_something(build3, region):
    _assert_softens(build3, region, seed=0)


def test_regions_and_errors():
    names = region_names(D, 3)
    assert len(names) == 3 * (9 + 6) + 2
    with pytest.raises(ModelError, match="unknown"):
        viaduct_builder(D, 3, **KW)({"block4.row1": 0.9})
    with pytest.raises(ModelError, match="loss"):
        Damage("block1.row1", 1.0)
    with pytest.raises(ModelError, match="stages"):
        Damage("block1.row1", 0.1, stages=3)


def test_schedule_sudden_gradual_and_overlapping():
    sudden = Damage("block1.row2", 0.1, start=100.0)
    gradual = Damage("pin1", 0.3, start=50.0, duration=30.0, stages=3)
    again = Damage("block1.row2", 0.5, start=200.0)
    events = schedule([sudden, gradual, again])
    times = [t for t, _ in events]
    assert times == [50.0, 60.0, 70.0, 100.0, 200.0]
    assert events[0][1] == {"pin1": pytest.approx(0.9)}
    assert events[2][1] == {"pin1": pytest.approx(0.7)}
    assert events[3][1]["block1.row2"] == pytest.approx(0.9)
    assert events[4][1]["block1.row2"] == pytest.approx(0.9 * 0.5)


# ------------------------------------------------------------------ the solid (hex8) model

SOLID = {"model": "solid", "mesh_size": 1.0}


@pytest.fixture(scope="module")
def solid1():
    return viaduct_builder(D, 1, **SOLID)


@pytest.fixture(scope="module")
def solid2():
    return viaduct_builder(D, 2, **SOLID)


def test_solid_intact_build_is_the_plain_model(solid1):
    from bridge_solver.models.viaduct_solid import solid_viaduct

    plain = solid_viaduct(D, 1, 1.0)
    _assert_same_matrices(solid1({}), plain)


def test_solid_column_touches_only_its_own_bricks(solid1):
    intact, damaged, dK, xr = _column_change(solid1)
    assert (damaged.M != intact.M).nnz == 0  # hex8 mass does not depend on E
    xyz = intact.node_xyz[_touched_nodes(intact, dK)]
    # the nodes of the column's bricks: inside its section, from the footing to the soffit
    assert np.all(np.abs(xyz[:, 0] - xr) <= D.column_bx / 2 + 1e-9)
    assert np.all(np.abs(xyz[:, 1] - D.column_line_y) <= D.column_by / 2 + 1e-9)
    assert np.all(xyz[:, 2] <= D.deck_top - D.beam_depth + 1e-9)
    # the base nodes are fixed (no DOFs): the lowest touched is the first level of 1 m bricks
    assert xyz[:, 2].min() == pytest.approx(1.0)
    assert xyz[:, 2].max() == pytest.approx(D.deck_top - D.beam_depth)
    _assert_linear_in_the_loss(solid1, intact, dK)


@pytest.mark.parametrize("region", ["block1.span1", "block2.span2.right", "pin1",
                                    "block2.row3", "block1.row1.right"])  # fmt: skip
def test_solid_regions_soften_something(solid2, region):
    _assert_softens(solid2, region, seed=1)


def test_solid_first_order_frequency_shift(solid1):
    """Rayleigh perturbation, as for the frame (Chopra 10.14): d(omega^2) = phi^T dK phi."""
    _assert_first_order_frequency_shift(solid1)
