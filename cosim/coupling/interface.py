"""The wheel-rail interface: where each wheel is, the rail-top profile under it, the contact law.

Penetration of wheel i (m, positive = compression), z up and displacements measured from the
static equilibrium on smooth rigid track:
``delta_i = delta0_i + w_rail(x_i) + r(x_i) - z_wheel_i`` where ``delta0`` is the law's static
compression under the wheel's static load and ``r`` the rail-top irregularity.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from cosim.contact import ContactLaw
from cosim.coupling.sides import Wheels


class ContactInterface:
    """Geometry and constitutive law of every wheel-rail contact of the train.

    ``bridge_extent``: the stretch of track (m) where the bridge solver models the rails
    (bridge plus transitions); the track is rigid ground elsewhere.
    """

    def __init__(
        self,
        wheels: Wheels,
        law: ContactLaw,
        irregularity: Callable[[NDArray, NDArray], NDArray],
        front_position: Callable[[float], float],
        bridge_extent: tuple[float, float],
    ) -> None:
        self.wheels = wheels
        self.law = law
        self.irregularity = irregularity
        self.front_position = front_position
        self.delta0 = np.asarray(law.static_compression(wheels.static_loads), dtype=float)
        self.bridge_extent = bridge_extent

    def on_bridge(self, x: NDArray) -> NDArray:
        """Indices of the wheels on the bridge solver's rails (elsewhere: rigid ground)."""
        lo, hi = self.bridge_extent
        return ((x >= lo) & (x <= hi)).nonzero()[0]

    def positions(self, time: float) -> NDArray:
        """Wheel positions along the track at ``time``, m from the bridge start."""
        return self.front_position(time) - self.wheels.offsets

    def path(self, times: Sequence[float]) -> tuple[NDArray, NDArray]:
        """Wheel positions (k, n) at each of ``times`` and the irregularity under them (k, n).

        Row by row the same numbers as :meth:`positions` and :meth:`rail_top` (a profile is a
        pointwise function of position and rail), in one vectorised evaluation.
        """
        fronts = np.array([self.front_position(t) for t in times], dtype=float)
        x = fronts[:, None] - self.wheels.offsets
        rails = np.broadcast_to(self.wheels.rails, x.shape).ravel()
        r = np.asarray(self.irregularity(x.ravel(), rails), dtype=float)
        return x, r.reshape(x.shape)

    def rail_top(self, x: NDArray) -> NDArray:
        """Irregularity under each wheel at positions ``x`` (m)."""
        return np.asarray(self.irregularity(x, self.wheels.rails), dtype=float)

    def penetration(self, z_wheel: NDArray, w_rail: NDArray, r: NDArray) -> NDArray:
        return self.delta0 + w_rail + r - z_wheel
