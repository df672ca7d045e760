"""Coupling schemes: what is exchanged when within one step (one small class each).

Every scheme advances both sides from t to t + dt through a port (:mod:`cosim.coupling.ports`:
how one evaluation goes for the vehicle's port kind) and returns the contact forces at t + dt
that both sides have used, with the iteration count and final residual.

- :class:`ImplicitScheme`: repeat the step with save/restore of both sides until the contact
  forces are a fixed point of the evaluation (the co-simulation then solves the same discrete
  equations as a monolithic solver); an acceleration proposes each new input, projected onto
  F >= 0 (a contact cannot pull). Convergence is judged by a list of measures, one per
  interface quantity (preCICE's shape), all of which must be met.
- :class:`JacobiScheme`: explicit, both sides step once with the predicted forces.
- :class:`GaussSeidelScheme`: explicit, staggered: the bridge first, the vehicle with the result.

The explicit schemes are only conditionally stable with a stiff penalty contact: see
:mod:`cosim.coupling.stability` for the limit the configuration enforces.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from cosim.coupling.accel import Acceleration
from cosim.coupling.convergence import ConvergenceMeasure
from cosim.coupling.errors import ConvergenceError, CouplingError
from cosim.coupling.ports import Port
from cosim.coupling.result import StepResult

__all__ = [
    "GaussSeidelScheme",
    "ImplicitScheme",
    "JacobiScheme",
    "StepResult",
    "require_rollback",
]


def require_rollback(vehicle) -> None:
    """Implicit coupling repeats steps: refuse a vehicle FMU that cannot restore its state."""
    if not vehicle.capabilities.can_rollback:
        raise CouplingError(
            "the implicit scheme needs fmi2GetFMUstate/SetFMUstate: this vehicle FMU "
            "cannot roll back (canGetAndSetFMUstate is false); use coupling.scheme = "
            "'gauss-seidel' with a stable coupling.substeps (see `cosim validate`)"
        )


class ImplicitScheme:
    """Iterate each step to convergence (needs save/restore on both sides).

    ``measures``: the convergence measures; each names the quantity it watches ("force" or the
    port's displacement quantity) and all must be met in the same iteration.
    """

    name = "implicit"

    def __init__(
        self,
        port: Port,
        acceleration: Acceleration,
        measures: list[ConvergenceMeasure],
        max_iterations: int,
    ) -> None:
        require_rollback(port.vehicle)
        if acceleration.needs_linearisation and not port.can_linearise:
            raise CouplingError(
                "coupling.acceleration = 'newton' needs the step's linearisation, which this "
                "vehicle FMU does not provide; use 'iqn-ils' or 'aitken'"
            )
        self.port = port
        self.acceleration = acceleration
        self.measures = measures
        self.max_iterations = max_iterations
        self._linearise = acceleration.needs_linearisation
        self._force = [m for m in measures if m.quantity == "force"]
        self._displacement = [m for m in measures if m.quantity != "force"]

    def advance(
        self, step: int, time: float, dt: float, x: NDArray, r: NDArray, guess: NDArray
    ) -> StepResult:
        port = self.port
        port.begin_step(time, dt, x, r, self._linearise)
        port.save()
        forces = guess
        predicted = None
        for iteration in range(1, self.max_iterations + 1):
            if iteration > 1:
                port.restore()
            h, displacement = port.evaluate(forces)
            # every measure sees every iteration (no short-circuit): each keeps its own state
            converged = [m.measure(forces, h) for m in self._force]
            if predicted is not None:
                converged += [m.measure(predicted, displacement) for m in self._displacement]
            if all(converged):
                self.acceleration.window_done()
                return port.result(forces, iteration, self.residual)
            linearisation = port.linearisation() if self._linearise else None
            # contact forces cannot pull: a proposal below zero means the contact opens
            new_forces = np.maximum(self.acceleration.update(forces, h, linearisation), 0.0)
            # The displacement expected for the new forces: from the sides' flexibility where
            # it is known (Newton), else the last one; the next evaluation is measured against it.
            predicted = (
                displacement
                if linearisation is None
                else linearisation.predict(displacement, new_forces - forces)
            )
            forces = new_forces
        worst = self._force[0] if self._force else self.measures[0]
        raise ConvergenceError(
            step + 1,  # 1-based like results.h5: step k ends at t = k dt
            time + dt,
            self.max_iterations,
            worst.worst,
            worst.norm,
            # what to use instead, where the acceleration knows its limits (IQN-ILS)
            getattr(self.acceleration, "failure_hint", ""),
        )

    @property
    def residual(self) -> float:
        """The force change of the last iteration (N): the results' per-step residual."""
        return self._force[0].norm if self._force else 0.0


class JacobiScheme:
    """Explicit: both sides step once with the predicted forces."""

    name = "jacobi"

    def __init__(self, port: Port) -> None:
        self.port = port

    def advance(
        self, step: int, time: float, dt: float, x: NDArray, r: NDArray, guess: NDArray
    ) -> StepResult:
        self.port.begin_step(time, dt, x, r, False)
        return self.port.jacobi(guess)


class GaussSeidelScheme:
    """Explicit, staggered: the bridge first, then the vehicle with the new rail motion."""

    name = "gauss-seidel"

    def __init__(self, port: Port) -> None:
        self.port = port

    def advance(
        self, step: int, time: float, dt: float, x: NDArray, r: NDArray, guess: NDArray
    ) -> StepResult:
        self.port.begin_step(time, dt, x, r, False)
        return self.port.gauss_seidel(guess)
