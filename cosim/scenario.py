"""The scenario file: one TOML file validated into typed, frozen objects (SI units throughout).

This is the only module that knows the file format. Solvers receive these objects (or plain
numbers taken from them), never raw dicts. Every default is documented on its field; every
invalid file raises :class:`~cosim.errors.ScenarioError` naming the file and the dotted field
path (``motion.speed``, ``observation[1].x``).

Relative paths in a scenario (FMU, mapping file, irregularity CSV) are resolved against the
directory of the scenario file.
"""

from __future__ import annotations

import copy
import difflib
import functools
import math
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from cosim.errors import ScenarioError

PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegativeFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]
FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
DampingRatio = Annotated[float, Field(ge=0, lt=1, allow_inf_nan=False)]


def _plausible(low: float, high: float, unit: str) -> AfterValidator:
    """A value outside ``[low, high]`` is a typo or a unit slip, not a design: refuse it."""

    def check(value: float) -> float:
        if not low <= value <= high:
            raise ValueError(f"outside the plausible range {low:g} to {high:g} {unit}")
        return value

    return AfterValidator(check)


#: Observation points the built-in viaduct design defines (see docs/viaduct-design.md).
VIADUCT_POINTS = ("point-1", "point-2", "point-3")


class _Model(BaseModel):
    """Strict base: unknown keys are errors, objects are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=False)


def _resolve_file(value: Path, info: ValidationInfo, what: str) -> Path:
    """Resolve ``value`` against the scenario's directory and require an existing file."""
    base = Path((info.context or {}).get("base_dir", "."))
    path = value if value.is_absolute() else base / value
    if not path.is_file():
        raise ValueError(f"{what} not found: {path}")
    return path.resolve()


# --------------------------------------------------------------------------- bridge


class ModalSettings(_Model):
    """Which modes a modal bridge model keeps (the notes ask for modes to at least 80-100 Hz)."""

    cutoff_hz: PositiveFloat = 100.0
    """Keep every mode up to this frequency."""
    max_modes: Annotated[int, Field(ge=1)] | None = None
    """Upper bound on the number of modes kept (None: no bound)."""


class _BridgeBase(_Model):
    damping_ratio: DampingRatio = 0.03
    """Viscous damping ratio of the whole structure (the reference uses 0.03)."""
    rayleigh_frequencies_hz: tuple[PositiveFloat, PositiveFloat] | None = None
    """Two frequencies at which the Rayleigh damping of the full-order model equals the ratio;
    None: the first mode and the cut-off frequency."""
    solver: Literal["modal", "full"] = "modal"
    """Modal superposition (fast; modal damping) or the full-order model (Rayleigh damping)."""
    modes: ModalSettings = ModalSettings()

    @field_validator("rayleigh_frequencies_hz")
    @classmethod
    def _increasing(cls, v: tuple[float, float] | None) -> tuple[float, float] | None:
        if v is not None and not v[0] < v[1]:
            raise ValueError(f"must be two increasing frequencies, got {list(v)}")
        return v


class _BeamBridge(_BridgeBase):
    EI: Annotated[PositiveFloat, _plausible(1e6, 1e14, "N m^2")]
    """Bending stiffness, N m^2."""
    mass_per_length: Annotated[PositiveFloat, _plausible(10.0, 1e6, "kg/m")]
    """Mass per unit length including superimposed dead load, kg/m."""
    elements_per_span: Annotated[int, Field(ge=2, le=2000)] = 40


class SimplySupportedBridge(_BeamBridge):
    """A single simply supported span."""

    kind: Literal["simply-supported"]
    span: PositiveFloat
    """Span length, m."""

    @property
    def spans(self) -> tuple[float, ...]:
        return (self.span,)

    @property
    def length(self) -> float:
        return self.span


class ContinuousBridge(_BeamBridge):
    """A beam continuous over intermediate supports."""

    kind: Literal["continuous"]
    spans: Annotated[tuple[PositiveFloat, ...], Field(min_length=1)]
    """Span lengths from the start of the bridge, m."""

    @property
    def length(self) -> float:
        return float(sum(self.spans))


class ViaductBridge(_BridgeBase):
    """The reference RC rigid-frame viaduct (docs/viaduct-design.md), as frame or solid model."""

    kind: Literal["viaduct"]
    model: Literal["frame", "solid"] = "frame"
    blocks: Annotated[int, Field(ge=1, le=20)] = 3
    block_length: PositiveFloat = 24.0
    """Length of one block including its cantilevers, m."""
    joint_gap: NonNegativeFloat = 1.0
    """Gap between the cantilever tips of neighbouring blocks (bridged by the pinned joint), m."""
    mesh_size: PositiveFloat = 0.5
    """Target element size of the solid model, m (ignored by the frame model)."""

    @property
    def length(self) -> float:
        return self.blocks * self.block_length + (self.blocks - 1) * self.joint_gap


Bridge = Annotated[
    SimplySupportedBridge | ContinuousBridge | ViaductBridge, Field(discriminator="kind")
]

# --------------------------------------------------------------------------- track


class RailSection(_Model):
    """The rail (UIC 60-like defaults from the reference case)."""

    E: Annotated[PositiveFloat, _plausible(1e10, 1e12, "Pa")] = 2.1e11
    area: Annotated[PositiveFloat, _plausible(1e-4, 0.1, "m^2")] = 0.00775
    mass_per_length: Annotated[PositiveFloat, _plausible(1.0, 1000.0, "kg/m")] = 60.8
    inertia: Annotated[PositiveFloat, _plausible(1e-7, 1e-2, "m^4")] = 3.09e-5
    """Second moment of area for vertical bending, m^4."""


class NoIrregularity(_Model):
    kind: Literal["none"]


PsdClass = Literal[
    "fra-1", "fra-2", "fra-3", "fra-4", "fra-5", "fra-6", "german-low", "german-high"
]


