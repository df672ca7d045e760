"""Wheel-rail normal contact laws (penalty, compression only), vectorised over wheels.

Every law maps the penetration ``delta`` (m; positive = compression, negative = gap) of each
wheel to the contact force ``F`` (N, >= 0, pressing wheel and rail apart) and its derivative
``dF/ddelta`` (N/m), which the interface-Newton coupling needs. In a gap both are zero: the
contact cannot pull.

The master measures wheel displacements from the static equilibrium, so it forms the
penetration as ``delta = delta0 + z_rail + r - z_wheel`` (z up, ``r`` the rail-top
irregularity) with ``delta0 = law.static_compression(P0)`` for the static wheel load ``P0``.

Hertz constant (Zhai's formula for the vertical wheel-rail contact, quoted in W. Zhai,
*Vehicle-Track Coupled Dynamics: Theory and Applications*, Springer 2020, and
W. Zhai, K. Wang, C. Cai, "Fundamentals of vehicle-track coupled dynamics", Vehicle System
Dynamics 47(11), 2009, 1349-1376)::

    F = (delta / G) ** 1.5,   G = 4.57e-8 * R ** -0.149   m / N^(2/3)   (conical tread)
                              G = 3.86e-8 * R ** -0.115   m / N^(2/3)   (worn tread)

with the wheel radius ``R`` in m.
"""

from __future__ import annotations

import math
from typing import ClassVar, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosim.contact.errors import ContactError

#: Zhai's coefficients ``(c, e)`` of ``G = c * R**e`` per wheel tread profile.
HERTZ_PROFILES: dict[str, tuple[float, float]] = {
    "conical": (4.57e-8, -0.149),
    "worn": (3.86e-8, -0.115),
}


