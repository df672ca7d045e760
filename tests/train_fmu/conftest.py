"""Shared fixtures: train FMUs built once per test session into a private cache directory."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from train_fmu.build import build_fmu


@pytest.fixture(scope="session")
def fmu_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fmu_cache")


@pytest.fixture(scope="session")
def train_fmu(fmu_cache: Path) -> Callable[[int], Path]:
    """``train_fmu(n)``: path of the n-car FMU (compiled at most once per session)."""

    def get(n_cars: int) -> Path:
        return build_fmu(n_cars, cache_dir=fmu_cache)

    return get
