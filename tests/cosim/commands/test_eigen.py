"""``cosim eigen`` on the quick scenario (a simply supported 24 m span)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from cosim.commands.eigen import eigen_cmd

QUICK = Path(__file__).parents[3] / "scenarios" / "quick.toml"


def test_eigen_json_first_frequency_and_plots(tmp_path: Path) -> None:
    # scenarios/quick.toml: span 24 m, EI 5e10 N m^2, m 1.5e4 kg/m, no transition zones.
    # f_1 = pi / (2 L^2) sqrt(EI / m) (Euler-Bernoulli pinned-pinned beam).
    result = CliRunner().invoke(
        eigen_cmd, [str(QUICK), "--modes", "2", "--json", "--plot", str(tmp_path / "m")]
    )
    assert result.exit_code == 0, result.output
    data = json.loads(result.output.splitlines()[0])
    f1 = np.pi / (2 * 24.0**2) * np.sqrt(5.0e10 / 1.5e4)
    assert data["modes"][0]["frequency_hz"] == pytest.approx(f1, rel=5e-3)
    assert data["modes"][0]["kind"] == "vertical bending"
    assert sorted(p.name for p in (tmp_path / "m").iterdir()) == ["mode_001.png", "mode_002.png"]


def test_eigen_table_and_bad_mode_count() -> None:
    result = CliRunner().invoke(eigen_cmd, [str(QUICK), "--modes", "3"])
    assert result.exit_code == 0, result.output
    assert "vertical bending" in result.output
    result = CliRunner().invoke(eigen_cmd, [str(QUICK), "--modes", "1000"])
    assert result.exit_code == 1
    assert "n_modes = 1000, must be in [1, 47]" in result.output
