"""The mode cache's key: a basis is reused only for the same model, selection and solver.

Why the solver version is in the key: a basis written by an older eigen solver would
otherwise be reused after the solver changed, so a run's answer would depend on the cache's
history (a basis from an intermediate solver once differed from a fresh solve at 1e-13).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bridge_solver import mode_cache, slicing
from bridge_solver.model import BridgeModel
from bridge_solver.models.beams import simply_supported_beam


@pytest.fixture(scope="module")
def beam() -> BridgeModel:
    return simply_supported_beam(25.0, 2.0e10, 1.5e4, n_elements=20, damping_ratio=0.02)


def _counting_solver(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Count the fresh solves ``cached_modes`` makes (the real solver still runs)."""
    solves: list[int] = []
    real = mode_cache.compute_modes

    def counted(*args: object, **kwargs: object) -> object:
        solves.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(mode_cache, "compute_modes", counted)
    return solves


def test_same_solver_version_hits_the_cache(
    beam: BridgeModel, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    solves = _counting_solver(monkeypatch)
    first = mode_cache.cached_modes(beam, max_modes=4, cache_dir=tmp_path)
    again = mode_cache.cached_modes(beam, max_modes=4, cache_dir=tmp_path)
    assert len(solves) == 1
    np.testing.assert_array_equal(first.phi, again.phi)


def test_changed_solver_version_misses_the_cache(
    beam: BridgeModel, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    solves = _counting_solver(monkeypatch)
    old_key = mode_cache.basis_key(beam, 4, None)
    mode_cache.cached_modes(beam, max_modes=4, cache_dir=tmp_path)
    # a basis "from the old solver" in the cache: one the current solver would not return
    stale = tmp_path / f"{old_key}.npz"
    with np.load(stale) as data:
        omega, phi = data["omega"], data["phi"]
    np.savez(stale, omega=omega * (1 + 1e-13), phi=phi)

    monkeypatch.setattr(slicing, "SOLVER_VERSION", slicing.SOLVER_VERSION + 1)
    assert mode_cache.basis_key(beam, 4, None) != old_key
    fresh = mode_cache.cached_modes(beam, max_modes=4, cache_dir=tmp_path)
    assert len(solves) == 2  # solved again, not read from the stale file
    np.testing.assert_array_equal(fresh.omega, omega)
