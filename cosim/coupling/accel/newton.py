"""Interface Newton on the contact forces with the exact step flexibility of both sides.

With ``delta(F) = delta_free - G F`` (G = rail flexibility + wheel compliance of this step,
both sides linear) and ``h = P(delta(F))``, the residual ``R(F) = h - F`` has the Jacobian
``J = -diag(P') G - I``; the Newton update is ``F + (I + diag(P') G)^-1 (h - F)``. For linear
sides and a linear contact law it is exact in one iteration; the next evaluation confirms it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from numpy.typing import NDArray


class Flexibility(Protocol):
    """``G`` of one step: d(penetration)/d(force) is ``-G``."""

    def matvec(self, x: NDArray) -> NDArray: ...

    def solve(self, tangent: NDArray, rhs: NDArray) -> NDArray:
        """``(I + diag(tangent) G)^-1 rhs``."""
        ...


@dataclass
class NewtonContext:
    """The linearisation the scheme hands over for one iteration."""

    flexibility: Flexibility
    """``G`` of this step (see ``cosim.coupling.flexibility``)."""
    tangent: NDArray
    """``P'``: dF/d(delta) of the contact law at this iteration's penetration (n,)."""


class InterfaceNewton:
    """Newton-Raphson on the interface forces (needs the sides' flexibilities)."""

    needs_flexibility = True

    def __init__(self) -> None:
        self.context: NewtonContext | None = None

    def update(self, x: NDArray, h: NDArray) -> NDArray:
        if self.context is None:
            raise RuntimeError("InterfaceNewton.update called without a NewtonContext")
        return x + self.context.flexibility.solve(self.context.tangent, h - x)

    def window_done(self) -> None:
        self.context = None