class PsdIrregularity(_Model):
    """A random profile sampled from a published PSD (one sample per seed)."""

    kind: Literal["psd"]
    spectrum: PsdClass
    """US FRA track class 1-6 or the German low/high-disturbance spectrum."""
    seed: Annotated[int, Field(ge=0)] = 0
    wavelength_min: PositiveFloat = 1.0
    """Shortest wavelength kept, m."""
    wavelength_max: PositiveFloat = 80.0
    """Longest wavelength kept, m."""
    seeds: Annotated[tuple[Annotated[int, Field(ge=0)], ...], Field(max_length=100)] = ()
    """Several seeds: the scenario runs once per seed (``seed`` is then ignored, so that
    ``--set track.irregularity.seeds=[1,2,3,4,5]`` works on any PSD scenario) and the run
    reports per point the mean, standard deviation and largest value over them
    (:mod:`cosim.seeds`). Empty: one run with ``seed``."""
    band: Literal["D1", "D2", "D3", "D1+D2"] | None = None
    """A wavelength band of EN 13848-1 instead of ``wavelength_min``/``wavelength_max``:
    D1 3-25 m, D2 25-70 m, D3 70-150 m, D1+D2 3-70 m (``cosim.track.psd.EN13848_BANDS``)."""

    @property
    def wavelengths(self) -> tuple[float, float]:
        """``(shortest, longest)`` wavelength kept, m: the band's, or the given ones."""
        if self.band is not None:
            from cosim.track.psd import wavelength_band

            return wavelength_band(self.band)
        return self.wavelength_min, self.wavelength_max

    @property
    def band_label(self) -> str:
        """The band as the report prints it, e.g. "EN 13848 D1+D2, 3-70 m" or "1-80 m"."""
        lo, hi = self.wavelengths
        prefix = f"EN 13848 {self.band}, " if self.band is not None else ""
        return f"{prefix}{lo:g}-{hi:g} m"

    @model_validator(mode="after")
    def _seeds(self) -> PsdIrregularity:
        if len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds = {list(self.seeds)}: each seed once")
        return self

    @model_validator(mode="after")
    def _band(self) -> PsdIrregularity:
        given = {"wavelength_min", "wavelength_max"} & self.model_fields_set
        if self.band is not None and given:
            raise ValueError(
                f"band = {self.band!r} sets the wavelengths: leave out {', '.join(sorted(given))}"
            )
        if not self.wavelength_min < self.wavelength_max:
            raise ValueError(
                f"wavelength_min ({self.wavelength_min}) must be < wavelength_max "
                f"({self.wavelength_max})"
            )
        return self


class BumpIrregularity(_Model):
    """One cosine-shaped bump (or dip, for a negative height)."""

    kind: Literal["bump"]
    position: FiniteFloat
    """Centre of the bump, m from the bridge start."""
    length: PositiveFloat
    height: FiniteFloat
    """Peak height, m (positive: the rail top rises)."""
    rails: Literal["both", "left", "right"] = "both"


class WaveIrregularity(_Model):
    """Cosine waves ``r = amplitude (1 - cos(2 pi (x - start) / wavelength))`` from ``start``
    over the whole wavelengths that fit before ``end`` (peak height ``2 amplitude``)."""

    kind: Literal["wave"]
    wavelength: PositiveFloat
    amplitude: PositiveFloat
    start: FiniteFloat | None = None
    """Where the wave begins, m from the bridge start (None: everywhere before ``end``)."""
    end: FiniteFloat | None = None
    """Where it ends (None: everywhere after ``start``)."""
    rails: Literal["both", "left", "right"] = "both"

    @model_validator(mode="after")
    def _ordered(self) -> WaveIrregularity:
        if self.start is not None and self.end is not None and not self.start < self.end:
            raise ValueError(f"start ({self.start}) must be < end ({self.end})")
        return self


class CsvIrregularity(_Model):
    """A measured profile: CSV with columns position, left, right (m)."""

    kind: Literal["csv"]
    path: Path

    @field_validator("path")
    @classmethod
    def _exists(cls, v: Path, info: ValidationInfo) -> Path:
        path = _resolve_file(v, info, "irregularity CSV")
        _check_profile_csv(path)
        return path


Irregularity = Annotated[
    NoIrregularity | PsdIrregularity | BumpIrregularity | WaveIrregularity | CsvIrregularity,
    Field(discriminator="kind"),
]


class RailRoughness(_Model):
    """Short-wave rail roughness, summed into the rail profile beside the long-wave
    irregularity: a random sample of a published 1/3-octave band spectrum
    (:mod:`cosim.track.roughness`). It excites the wheelset and the rail on its pads, so it
    needs a track ``structure`` with pads (refused on the ``direct`` rail)."""

    kind: Literal["psd"]
    spectrum: Literal["iso-3095", "average-network"]
    """CNOSSOS-EU Table G-1b (Directive (EU) 2021/1226): the EN ISO 3095:2013 limit
    ("iso-3095") or the average network ("average-network"); docs/track-structure.md."""
    wavelength_min: PositiveFloat
    """Shortest wavelength kept, m (>= 4 x speed x dt: the time step must resolve it)."""
    wavelength_max: PositiveFloat
    """Longest wavelength kept, m (<= 2.24 m, the table's longest band edge)."""
    seed: Annotated[int, Field(ge=0)] | None = None
    """Seed of the phases; None: the irregularity's seed (each of its ``seeds`` in turn),
    drawn from an independent random stream."""

    @model_validator(mode="after")
    def _band(self) -> RailRoughness:
        from cosim.track.roughness import WAVELENGTH_RANGE

        lo, hi = WAVELENGTH_RANGE
        if not self.wavelength_min < self.wavelength_max:
            raise ValueError(
                f"wavelength_min ({self.wavelength_min}) must be < wavelength_max "
                f"({self.wavelength_max})"
            )
        if self.wavelength_max > hi * (1 + 1e-9) or self.wavelength_min < lo * (1 - 1e-9):
            raise ValueError(
                f"wavelengths {self.wavelength_min:g}-{self.wavelength_max:g} m: the "
                f"{self.spectrum} table covers {lo:.4g}-{hi:.4g} m"
            )
        return self

    def label(self, seed: int) -> str:
        """The roughness as the report prints it, e.g. "iso-3095, 0.3-1 m, seed 1"."""
        return f"{self.spectrum}, {self.wavelength_min:g}-{self.wavelength_max:g} m, seed {seed}"


def _check_profile_csv(path: Path) -> None:
    """Reject a profile CSV the irregularity reader would refuse (header, numbers, order)."""
    from cosim.track.measured import read_profile_csv

    read_profile_csv(path)


# Track structure between wheel and deck. The defaults are those of
# bridge_solver.models.track (SlabSpec, BallastSpec, TrackSpec), whose docstring gives the
# source of each value; tests/cosim/test_track_scenario.py checks that both agree.


