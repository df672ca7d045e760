"""cosim check-fmu: the verdict and exit code for good FMUs, one clear message per bad FMU."""

from __future__ import annotations

import json
import re
import zipfile
from pathlib import Path

import pytest

from cosim.cli import main
from tests.cosim.conftest import MODELS


def _check(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str]:
    code = main(["check-fmu", *map(str, args)])
    out = capsys.readouterr()
    assert "Traceback" not in out.out + out.err
    return code, out.out + out.err


def _rewrite(src: Path, dst: Path, edit) -> Path:
    """Copy an FMU, passing each member's (name, bytes) through ``edit`` (None drops it)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            new = edit(item.filename, zin.read(item.filename))
            if new is not None:
                zout.writestr(item.filename, new)
    return dst


def _edit_description(src: Path, dst: Path, edit) -> Path:
    """Copy an FMU with its ``modelDescription.xml`` passed through ``edit`` (bytes)."""
    return _rewrite(src, dst, lambda name, data: edit(data) if name == "modelDescription.xml"
                    else data)  # fmt: skip


def _mapping(
    tmp_path: Path, *replacements: tuple[str, str], model: str = "quarter_car",
    name: str = "edited.toml",
) -> Path:
    """``model``'s mapping file with every ``(old, new)`` replaced (each old must be there)."""
    text = (MODELS / f"{model}.toml").read_text()
    for old, new in replacements:
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / name
    path.write_text(text)
    return path


def _sign_flipped(name: str, unit: str) -> tuple[str, str]:
    """The replacement that maps FMU variable ``name`` (in ``unit``) with ``sign = -1``."""
    port = f'{{ name = "{name}", unit = "{unit}"'
    return f"{port} }}", f"{port}, sign = -1 }}"


