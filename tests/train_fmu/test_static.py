"""Static equilibrium: wheel loads carry the car weight and the train starts at rest."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from cosim.fmu import VehicleSlave

# Table 2 of the reference case (shinkansen-case.md): weights in kN of body, bogie, wheelset;
# a car has one body, two bogies and four wheelsets -> 321.616 + 2*25.862 + 4*17.689 = 444.096 kN
CAR_WEIGHT = (321.616 + 2 * 25.862 + 4 * 17.689) * 1e3


@pytest.mark.parametrize("n_cars", [1, 16])
def test_static_wheel_loads_carry_the_car_weight(train_fmu: Callable[[int], Path],
                                                 n_cars: int) -> None:
    with VehicleSlave(train_fmu(n_cars)) as train:
        loads = train.static_loads()
        assert loads.shape == (8 * n_cars,)
        np.testing.assert_allclose(loads.reshape(n_cars, 8).sum(axis=1), CAR_WEIGHT, rtol=1e-9)
        np.testing.assert_allclose(loads, CAR_WEIGHT / 8, rtol=1e-9)  # symmetric car: 1/8 each
    starts = [float(v.start) for v in read_model_description(str(train_fmu(n_cars))).modelVariables
              if v.name.endswith("].F")]
    np.testing.assert_allclose(starts, CAR_WEIGHT / 8, rtol=1e-9)


def test_at_rest_on_static_loads_nothing_moves(train_fmu: Callable[[int], Path]) -> None:
    """Displacements are measured from the static equilibrium: no start-up transient."""
    with VehicleSlave(train_fmu(16)) as train:
        loads = train.static_loads()
        for _ in range(100):
            train.step(1e-3, loads)
        z, vz = train.get_outputs()
        assert np.all(z == 0.0) and np.all(vz == 0.0)
        assert np.all(train.car_accelerations() == 0.0)


def test_wheel_positions_follow_table_1(train_fmu: Callable[[int], Path]) -> None:
    # Table 1: c = 12.5, x1 = 8.75, x2 = 1.25, y1 = 0.70; train front at the car-1 body front;
    # wheelsets at c - x1 -/+ x2 and c + x1 -/+ x2 behind it, the next car 2c = 25 m further.
    with VehicleSlave(train_fmu(2)) as train:
        x, y = train.wheel_geometry()
    car = np.repeat([2.5, 5.0, 20.0, 22.5], 2)
    np.testing.assert_allclose(x, np.concatenate([car, car + 25.0]), rtol=1e-15)
    np.testing.assert_allclose(y, np.tile([0.7, -0.7], 8), rtol=1e-15)