class SlabLayer(_Model):
    """Track-slab panels on a CA-mortar layer (the Shinkansen A-type slab by default)."""

    length: PositiveFloat = 4.93
    """Panel length, m."""
    width: PositiveFloat = 2.34
    """Panel width, m (half of it under each rail)."""
    thickness: PositiveFloat = 0.19
    """Panel thickness, m."""
    gap: NonNegativeFloat = 0.07
    """Gap between panels, m (length + gap must be whole fastener spacings)."""
    E: PositiveFloat = 3.7e10
    """Slab concrete Young's modulus, Pa."""
    density: PositiveFloat = 2500.0
    """Slab concrete density, kg/m^3."""
    mortar_modulus: PositiveFloat = 4.0e9
    """Mortar stiffness per unit slab area, N/m^3 (its E over its thickness: 200 MPa / 50 mm)."""
    mortar_damping: NonNegativeFloat = 8.0e4
    """Mortar damping, N s/m per m of rail."""


class BallastLayer(_Model):
    """Sleepers in ballast, per rail (half a sleeper); ``ballast_mass`` > 0: three layers."""

    sleeper_mass: PositiveFloat = 150.0
    """Half-sleeper mass, kg."""
    ballast_stiffness: PositiveFloat = 1.2e8
    """Ballast spring under a half sleeper, N/m."""
    ballast_damping: NonNegativeFloat = 6.0e4
    """Ballast damping under a half sleeper, N s/m."""
    ballast_mass: NonNegativeFloat = 0.0
    """Vibrating ballast mass under a half sleeper, kg (0: the two-layer model)."""
    subgrade_stiffness: PositiveFloat = 8.0e7
    """Subgrade spring under that ballast mass, N/m (three-layer model only)."""
    subgrade_damping: NonNegativeFloat = 9.0e4
    """Subgrade damping under that ballast mass, N s/m (three-layer model only)."""


class TrackStructure(_Model):
    """What carries the rail: ``direct`` (rigidly on the deck, the default), ``slab`` or
    ``ballasted`` (the rail on discrete pads over slab panels or sleepers)."""

    kind: Literal["direct", "slab", "ballasted"] = "direct"
    fastener_spacing: PositiveFloat | None = None
    """Fastening (sleeper) spacing, m; default 0.625 on a slab, 0.6 in ballast."""
    pad_stiffness: PositiveFloat | None = None
    """Rail-pad stiffness per fastening, N/m; default 6e7 on a slab, 1.2e8 in ballast."""
    pad_damping: NonNegativeFloat | None = None
    """Rail-pad damping per fastening, N s/m; default 4.77e4 on a slab, 5e4 in ballast."""
    rail_elements_per_bay: Annotated[int, Field(ge=1, le=16)] = 2
    """Rail beam elements between two fastenings."""
    slab: SlabLayer = SlabLayer()
    ballast: BallastLayer = BallastLayer()

    @model_validator(mode="after")
    def _whole_bays(self) -> TrackStructure:
        if self.kind == "slab":
            a = self.fastener_spacing if self.fastener_spacing is not None else 0.625
            bays = (self.slab.length + self.slab.gap) / a
            if abs(bays - round(bays)) > 1e-6:
                raise ValueError(
                    f"slab length + gap ({self.slab.length + self.slab.gap:g} m) must be a "
                    f"whole number of fastener spacings ({a:g} m)"
                )
        return self


class Track(_Model):
    """Rigid ground before and after the bridge, the rail, the transition onto the bridge."""

    approach_length: NonNegativeFloat = 500.0
    """Length of track before the bridge, m."""
    exit_length: NonNegativeFloat = 500.0
    """Length of track after the bridge, m."""
    transition_length: NonNegativeFloat = 20.0
    """Rail on an elastic foundation at each bridge end before rigid ground begins, m."""
    foundation_modulus: Annotated[PositiveFloat, _plausible(1e5, 1e11, "N/m/m")] = 1.0e8
    """Support stiffness of that rail per unit length, N/m per m of rail; with a track
    ``structure`` the stiffness of the formation under the track."""
    rail: RailSection = RailSection()
    structure: TrackStructure = TrackStructure()
    """The track between rail and deck (and embankment): see :class:`TrackStructure`."""
    irregularity: Irregularity = NoIrregularity(kind="none")
    roughness: RailRoughness | None = None
    """Short-wave rail roughness summed into the profile (None: none); needs a ``structure``
    with pads (see :class:`RailRoughness`)."""
    irregularity_fade_in: NonNegativeFloat = 20.0
    """A random or measured profile is zero up to the train front's start position and fades
    in (cosine ramp) over this length, m, so that the train starts at rest on a smooth rail."""

    @property
    def roughness_seed(self) -> int:
        """The roughness's seed: its own, else the irregularity's (0 without a PSD one)."""
        if self.roughness is not None and self.roughness.seed is not None:
            return self.roughness.seed
        return getattr(self.irregularity, "seed", 0)


# --------------------------------------------------------------------------- vehicle


class BuiltinVehicle(_Model):
    """The built-in train FMU (docs/vehicle-fmu-contract.md), built from C for ``cars`` cars."""

    kind: Literal["builtin"]
    cars: Annotated[int, Field(ge=1, le=32)] = 16
    parameters: dict[str, FiniteFloat] = {}
    """FMU parameter overrides by variable name (defaults: the reference Tables 1 and 2)."""


class FmuVehicle(_Model):
    """Any vehicle FMU plus a file mapping the contract's roles to its variables."""

    kind: Literal["fmu"]
    path: Path
    mapping: Path
    parameters: dict[str, FiniteFloat] = {}

    @field_validator("path")
    @classmethod
    def _fmu_exists(cls, v: Path, info: ValidationInfo) -> Path:
        return _resolve_file(v, info, "FMU")

    @field_validator("mapping")
    @classmethod
    def _mapping_exists(cls, v: Path, info: ValidationInfo) -> Path:
        return _resolve_file(v, info, "mapping file")


class HslmB(_Model):
    """HSLM-B of EN 1991-2:2003 Annex E (E.1(2)): N point forces of 170 kN at uniform spacing
    d, N and d read from Figure E.4 for the span L the train is chosen for (simply supported
    spans below 7 m, Table 6.4). The figure's curves are not built in: give its N and d."""

    span: Annotated[float, Field(gt=0, lt=7.0, allow_inf_nan=False)]
    """The span L (m) the train is chosen for; on a simply supported bridge, its span."""
    forces: Annotated[int, Field(ge=1, le=1000)]
    """N, the number of point forces, from Figure E.4 for ``span``."""
    spacing: Annotated[float, Field(gt=0, allow_inf_nan=False)]
    """d, their uniform spacing (m), from Figure E.4 for ``span``."""


