"""The stepping interface the master drives; any bridge solver (ours or another) implements it.

Conventions (SI units, global axes: x along the track, y to the left, z up):
- A *contact* is a vertical point load on one rail at a longitudinal position ``x`` (m, measured
  from the start of the bridge, negative on the approach). ``rail`` is the index of the rail in
  ``BridgeModel.rails`` (0 = left, 1 = right for the built-in models).
- Forces are vertical forces in +z acting on the rail: a wheel pressing down gives a negative
  value. Displacements, velocities and accelerations are in +z, measured from the dead-load
  equilibrium state.
- A contact outside the modelled rail (on rigid ground) gets zero response and its load is
  ignored.
- ``step`` advances from t_n to t_{n+1} = t_n + dt with the loads (positions and values) at
  t_{n+1}; the solver keeps the loads of t_n itself (HHT-alpha evaluates the load at
  t_{n+1+alpha}). Each call to ``step`` must be preceded by ``save_state``/``restore_state`` if
  the master wants to repeat the step.
"""

from __future__ import annotations

from typing import Any, Protocol

from numpy.typing import NDArray


class BridgeStepper(Protocol):
    """A bridge that advances in time under moving point loads on its rails."""

    dt: float
    time: float

    def step(self, x: NDArray, rail: NDArray, force: NDArray) -> None:
        """Advance to ``time + dt`` with loads ``force`` at ``(x, rail)`` at the end of the step."""
        ...

    def rail_response(self, x: NDArray, rail: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        """Vertical displacement, velocity, acceleration of the rail at ``(x, rail)`` now."""
        ...

    def observe(self) -> tuple[NDArray, NDArray, NDArray]:
        """Vertical displacement, velocity, acceleration at the model's observation points now."""
        ...

    def contact_flexibility(self, x: NDArray, rail: NDArray) -> NDArray:
        """Matrix ``G[i, j] = d w_rail(x_i) at t_{n+1} / d force_j at t_{n+1}`` of the next step.

        For a linear bridge this is constant for fixed positions; the master uses it to build an
        exact interface-Newton step.
        """
        ...

    def save_state(self) -> Any:
        """An opaque snapshot of everything ``step`` changes."""
        ...

    def restore_state(self, state: Any) -> None:
        """Return to a snapshot taken by ``save_state``."""
        ...
