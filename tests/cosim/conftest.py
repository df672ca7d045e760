"""Shared fixtures: third-party vehicle FMUs built with pythonfmu once per test session."""

from __future__ import annotations

from pathlib import Path

import pytest

MODELS = Path(__file__).parent / "fmu_models"


def _build(script: str, dest: Path, **options: bool) -> Path:
    from pythonfmu.builder import FmuBuilder

    dest.mkdir(parents=True, exist_ok=True)
    return FmuBuilder.build_FMU(
        MODELS / script, dest=dest, project_files=[MODELS / "units.py"], **options
    )


@pytest.fixture(scope="session")
def pythonfmu_fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """FMUs by role: ``quarter_car`` / ``sprung_mass`` (with get/set state) and
    ``quarter_car_no_state`` (the same quarter car without it)."""
    root = tmp_path_factory.mktemp("pythonfmu")
    return {
        "quarter_car": _build("quarter_car.py", root / "state", canGetAndSetFMUstate=True),
        "sprung_mass": _build("sprung_mass.py", root / "state", canGetAndSetFMUstate=True),
        "quarter_car_no_state": _build(
            "quarter_car.py", root / "nostate", canGetAndSetFMUstate=False
        ),
    }
