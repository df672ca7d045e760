"""Built-in beam bridges: simply supported and continuous, for tests and quick scenarios.

The beam is a line of 3D frame elements along x at y = z = 0 made planar in effect: every node
has ux, uy, rx and rz restrained, leaving the vertical deflection uz and the rotation ry
(dw/dx = -ry). Supports fix uz (a pin also restrains nothing more: ux is restrained everywhere,
so there are no axial modes). Both rails are the beam itself: the two ``RailLine`` records (at
y = +/- half gauge) map onto the beam's uz and ry DOFs, so a wheel on either rail loads the beam
axis (no torsion in a planar beam).

Optionally (``transition``) the track continues beyond both ends as a beam on a Winkler
foundation (see :mod:`bridge_solver.models.rail`): one line standing for both rails (twice the
rail bending stiffness, mass and foundation modulus), sharing the beam's end nodes and fixed at
its far ends. The rails then extend from ``-transition.length`` to ``length +
transition.length``.

``x = 0`` is the first support; ``length`` is the sum of the spans. Observation points get a
node of their own (inserted into the mesh) so they are exact.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from bridge_solver.assembly import G_ACCEL, ModelBuilder
from bridge_solver.elements.beam3d import FrameSection
from bridge_solver.errors import ModelError
from bridge_solver.model import BridgeModel, ObservationPoint, RailLine
from bridge_solver.models.rail import RailSpec, add_embankment

log = logging.getLogger(__name__)

__all__ = ["continuous_beam", "simply_supported_beam"]

"""Gravitational acceleration used for dead loads (m/s^2)."""

_PLANAR_FIXED = (0, 1, 3, 5)  # ux, uy, rx, rz


def _check_positive(name: str, value: float) -> None:
    if not np.isfinite(value) or value <= 0:
        msg = f"{name} = {value!r}, must be finite and positive"
        raise ModelError(msg)


def _mesh_x(
    supports: NDArray[np.float64], n_elements: int, extra: Sequence[float]
) -> NDArray[np.float64]:
    """Node positions: ``n_elements`` over the length, split at supports and observation points."""
    length = supports[-1]
    x = [np.linspace(0.0, length, n_elements + 1), supports, np.asarray(extra, dtype=float)]
    xs = np.sort(np.concatenate(x))
    tol = 1e-9 * length
    return xs[np.concatenate([[True], np.diff(xs) > tol])]


def continuous_beam(
    spans: Sequence[float],
    EI: float,
    mass_per_length: float,
    n_elements: int = 40,
    damping_ratio: float = 0.02,
    observation_x: Sequence[float] | dict[str, float] = (),
    half_gauge: float = 0.7,
    transition: RailSpec | None = None,
    name: str = "continuous-beam",
    timoshenko_shear_area_G: float | None = None,
) -> BridgeModel:
    """A beam over ``len(spans) + 1`` supports (uz fixed), Euler-Bernoulli by default.

    Args:
        spans: span lengths (m), the first support at x = 0.
        EI: bending stiffness (N m^2). mass_per_length: kg/m (all mass, incl. superimposed).
        n_elements: elements over the whole length (before inserting support/observation nodes).
        damping_ratio: modal damping ratio carried in the model for the stepper.
        observation_x: positions (m) of virtual accelerometers; a dict gives them names.
        half_gauge: lateral position of the two rails (their y), m.
        transition: continue the rails onto the embankment on a Winkler foundation.
        name: model name.
        timoshenko_shear_area_G: the shear stiffness G As (N) for a Timoshenko beam (shear
            deformation only: without a section depth the rotary inertia is left out).

    Returns:
        The assembled :class:`BridgeModel`; ``meta`` holds spans, supports_x, EI,
        mass_per_length and the node x positions.
    """
    spans_a = np.asarray(spans, dtype=float).ravel()
    if spans_a.size == 0 or np.any(~np.isfinite(spans_a)) or np.any(spans_a <= 0):
        msg = f"spans = {list(spans)!r}, must be one or more positive lengths"
        raise ModelError(msg)
    _check_positive("EI", EI)
    _check_positive("mass_per_length", mass_per_length)
    if n_elements < 1:
        msg = f"n_elements = {n_elements}, must be >= 1"
        raise ModelError(msg)
    if not 0 <= damping_ratio < 1:
        msg = f"damping_ratio = {damping_ratio}, must be in [0, 1)"
        raise ModelError(msg)
    supports = np.concatenate([[0.0], np.cumsum(spans_a)])
    length = float(supports[-1])
    obs = (
        dict(observation_x)
        if isinstance(observation_x, dict)
        else {f"x={x:g}": float(x) for x in observation_x}
    )
    for key, x in obs.items():
        if not 0.0 <= x <= length:
            msg = f"observation point {key!r} at x = {x}, outside the beam [0, {length}]"
            raise ModelError(msg)
    x = _mesh_x(supports, n_elements, list(obs.values()))

    b = ModelBuilder()
    nodes = b.add_nodes(np.c_[x, np.zeros_like(x), np.zeros_like(x)])
    # Unit E, G and A: the section stores EI in Iy; rho A = m; As G from the option.
    timo = timoshenko_shear_area_G is not None
    section = FrameSection(
        E=1.0,
        G=1.0,
        A=1.0,
        Iy=EI,
        Iz=EI,
        J=EI,
        rho=mass_per_length,
        Asz=timoshenko_shear_area_G if timo else None,
        Asy=timoshenko_shear_area_G if timo else None,
    )
    b.add_frame_elements(nodes[:-1], nodes[1:], section, timoshenko=timo, rotary_inertia=False)
    b.constraints.fix(nodes, _PLANAR_FIXED)
    support_nodes = nodes[np.searchsorted(x, supports - 1e-9 * length)]
    b.constraints.fix(support_nodes, (2,))

    rail_x = x
    rail_nodes = nodes
    if transition is not None:
        before = add_embankment(b, nodes[0], direction=-1.0, spec=transition, lines=2)
        after = add_embankment(b, nodes[-1], direction=+1.0, spec=transition, lines=2)
        rail_nodes = np.concatenate([before[::-1], nodes, after])
        rail_x = b.node_xyz[rail_nodes, 0]

    sys = b.assemble()
    w_dof = sys.node_dofs[rail_nodes, 2]
    s_dof = sys.node_dofs[rail_nodes, 4]
    rails = tuple(
        RailLine(name=nm, y=y, x=rail_x.copy(), w_dof=w_dof.copy(), slope_dof=s_dof.copy())
        for nm, y in (("left", half_gauge), ("right", -half_gauge))
    )
    observation = tuple(
        ObservationPoint(
            name=key,
            x=xo,
            y=0.0,
            z=0.0,
            w_dof=int(sys.node_dofs[nodes[int(np.argmin(np.abs(x - xo)))], 2]),
        )
        for key, xo in obs.items()
    )
    log.info("%s: %d spans, %d nodes, %d free DOFs", name, len(spans_a), len(x), sys.n_free)
    return BridgeModel(
        name=name,
        K=sys.K,
        M=sys.M,
        rails=rails,
        observation_points=observation,
        length=length,
        damping_ratio=float(damping_ratio),
        node_xyz=sys.node_xyz,
        node_dofs=sys.node_dofs,
        gravity_load=sys.gravity_load(G_ACCEL),
        meta={
            "spans": spans_a.tolist(),
            "supports_x": supports.tolist(),
            "EI": float(EI),
            "mass_per_length": float(mass_per_length),
            "node_x": x,
            "transition": transition,
        },
    )


def simply_supported_beam(
    span: float,
    EI: float,
    mass_per_length: float,
    n_elements: int = 40,
    damping_ratio: float = 0.02,
    observation_x: Sequence[float] | dict[str, float] = (),
    half_gauge: float = 0.7,
    transition: RailSpec | None = None,
    name: str = "simply-supported-beam",
    timoshenko_shear_area_G: float | None = None,
) -> BridgeModel:
    """A single simply supported span from x = 0 to x = ``span`` (see :func:`continuous_beam`)."""
    _check_positive("span", span)
    return continuous_beam(
        [span],
        EI,
        mass_per_length,
        n_elements=n_elements,
        damping_ratio=damping_ratio,
        observation_x=observation_x,
        half_gauge=half_gauge,
        transition=transition,
        name=name,
        timoshenko_shear_area_G=timoshenko_shear_area_G,
    )
