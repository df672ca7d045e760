"""Bad parameters and non-finite inputs fail with a message naming the variable."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from cosim.fmu import FmuCallError, VehicleSlave


def test_negative_mass_fails_in_set_real(train_fmu: Callable[[int], Path]) -> None:
    with pytest.raises(FmuCallError, match=r"fmi2SetReal: m_body = -1, must be > 0") as info:
        VehicleSlave(train_fmu(1), {"m_body": -1.0}, instance_name="bad")
    assert info.value.function == "fmi2SetReal"
    assert info.value.status == 3
    assert info.value.instance == "bad"


def test_alpha_outside_range_fails(train_fmu: Callable[[int], Path]) -> None:
    with pytest.raises(FmuCallError, match=r"alpha = -0.5, must be >= -0.333333"):
        VehicleSlave(train_fmu(1), {"alpha": -0.5})


def test_inconsistent_geometry_fails_entering_initialisation(
        train_fmu: Callable[[int], Path]) -> None:
    expected = r"fmi2EnterInitializationMode: x2 = 9 must be smaller than x1"
    with pytest.raises(FmuCallError, match=expected) as info:
        VehicleSlave(train_fmu(1), {"x2": 9.0})
    assert info.value.function == "fmi2EnterInitializationMode"


def test_n_cars_cannot_be_set(train_fmu: Callable[[int], Path]) -> None:
    with pytest.raises(FmuCallError, match=r"n_cars = 40: n_cars is structural"):
        VehicleSlave(train_fmu(1), {"n_cars": 40})


def test_substeps_outside_range_fails(train_fmu: Callable[[int], Path]) -> None:
    with pytest.raises(FmuCallError, match=r"substeps = 0, must be in 1\.\.10000"):
        VehicleSlave(train_fmu(1), {"substeps": 0})


def test_nan_input_fails_the_step_and_leaves_the_state(train_fmu: Callable[[int], Path]) -> None:
    with VehicleSlave(train_fmu(1)) as train:
        forces = train.static_loads()
        forces[3] = np.nan
        with pytest.raises(FmuCallError,
                           match=r"fmi2DoStep at t = 0: input wheel\[4\]\.F = nan is not finite"):
            train.step(1e-3, forces)
        z, vz = train.get_outputs()
        assert np.all(np.isfinite(z)) and np.all(np.isfinite(vz))