class MovingLoadVehicle(_Model):
    """Axle loads moving at the prescribed speed, no vehicle dynamics (EN 1991-2, 6.4.6):
    an HSLM-A or HSLM-B train of EN 1991-2 Annex E, or a CSV of axle positions and loads
    (:mod:`cosim.moving_load`). Irregularity, contact and coupling settings are ignored; the
    time step is ``integrator.dt`` when the file sets it, else 1 / (10 x the modal cut-off)."""

    kind: Literal["moving-load"]
    train: Literal[
        "HSLM-A1", "HSLM-A2", "HSLM-A3", "HSLM-A4", "HSLM-A5",
        "HSLM-A6", "HSLM-A7", "HSLM-A8", "HSLM-A9", "HSLM-A10", "HSLM-B", "csv",
    ]  # fmt: skip
    path: Path | None = None
    """For ``train = "csv"``: columns ``position`` (m behind the front axle), ``load`` (N)."""
    hslm_b: HslmB | None = None
    """For ``train = "HSLM-B"``: the span and Figure E.4's N and d for it."""

    @field_validator("path")
    @classmethod
    def _csv_exists(cls, v: Path | None, info: ValidationInfo) -> Path | None:
        if v is None:
            return v
        path = _resolve_file(v, info, "train CSV")
        from cosim.moving_load import read_train_csv

        try:
            read_train_csv(path)
        except ScenarioError as exc:
            raise ValueError(str(exc)) from None
        return path

    @model_validator(mode="after")
    def _settings_for_train(self) -> MovingLoadVehicle:
        if (self.train == "csv") != (self.path is not None):
            raise ValueError('give path exactly when train = "csv"')
        if (self.train == "HSLM-B") != (self.hslm_b is not None):
            raise ValueError(
                'give hslm_b = { span, forces, spacing } exactly when train = "HSLM-B"'
            )
        return self


Vehicle = Annotated[BuiltinVehicle | FmuVehicle | MovingLoadVehicle, Field(discriminator="kind")]

# --------------------------------------------------------------------------- motion


class Braking(_Model):
    """Constant deceleration from a given time or from a given train-front position."""

    deceleration: PositiveFloat
    """m/s^2."""
    from_time: NonNegativeFloat | None = None
    from_position: FiniteFloat | None = None

    @model_validator(mode="after")
    def _one_trigger(self) -> Braking:
        if (self.from_time is None) == (self.from_position is None):
            raise ValueError("give exactly one of from_time or from_position")
        return self


class Motion(_Model):
    """Prescribed longitudinal motion of the train front."""

    start_position: FiniteFloat = -75.0
    """Train-front position at t = 0, m from the bridge start (negative: before the bridge)."""
    speed: PositiveFloat
    """Initial (constant unless braking) speed, m/s."""
    braking: Braking | None = None


# --------------------------------------------------------------------------- contact


class Contact(_Model):
    """Vertical wheel-rail penalty contact, compression only (separation allowed)."""

    law: Literal["linear", "linearised-hertz", "hertz"] = "linearised-hertz"
    """``hertz``: F = (delta/G)^1.5, G = 4.57e-8 R^-0.149 (Zhai); ``linearised-hertz``: its
    tangent at the static wheel load; ``linear``: the given stiffness."""
    stiffness: PositiveFloat | None = None
    """Penalty stiffness for ``law = "linear"``, N/m."""
    wheel_radius: PositiveFloat = 0.43

    @model_validator(mode="after")
    def _stiffness_for_linear(self) -> Contact:
        if self.law == "linear" and self.stiffness is None:
            raise ValueError('law = "linear" needs a stiffness (N/m)')
        return self


# --------------------------------------------------------------------------- coupling


class Tolerance(_Model):
    """A step has converged when, for forces and displacements alike,
    |change| <= abs + rel * |value| holds for every contact."""

    force_abs: PositiveFloat = 1e-3
    """N."""
    force_rel: PositiveFloat = 1e-9
    displacement_abs: PositiveFloat = 1e-12
    """m."""
    displacement_rel: PositiveFloat = 1e-9


class Guard(_Model):
    """Run-time divergence guard of every scheme: a step beyond one of these bounds stops the
    run (non-zero exit, results kept) instead of being reported as an answer.

    Defaults are far outside any physical train-bridge response (the reference run peaks at
    1.5x the static wheel load, 7 mm wheel displacement and 3.3 m/s^2 at the deck) and well
    inside what a diverging coupling produces (explicit coupling at dt = 1 ms: 20-120x)."""

    max_force_ratio: Annotated[PositiveFloat, Field(gt=1)] = 10.0
    """Largest contact force as a multiple of the wheel's static load."""
    max_wheel_displacement: PositiveFloat = 0.1
    """Largest vertical wheel displacement from the static state, m."""
    max_acceleration: PositiveFloat = 200.0
    """Largest acceleration at an observation point, m/s^2 (about 20 g)."""


class Coupling(_Model):
    """How the master couples vehicle and bridge at each step."""

    scheme: Literal["implicit", "jacobi", "gauss-seidel"] = "implicit"
    acceleration: Literal["constant", "aitken", "iqn-ils", "newton"] = "newton"
    """Acceleration of the implicit scheme's fixed-point iteration."""
    relaxation: Annotated[float, Field(gt=0, le=1)] = 0.5
    """Constant under-relaxation factor, and Aitken's initial factor (IQN-ILS: iqn_relaxation)."""
    max_iterations: Annotated[int, Field(ge=1, le=10000)] = 50
    extrapolation: Literal["constant", "linear"] = "linear"
    """Input prediction of the explicit schemes."""
    iqn_reuse: Annotated[int, Field(ge=0)] = 0
    """Past steps whose IQN-ILS columns are reused."""
    iqn_filter: Annotated[float, Field(ge=0, lt=1, allow_inf_nan=False)] = 1e-4
    """QR2 filter limit of IQN-ILS: a secant column less new than this fraction of its norm is
    dropped (docs/coupling-stability.md, IQN-ILS)."""
    iqn_relaxation: Annotated[float, Field(gt=0, le=1)] = 0.1
    """IQN-ILS's under-relaxation of each step's first iteration, before any secant exists
    (preCICE's robust 0.1: it contracts up to a loop gain of 19)."""
    substeps: Annotated[int, Field(ge=1, le=1000)] | None = None
    """Communication sub-steps per ``integrator.dt`` of the explicit schemes (None: the fewest
    that keep them stable, docs/coupling-stability.md; fewer are refused)."""
    driver: Literal["auto", "compiled", "python"] = "auto"
    """Who runs the implicit steps: "compiled" (cosim.coupling.driver: a block of steps per C
    call, same equations; refused where it does not cover the configuration), "python" (the
    reference loop) or "auto" (compiled where covered, else python; the run log, `cosim
    validate` and the results' ``coupling_driver`` say which ran and why)."""
    tolerance: Tolerance = Tolerance()
    guard: Guard = Guard()


