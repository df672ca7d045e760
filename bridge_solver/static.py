"""Static deflection of the bridge under point loads on its rails (a train standing on it).

Displacements are measured from the dead-load equilibrium, so the bridge's own weight does not
appear: K u = N^T f for the contact forces f alone.
"""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray

from bridge_solver.errors import ModelError
from bridge_solver.linalg import spd_lu
from bridge_solver.loads import RailInterpolator
from bridge_solver.model import BridgeModel

__all__ = ["static_deflection"]

log = logging.getLogger(__name__)


def static_deflection(
    model: BridgeModel, x: NDArray, rail: NDArray, force: NDArray
) -> NDArray[np.float64]:
    """Free-DOF displacements (n_dof,) of ``model`` under vertical ``force`` at ``(x, rail)``."""
    rails = RailInterpolator(model.rails, model.n_dof)
    x, rail = rails.check(x, rail, force)
    F = rails.load_vector(rails.locate(x, rail), np.asarray(force, dtype=float))
    try:
        lu = spd_lu(model.K)
    except RuntimeError as exc:
        msg = f"model {model.name!r}: stiffness K is singular ({exc}); is the bridge supported?"
        raise ModelError(msg) from None
    log.debug("static deflection of %r under %d contacts", model.name, x.size)
    return lu.solve(F)