def _positive(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """``value`` as a float array, checked finite and > 0 (error names ``name``)."""
    arr = np.asarray(value, dtype=float)
    if arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        msg = f"{name} = {value!r}: must be finite and > 0"
        raise ContactError(msg)
    return arr


def _penetration(delta: ArrayLike) -> NDArray[np.float64]:
    arr = np.asarray(delta, dtype=float)
    # a sum is finite iff every term is (short of overflow, which the full test then clears)
    if not math.isfinite(float(np.add.reduce(arr, axis=None))) and not np.all(np.isfinite(arr)):
        bad = np.flatnonzero(~np.isfinite(arr.ravel()))
        msg = f"penetration delta is not finite at wheel index(es) {bad.tolist()}"
        raise ContactError(msg)
    return arr


def _check_shapes(per_wheel: NDArray[np.float64], delta: NDArray[np.float64]) -> None:
    if per_wheel.shape == delta.shape or per_wheel.ndim == 0:
        return
    try:
        np.broadcast_shapes(per_wheel.shape, delta.shape)
    except ValueError:
        msg = (
            f"penetration delta has shape {delta.shape} but the law has per-wheel parameters "
            f"of shape {per_wheel.shape}"
        )
        raise ContactError(msg) from None


def hertz_constant(radius: float, profile: str = "conical") -> float:
    """Zhai's Hertz contact constant ``G`` (m/N^(2/3)) for wheel radius ``radius`` (m).

    Raises:
        ContactError: radius not finite and > 0, or unknown ``profile``.
    """
    if profile not in HERTZ_PROFILES:
        msg = f"hertz profile = {profile!r}: must be one of {sorted(HERTZ_PROFILES)}"
        raise ContactError(msg)
    r = float(_positive("radius", radius))
    c, e = HERTZ_PROFILES[profile]
    return c * r**e


class ContactLaw(Protocol):
    """What the master needs from a normal contact law."""

    name: ClassVar[str]

    def force(self, delta: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Contact force (N, >= 0) and dF/ddelta (N/m) for penetrations ``delta`` (m)."""
        ...

    def static_compression(self, static_load: ArrayLike) -> NDArray[np.float64]:
        """Penetration (m) at which the law carries ``static_load`` (N)."""
        ...


class LinearPenalty:
    """``F = k * max(delta, 0)``: a linear penalty spring that cannot pull.

    Args:
        stiffness: k in N/m, scalar or one per wheel.
    """

    name: ClassVar[str] = "linear"

    def __init__(self, stiffness: ArrayLike) -> None:
        self.stiffness = _positive("stiffness", stiffness)

    def force(self, delta: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Force and tangent stiffness; both zero in a gap (delta <= 0)."""
        d = _penetration(delta)
        _check_shapes(self.stiffness, d)
        closed = d > 0.0
        return np.where(closed, self.stiffness * d, 0.0), np.where(closed, self.stiffness, 0.0)

    def static_compression(self, static_load: ArrayLike) -> NDArray[np.float64]:
        """``P0 / k``."""
        return _positive("static_load", static_load) / self.stiffness


class LinearisedHertz(LinearPenalty):
    """A linear penalty spring with the tangent stiffness of the Hertz law at the static load.

    ``k = dF/ddelta`` of ``F = (delta/G)^1.5`` at ``F = P0``: ``k = 1.5 * P0**(1/3) / G``. The
    spring passes through the origin (``F = k * max(delta, 0)``, so ``delta0 = P0 / k``), which
    is the usual linearisation in train-bridge interaction models; it is not the tangent line
    through the Hertz static point.

    Args:
        static_load: P0 in N, scalar or one per wheel.
        radius: wheel radius in m (for Zhai's ``G``), unless ``G`` is given.
        profile: ``"conical"`` or ``"worn"`` (Zhai's two formulas for ``G``).
        G: Hertz constant in m/N^(2/3), overriding ``radius``/``profile``.
    """

    name: ClassVar[str] = "linearised-hertz"

    def __init__(
        self,
        static_load: ArrayLike,
        radius: float | None = None,
        profile: str = "conical",
        G: float | None = None,
    ) -> None:
        self.G = _hertz_G(radius, profile, G)
        self.static_load = _positive("static_load", static_load)
        super().__init__(1.5 * np.cbrt(self.static_load) / self.G)


class Hertz:
    """The nonlinear Hertz law ``F = (max(delta, 0) / G) ** 1.5``.

    Args:
        radius: wheel radius in m (for Zhai's ``G``), unless ``G`` is given.
        profile: ``"conical"`` or ``"worn"`` (Zhai's two formulas for ``G``).
        G: Hertz constant in m/N^(2/3), overriding ``radius``/``profile``.
    """

    name: ClassVar[str] = "hertz"

    def __init__(
        self, radius: float | None = None, profile: str = "conical", G: float | None = None
    ) -> None:
        self.G = _hertz_G(radius, profile, G)

    def force(self, delta: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``F = (d/G)^1.5`` and ``dF/dd = 1.5 d^0.5 / G^1.5`` for d > 0, else 0."""
        d = np.maximum(_penetration(delta), 0.0)
        root = np.sqrt(d / self.G)
        return root**3, 1.5 * root / self.G

    def static_compression(self, static_load: ArrayLike) -> NDArray[np.float64]:
        """``G * P0**(2/3)``."""
        return self.G * _positive("static_load", static_load) ** (2.0 / 3.0)


def _hertz_G(radius: float | None, profile: str, G: float | None) -> float:
    if G is not None:
        return float(_positive("G", G))
    if radius is None:
        msg = "hertz contact: give the wheel radius (m) or the Hertz constant G (m/N^(2/3))"
        raise ContactError(msg)
    return hertz_constant(radius, profile)


#: Scenario name -> contact law class.
CONTACT_LAWS: dict[str, type[LinearPenalty] | type[Hertz]] = {
    cls.name: cls for cls in (LinearPenalty, LinearisedHertz, Hertz)
}


def make_contact_law(name: str, **params: object) -> ContactLaw:
    """Build the law registered as ``name`` from keyword parameters.

    Raises:
        ContactError: unknown name (lists the known ones) or parameters the law does not take.
    """
    if name not in CONTACT_LAWS:
        msg = f"contact law = {name!r}: must be one of {sorted(CONTACT_LAWS)}"
        raise ContactError(msg)
    try:
        return CONTACT_LAWS[name](**params)  # type: ignore[arg-type]
    except TypeError as exc:
        msg = f"contact law {name!r}: {exc}"
        raise ContactError(msg) from None
