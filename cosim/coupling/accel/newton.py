"""Interface Newton on the contact forces with the exact step flexibility of both sides.

With ``delta(F) = delta_free - G F`` (G = rail flexibility + wheel compliance of this step,
both sides linear) and ``h = P(delta(F))``, the residual ``R(F) = h - F`` has the Jacobian
``J = -diag(P') G - I``; the Newton update is ``F + (I + diag(P') G)^-1 (h - F)``. For linear
sides and a linear contact law it is exact in one iteration; the next evaluation confirms it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lu_factor, lu_solve


@dataclass
class NewtonContext:
    """The linearisation the scheme hands over for one iteration."""

    flexibility: NDArray
    """``G``: d(penetration)/d(force) is ``-G`` (n x n, this step)."""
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
        G, t = self.context.flexibility, self.context.tangent
        A = t[:, None] * G
        A[np.diag_indices_from(A)] += 1.0
        return x + lu_solve(lu_factor(A, check_finite=False), h - x, check_finite=False)

    def window_done(self) -> None:
        self.context = None
