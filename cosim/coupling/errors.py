"""Errors of the coupling loop; each names the time, step and the wheel at fault."""

from __future__ import annotations

from cosim.errors import CosimError


class ConvergenceError(CosimError):
    """An implicit step that did not converge within the iteration limit."""

    def __init__(
        self, step: int, time: float, iterations: int, wheel: int, residual: float, hint: str = ""
    ):
        super().__init__(
            f"coupling did not converge at step {step} (t = {time:.6f} s) after {iterations} "
            f"iterations: largest force residual {residual:.6g} N at wheel {wheel + 1}"
            + (f"; {hint}" if hint else "")
        )
        self.step, self.time, self.iterations = step, time, iterations
        self.wheel, self.residual = wheel, residual


class CouplingError(CosimError):
    """A side returned a non-finite value or failed during a step."""


class CouplingConfigError(CouplingError):
    """No coupling the master could run for this vehicle and scenario (bad input: exit 2)."""

    exit_code = 2
