"""The sweep file: a base scenario, the axes that vary it, the outputs per point, the engine.

A TOML file, validated like a scenario (every bad field named with its dotted path)::

    name = "viaduct-hslm"
    base = "viaduct-hslm.toml"          # the base scenario, relative to this file

    [[axis]]                            # several axes form a grid ...
    path = "vehicle.train"              # any scenario field by dotted path
    values = ["HSLM-A1", "HSLM-A2"]

    [[axis]]
    path = "motion.speed"
    range = { start = 120, stop = 420, step = 5 }   # stop included when on the grid
    unit = "km/h"                       # converted to SI (m/s) at this edge

    [[axis]]                            # ... axes with the same zip name vary together
    path = "track.irregularity.seed"
    values = [1, 2, 3]
    zip = "seeds"

    [outputs]
    points = []                         # observation points (empty: all)
    time_histories = "none"             # or "netcdf" (one .nc per point) / "run-folders"

    [engine]
    workers = 0                         # local worker processes (0: one per core)

:func:`expand` turns the file into points, each the base scenario with its overrides applied
(:func:`cosim.scenario.apply_overrides`) and validated; every point is validated before
anything runs, and every invalid one is reported.
"""

from __future__ import annotations

import hashlib
import itertools
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from cosim.errors import ScenarioError
from cosim.scenario import Scenario, apply_overrides, parse_scenario, read_scenario_data

#: Units an axis may be given in, and the number to divide by for SI (km/h: v / 3.6 m/s).
UNITS: dict[str, float] = {"km/h": 3.6, "m/s": 1.0, "%": 100.0, "1": 1.0}


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Range(_Model):
    """``start`` to ``stop`` (included when a whole number of steps away) by ``step``."""

    start: Annotated[float, Field(allow_inf_nan=False)]
    stop: Annotated[float, Field(allow_inf_nan=False)]
    step: Annotated[float, Field(gt=0, allow_inf_nan=False)]

    @model_validator(mode="after")
    def _ordered(self) -> Range:
        if self.stop < self.start:
            raise ValueError(f"stop ({self.stop}) must be >= start ({self.start})")
        if (self.stop - self.start) / self.step > 100_000:
            raise ValueError("more than 100000 values")
        return self

    def values(self) -> list[float]:
        n = math.floor((self.stop - self.start) / self.step + 1e-9)
        # start + i step, rounded to 12 significant digits (5 km/h steps stay exact decimals)
        return [float(f"{self.start + i * self.step:.12g}") for i in range(n + 1)]


class Axis(_Model):
    """One varied scenario field."""

    path: Annotated[str, Field(min_length=1)]
    """Dotted scenario field path, e.g. ``motion.speed`` or ``observation[0].x``."""
    values: Annotated[list[Any], Field(min_length=1)] | None = None
    range: Range | None = None
    unit: Literal["km/h", "m/s", "%", "1"] | None = None
    """Unit of the values given (converted to SI); None: already SI."""
    zip: str | None = None
    """Axes with the same zip name vary together (equal lengths) instead of forming a grid."""

    @model_validator(mode="after")
    def _one_source(self) -> Axis:
        if (self.values is None) == (self.range is None):
            raise ValueError("give exactly one of values or range")
        if self.unit not in (None, "1") and not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in self.given()
        ):
            raise ValueError(f"unit = {self.unit!r} needs numeric values")
        return self

    def given(self) -> list[Any]:
        """The values as written in the file."""
        return list(self.values) if self.values is not None else self.range.values()  # type: ignore[union-attr]

    def si(self) -> list[Any]:
        """The values in SI units (what the scenario receives)."""
        if self.unit is None or self.unit == "1":
            return self.given()
        divisor = UNITS[self.unit]
        return [v / divisor for v in self.given()]


class Outputs(_Model):
    """What the table holds per point (see :mod:`cosim.sweep.outputs` for the columns)."""

    points: tuple[str, ...] = ()
    """Observation points reported (empty: every point of the scenario)."""
    time_histories: Literal["none", "netcdf", "run-folders"] = "none"
    """Keep each point's time histories: none, a netCDF file (observation histories, xarray +
    h5netcdf) or the whole run folder (results.h5)."""


class Engine(_Model):
    """Where the points run (the command line overrides)."""

    workers: Annotated[int, Field(ge=0, le=1024)] = 0
    """Local worker processes (0: one per core)."""
    scheduler: str | None = None
    """Address of a running Dask scheduler (e.g. ``tcp://host:8786``); None: a local cluster."""


class SweepFile(_Model):
    """The whole sweep file."""

    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9_.-]+$")]
    description: str = ""
    base: Path
    """The base scenario file (relative: to the sweep file's directory)."""
    axis: Annotated[tuple[Axis, ...], Field(min_length=1)]
    outputs: Outputs = Outputs()
    engine: Engine = Engine()

    @model_validator(mode="after")
    def _zips(self) -> SweepFile:
        lengths: dict[str, int] = {}
        paths: set[str] = set()
        for i, a in enumerate(self.axis):
            if a.path in paths:
                raise ValueError(f"axis[{i}].path: {a.path!r} is varied twice")
            paths.add(a.path)
            if a.zip is not None:
                n = len(a.given())
                if lengths.setdefault(a.zip, n) != n:
                    raise ValueError(
                        f"axis[{i}]: zip {a.zip!r} has {n} values, its first axis {lengths[a.zip]}"
                    )
        return self


@dataclass(frozen=True)
class Point:
    """One point of the sweep: its index, axis values (SI and as given), scenario and key."""

    index: int
    overrides: dict[str, Any]
    given: dict[str, Any]
    scenario: Scenario
    key: str


