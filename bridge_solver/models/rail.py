"""The rails: beams on the deck, continuous across block joints, onto the embankment.

A rail is a line of frame elements along x at lateral position y (+/- half gauge). Where it lies
on the bridge each rail node sits above a deck node and is connected to it rigidly
(:meth:`bridge_solver.assembly.Constraints.rail_link`: deck node master, with the rail's
vertical displacement kept as the free coordinate), so the rail follows the deck's translations
and rotations and adds its own bending stiffness and mass. The rail is one line over the whole
bridge, hence continuous across the joints between blocks. On the bridge its nodes are the
deck mesh (one rail node per given deck node).

Beyond both bridge ends the rail continues over ``transition_length`` onto the embankment as a
beam on a Winkler foundation (``foundation_modulus`` N/m per m of rail, consistent foundation
stiffness), with node spacing ``spacing``; its far end is fixed (rigid ground beyond). On the
embankment only the vertical bending DOFs (uz, ry) are free: longitudinal, lateral and
torsional rail motion is held by the sleepers. Section defaults are those of the reference case
(A = 0.00775 m^2, 60.8 kg/m, I = 3.09e-5 m^4, steel E = 2.1e11 Pa, G = 8.1e10 Pa). The lateral
second moment and torsion constant are of a 60E1 rail (EN 13674-1: Iz = 5.12e-6 m^4; J about
2e-6 m^4); on the bridge they only add to the deck's much larger values and on the embankment
they are restrained, so they barely matter.

Use: model code calls :func:`add_rail` on its :class:`~bridge_solver.assembly.ModelBuilder` for
each rail, assembles, then turns each handle into a :class:`~bridge_solver.model.RailLine` with
:func:`rail_line`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import sparse

from bridge_solver.assembly import AssembledSystem, ModelBuilder
from bridge_solver.elements.beam3d import STEEL_E, STEEL_G, FrameSection
from bridge_solver.errors import ModelError
from bridge_solver.model import RailLine

log = logging.getLogger(__name__)

__all__ = ["RailHandle", "RailSpec", "add_embankment", "add_rail", "rail_line"]

_EMBANKMENT_FIXED = (3, 5)  # rx, rz held by the sleepers
_FAR_END_FIXED = (1, 2, 3, 4, 5)  # the rail continues on rigid ground: all but ux
# ux (and uy but at the far end) stay free on the embankment: only the vertical support is
# modelled there.
# Holding them (as sleepers and ballast do, elastically) made the rails' axial and lateral
# stiffness a support of the whole viaduct (its 3-block longitudinal sway went from 2.8 to
# 8 Hz); longitudinal and lateral rail-structure interaction is outside the model, as
# traction and creep are in the reference case.


@dataclass(frozen=True)
class RailSpec:
    """Rail section, foundation and transition-zone options (SI units).

    Args:
        E, G: steel moduli (Pa). area: m^2. mass_per_length: kg/m. I: vertical-bending second
            moment (m^4). I_lateral, J: lateral second moment and torsion constant (m^4).
        foundation_modulus: Winkler modulus of the embankment per unit rail length (N/m/m).
        transition_length: length of modelled rail beyond each bridge end (m); 0 = none (the
            rail then ends free at the bridge ends).
        spacing: node spacing of the rail on the embankment (m).
    """

    E: float = STEEL_E
    G: float = STEEL_G
    area: float = 0.00775
    mass_per_length: float = 60.8
    I: float = 3.09e-5
    I_lateral: float = 5.12e-6
    J: float = 2.0e-6
    foundation_modulus: float = 1.0e8
    transition_length: float = 20.0
    spacing: float = 0.5

    def __post_init__(self) -> None:
        for name in ("E", "G", "area", "mass_per_length", "I", "I_lateral", "J", "spacing"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                msg = f"rail.{name} = {value!r}, must be finite and positive"
                raise ModelError(msg)
        for name in ("foundation_modulus", "transition_length"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                msg = f"rail.{name} = {value!r}, must be finite and >= 0"
                raise ModelError(msg)

    def section(self, lines: int = 1) -> FrameSection:
        """Frame section of ``lines`` rails acting together (stiffness and mass times lines)."""
        return FrameSection(
            E=self.E,
            G=self.G,
            A=lines * self.area,
            Iy=lines * self.I,
            Iz=lines * self.I_lateral,
            J=lines * self.J,
            rho=self.mass_per_length / self.area,
        )


@dataclass(frozen=True)
class RailHandle:
    """A rail added to a builder: its name, y and node ids ordered by x."""

    name: str
    y: float
    nodes: NDArray[np.int64]


def add_embankment(
    builder: ModelBuilder, end_node: int, direction: float, spec: RailSpec, lines: int = 1
) -> NDArray[np.int64]:
    """Continue a rail from ``end_node`` over the embankment in ``direction`` (+1 or -1 in x).

    Adds nodes every ``spec.spacing`` (rounded so the length is exact), frame elements and the
    Winkler foundation of ``lines`` rails; restrains rx, rz of the new nodes and uz and the
    rotations of the far end (ux stays free: see ``_FAR_END_FIXED``). Returns the new
    nodes ordered away from the bridge (empty if
    ``spec.transition_length`` is 0).
    """
    if direction not in (-1.0, 1.0):
        msg = f"direction = {direction}, must be +1 or -1"
        raise ModelError(msg)
    if spec.transition_length == 0:
        return np.zeros(0, dtype=np.int64)
    start = builder.node_xyz[end_node]
    n = max(1, int(np.ceil(spec.transition_length / spec.spacing - 1e-9)))
    s = np.linspace(0.0, spec.transition_length, n + 1)[1:]
    xyz = np.tile(start, (n, 1))
    xyz[:, 0] += direction * s
    new = builder.add_nodes(xyz)
    chain = np.concatenate([[end_node], new])
    builder.add_frame_elements(chain[:-1], chain[1:], spec.section(lines))
    if spec.foundation_modulus > 0:
        builder.add_foundation(chain[:-1], chain[1:], lines * spec.foundation_modulus)
    builder.constraints.fix(new[:-1], _EMBANKMENT_FIXED)
    builder.constraints.fix(new[-1:], _FAR_END_FIXED)
    return new


def add_rail(
    builder: ModelBuilder,
    name: str,
    y: float,
    deck_nodes: ArrayLike,
    spec: RailSpec | None = None,
    z_offset: float = 0.0,
    link: str = "rigid",
) -> RailHandle:
    """Add one rail over ``deck_nodes`` (ordered by increasing x, one per x) and its transitions.

    Args:
        builder: the model under construction.
        name: rail name (e.g. "left").
        y: lateral position of the rail (m).
        deck_nodes: deck nodes carrying the rail, one per rail node, increasing x.
        spec: rail section and transition options (defaults: the reference case).
        z_offset: height of the rail axis above the deck nodes (m).
        link: "rigid" (6-DOF deck nodes, :meth:`Constraints.rail_link`) or "translations"
            (tie the rail translations to deck nodes at the same point, e.g. solid surface nodes;
            the rail's rotations stay its own).

    Returns:
        The handle for :func:`rail_line` after assembly.
    """
    spec = spec or RailSpec()
    deck = np.atleast_1d(np.asarray(deck_nodes, dtype=np.int64))
    if len(deck) < 2:
        msg = f"rail {name!r}: needs at least two deck nodes, got {len(deck)}"
        raise ModelError(msg)
    dxyz = builder.node_xyz[deck]
    if np.any(np.diff(dxyz[:, 0]) <= 0):
        msg = f"rail {name!r}: deck_nodes must have strictly increasing x"
        raise ModelError(msg)
    if link not in ("rigid", "translations"):
        msg = f"rail {name!r}: link = {link!r}, must be 'rigid' or 'translations'"
        raise ModelError(msg)
    rxyz = np.c_[dxyz[:, 0], np.full(len(deck), y), dxyz[:, 2] + z_offset]
    if link == "translations" and not np.allclose(rxyz, dxyz, atol=1e-9):
        msg = f"rail {name!r}: link='translations' needs deck nodes at the rail position"
        raise ModelError(msg)
    on_bridge = builder.add_nodes(rxyz)
    builder.add_frame_elements(on_bridge[:-1], on_bridge[1:], spec.section())
    if link == "rigid":
        builder.constraints.rail_link(deck, on_bridge)
    else:
        builder.constraints.tie(on_bridge, deck, (0, 1, 2))
    before = add_embankment(builder, int(on_bridge[0]), -1.0, spec)
    after = add_embankment(builder, int(on_bridge[-1]), 1.0, spec)
    nodes = np.concatenate([before[::-1], on_bridge, after])
    return RailHandle(name=name, y=float(y), nodes=nodes)


def _single_dof(op: sparse.csr_matrix, what: str) -> NDArray[np.int64]:
    """Free DOF of each row of a 0/1 operator (row = that DOF), -1 for an empty (fixed) row."""
    op = op.tocsr()
    nnz = np.diff(op.indptr)
    if np.any(nnz > 1) or not np.allclose(op.data, 1.0):
        bad = int(np.flatnonzero((nnz > 1) | (op.sum(axis=1).A1 != nnz))[0])
        msg = f"{what}: rail node {bad} is a combination of several DOFs, not one free DOF"
        raise ModelError(msg)
    out = np.full(op.shape[0], -1, dtype=np.int64)
    has = nnz == 1
    out[has] = op.indices[op.indptr[:-1][has]]
    return out


def rail_line(system: AssembledSystem, handle: RailHandle) -> RailLine:
    """The :class:`RailLine` of an added rail on the assembled system's free DOFs."""
    w = _single_dof(system.dof_operator(handle.nodes, 2), f"rail {handle.name!r} uz")
    s = _single_dof(system.dof_operator(handle.nodes, 4), f"rail {handle.name!r} ry")
    x = system.node_xyz[handle.nodes, 0].copy()
    return RailLine(name=handle.name, y=handle.y, x=x, w_dof=w, slope_dof=s, slope_sign=-1.0)