# --------------------------------------------------------------------------- integrator


class Integrator(_Model):
    """HHT-alpha stepping shared by both sides."""

    dt: PositiveFloat = 0.001
    """Communication (and bridge) time step, s."""
    alpha: Annotated[float, Field(ge=-1 / 3, le=0)] = -0.05
    """HHT alpha in [-1/3, 0]; 0 is the trapezoidal rule (no numerical damping)."""
    end_time: Literal["auto"] | PositiveFloat = "auto"
    """Simulated time, s, or "auto": until the last axle leaves the bridge plus
    ``free_vibration_time``."""
    free_vibration_time: NonNegativeFloat = 1.0
    fmu_substeps: Annotated[int, Field(ge=1, le=1000)] = 1
    allow_coarse_step: bool = False
    """Run a ``dt`` too coarse to resolve the wheel-on-contact mode or the highest mode kept
    (refused otherwise: see docs/time-step-study.md). For time-step studies only."""


# --------------------------------------------------------------------------- outputs


class ObservationSpec(_Model):
    """A virtual sensor on the deck. Leave ``x`` out to use a point the bridge design defines."""

    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9_-]+$")]
    x: FiniteFloat | None = None
    """Position along the bridge, m from its start."""
    y: FiniteFloat = 0.0
    quantity: Literal["acceleration", "velocity", "displacement"] = "acceleration"


class SensorModel(_Model):
    """Virtual accelerometer model for the ROS 2 streams (off by default: exact samples)."""

    rate_hz: PositiveFloat | None = None
    """Output sample rate (None: the solver rate)."""
    noise_density: NonNegativeFloat = 0.0
    """m/s^2 per sqrt(Hz)."""
    bias: FiniteFloat = 0.0
    range: PositiveFloat | None = None
    """Full-scale range +/-, m/s^2 (None: unlimited)."""
    bits: Annotated[int, Field(ge=0, le=32)] = 0
    """Quantisation bits over the range (0: none)."""
    dropout: Annotated[float, Field(ge=0, lt=1)] = 0.0
    seed: Annotated[int, Field(ge=0)] = 0

    @model_validator(mode="after")
    def _bits_need_range(self) -> SensorModel:
        if self.bits and self.range is None:
            raise ValueError(
                f"bits = {self.bits} needs range (the full scale, m/s^2, that the bits divide)"
            )
        return self


class RosSettings(_Model):
    """How ``cosim run --ros`` publishes (docs/ros-and-mcap.md); none of it changes results."""

    domain: Annotated[int, Field(ge=0, le=232)] | None = None
    """ROS_DOMAIN_ID of the run; ``--ros-domain`` overrides it; None: ROS_DOMAIN_ID when set,
    else a free, isolated one."""
    discovery: Literal["localhost", "subnet", "off", "system-default"] = "localhost"
    """ROS_AUTOMATIC_DISCOVERY_RANGE of the run's nodes."""
    qos: Literal["reliable", "sensor-data"] = "reliable"
    """Sensor streams: reliable (nothing lost, the run waits for slow subscribers) or the
    sensor-data profile (best effort, keep last 5)."""
    publish_cars: bool = False
    """Also publish the car-body IMUs ``/train/car<k>/imu`` (built-in train)."""
    real_time_factor: PositiveFloat | None = None
    """Pace simulated time at this multiple of wall time (None: as fast as possible)."""
    sensor_subscribers: Annotated[int, Field(ge=0, le=100)] = 0
    """Outside subscriptions each sensor stream waits for before its first message (besides
    the recorder), so that a live consumer sees the run from its start."""


class Output(_Model):
    """What a run writes, and how the report post-processes it."""

    directory: Path = Path("logs")
    """Parent of the run folder ``<scenario>-<timestamp>/`` (relative: to the working dir)."""
    report: bool = True
    mcap: bool = True
    """Record the ROS 2 streams to run.mcap (needs the ROS 2 packages)."""
    lowpass_hz: PositiveFloat | None = 40.0
    """Report values also after this low-pass filter (unfiltered values are always given)."""
    sensor: SensorModel = SensorModel()
    ros: RosSettings = RosSettings()


# --------------------------------------------------------------------------- SHM (docs/shm.md)


class ShmWind(_Model):
    """Quasi-steady wind buffeting of the deck (cosim.shm.excitation.WindGusts)."""

    mean_speed: PositiveFloat = 10.0
    """Mean wind speed across the bridge at deck height, m/s."""
    intensity_u: NonNegativeFloat = 0.15
    """Along-wind turbulence intensity sigma_u / U."""
    intensity_w: NonNegativeFloat = 0.08
    """Vertical turbulence intensity sigma_w / U."""
    length_scale: PositiveFloat = 50.0
    """Integral length scale of the gusts, m."""
    coherence_length: PositiveFloat = 20.0
    """Coherence exp(-|dx| / L_c) along the deck, m."""
    lift_slope: NonNegativeFloat = 4.0
    """dC_L / d(alpha) of the deck, per rad."""
    drag_coefficient: NonNegativeFloat = 1.5
    station_spacing: PositiveFloat = 2.0
    """Largest distance between wind stations, m."""
    spectrum: Literal["first-order", "kaimal"] = "first-order"
    """Gust spectrum: "first-order" (Ornstein-Uhlenbeck, f^-2 tail) or "kaimal" (EN 1991-1-4
    Annex B, f^-5/3 tail; a sum of 12 OU processes within 2 % of it)."""


class ShmTremor(_Model):
    """Kanai-Tajimi ground micro-tremor (cosim.shm.excitation.GroundTremor)."""

    rms: tuple[NonNegativeFloat, NonNegativeFloat, NonNegativeFloat] = (1.0e-3, 1.0e-3, 1.0e-3)
    """rms base acceleration along x, y, z, m/s^2."""
    ground_frequency: PositiveFloat = 5.0
    """Kanai-Tajimi ground frequency, Hz."""
    ground_damping: PositiveFloat = 0.6