def test_good_fmu_is_usable_with_every_scheme(
    pythonfmu_fmus: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    code, out = _check(capsys, pythonfmu_fmus["quarter_car"], "--map", MODELS / "quarter_car.toml")
    assert code == 0, out
    assert "verdict     usable" in out
    assert re.search(r"implicit/newton +yes: step sensitivities by finite differences", out)


def test_displacement_driven_fmu_json_report(
    pythonfmu_fmus: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    code, out = _check(
        capsys, pythonfmu_fmus["sprung_mass"], "--map", MODELS / "sprung_mass.toml", "--json"
    )
    report = json.loads(out)
    assert code == 0 and report["port"] == "displacement-driven"
    assert report["smoke"]["static_weight_error"] <= 1e-3
    assert report["smoke"]["rolling_steps"] == 1000


def test_builtin_train_checks_with_the_contract_names(capsys: pytest.CaptureFixture[str],
                                                      tmp_path: Path) -> None:
    from train_fmu.build import build_fmu

    code, out = _check(capsys, build_fmu(1, cache_dir=tmp_path))
    assert code == 0, out
    assert "the FMU's step Jacobian (cosim_step_directional_derivative)" in out


def test_fmu_without_state_is_usable_with_limits(
    pythonfmu_fmus: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    fmu = pythonfmu_fmus["quarter_car_no_state"]
    code, out = _check(capsys, fmu, "--map", MODELS / "quarter_car.toml")
    assert code == 1, out
    assert "limit  QuarterCar.fmu: no rollback: explicit coupling only" in out
    assert re.search(r"implicit/newton +no: canGetAndSetFMUstate is false", out)


def test_static_loads_that_do_not_match_the_fmu_are_unusable(
    pythonfmu_fmus: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The FMU's weight is (38000 + 2000) kg * 9.81 = 392.4 kN; the mapping claims 300 kN.
    mapping = _mapping(tmp_path, ('static_load = { name = "Fz_static", unit = "kN" }',
                                  "static_load = [300000.0]"))
    code, out = _check(capsys, pythonfmu_fmus["quarter_car"], "--map", mapping)
    assert code == 2
    assert "the contact forces sum to the weight 300000 N only within" in out


def test_not_a_zip(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fmu = tmp_path / "text.fmu"
    fmu.write_text("not an archive")
    code, out = _check(capsys, fmu)
    assert code == 2
    assert f"{fmu}: not a zip file (an FMU is a zip archive)" in out


def test_no_model_description(
    pythonfmu_fmus: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fmu = _rewrite(pythonfmu_fmus["quarter_car"], tmp_path / "nomd.fmu",
                   lambda name, data: None if name == "modelDescription.xml" else data)
    code, out = _check(capsys, fmu)
    assert code == 2
    assert f"{fmu}: no modelDescription.xml in the archive" in out


def test_model_exchange_only(
    pythonfmu_fmus: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    def to_me(data: bytes) -> bytes:
        return re.sub(rb"<CoSimulation([^>]*?)canGetAndSetFMUstate",
                      rb"<ModelExchange\1canGetAndSetFMUstate", data)  # fmt: skip

    fmu = _edit_description(pythonfmu_fmus["quarter_car"], tmp_path / "me.fmu", to_me)
    code, out = _check(capsys, fmu, "--map", MODELS / "quarter_car.toml")
    assert code == 2
    assert "me.fmu: model exchange only: the master needs FMI Co-Simulation" in out


def test_no_binary_for_this_platform(
    pythonfmu_fmus: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import fmpy

    fmu = _rewrite(pythonfmu_fmus["quarter_car"], tmp_path / "nobin.fmu",
                   lambda name, data: None if name.startswith(f"binaries/{fmpy.platform}/")
                   else data)
    code, out = _check(capsys, fmu, "--map", MODELS / "quarter_car.toml")
    assert code == 2
    assert f"nobin.fmu: no binary for {fmpy.platform} (binaries: " in out


@pytest.mark.parametrize(
    ("replace", "message"),
    [
        (('force = { name = "tyre.Fz"', 'force = { name = "tyre.Fzz"'),
         "edited.toml: wheel.force: 'tyre.Fzz' is not a variable of QuarterCar.fmu"),
        (('displacement = { name = "hub.z"', 'displacement = { name = "tyre.Fz"'),
         "edited.toml: wheel.displacement: 'tyre.Fz' has causality 'input', expected 'output'"),
        (('unit = "mm/s"', 'unit = "m/s"'),
         "edited.toml: wheel.velocity: 'hub.vz' is in 'mm/s' in the FMU, the mapping says 'm/s'"),
        (('unit = "kN" }\ndisplacement', 'unit = "kip" }\ndisplacement'),
         "edited.toml: wheel.force.unit: unknown unit 'kip'"),
        (('unit = "kN" }\ndisplacement', 'unit = "mm" }\ndisplacement'),
         "edited.toml: wheel.force: unit 'mm' is a length, expected a force"),
    ],
    ids=["missing-variable", "wrong-causality", "unit-mismatch", "unknown-unit", "wrong-quantity"],
)
def test_bad_mapping_is_named(
    pythonfmu_fmus: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    replace: tuple[str, str],
    message: str,
) -> None:
    code, out = _check(capsys, pythonfmu_fmus["quarter_car"], "--map", _mapping(tmp_path, replace))
    assert code == 2
    assert message in out, out


# ---------------------------------------------------------------------------- FMI 3.0


def _errors(out: str) -> list[str]:
    return [line for line in out.splitlines() if line.startswith("error ")]


def test_fmi3_fmu_is_usable_with_every_scheme(
    pythonfmu3_fmus: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    fmu = pythonfmu3_fmus["quarter_car"]
    code, out = _check(capsys, fmu, "--map", MODELS / "quarter_car.toml")
    assert code == 0, out
    assert "model       QuarterCar3 (FMI 3.0)" in out
    assert re.search(r"canGetAndSetFMUState +yes", out)
    assert "implicit/aitken    yes: repeats steps with fmi3GetFMUState / fmi3SetFMUState" in out
    assert re.search(r"implicit/newton +yes: step sensitivities by finite differences", out)
    assert "verdict     usable" in out


def test_fmi3_fmu_without_state_is_usable_with_limits(
    pythonfmu3_fmus: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    fmu = pythonfmu3_fmus["quarter_car_no_state"]
    code, out = _check(capsys, fmu, "--map", MODELS / "quarter_car.toml", "--json")
    report, _ = json.JSONDecoder().raw_decode(out)  # the verdict line follows on stderr
    assert code == 1
    assert report["capabilities"]["canGetAndSetFMUState"] is False
    assert report["schemes"]["implicit/newton"].startswith("no: canGetAndSetFMUState is false")
    assert report["smoke"]["rolling_steps"] == 1000


@pytest.mark.parametrize(
    ("replace", "message"),
    [
        (('force = { name = "tyre.Fz"', 'force = { name = "tyre.Fzz"'),
         "edited.toml: wheel.force: 'tyre.Fzz' is not a variable of QuarterCar3.fmu"),
        (('unit = "mm/s"', 'unit = "m/s"'),
         "edited.toml: wheel.velocity: 'hub.vz' is in 'mm/s' in the FMU, the mapping says 'm/s'"),
        (('displacement = { name = "hub.z"', 'displacement = { name = "time"'),
         "edited.toml: wheel.displacement: 'time' has causality 'independent', expected 'output'"),
    ],
    ids=["missing-variable", "unit-mismatch", "wrong-causality"],
)
def test_fmi3_bad_mapping_gives_one_clear_message(
    pythonfmu3_fmus: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    replace: tuple[str, str],
    message: str,
) -> None:
    fmu = pythonfmu3_fmus["quarter_car"]
    code, out = _check(capsys, fmu, "--map", _mapping(tmp_path, replace))
    assert code == 2
    errors = _errors(out)
    assert len(errors) == 1 and errors[0].endswith(message), out


def test_unsupported_fmi_version_is_named(
    pythonfmu3_fmus: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fmu = _edit_description(
        pythonfmu3_fmus["quarter_car"],
        tmp_path / "fmi31.fmu",
        lambda data: data.replace(b'fmiVersion="3.0"', b'fmiVersion="3.1"'),
    )
    code, out = _check(capsys, fmu, "--map", MODELS / "quarter_car.toml")
    assert code == 2
    assert "fmi31.fmu: FMI 3.1 is not supported (FMI 2.0 and 3.0 are)" in out


# ---------------------------------------------------------------- physics probes


def _inferred(out: str, key: str) -> float:
    match = re.search(rf"inferred    {re.escape(key)} = (\S+)", out)
    assert match, out
    return float(match.group(1))


def test_probes_infer_the_quarter_car_mass_from_momentum(
    pythonfmu_fmus: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    code, out = _check(capsys, pythonfmu_fmus["quarter_car"], "--map", MODELS / "quarter_car.toml")
    assert code == 0, out
    # m_body + m_hub = 38000 + 2000 kg (fmu_models/quarter_car.py); momentum of a rigid
    # body under a constant force: both estimates are that mass
    assert _inferred(out, "mass from static loads / g (kg)") == pytest.approx(40000.0, rel=1e-6)
    assert _inferred(out, "mass from momentum under the force step (kg)") == pytest.approx(
        40000.0, rel=0.01)  # the suspension (4.6 Hz, 90 % damped) has settled after 4 s
    assert _inferred(out, "displacement / integrated velocity (1)") == pytest.approx(1, rel=1e-3)


def test_probe_catches_a_z_axis_flipped_in_the_mapping(
    pythonfmu_fmus: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A quarter car whose z axis points down, mapped without sign = -1: the static and rolling
    # smoke runs pass (everything stays 0), a run "completes" with contact loss.
    mapping = _mapping(tmp_path, _sign_flipped("hub.z", "mm"), _sign_flipped("hub.vz", "mm/s"),
                       name="flipped.toml")  # fmt: skip
    code, out = _check(capsys, pythonfmu_fmus["quarter_car"], "--map", mapping)
    assert code == 2, out
    errors = [line for line in out.splitlines() if line.startswith("error ")]
    assert len(errors) == 1, out
    assert "moved 'hub.z' down" in errors[0] and "sign = -1" in errors[0]
    assert _inferred(out, "first-step lift per extra force (m/N)") < 0.0


def test_probe_catches_a_velocity_of_the_wrong_sign(
    pythonfmu_fmus: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mapping = _mapping(tmp_path, _sign_flipped("hub.vz", "mm/s"))
    code, out = _check(capsys, pythonfmu_fmus["quarter_car"], "--map", mapping)
    assert code == 2, out
    assert "moved 'hub.vz' down" in out


def _without_units(src: Path, dst: Path) -> Path:
    """The FMU with every unit attribute removed from its model description (a tool that
    declares none: the mapping's units are then believed)."""
    return _edit_description(src, dst, lambda data: re.sub(rb'\sunit="[^"]*"', b"", data))


def test_probe_catches_a_displacement_in_the_wrong_unit(
    pythonfmu_fmus: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fmu = _without_units(pythonfmu_fmus["quarter_car"], tmp_path / "QuarterCar.fmu")
    # hub.z is in mm; the mapping says m: 1000 times too much lift for the velocity
    mapping = _mapping(tmp_path, ('{ name = "hub.z", unit = "mm" }',
                                  '{ name = "hub.z", unit = "m" }'))
    code, out = _check(capsys, fmu, "--map", mapping)
    assert code == 2, out
    assert "outputs disagree in unit or sign" in out
    assert _inferred(out, "displacement / integrated velocity (1)") == pytest.approx(1000, rel=1e-3)


def test_probe_flags_a_force_unit_wrong_in_inputs_and_static_loads_alike(
    pythonfmu_fmus: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # kN taken as N everywhere: the two masses agree (both 40 kg), the mass per wheel cannot
    fmu = _without_units(pythonfmu_fmus["quarter_car"], tmp_path / "QuarterCar.fmu")
    mapping = _mapping(tmp_path, ('unit = "kN"', 'unit = "N"'), name="newton.toml")
    code, out = _check(capsys, fmu, "--map", mapping)
    assert code == 1, out
    assert "imply 40 kg per wheel, outside 200..100000 kg" in out


def test_probes_infer_the_sprung_mass_from_the_rising_rail(
    pythonfmu_fmus: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out = _check(capsys, pythonfmu_fmus["sprung_mass"], "--map", MODELS / "sprung_mass.toml")
    assert code == 0, out
    # mass = 30000 kg (fmu_models/sprung_mass.py); 4.4 Hz with 5 % damping: after 4 s the
    # residual oscillation of the velocity is exp(-0.05 * 27.6 * 4) ~ 0.4 % of v0
    assert _inferred(out, "mass from momentum under the rising rail (kg)") == pytest.approx(
        30000.0, rel=0.01)
    flips = (_sign_flipped("rail.dz", "mm"), _sign_flipped("rail.vz", "mm/s"))
    flipped = _mapping(tmp_path, *flips, model="sprung_mass", name="flipped.toml")
    code, out = _check(capsys, pythonfmu_fmus["sprung_mass"], "--map", flipped)
    assert code == 2, out
    assert "made 'contact.F' fall" in out
