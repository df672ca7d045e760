"""The track structure between wheel and deck: rail on discrete pads over a slab or sleepers.

Three kinds (:data:`TRACK_KINDS`):

- ``direct``: the rail linked rigidly to the deck (:mod:`bridge_solver.models.rail`); no track
  structure is built (the model as it always was).
- ``slab``: the rail on discrete fastenings (pad spring and damper every ``fastener_spacing``)
  over track-slab panels (Euler-Bernoulli beams of the slab's half width under each rail,
  discontinuous between panels) on a continuous elastic layer (CA mortar, lumped at the slab
  nodes by tributary length) on the deck: the Shinkansen slab track.
- ``ballasted``: the rail on pads over sleepers (point masses, half a sleeper per rail) on
  ballast springs and dampers; with ``ballast_mass > 0`` the ballast below each sleeper is a
  mass on a subgrade spring and damper (the classic three-layer model, Zhai et al. 2004).

The track is built per rail of an assembled :class:`~bridge_solver.model.BridgeModel` over the
whole length of that rail line (``RailLine.x``: the deck and, with transitions, the embankment
on its Winkler foundation), so the transition at the bridge ends is the same track on a softer
bed. The bridge's own rail line then serves as the *bed*: the track's lowest springs (mortar,
ballast or subgrade) join a track DOF to the bed's vertical displacement at the spring's x, the
Hermite interpolation of the bed line (:class:`bridge_solver.loads.RailInterpolator`). So the
same track sits on any bridge model (beam, frame, solid) and solver (modal, full order): see
:mod:`bridge_solver.tracked`.

All track DOFs are vertical: rail and slab nodes carry (w, dw/dx), sleepers and ballast masses
w. Longitudinal and lateral track behaviour is outside the model (as it is for the direct rail).

Default values and their sources (SI units):

- rail: 60 kg/m class (the reference case's rail, :class:`~bridge_solver.models.rail.RailSpec`).
- ``fastener_spacing`` 0.625 m: 8 fastenings per 4.93 m J-slab (Ando, Sunaga, Aoki, Haga,
  "Development of slab tracks for Hokuriku Shinkansen line", QR of RTRI 42(1), 2001, 35-41).
- slab: 4.93 m x 2.34 m x 0.19 m panels (A-type slab, same source), 0.07 m between panels
  (panel pitch 5.0 m = 8 x 0.625 m); concrete E = 37 GPa (C50/60, EN 1992-1-1 Table 3.1),
  density 2500 kg/m^3.
- pad (slab track): 60 MN/m per fastening, damping 47.7 kN s/m (Zhai, *Vehicle-Track
  Coupled Dynamics: Theory and Applications*, Springer 2020, ch. 2, slab-track parameters).
- CA mortar: 50 mm layer (Ando et al. 2001); E = 200 MPa, mid-range of the 100-300 MPa of
  cement-asphalt mortar (Esveld, *Modern Railway Track*, 2nd ed. 2001, ch. 12); as a layer
  E / t = 4e9 N/m^3 over the half slab width; damping 80 kN s/m per m of rail (Zhai 2020,
  CA-mortar damping, order of magnitude).
- ballasted: sleeper spacing 0.6 m and half sleeper mass 150 kg (B70-class monoblock sleeper
  of about 300 kg, EN 13230-2 type; Esveld 2001 ch. 6); pad 120 MN/m, 50 kN s/m; ballast
  120 MN/m and 60 kN s/m per half sleeper; three-layer option: ballast mass 500 kg per half
  sleeper on a subgrade of 80 MN/m and 90 kN s/m (orders as in Zhai, Wang & Lin, "Modelling
  and experiment of railway ballast vibrations", J. Sound Vib. 270 (2004) 673-683, Table 1).

These are typical published values, not a calibration: docs/track-structure.md shows what the
answer's sensitivity to them is.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy import sparse

from bridge_solver.errors import ModelError
from bridge_solver.model import BridgeModel, RailLine

log = logging.getLogger(__name__)

__all__ = [
    "TRACK_KINDS",
    "BallastSpec",
    "SlabSpec",
    "TrackSpec",
    "TrackSystem",
    "beam_matrices",
    "build_track",
]

TRACK_KINDS = ("direct", "slab", "ballasted")


def _positive(owner: str, **values: float) -> None:
    for name, value in values.items():
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            msg = f"{owner}.{name} = {value!r}, must be finite and positive"
            raise ModelError(msg)


def _non_negative(owner: str, **values: float) -> None:
    for name, value in values.items():
        if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
            msg = f"{owner}.{name} = {value!r}, must be finite and >= 0"
            raise ModelError(msg)


@dataclass(frozen=True)
class SlabSpec:
    """Track slab panels on CA mortar (defaults: the Shinkansen A-type slab, module docstring).

    ``length``, ``width``, ``thickness``: panel dimensions (m); ``gap``: between panels (m);
    ``E`` (Pa), ``density`` (kg/m^3): slab concrete; ``mortar_modulus``: mortar stiffness per
    unit area of slab, N/m^3 (E / thickness of the layer); ``mortar_damping``: N s/m per m of
    rail (per half slab).
    """

    length: float = 4.93
    width: float = 2.34
    thickness: float = 0.19
    gap: float = 0.07
    E: float = 3.7e10
    density: float = 2500.0
    mortar_modulus: float = 200e6 / 0.05
    mortar_damping: float = 8.0e4

    def __post_init__(self) -> None:
        _positive("slab", length=self.length, width=self.width, thickness=self.thickness,
                  E=self.E, density=self.density, mortar_modulus=self.mortar_modulus)  # fmt: skip
        _non_negative("slab", gap=self.gap, mortar_damping=self.mortar_damping)

    @property
    def pitch(self) -> float:
        """Panel length plus gap, m."""
        return self.length + self.gap

    @property
    def half_EI(self) -> float:
        """Bending stiffness of the half slab under one rail, N m^2."""
        return self.E * (self.width / 2) * self.thickness**3 / 12

    @property
    def half_mass_per_length(self) -> float:
        """Mass of the half slab under one rail, kg/m."""
        return self.density * (self.width / 2) * self.thickness

    @property
    def mortar_per_length(self) -> float:
        """Mortar stiffness under one rail (half slab width), N/m per m of rail."""
        return self.mortar_modulus * self.width / 2


@dataclass(frozen=True)
class BallastSpec:
    """Sleepers in ballast, per rail (half a sleeper); ``ballast_mass`` 0: two-layer model."""

    sleeper_mass: float = 150.0
    ballast_stiffness: float = 1.2e8
    ballast_damping: float = 6.0e4
    ballast_mass: float = 0.0
    subgrade_stiffness: float = 8.0e7
    subgrade_damping: float = 9.0e4

    def __post_init__(self) -> None:
        _positive("ballast", sleeper_mass=self.sleeper_mass,
                  ballast_stiffness=self.ballast_stiffness,
                  subgrade_stiffness=self.subgrade_stiffness)  # fmt: skip
        _non_negative("ballast", ballast_damping=self.ballast_damping,
                      ballast_mass=self.ballast_mass,
                      subgrade_damping=self.subgrade_damping)  # fmt: skip


@dataclass(frozen=True)
class TrackSpec:
    """The track structure (see the module docstring for the kinds and sourced defaults).

    ``pad_stiffness`` (N/m) and ``pad_damping`` (N s/m) per fastening; ``fastener_spacing``
    (m); ``rail_elements_per_bay``: rail beam elements between two fastenings; ``rail_EI``
    (N m^2) and ``rail_mass_per_length`` (kg/m) of one rail. ``pad_stiffness`` and
    ``pad_damping`` default per kind (None): 60 MN/m, 47.7 kN s/m on a slab; 120 MN/m,
    50 kN s/m on sleepers.
    """

    kind: str = "direct"
    fastener_spacing: float | None = None
    pad_stiffness: float | None = None
    pad_damping: float | None = None
    rail_EI: float = 2.1e11 * 3.09e-5
    rail_mass_per_length: float = 60.8
    rail_elements_per_bay: int = 2
    slab: SlabSpec = field(default_factory=SlabSpec)
    ballast: BallastSpec = field(default_factory=BallastSpec)

    def __post_init__(self) -> None:
        if self.kind not in TRACK_KINDS:
            msg = f"track.kind = {self.kind!r}, must be one of {', '.join(TRACK_KINDS)}"
            raise ModelError(msg)
        _positive(
            "track",
            fastener_spacing=self.spacing,
            pad_stiffness=self.pad_k,
            rail_EI=self.rail_EI,
            rail_mass_per_length=self.rail_mass_per_length,
        )
        _non_negative("track", pad_damping=self.pad_c)
        n = self.rail_elements_per_bay
        if not (isinstance(n, int) and n >= 1):
            msg = f"track.rail_elements_per_bay = {n!r}, must be an integer >= 1"
            raise ModelError(msg)
        if self.kind == "slab":
            bays = self.slab.pitch / self.spacing
            if abs(bays - round(bays)) > 1e-6 or round(bays) < 1:
                msg = (
                    f"track.slab: panel pitch {self.slab.pitch:g} m (length + gap) must be a "
                    f"whole number of fastener spacings ({self.spacing:g} m)"
                )
                raise ModelError(msg)

    @property
    def spacing(self) -> float:
        """Fastener (sleeper) spacing, m: 0.625 on a slab, 0.6 in ballast by default."""
        if self.fastener_spacing is not None:
            return self.fastener_spacing
        return 0.6 if self.kind == "ballasted" else 0.625

    @property
    def pad_k(self) -> float:
        """Pad stiffness per fastening, N/m."""
        if self.pad_stiffness is not None:
            return self.pad_stiffness
        return 1.2e8 if self.kind == "ballasted" else 6.0e7

    @property
    def pad_c(self) -> float:
        """Pad damping per fastening, N s/m."""
        if self.pad_damping is not None:
            return self.pad_damping
        return 5.0e4 if self.kind == "ballasted" else 4.77e4

    def mass_per_length(self) -> float:
        """Mass of the modelled track under one rail (rail, half slab or sleepers), kg/m."""
        m = self.rail_mass_per_length
        if self.kind == "slab":
            m += self.slab.half_mass_per_length * self.slab.length / self.slab.pitch
        elif self.kind == "ballasted":
            m += (self.ballast.sleeper_mass + self.ballast.ballast_mass) / self.spacing
        return m


def beam_matrices(EI: float, m: float, L: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
    """Euler-Bernoulli beam elements in (w_i, w'_i, w_j, w'_j): stiffness and consistent mass,
    (n, 4, 4) each (Przemieniecki, *Theory of Matrix Structural Analysis*, 1968, ch. 5 and 11)."""
    L = np.asarray(L, dtype=float)[:, None, None]
    k = np.array([[12.0, 6.0, -12.0, 6.0], [6.0, 4.0, -6.0, 2.0],
                  [-12.0, -6.0, 12.0, -6.0], [6.0, 2.0, -6.0, 4.0]])  # fmt: skip
    m_ = np.array([[156.0, 22.0, 54.0, -13.0], [22.0, 4.0, 13.0, -3.0],
                   [54.0, 13.0, 156.0, -22.0], [-13.0, -3.0, -22.0, 4.0]])  # fmt: skip
    # powers of L per entry: w-w 0, w-w' 1, w'-w' 2
    p = np.array([[0, 1, 0, 1], [1, 2, 1, 2], [0, 1, 0, 1], [1, 2, 1, 2]])
    K = EI * k[None] * L ** (p[None] - 3)
    M = m * m_[None] * L ** (p[None] + 1) / 420.0
    return K, M


@dataclass
class TrackSystem:
    """The assembled track of a model's rails, on its own DOFs 0 .. n_dof - 1.

    ``K``, ``M``, ``C``: the track's own matrices (rail beams, pads, slab beams, masses, and
    the inter-layer springs), sparse. ``bed_*``: the springs to the bridge (one row each):
    ``bed_dof`` the track DOF, ``bed_rail`` the bridge rail line and ``bed_x`` the position
    where it meets the bed, ``bed_k`` (N/m), ``bed_c`` (N s/m). ``rails``: the track's rails
    as :class:`RailLine` records on the track DOFs (slope_sign +1: the slot is dw/dx).
    """

    spec: TrackSpec
    K: sparse.csr_matrix
    M: sparse.csr_matrix
    C: sparse.csr_matrix
    bed_dof: NDArray[np.int64]
    bed_rail: NDArray[np.int64]
    bed_x: NDArray[np.float64]
    bed_k: NDArray[np.float64]
    bed_c: NDArray[np.float64]
    rails: tuple[RailLine, ...]
    fasteners_x: tuple[NDArray[np.float64], ...]

    @property
    def n_dof(self) -> int:
        """Number of track DOFs."""
        return int(self.K.shape[0])


class _Assembler:
    """COO triplets of K, M, C over a growing DOF count."""

    def __init__(self) -> None:
        self.n = 0
        self.parts: dict[str, list[tuple[NDArray, NDArray, NDArray]]] = {"K": [], "M": [],
                                                                         "C": []}  # fmt: skip

    def dofs(self, count: int) -> NDArray[np.int64]:
        out = np.arange(self.n, self.n + count, dtype=np.int64)
        self.n += count
        return out

    def renumbered(self, used: NDArray[np.bool_]) -> NDArray[np.int64]:
        """Map old DOF -> new (consecutive over ``used``, -1 otherwise); applies it."""
        new = np.full(self.n + 1, -1, dtype=np.int64)
        new[:-1][used] = np.arange(int(used.sum()))
        for what, parts in self.parts.items():
            self.parts[what] = [(new[r], new[c], v) for r, c, v in parts]
        self.n = int(used.sum())
        return new

    def stack(self, what: str, dmap: NDArray[np.int64], mats: NDArray[np.float64]) -> None:
        """Element matrices on DOF maps; -1 marks a fixed DOF (its rows and columns dropped)."""
        k = dmap.shape[1]
        rows = np.repeat(dmap, k, axis=1).ravel()
        cols = np.tile(dmap, (1, k)).ravel()
        keep = (rows >= 0) & (cols >= 0)
        self.parts[what].append((rows[keep], cols[keep], mats.ravel()[keep]))

    def spring(self, what: str, a: NDArray, b: NDArray, value: NDArray) -> None:
        """Springs (dampers) between DOFs a and b: [[v, -v], [-v, v]]."""
        v = np.asarray(value, dtype=float) * np.ones(len(a))
        mats = v[:, None, None] * np.array([[1.0, -1.0], [-1.0, 1.0]])[None]
        self.stack(what, np.stack([a, b], axis=1), mats)

    def beam(self, nodes_w: NDArray, nodes_s: NDArray, x: NDArray, EI: float, m: float) -> None:
        K, M = beam_matrices(EI, m, np.diff(x))
        dmap = np.stack([nodes_w[:-1], nodes_s[:-1], nodes_w[1:], nodes_s[1:]], axis=1)
        self.stack("K", dmap, K)
        self.stack("M", dmap, M)

    def matrix(self, what: str) -> sparse.csr_matrix:
        parts = self.parts[what]
        if not parts:
            return sparse.csr_matrix((self.n, self.n))
        r, c, v = (np.concatenate(p) for p in zip(*parts, strict=True))
        return sparse.coo_matrix((v, (r, c)), shape=(self.n, self.n)).tocsr()


END_LENGTH = 5.0
"""Length (m) before each held rail end over which pads and bed springs stiffen."""
END_STIFFENING = 5.0
"""Their stiffness factor at the held end (1 at ``END_LENGTH`` from it). Not more: at 20 the
pads there (1.2e9 N/m) were as stiff as the wheel-rail contact (1.1e9 N/m), the wheel on that
stiff end resonated near 110-120 Hz, and the fastenings passing at v / 0.625 m (107-113 Hz at
240-255 km/h) drove it off the rail (tests/bridge_solver/test_track.py, a wheel leaving the
track; docs/track-structure.md, "Track ends")."""


def end_stiffening(x: NDArray[np.float64], x0: float, x1: float) -> NDArray[np.float64]:
    """Stiffness factor of pads and bed springs at ``x`` on a rail line [x0, x1]: 1, rising
    linearly to :data:`END_STIFFENING` over the last :data:`END_LENGTH` before either end.

    Beyond the rail's held ends the wheels run on rigid ground (zero rail deflection), while on
    the track the rail deflects under them (0.5-0.9 mm at 55 kN on the embankment): left
    abrupt, the wheels hop where they leave the track. A graded transition, as transition-zone
    design does with stiffer pads and bed, takes the deflection down over a few metres; a
    moderate final factor keeps the stiff end's own wheel-on-track resonance below the
    fastening-passing frequencies of the speeds run (:data:`END_STIFFENING`)."""
    d = np.minimum(np.asarray(x, dtype=float) - x0, x1 - np.asarray(x, dtype=float))
    return 1.0 + (END_STIFFENING - 1.0) * np.clip(1.0 - d / END_LENGTH, 0.0, 1.0)


def _fasteners(x0: float, x1: float, spacing: float, phase: float) -> NDArray[np.float64]:
    """Fastener positions in [x0, x1]: x0 + phase + k spacing."""
    n = int(np.floor((x1 - x0 - phase) / spacing + 1e-9)) + 1
    return x0 + phase + spacing * np.arange(max(n, 0))


def build_track(model: BridgeModel, spec: TrackSpec) -> TrackSystem:
    """The track ``spec`` on every rail of ``model``, over each rail line's x range.

    Fastenings start half a spacing after the line's first node; a slab track's panels start
    at the line's first node (panel pitch = whole fastener spacings, so every panel carries
    the same fastenings). The rail extends from the line's first to its last node (free ends);
    beyond it a wheel is on rigid ground, as with the direct rail.
    """
    if spec.kind == "direct":
        msg = "build_track: kind 'direct' has no track structure (the rail is on the deck)"
        raise ModelError(msg)
    a = spec.spacing
    asm = _Assembler()
    bed: dict[str, list[NDArray]] = {"dof": [], "rail": [], "x": [], "k": [], "c": []}
    rails: list[RailLine] = []
    fasteners: list[NDArray] = []
    for r, line in enumerate(model.rails):
        x0, x1 = float(line.x[0]), float(line.x[-1])
        if x1 - x0 < a:
            msg = f"rail {line.name!r}: {x1 - x0:g} m long, shorter than a fastener spacing"
            raise ModelError(msg)
        xf = _fasteners(x0, x1, a, a / 2)
        n_el = spec.rail_elements_per_bay
        sub = (np.arange(1, n_el) / n_el) * a
        xr = np.unique(np.round(np.concatenate(
            [[x0, x1], xf, (xf[:, None] + sub[None, :]).ravel(),
             (xf[:, None] - sub[None, :]).ravel()]), 12))  # fmt: skip
        xr = xr[(xr >= x0) & (xr <= x1)]
        w = asm.dofs(xr.size)
        s = asm.dofs(xr.size)
        # the rail's ends are held (w = w' = 0): rigid ground beyond, as the bed's far ends
        w[[0, -1]] = -1
        s[[0, -1]] = -1
        asm.beam(w, s, xr, spec.rail_EI, spec.rail_mass_per_length)
        rail_at = w[np.searchsorted(xr, xf - 1e-9)]
        if not np.allclose(xr[np.searchsorted(xr, xf - 1e-9)], xf, atol=1e-9):  # pragma: no cover
            raise ModelError("track: fastener positions missing from the rail nodes")
        rails.append(RailLine(name=line.name, y=line.y, x=xr, w_dof=w, slope_dof=s,
                              slope_sign=1.0))  # fmt: skip
        fasteners.append(xf)
        if spec.kind == "slab":
            support = _add_slab(asm, spec, xf, x0, x1, r, bed)
        else:
            support = _add_ballast(asm, spec, xf, r, bed)
        asm.spring("K", rail_at, support, spec.pad_k * end_stiffening(xf, x0, x1))
        if spec.pad_c > 0:
            asm.spring("C", rail_at, support, spec.pad_c)
    # the bed springs stiffen towards the held ends as the pads do
    for i in range(len(bed["k"])):
        x0, x1 = (float(model.rails[int(bed["rail"][i][0])].x[k]) for k in (0, -1))
        bed["k"][i] = bed["k"][i] * end_stiffening(bed["x"][i], x0, x1)
    # drop the DOFs taken for the held rail ends (numbered, never used)
    used = np.zeros(asm.n, dtype=bool)
    for parts in asm.parts.values():
        for r, c, _ in parts:
            used[r] = True
            used[c] = True
    new = asm.renumbered(used)
    rails = [RailLine(name=r.name, y=r.y, x=r.x, w_dof=new[r.w_dof], slope_dof=new[r.slope_dof],
                      slope_sign=1.0) for r in rails]  # fmt: skip
    bed["dof"] = [new[d] for d in bed["dof"]]
    track = TrackSystem(
        spec=spec,
        K=asm.matrix("K"),
        M=asm.matrix("M"),
        C=asm.matrix("C"),
        bed_dof=np.concatenate(bed["dof"]).astype(np.int64),
        bed_rail=np.concatenate(bed["rail"]).astype(np.int64),
        bed_x=np.concatenate(bed["x"]),
        bed_k=np.concatenate(bed["k"]),
        bed_c=np.concatenate(bed["c"]),
        rails=tuple(rails),
        fasteners_x=tuple(fasteners),
    )
    log.info("%s track on %d rails: %d DOFs, %d bed springs", spec.kind, len(rails),
             track.n_dof, track.bed_dof.size)  # fmt: skip
    return track


def _add_slab(asm: _Assembler, spec: TrackSpec, xf: NDArray, x0: float, x1: float, rail: int,
              bed: dict[str, list[NDArray]]) -> NDArray[np.int64]:  # fmt: skip
    """Slab panels under one rail (nodes at the panel ends and fastenings, beam elements, the
    mortar lumped by tributary length); returns the slab w DOF under each fastening."""
    sl = spec.slab
    under = np.empty(xf.size, dtype=np.int64)
    start = x0
    while start < x1 - 1e-9:
        end = min(start + sl.length, x1)
        inside = (xf >= start - 1e-9) & (xf <= end + 1e-9)
        xs = np.unique(np.round(np.concatenate([[start, end], xf[inside]]), 12))
        if xs.size >= 2:
            w = asm.dofs(xs.size)
            s = asm.dofs(xs.size)
            asm.beam(w, s, xs, sl.half_EI, sl.half_mass_per_length)
            under[inside] = w[np.searchsorted(xs, xf[inside] - 1e-9)]
            mid = 0.5 * (xs[1:] + xs[:-1])
            trib = np.diff(np.concatenate([[xs[0]], mid, [xs[-1]]]))
            bed["dof"].append(w)
            bed["rail"].append(np.full(w.size, rail))
            bed["x"].append(xs)
            bed["k"].append(sl.mortar_per_length * trib)
            bed["c"].append(sl.mortar_damping * trib)
        start += sl.pitch
    return under


def _add_ballast(asm: _Assembler, spec: TrackSpec, xf: NDArray, rail: int,
                 bed: dict[str, list[NDArray]]) -> NDArray[np.int64]:  # fmt: skip
    """Half sleepers (and ballast masses) under one rail's fastenings; returns the sleepers."""
    b = spec.ballast
    n = xf.size
    sleeper = asm.dofs(n)
    asm.stack("M", sleeper[:, None], np.full((n, 1, 1), b.sleeper_mass))
    lower, k, c = sleeper, b.ballast_stiffness, b.ballast_damping
    if b.ballast_mass > 0:
        mass = asm.dofs(n)
        asm.stack("M", mass[:, None], np.full((n, 1, 1), b.ballast_mass))
        asm.spring("K", sleeper, mass, b.ballast_stiffness)
        if b.ballast_damping > 0:
            asm.spring("C", sleeper, mass, b.ballast_damping)
        lower, k, c = mass, b.subgrade_stiffness, b.subgrade_damping
    bed["dof"].append(lower)
    bed["rail"].append(np.full(n, rail))
    bed["x"].append(xf.copy())
    bed["k"].append(np.full(n, k))
    bed["c"].append(np.full(n, c))
    return sleeper