class ShmSensor(_Model):
    """A 3-axis bridge sensor: by ``point`` (a named point of the bridge model) or by ``x``, ``y``
    (nearest deck node; the distance is reported when not exact)."""

    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z][A-Za-z0-9_-]*$")]
    point: str | None = None
    x: FiniteFloat | None = None
    """m from the bridge start."""
    y: FiniteFloat = 0.0
    """m, +y to the left."""
    sensor: SensorModel | None = None
    """This sensor's own model (default: ``shm.sensor``)."""

    @model_validator(mode="after")
    def _where(self) -> ShmSensor:
        if (self.point is None) == (self.x is None):
            raise ValueError("give either point or x (and y)")
        return self


class ShmDamage(_Model):
    """A stiffness loss of a named region (bridge_solver.damage: e.g. ``block1.row2``)."""

    region: Annotated[str, Field(min_length=1)]
    loss: Annotated[float, Field(gt=0, lt=1, allow_inf_nan=False)]
    """Fraction of stiffness lost (0.1: E and G at 90 %)."""
    start: NonNegativeFloat = 0.0
    """Time the damage appears (or starts growing), s."""
    duration: NonNegativeFloat = 0.0
    """0: sudden; else the period over which it grows, s."""
    stages: Annotated[int, Field(ge=1, le=1000)] = 1
    """Equal loss steps over ``duration``."""


class Shm(_Model):
    """What the structure experiences for SHM: ambient load, damage, 3-axis sensors
    (``cosim ambient``, ``cosim traffic``, and ``cosim run``: damage in force from t = 0,
    ambient load during the run, sensors into results.h5 and shm.mcap; docs/shm.md)."""

    duration: PositiveFloat = 600.0
    """Simulated time of an ambient record, s."""
    dt: PositiveFloat = 0.002
    """Solver step of the ambient record, s."""
    cutoff_hz: PositiveFloat = 60.0
    """Modes kept for the ambient response, Hz."""
    seed: Annotated[int, Field(ge=0)] = 0
    """Seed of the wind and tremor streams."""
    wind: ShmWind | None = ShmWind()
    """Wind buffeting (default: on with the defaults; ``wind = false``: none)."""
    tremor: ShmTremor | None = ShmTremor()
    """Ground micro-tremor (default: on with the defaults; ``tremor = false``: none)."""
    sensor: SensorModel = SensorModel(rate_hz=200.0, noise_density=5.0e-6 * 9.80665)
    """Default sensor model (5 ug/sqrt(Hz) at 200 Hz)."""
    sensors: tuple[ShmSensor, ...] = ()
    damage: tuple[ShmDamage, ...] = ()
    truth_max_hz: PositiveFloat = 30.0
    """Modes listed in the ground truth, Hz."""

    @field_validator("wind", "tremor", mode="before")
    @classmethod
    def _false_is_none(cls, value: Any) -> Any:
        """TOML has no null: ``false`` switches a source off."""
        return None if value is False else value

    @model_validator(mode="after")
    def _unique(self) -> Shm:
        names = [s.name for s in self.sensors]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"duplicate sensor names {dup}")
        return self


# --------------------------------------------------------------------------- scenario


class Scenario(_Model):
    """A complete co-simulation case."""

    name: Annotated[str, Field(min_length=1, max_length=100, pattern=r"^[A-Za-z0-9_.-]+$")]
    """Also the run folder's name prefix: letters, digits, ``_ . -``, at most 100."""
    description: str = ""
    bridge: Bridge
    track: Track = Track()
    vehicle: Vehicle
    motion: Motion
    contact: Contact = Contact()
    coupling: Coupling = Coupling()
    integrator: Integrator = Integrator()
    observation: tuple[ObservationSpec, ...] = ()
    output: Output = Output()
    shm: Shm | None = None
    """Ambient excitation, damage and SHM sensors (None: none; docs/shm.md)."""

    @model_validator(mode="after")
    def _cross_checks(self) -> Scenario:
        problems: list[tuple[str, str]] = []
        length = self.bridge.length
        names: set[str] = set()
        for i, obs in enumerate(self.observation):
            if obs.name in names:
                problems.append((f"observation[{i}].name", f"duplicate name {obs.name!r}"))
            names.add(obs.name)
            if obs.x is None:
                if not (isinstance(self.bridge, ViaductBridge) and obs.name in VIADUCT_POINTS):
                    problems.append(
                        (
                            f"observation[{i}].x",
                            "missing: only the viaduct defines named points "
                            f"{list(VIADUCT_POINTS)}",
                        )
                    )
            elif not 0.0 <= obs.x <= length:
                problems.append(
                    (
                        f"observation[{i}].x",
                        f"= {obs.x}: outside the bridge (0 to {length:g} m)",
                    )
                )
        if self.motion.start_position < -self.track.approach_length:
            problems.append(
                (
                    "motion.start_position",
                    f"= {self.motion.start_position}: before the start of the track "
                    f"(-track.approach_length = {-self.track.approach_length:g} m)",
                )
            )
        if self.motion.start_position > length + self.track.exit_length:
            problems.append(("motion.start_position", "= beyond the end of the track"))
        if isinstance(self.integrator.end_time, float) and self.integrator.end_time < (
            self.integrator.dt
        ):
            problems.append(
                (
                    "integrator.end_time",
                    f"= {self.integrator.end_time}: shorter than one step "
                    f"(dt = {self.integrator.dt})",
                )
            )
        problems.extend(self._roughness_problems())
        v = self.vehicle
        if (
            isinstance(v, MovingLoadVehicle)
            and v.hslm_b is not None
            and isinstance(self.bridge, SimplySupportedBridge)
            and not math.isclose(v.hslm_b.span, self.bridge.span, rel_tol=1e-9)
        ):
            problems.append(
                (
                    "vehicle.hslm_b.span",
                    f"= {v.hslm_b.span:g} m: HSLM-B is chosen for the span it crosses, and "
                    f"bridge.span = {self.bridge.span:g} m",
                )
            )
        if self.name.strip(".") == "":
            problems.append(("name", f"= {self.name!r}: not usable as a folder name"))
        rate = self.output.sensor.rate_hz
        if rate is not None and rate > 1.0 / self.integrator.dt * (1 + 1e-9):
            problems.append(
                (
                    "output.sensor.rate_hz",
                    f"= {rate:g}: above the solver rate 1/dt = {1.0 / self.integrator.dt:g} Hz "
                    "(a sensor cannot sample faster than the simulation)",
                )
            )
        if problems:
            raise _CrossCheckError(problems)
        return self


    def _roughness_problems(self) -> list[tuple[str, str]]:
        """Rail roughness needs rail pads, and a time step that resolves its shortest wave."""
        rough = self.track.roughness
        if rough is None:
            return []
        if self.track.structure.kind == "direct":
            return [
                (
                    "track.roughness",
                    "needs rail pads: track.structure.kind is 'direct' (the rail rigidly on "
                    "the deck); set it to 'slab' or 'ballasted', or leave out the roughness",
                )
            ]
        shortest = 4.0 * self.motion.speed * self.integrator.dt
        if rough.wavelength_min < shortest * (1 - 1e-9):
            return [
                (
                    "track.roughness.wavelength_min",
                    f"= {rough.wavelength_min:g} m: shorter than 4 x speed x dt = "
                    f"{shortest:.4g} m, which the time step does not resolve (at "
                    f"{self.motion.speed:g} m/s, dt {self.integrator.dt:g} s)",
                )
            ]
        return []


