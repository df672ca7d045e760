"""Accelerations of the implicit scheme's fixed-point iteration on the contact forces.

Each takes the input forces of an iteration ``x`` and the forces the contact law returned for
them ``h = H(x)`` and proposes the next input. One file per method, one protocol, one
name -> class table for the scenario loader.
"""

from __future__ import annotations

from typing import Protocol

from numpy.typing import NDArray

from cosim.coupling.accel.aitken import AitkenAcceleration
from cosim.coupling.accel.constant import ConstantRelaxation
from cosim.coupling.accel.iqn_ils import IQNILSAcceleration
from cosim.coupling.accel.newton import InterfaceNewton, NewtonContext


class Acceleration(Protocol):
    """What the implicit scheme needs from an acceleration."""

    def update(self, x: NDArray, h: NDArray) -> NDArray:
        """Next input forces from this iteration's input ``x`` and output ``h``."""
        ...

    def window_done(self) -> None:
        """The step converged: forget per-step history (keep what may be reused)."""
        ...


ACCELERATIONS = {
    "constant": ConstantRelaxation,
    "aitken": AitkenAcceleration,
    "iqn-ils": IQNILSAcceleration,
    "newton": InterfaceNewton,
}

__all__ = [
    "ACCELERATIONS",
    "Acceleration",
    "AitkenAcceleration",
    "ConstantRelaxation",
    "IQNILSAcceleration",
    "InterfaceNewton",
    "NewtonContext",
]