@dataclass(frozen=True)
class Sweep:
    """A validated sweep file and its expanded points."""

    path: Path
    spec: SweepFile
    base_path: Path
    points: tuple[Point, ...]

    @property
    def axes(self) -> tuple[Axis, ...]:
        return self.spec.axis


def read_sweep_file(path: str | Path) -> SweepFile:
    """Parse and validate a sweep file (not its points).

    Raises:
        ScenarioError: missing, unreadable, not TOML, or a field is invalid (each named).
    """
    path = Path(path)
    label = str(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ScenarioError(label, [("", "sweep file not found")]) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(label, [("", f"cannot read sweep file: {exc}")]) from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(label, [("", f"TOML syntax error: {exc}")]) from None
    try:
        return SweepFile.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(label, _problems(exc)) from None


def _problems(exc: ValidationError) -> list[tuple[str, str]]:
    out = []
    for err in exc.errors(include_url=False):
        parts: list[str] = []
        for item in err["loc"]:
            if isinstance(item, int):
                parts[-1:] = [f"{parts[-1] if parts else ''}[{item}]"]
            else:
                parts.append(str(item))
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            msg = f"unknown key {str(err['loc'][-1])!r}"
        elif err["type"] == "missing":
            msg = "required field is missing"
        out.append((".".join(parts), msg))
    return out


def expand(path: str | Path) -> Sweep:
    """Read the sweep file and build every point's validated scenario.

    Raises:
        ScenarioError: the sweep file or its base scenario is invalid, or one or more points'
            scenarios do not validate (one line per problem, naming the point's axis values).
    """
    path = Path(path)
    spec = read_sweep_file(path)
    base_path = spec.base if spec.base.is_absolute() else path.parent / spec.base
    base = read_scenario_data(base_path)
    problems: list[tuple[str, str]] = _one_run_per_point(base, spec)
    points: list[Point] = []
    for index, (overrides, given) in enumerate(grid(spec.axis)):
        where = ", ".join(f"{k}={v!r}" for k, v in given.items())
        try:
            data = apply_overrides(base, overrides, str(base_path))
            scenario = parse_scenario(data, f"point {index} ({where})", base_dir=base_path.parent)
        except ScenarioError as exc:
            problems.extend((f"point {index} ({where}): {f}", m) for f, m in exc.problems)
            continue
        for name in spec.outputs.points:
            if name not in {o.name for o in scenario.observation}:
                problems.append(
                    ("outputs.points", f"{name!r} is not an observation point of the scenario")
                )
        points.append(Point(index, overrides, given, scenario, point_key(scenario)))
    if problems:
        unique = list(dict.fromkeys(problems))
        raise ScenarioError(str(path), unique)
    return Sweep(path, spec, base_path, tuple(points))


SEED_AXIS = "track.irregularity.seed"


def _one_run_per_point(base: dict[str, Any], spec: SweepFile) -> list[tuple[str, str]]:
    """A point is one run: a base that lists several irregularity seeds (``cosim run``'s one
    run per seed, as the reference case does) gives up that list to a seed axis, which is
    how a sweep varies the seed (in place, so every point runs the seed its axis names);
    without one it is refused, not silently run for ``seed`` alone."""
    irregularity = base.get("track", {}).get("irregularity", {})
    if not isinstance(irregularity, dict) or not irregularity.get("seeds"):
        return []
    if any(a.path == SEED_AXIS for a in spec.axis):
        irregularity["seeds"] = []
        return []
    return [(
        "base",
        f"the base scenario lists track.irregularity.seeds {list(irregularity['seeds'])}, one "
        f"run each; a sweep point is one run: vary the seed as an axis (path = '{SEED_AXIS}')",
    )]  # fmt: skip


def grid(axes: tuple[Axis, ...]) -> list[tuple[dict[str, Any], dict[str, Any]]]:
    """Every combination of the axes: zipped groups vary together, groups form a grid (the
    first axis varies slowest). Returns (SI overrides, values as given) per point."""
    groups: dict[str, list[Axis]] = {}
    for i, a in enumerate(axes):
        groups.setdefault(a.zip if a.zip is not None else f"#{i}", []).append(a)
    dims = []
    for members in groups.values():
        n = len(members[0].given())
        dims.append(
            [
                (
                    {a.path: a.si()[k] for a in members},
                    {(a.path if a.unit in (None, "1") else f"{a.path} [{a.unit}]"): a.given()[k]
                     for a in members},
                )
                for k in range(n)
            ]
        )  # fmt: skip
    out = []
    for combo in itertools.product(*dims):
        overrides: dict[str, Any] = {}
        given: dict[str, Any] = {}
        for o, g in combo:
            overrides.update(o)
            given.update(g)
        out.append((overrides, given))
    return out


def point_key(scenario: Scenario) -> str:
    """Content key of a point: its validated scenario and the bytes of every file it names
    (FMU, mapping, CSV), so an edited input file is a new point."""
    h = hashlib.sha256(scenario.model_dump_json().encode())
    for file in sorted(_files(scenario)):
        h.update(file.encode())
        try:
            h.update(hashlib.sha256(Path(file).read_bytes()).digest())
        except OSError:
            h.update(b"<unreadable>")
    return h.hexdigest()[:24]


def _files(node: Any) -> set[str]:
    """Every existing file path inside a (nested) scenario object."""
    found: set[str] = set()
    if isinstance(node, BaseModel):
        for name in type(node).model_fields:
            found |= _files(getattr(node, name))
    elif isinstance(node, tuple | list):
        for item in node:
            found |= _files(item)
    elif isinstance(node, Path) and node.is_file():
        found.add(str(node))
    return found