class _CrossCheckError(ValueError):
    """Several problems found by the scenario-wide checks, each with its own field path."""

    def __init__(self, problems: list[tuple[str, str]]) -> None:
        super().__init__("; ".join(f"{f}: {m}" for f, m in problems))
        self.problems = problems


# --------------------------------------------------------------------------- loading


def read_scenario_data(path: str | Path) -> dict[str, Any]:
    """The raw mapping of a scenario file (TOML parsed, not validated).

    Raises:
        ScenarioError: the file is missing, unreadable or not valid TOML.
    """
    path = Path(path)
    label = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(label, [("", "scenario file not found")]) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(label, [("", f"cannot read scenario file: {exc}")]) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(label, [("", f"TOML syntax error: {exc}")]) from None


def load_scenario(path: str | Path, overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Read and validate a scenario file, with ``overrides`` by dotted field path applied.

    ``overrides`` maps paths such as ``"motion.speed"`` or ``"observation[1].x"`` to values
    (see :func:`apply_overrides`).

    Raises:
        ScenarioError: the file is missing, is not valid TOML, an override path is invalid,
            or the result does not validate; the message names the file and each field.
    """
    path = Path(path)
    data = read_scenario_data(path)
    label = str(path)
    if overrides:
        data = apply_overrides(data, overrides, label)
        label += " (with overrides)"
    return parse_scenario(data, label, base_dir=path.parent)


_PATH_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


def apply_overrides(
    data: dict[str, Any], overrides: Mapping[str, Any], label: str = "scenario"
) -> dict[str, Any]:
    """A deep copy of ``data`` with each ``dotted.path[i].field = value`` of ``overrides`` set.

    Missing tables on the way are created (``bridge.modes.cutoff_hz`` works when the file has
    no ``modes``); list indices must exist. The result is validated by the caller as any
    scenario is, so a value of the wrong type or an unknown key is reported by its path.

    Raises:
        ScenarioError: a path is malformed or walks through a value that is not a table or
            list, or indexes past the end of a list.
    """
    out = copy.deepcopy(data)
    for dotted, value in overrides.items():
        node: Any = out
        steps: list[str | int] = []
        for part in dotted.split("."):
            m = _PATH_PART.match(part)
            if m is None:
                raise ScenarioError(label, [(dotted, "not a field path (a.b[0].c)")])
            steps.append(m.group(1))
            steps.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
        for i, step in enumerate(steps):
            last = i == len(steps) - 1
            where = _path_text(steps[: i + 1])
            if isinstance(step, int):
                if not isinstance(node, list) or step >= len(node):
                    size = len(node) if isinstance(node, list) else 0
                    raise ScenarioError(label, [(where, f"no such entry (the list has {size})")])
            elif not isinstance(node, dict):
                raise ScenarioError(label, [(where, "its parent is not a table")])
            if last:
                node[step] = copy.deepcopy(value)
            else:
                nxt = steps[i + 1]
                if isinstance(step, str) and step not in node:
                    node[step] = [] if isinstance(nxt, int) else {}
                node = node[step]
    return out


def _path_text(steps: list[str | int]) -> str:
    text = ""
    for s in steps:
        text += f"[{s}]" if isinstance(s, int) else (f".{s}" if text else s)
    return text


def parse_override(assignment: str) -> tuple[str, Any]:
    """``"motion.speed=80"`` -> ``("motion.speed", 80)``: the value is read as a TOML value
    (numbers, booleans, quoted strings, arrays, inline tables), else taken as a bare string.

    Raises:
        ValueError: there is no ``=`` or no path before it.
    """
    path, sep, text = assignment.partition("=")
    path = path.strip()
    if not sep or not path:
        raise ValueError(f"--set {assignment!r}: expected PATH=VALUE, e.g. motion.speed=80")
    try:
        value = tomllib.loads(f"v = {text.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = text.strip()
    return path, value


def parse_scenario(data: dict[str, Any], label: str, base_dir: Path = Path(".")) -> Scenario:
    """Validate an already parsed scenario mapping (``label`` names it in errors)."""
    try:
        return Scenario.model_validate(data, context={"base_dir": base_dir})
    except ValidationError as exc:
        raise ScenarioError(label, _problems(exc, data)) from None


def _problems(exc: ValidationError, data: dict[str, Any]) -> list[tuple[str, str]]:
    """Turn pydantic's errors into (dotted field path, readable message) pairs."""
    problems: list[tuple[str, str]] = []
    for err in exc.errors(include_url=False):
        ctx_error = (err.get("ctx") or {}).get("error")
        if isinstance(ctx_error, _CrossCheckError):
            problems.extend(ctx_error.problems)
            continue
        field, node = _field_path(err["loc"], data)
        if err["type"] in ("union_tag_invalid", "union_tag_not_found"):
            field += ".kind"
        problems.append((field, _message(err, node)))
    return problems


def _field_path(loc: tuple[Any, ...], data: Any) -> tuple[str, Any]:
    """Dotted path of ``loc`` through the raw data, skipping union tags pydantic inserts."""
    parts: list[str] = []
    node: Any = data
    for item in loc:
        if isinstance(item, int):
            parts[-1:] = [f"{parts[-1] if parts else ''}[{item}]"]
            in_range = isinstance(node, list | tuple) and item < len(node)
            node = node[item] if in_range else None
            continue
        if isinstance(node, dict) and item not in node and node.get("kind") == item:
            continue  # the discriminator's tag, not a key of the file
        parts.append(str(item))
        node = node.get(item) if isinstance(node, dict) else None
    return ".".join(parts), node


def _message(err: dict[str, Any], value: Any) -> str:
    """A readable message for one pydantic error, quoting the bad value."""
    kind = err["type"]
    loc = err["loc"]
    if kind == "extra_forbidden":
        key = str(loc[-1])
        return f"unknown key {key!r}{_suggestion(key)}"
    if kind == "missing":
        return "required field is missing"
    if kind == "union_tag_invalid":
        tags = err.get("ctx", {}).get("expected_tags", "")
        return f"unknown kind {err['input'].get('kind')!r}; expected one of {tags}"
    if kind == "union_tag_not_found":
        return "missing 'kind' (which type of object this is)"
    msg = err["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    if value is not None and not isinstance(value, dict):
        return f"= {value!r}: {msg}"
    return msg


def _suggestion(key: str) -> str:
    """' (did you mean ...?)' for a typo of a key that exists anywhere in the schema."""
    close = difflib.get_close_matches(key, _schema_keys(), n=1, cutoff=0.75)
    return f" (did you mean {close[0]!r}?)" if close else ""


@functools.cache
def _schema_keys() -> tuple[str, ...]:
    """Every field name of the scenario schema, at any depth."""
    keys: set[str] = set()
    stack: list[type[BaseModel]] = [Scenario]
    visited: set[type[BaseModel]] = set()
    while stack:
        model = stack.pop()
        if model in visited:
            continue
        visited.add(model)
        for name, info in model.model_fields.items():
            keys.add(name)
            stack.extend(_models_in(info.annotation))
    return tuple(sorted(keys))


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    """Every BaseModel subclass mentioned in a (possibly nested or annotated) type."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    found: list[type[BaseModel]] = []
    for arg in getattr(annotation, "__args__", ()) or ():
        found.extend(_models_in(arg))
    origin = getattr(annotation, "__origin__", None)
    if origin is not None and origin is not annotation:
        found.extend(_models_in(origin))
    return found


def summary(scenario: Scenario) -> list[str]:
    """A few human-readable lines describing what the scenario will simulate."""
    b, v, m, i = scenario.bridge, scenario.vehicle, scenario.motion, scenario.integrator
    if isinstance(b, ViaductBridge):
        bridge = f"{b.blocks}-block RC rigid-frame viaduct ({b.model} model), {b.length:g} m"
    elif isinstance(b, ContinuousBridge):
        bridge = f"continuous beam, spans {list(b.spans)} m, {b.length:g} m"
    else:
        bridge = f"simply supported beam, span {b.span:g} m"
    bridge += f", damping {b.damping_ratio:.1%}, {b.solver} solver"
    if b.solver == "modal":
        bridge += f" (modes to {b.modes.cutoff_hz:g} Hz)"
    if isinstance(v, MovingLoadVehicle):
        vehicle = f"moving axle loads, {v.train if v.path is None else v.path.name}"
        if v.hslm_b is not None:
            hb = v.hslm_b
            vehicle += f" ({hb.forces} x 170 kN at {hb.spacing:g} m, for L = {hb.span:g} m)"
    elif isinstance(v, BuiltinVehicle):
        vehicle = f"built-in train FMU, {v.cars} car(s)"
    else:
        vehicle = f"FMU {v.path.name} mapped by {v.mapping.name}"
    motion = f"{m.speed:g} m/s ({m.speed * 3.6:g} km/h) from x = {m.start_position:g} m"
    if m.braking is not None:
        trigger = (
            f"t = {m.braking.from_time:g} s"
            if m.braking.from_time is not None
            else f"x = {m.braking.from_position:g} m"
        )
        motion += f", braking at {m.braking.deceleration:g} m/s^2 from {trigger}"
    t = scenario.track
    irr = t.irregularity
    irregularity = (
        irr.kind
        if not isinstance(irr, PsdIrregularity)
        else (
            f"psd {irr.spectrum} ("
            + (f"seeds {', '.join(map(str, irr.seeds))}: one run each" if irr.seeds
               else f"seed {irr.seed}")
            + f", {irr.band_label})"
        )
    )
    if t.roughness is not None:
        irregularity += f"; roughness {t.roughness.label(t.roughness_seed)}"
    if t.structure.kind != "direct":
        irregularity += f"; {t.structure.kind} track"
    end = (
        f"until the last axle leaves + {i.free_vibration_time:g} s"
        if i.end_time == "auto"
        else f"{i.end_time:g} s"
    )
    c = scenario.coupling
    coupling = f"{c.scheme}" + (f" with {c.acceleration}" if c.scheme == "implicit" else "")
    contact = scenario.contact.law
    dt = f"{i.dt:g} s"
    if isinstance(v, MovingLoadVehicle):
        from cosim.moving_load import moving_load_dt

        contact, coupling = "none (moving loads)", "prescribed loads, no iteration"
        given = i.dt if "dt" in i.model_fields_set else None
        dt = f"{moving_load_dt(b.modes.cutoff_hz, given):.4g} s"
        if given is None:
            dt += " (1 / (10 x modes.cutoff_hz))"
    points = ", ".join(o.name for o in scenario.observation) or "none"
    return [
        f"scenario   {scenario.name}",
        f"bridge     {bridge}",
        f"track      approach {t.approach_length:g} m, exit {t.exit_length:g} m, "
        f"irregularity {irregularity}",
        f"vehicle    {vehicle}",
        f"motion     {motion}",
        f"contact    {contact}",
        f"coupling   {coupling}"
        + (
            ""
            if isinstance(v, MovingLoadVehicle)
            else f", max {c.max_iterations} iterations (as asked)"
        ),
        f"integrator dt = {dt}, HHT alpha = {i.alpha:g}, {end}",
        f"observe    {points}",
        *_shm_line(scenario),
    ]


def _shm_line(scenario: Scenario) -> list[str]:
    """What ``[shm]`` adds to a run (docs/shm.md), or nothing without it."""
    shm = scenario.shm
    if shm is None:
        return []
    load = " + ".join(n for n, on in (("wind", shm.wind), ("tremor", shm.tremor)) if on)
    damage = ", ".join(f"{d.region} -{100 * d.loss:g} %" for d in shm.damage) or "none"
    return [f"shm        ambient {load or 'none'} (seed {shm.seed}), damage {damage}, "
            f"{len(shm.sensors)} 3-axis sensors"]
