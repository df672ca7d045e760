"""Shared fixtures: third-party vehicle FMUs built with pythonfmu (FMI 2.0) and pythonfmu3
(FMI 3.0) once per test session."""

from __future__ import annotations

from pathlib import Path

import pytest

MODELS = Path(__file__).parent / "fmu_models"


_PROJECT_FILES = [MODELS / "units.py", MODELS / "quarter_car_dynamics.py"]


def _build(script: str, dest: Path, **options: bool) -> Path:
    from pythonfmu.builder import FmuBuilder

    dest.mkdir(parents=True, exist_ok=True)
    return FmuBuilder.build_FMU(MODELS / script, dest=dest, project_files=_PROJECT_FILES, **options)


def _build3(script: str, dest: Path, **options: bool) -> Path:
    from pythonfmu3 import FmuBuilder

    dest.mkdir(parents=True, exist_ok=True)
    # pythonfmu3 0.3.4 writes canHandleVariableCommunicationStepSize from another option's
    # value unless it is given; the model handles any step size.
    return FmuBuilder.build_FMU(
        MODELS / script,
        dest=dest,
        project_files=[MODELS / "quarter_car_dynamics.py"],
        canHandleVariableCommunicationStepSize=True,
        **options,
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


@pytest.fixture(scope="session")
def pythonfmu3_fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """FMI 3.0 Co-Simulation FMUs (pythonfmu3) by role: ``quarter_car`` (with get/set state)
    and ``quarter_car_no_state``: the FMI 2.0 quarter car's model (fmu_models/quarter_car_fmi3.py).
    """
    pytest.importorskip("pythonfmu3")
    root = tmp_path_factory.mktemp("pythonfmu3")
    return {
        "quarter_car": _build3("quarter_car_fmi3.py", root / "state", canGetAndSetFMUState=True),
        "quarter_car_no_state": _build3(
            "quarter_car_fmi3.py", root / "nostate", canGetAndSetFMUState=False
        ),
    }
