"""Convergence measures of the implicit iteration, one object per quantity (preCICE style).

A measure sees successive iterates of one interface quantity within a step and says whether
the change between the last two is small: ``|new - old| <= abs_tol + rel_tol * |new|`` for
every component. Its short name becomes a column of the run's iteration table.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


class AbsRelMeasure:
    """Component-wise absolute-or-relative change criterion."""

    def __init__(self, name: str, abs_tol: float, rel_tol: float) -> None:
        if not abs_tol > 0 or not rel_tol > 0:
            raise ValueError(f"{name}: tolerances must be > 0, got abs {abs_tol}, rel {rel_tol}")
        self.name = name
        self.abs_tol = abs_tol
        self.rel_tol = rel_tol
        self.norm = np.inf
        self.worst = -1

    def measure(self, old: NDArray, new: NDArray) -> bool:
        """Record the change from ``old`` to ``new``; True when it is within tolerance."""
        change = np.abs(new - old)
        if change.size == 0:
            self.norm, self.worst = 0.0, -1
            return True
        scaled = change / (self.abs_tol + self.rel_tol * np.abs(new))
        self.worst = int(scaled.argmax())
        self.norm = float(change[self.worst])
        return bool(scaled[self.worst] <= 1.0)
