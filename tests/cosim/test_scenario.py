"""Scenario files: shipped ones validate; each malformed one gets exit 2 and a clear message."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

from cosim.cli import main
from cosim.errors import ScenarioError
from cosim.scenario import (
    BuiltinVehicle,
    SimplySupportedBridge,
    ViaductBridge,
    load_scenario,
)

ROOT = Path(__file__).resolve().parents[2]
QUICK = ROOT / "scenarios" / "quick.toml"
REFERENCE = ROOT / "scenarios" / "shinkansen-viaduct.toml"


def test_reference_scenario_matches_the_reference_case() -> None:
    s = load_scenario(REFERENCE)
    # shared/reference/shinkansen-case.md: 16 cars, 75 m/s, 3 blocks of 24 m, 74 m in all,
    # 500 m entrance and exit zones, first car 75 m before the bridge, damping 0.03.
    assert isinstance(s.bridge, ViaductBridge) and isinstance(s.vehicle, BuiltinVehicle)
    assert s.vehicle.cars == 16
    assert s.motion.speed == 75.0 and s.motion.start_position == -75.0
    assert s.bridge.blocks == 3 and s.bridge.length == 74.0
    assert s.bridge.damping_ratio == 0.03
    assert s.track.approach_length == 500.0 and s.track.exit_length == 500.0
    assert s.integrator.dt == 0.001
    assert [o.name for o in s.observation] == ["point-1", "point-2", "point-3"]
    # issue 13: the rail on the slab track, the irregularity in EN 13848's D1+D2 band
    assert s.track.structure.kind == "slab"
    assert s.track.irregularity.band == "D1+D2"


def test_quick_scenario_is_small() -> None:
    s = load_scenario(QUICK)
    assert isinstance(s.bridge, SimplySupportedBridge) and s.bridge.length == 24.0
    assert isinstance(s.vehicle, BuiltinVehicle) and s.vehicle.cars == 2


def test_validate_prints_a_summary(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["validate", str(REFERENCE)]) == 0
    out = capsys.readouterr().out
    assert "3-block RC rigid-frame viaduct" in out
    assert "16 car(s)" in out
    assert "75 m/s (270 km/h)" in out
    assert out.rstrip().endswith("valid")


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    from cosim import __version__

    assert main(["--version"]) == 0
    assert __version__ in capsys.readouterr().out


def test_help_lists_commands_with_examples(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert "validate" in out and "Example" in out


# --------------------------------------------------------------------------- malformed


def _write(tmp_path: Path, edit: str, base: Path = QUICK) -> Path:
    """The quick scenario with a text substitution ``old => new`` applied (or appended)."""
    text = base.read_text()
    if " => " in edit:
        old, new = edit.split(" => ", 1)
        assert old in text, old
        text = text.replace(old, new, 1)
    else:
        text += "\n" + edit
    path = tmp_path / "case.toml"
    path.write_text(text)
    return path


MALFORMED: list[tuple[str, str, str]] = [
    # (id, edit, regex the message must match after "<file>: ")
    ("toml-syntax", "[motion] => [motion", r"TOML syntax error: .*\(at line \d+, column \d+\)"),
    ("unknown-key", "speed = 75.0 => sped = 75.0", r"motion\.sped: unknown key 'sped' .*'speed'"),
    ("wrong-type", 'speed = 75.0 => speed = "fast"', r"motion\.speed: = 'fast': .*number"),
    ("zero-speed", "speed = 75.0 => speed = 0.0", r"motion\.speed: = 0\.0: .*greater than 0"),
    ("negative-speed", "speed = 75.0 => speed = -75.0", r"motion\.speed: = -75\.0: .*greater"),
    ("zero-dt", "dt = 0.001 => dt = 0.0", r"integrator\.dt: = 0\.0: .*greater than 0"),
    ("negative-dt", "dt = 0.001 => dt = -1e-3", r"integrator\.dt: = -0\.001: .*greater"),
    ("alpha-positive", "alpha = -0.05 => alpha = 0.1", r"integrator\.alpha: = 0\.1: .*less"),
    ("alpha-too-low", "alpha = -0.05 => alpha = -0.5", r"integrator\.alpha: = -0\.5: .*greater"),
    (
        "unknown-bridge-kind",
        'kind = "simply-supported" => kind = "arch"',
        r"bridge\.kind: unknown kind 'arch'; expected one of .*'viaduct'",
    ),
    (
        "observation-outside",
        "x = 12.0 => x = 30.0",
        r"observation\[0\]\.x: = 30\.0: outside the bridge \(0 to 24 m\)",
    ),
    ("observation-negative", "x = 6.0 => x = -1.0", r"observation\[1\]\.x: = -1\.0: outside"),
    ("empty-train", "cars = 2 => cars = 0", r"vehicle\.cars: = 0: .*greater than or equal to 1"),
    ("too-many-cars", "cars = 2 => cars = 33", r"vehicle\.cars: = 33: .*less than or equal to 32"),
    (
        "missing-fmu",
        'kind = "builtin"\ncars = 2 => kind = "fmu"\npath = "train.fmu"\nmapping = "map.toml"',
        r"vehicle\.path: = 'train\.fmu': FMU not found: .*train\.fmu",
    ),
    (
        "missing-csv",
        'kind = "none" => kind = "csv"\npath = "profile.csv"',
        r"track\.irregularity\.path: = 'profile\.csv': irregularity CSV not found",
    ),
    (
        "tolerance-zero",
        "[coupling.tolerance]\nforce_abs = 0.0",
        r"coupling\.tolerance\.force_abs: = 0\.0: .*greater than 0",
    ),
    (
        "tolerance-negative",
        "[coupling.tolerance]\ndisplacement_rel = -1e-9",
        r"coupling\.tolerance\.displacement_rel: = -1e-09: .*greater than 0",
    ),
    ("missing-required", "EI = 5.0e10 => #", r"bridge\.EI: required field is missing"),
    (
        "braking-without-trigger",
        "speed = 75.0 => speed = 75.0\nbraking = { deceleration = 1.0 }",
        r"motion\.braking: give exactly one of from_time or from_position",
    ),
    (
        "psd-band-reversed",
        'kind = "none" => kind = "psd"\nspectrum = "fra-6"\nwavelength_min = 50.0\n'
        "wavelength_max = 5.0",
        r"track\.irregularity: wavelength_min \(50\.0\) must be < wavelength_max",
    ),
    (
        "unknown-psd",
        'kind = "none" => kind = "psd"\nspectrum = "fra-9"',
        r"track\.irregularity\.spectrum: = 'fra-9': Input should be 'fra-1'",
    ),
    (
        "start-before-track",
        "start_position = -10.0 => start_position = -100.0",
        r"motion\.start_position: = -100\.0: before the start of the track",
    ),
    (
        "duplicate-observation",
        'name = "quarter" => name = "midspan"',
        r"observation\[1\]\.name: duplicate name 'midspan'",
    ),
    (
        "linear-contact-without-stiffness",
        '[contact]\nlaw = "linear"',
        r'contact: law = "linear" needs a stiffness',
    ),
    ("damping-ratio-above-one", "damping_ratio = 0.02 => damping_ratio = 1.5", r"damping_ratio"),
    ("nan-value", "EI = 5.0e10 => EI = nan", r"bridge\.EI: = nan: .*finite"),
    (
        "relaxation-out-of-range",
        "[coupling]\nrelaxation = 1.4",
        r"coupling\.relaxation: = 1\.4: .*less than or equal to 1",
    ),
    (
        "iqn-filter-out-of-range",
        "[coupling]\niqn_filter = 1.0",
        r"coupling\.iqn_filter: = 1\.0: .*less than 1",
    ),
]


@pytest.mark.parametrize(
    ("edit", "pattern"), [m[1:] for m in MALFORMED], ids=[m[0] for m in MALFORMED]
)
def test_malformed_scenario_exit_2_with_one_clear_message(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], edit: str, pattern: str
) -> None:
    path = _write(tmp_path, edit)
    assert main(["validate", str(path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    err = captured.err.strip()
    assert "Traceback" not in err
    lines = err.splitlines()
    assert all(line.startswith(f"{path}: ") for line in lines), err
    assert any(re.search(pattern, line[len(str(path)) + 2 :]) for line in lines), err


HEADER = "position,left,right\n"


@pytest.mark.parametrize(
    ("rows", "pattern"),
    [
        (HEADER + "0.0,0,0\n1.0,0,0\n1.0,0,0\n", r"line 4: position 1.0 does not increase"),
        (HEADER + "0.0,0,0\n2.0,0,0\n1.0,0,0\n", r"line 4: position 1.0 does not increase"),
        (HEADER + "0.0,0,0\n1.0,nan,0\n", r"line 3: column 'left' = 'nan' is not finite"),
        ("position,left\n0.0,0\n1.0,0\n", r"line 1: missing column\(s\) \['right'\]"),
        (HEADER + "0.0,a,0\n1.0,0,0\n", r"line 2: column 'left' = 'a' is not a number"),
        (HEADER + "0.0,0,0\n", r"needs at least 2 data rows"),
    ],
    ids=["repeated", "decreasing", "nan", "missing-column", "text", "one-row"],
)
def test_bad_irregularity_csv(tmp_path: Path, rows: str, pattern: str) -> None:
    (tmp_path / "profile.csv").write_text(rows)
    path = _write(tmp_path, 'kind = "none" => kind = "csv"\npath = "profile.csv"')
    with pytest.raises(ScenarioError, match=r"track\.irregularity\.path: .*" + pattern):
        load_scenario(path)


def test_csv_path_is_relative_to_the_scenario(tmp_path: Path) -> None:
    (tmp_path / "profile.csv").write_text("# measured\n" + HEADER + "0.0,0,0\n1.0,1e-3,0\n")
    s = load_scenario(_write(tmp_path, 'kind = "none" => kind = "csv"\npath = "profile.csv"'))
    assert s.track.irregularity.path == (tmp_path / "profile.csv").resolve()


def test_several_problems_are_all_reported(tmp_path: Path) -> None:
    path = _write(tmp_path, "speed = 75.0 => speed = -1.0")
    text = path.read_text().replace("dt = 0.001", "dt = 0.0")
    path.write_text(text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    fields = [field for field, _ in info.value.problems]
    assert fields == ["motion.speed", "integrator.dt"]


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="scenario file not found"):
        load_scenario(tmp_path / "nope.toml")


def test_every_documented_default_is_what_the_file_would_say() -> None:
    # A scenario with only the required fields gets the documented defaults.
    data = tomllib.loads(
        'name = "m"\n[bridge]\nkind = "viaduct"\n[vehicle]\nkind = "builtin"\n'
        "[motion]\nspeed = 75.0\n"
    )
    from cosim.scenario import parse_scenario

    s = parse_scenario(data, "inline")
    assert s.integrator.end_time == "auto" and s.contact.law == "linearised-hertz"
    assert s.coupling.scheme == "implicit" and s.bridge.model == "frame"
