"""Mapping files: patterns and lists expand per wheel, units convert to SI, errors name the key;
the walk-through's mapping is the tested one."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from types import SimpleNamespace

import pytest

from cosim.fmu.errors import MappingError
from cosim.fmu.mapping import load_mapping, parse_mapping, resolve_mapping, unit_factor
from tests.cosim.conftest import MODELS

DOCS = Path(__file__).parents[3] / "docs" / "third-party-vehicles.md"


def _md(variables: list[tuple[str, str, str | None]]) -> SimpleNamespace:
    """A stand-in model description: (name, causality, unit), Real, value reference = index."""
    return SimpleNamespace(
        modelVariables=[
            SimpleNamespace(name=n, causality=c, unit=u, type="Real", valueReference=i,
                            declaredType=None)
            for i, (n, c, u) in enumerate(variables)
        ]
    )


def _force_mapping(**wheel: object) -> dict:
    base = {"force": "w{i}.F", "displacement": "w{i}.z", "velocity": "w{i}.v",
            "x": [0.0, 2.5], "y": [0.7, -0.7]}
    base.update(wheel)
    return {"port": "force-driven", "wheels": 2, "wheel": base}


def _variables(unit_f: str | None = "kN") -> list[tuple[str, str, str | None]]:
    out = []
    for i in (1, 2):
        out += [(f"w{i}.F", "input", unit_f), (f"w{i}.z", "output", "mm"),
                (f"w{i}.v", "output", None)]
    return out


def test_pattern_expands_per_wheel_with_si_factors() -> None:
    m = parse_mapping(_force_mapping(), "m.toml")
    r = resolve_mapping(m, _md(_variables()), "m.toml", "v.fmu")
    assert r.ports["force"].names == ("w1.F", "w2.F")
    assert r.ports["force"].value_references == (0, 3)
    # kN -> N and mm -> m from the FMU's own declarations; no unit anywhere: SI.
    assert (r.ports["force"].scale, r.ports["displacement"].scale) == (1e3, 1e-3)
    assert r.ports["velocity"].scale == 1.0
    assert r.numbers["x"].tolist() == [0.0, 2.5]


def test_explicit_list_and_sign() -> None:
    m = parse_mapping(
        _force_mapping(displacement={"name": ["w1.z", "w2.z"], "unit": "mm", "sign": -1}), "m"
    )
    r = resolve_mapping(m, _md(_variables()), "m", "v.fmu")
    assert r.ports["displacement"].scale == -1e-3


def test_every_problem_at_once_naming_file_key_and_variable() -> None:
    m = parse_mapping(_force_mapping(force="F_{i}", x=[0.0]), "m.toml")
    with pytest.raises(MappingError) as info:
        resolve_mapping(m, _md(_variables()), "m.toml", "v.fmu")
    assert str(info.value).splitlines() == [
        "m.toml: wheel.force: 'F_1' is not a variable of v.fmu",
        "m.toml: wheel.force: 'F_2' is not a variable of v.fmu",
        "m.toml: wheel.x: gives 1 values, expected 2 (one per wheel)",
    ]


def test_missing_role_and_foreign_role_are_named() -> None:
    data = _force_mapping(contact_force="w{i}.F")
    del data["wheel"]["velocity"]
    with pytest.raises(MappingError, match=re.escape(
        "m.toml: wheel.velocity: required for a force-driven vehicle\n"
        "m.toml: wheel.contact_force: not a role of a force-driven vehicle"
    )):
        parse_mapping(data, "m.toml")


def test_unit_table() -> None:
    # Conversion factors by definition of the units (SI brochure; 1 Gal = 1 cm/s^2).
    assert unit_factor("km/h", "velocity") == pytest.approx(1 / 3.6)
    assert unit_factor("MN", "force") == 1e6 and unit_factor("Gal", "acceleration") == 1e-2
    with pytest.raises(ValueError, match="unknown unit 'lbf'"):
        unit_factor("lbf", "force")


def test_bad_toml_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("port = \n")
    with pytest.raises(MappingError, match=r"bad\.toml: TOML syntax error"):
        load_mapping(path)


def test_walk_through_mapping_is_the_tested_file() -> None:
    block = re.search(r"```toml\n(.+?)```", DOCS.read_text(), re.S).group(1)
    assert tomllib.loads(block) == tomllib.loads((MODELS / "quarter_car.toml").read_text())
