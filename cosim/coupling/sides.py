"""What the master needs from each side of the coupling.

The bridge side is ``bridge_solver.stepping.BridgeStepper``. The vehicle side is a
force-driven vehicle (docs/vehicle-fmu-contract.md, port kind a): contact forces in,
wheel contact-point motion out.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Wheels:
    """Where the wheels are on the train and what they carry at rest."""

    offsets: NDArray[np.float64]
    """Longitudinal distance behind the train front, m (>= 0)."""
    rails: NDArray[np.int64]
    """Rail each wheel runs on: 0 = left (y > 0), 1 = right."""
    static_loads: NDArray[np.float64]
    """Wheel load at rest, N (positive: compression)."""

    def __post_init__(self) -> None:
        n = self.offsets.shape[0]
        if self.rails.shape != (n,) or self.static_loads.shape != (n,):
            raise ValueError("Wheels: offsets, rails and static_loads must have one entry each")

    @property
    def n(self) -> int:
        return int(self.offsets.shape[0])


class ForceDrivenVehicle(Protocol):
    """A vehicle stepped with contact forces at the end of each step (contract, kind a)."""

    wheels: Wheels
    n_cars: int
    can_rollback: bool

    def step(self, time: float, dt: float, forces: NDArray) -> None:
        """Advance from ``time`` to ``time + dt``; ``forces`` act at ``time + dt`` (N)."""
        ...

    def wheel_motion(self) -> tuple[NDArray, NDArray]:
        """Vertical displacement (m) and velocity (m/s) of each wheel's contact point, z up,
        from the static equilibrium."""
        ...

    def car_accelerations(self) -> NDArray:
        """Car-body vertical accelerations (n_cars, 3): centre, over front and rear bogie."""
        ...

    def compliance(self, dt: float) -> NDArray:
        """``S[i, j] = d z_i(t+dt) / d F_j(t+dt)`` for the next step (m/N)."""
        ...

    def save_state(self) -> Any: ...

    def restore_state(self, state: Any) -> None: ...
