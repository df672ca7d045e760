"""From the scenario's coupling settings to a scheme: the one place that maps names to objects.

Tables, not if-chains: :data:`ACCELERATIONS` maps ``coupling.acceleration`` to a constructor
taking the scenario's coupling settings, :data:`SCHEMES` maps ``coupling.scheme`` to the scheme
class, :data:`PORTS` maps the vehicle's declared port kind to its evaluation strategy.

:func:`plan_coupling` decides what will actually run before anything runs, so that
``cosim validate`` can say it: the implicit scheme needs a vehicle that can roll back; a vehicle
that cannot is run with the explicit Gauss-Seidel scheme only with communication sub-steps that
keep it stable (:mod:`cosim.coupling.stability`), or refused with what the FMU lacks. Explicit
schemes asked for by the user get the same sub-stepping.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from cosim.coupling.accel import (
    Acceleration,
    AitkenAcceleration,
    ConstantRelaxation,
    InterfaceNewton,
    IQNILSAcceleration,
)
from cosim.coupling.convergence import AbsRelMeasure
from cosim.coupling.errors import CouplingConfigError
from cosim.coupling.ports import DisplacementPort, ForcePort, Port
from cosim.coupling.schemes import GaussSeidelScheme, ImplicitScheme, JacobiScheme
from cosim.coupling.stability import GROWTH_BUDGET, stable_substeps

__all__ = [
    "ACCELERATIONS",
    "PORTS",
    "SCHEMES",
    "CouplingPlan",
    "build_scheme",
    "plan_coupling",
    "unsprung_masses",
]

log = logging.getLogger(__name__)

ACCELERATIONS: dict[str, Callable[[Any], Acceleration]] = {
    "constant": lambda c: ConstantRelaxation(c.relaxation),
    "aitken": lambda c: AitkenAcceleration(c.relaxation),
    "iqn-ils": lambda c: IQNILSAcceleration(c.iqn_relaxation, c.iqn_reuse, c.iqn_filter),
    "newton": lambda c: InterfaceNewton(),
}
"""``coupling.acceleration`` -> constructor of the scenario's ``coupling`` settings."""

SCHEMES = {
    "implicit": ImplicitScheme,
    "jacobi": JacobiScheme,
    "gauss-seidel": GaussSeidelScheme,
}

PORTS: dict[str, Callable[..., Port]] = {
    "force-driven": lambda vehicle, bridge, interface, speed, alpha: ForcePort(
        vehicle, bridge, interface
    ),
    "displacement-driven": DisplacementPort,
}
"""The vehicle's port kind -> its evaluation strategy ``(vehicle, bridge, interface, speed,
alpha)``."""


@dataclass(frozen=True)
class CouplingPlan:
    """What the run will do, decided before it starts (printed by ``cosim validate``)."""

    scheme: str
    acceleration: str | None
    """None for the explicit schemes."""
    substeps: int
    """Communication sub-steps per ``integrator.dt`` (1 for the implicit scheme)."""
    reason: str
    """Why this configuration (empty when it is exactly the scenario's)."""

    def describe(self) -> str:
        text = self.scheme + (f" with {self.acceleration}" if self.acceleration else "")
        if self.substeps > 1:
            text += f", {self.substeps} communication sub-steps per step"
        return text + (f" ({self.reason})" if self.reason else "")


def unsprung_masses(
    vehicle: Any,
    dt: float,
    alpha: float,
    fresh: Callable[[], Any] | None = None,
) -> np.ndarray | None:
    """Each wheel's unsprung mass (kg) from the vehicle's step compliance, or None.

    Over one HHT-alpha step a free mass ``m`` moves ``(1+alpha) beta dt^2 / m`` per unit of the
    force at the step's end; the suspension adds a relative ``k beta dt^2 / m`` (below 1e-3
    for a primary spring at dt = 1 ms), so ``m = (1+alpha) beta dt^2 / S_ii``.

    The compliance comes from the vehicle (directional derivatives or finite differences with
    rollback); for an FMU that offers neither, ``fresh`` (a factory of new, initialised
    instances) gives it by stepping two new instances once, at the static loads and with every
    load raised by 0.1 %: within one step a wheel's response to the other wheels' forces passes
    through the suspension and is of a higher order in dt, so the difference is the diagonal.
    """
    try:
        s = np.diag(np.asarray(vehicle.compliance(dt), dtype=float))
    except Exception as exc:  # an FMU that cannot give it: no rollback, no derivatives
        log.info("no step compliance from the vehicle: %s", exc)
        s = None if fresh is None else _probe_compliance(fresh, vehicle.wheels.static_loads, dt)
    if s is None or not np.all(np.isfinite(s)) or not np.all(s > 0):
        return None
    beta = 0.25 * (1.0 - alpha) ** 2
    return (1.0 + alpha) * beta * dt**2 / s


def _probe_compliance(
    fresh: Callable[[], Any], static_loads: np.ndarray, dt: float
) -> np.ndarray | None:
    """Diagonal step compliance from two fresh instances (see :func:`unsprung_masses`)."""
    loads = np.asarray(static_loads, dtype=float)
    change = 1e-3 * loads
    z = []
    for forces in (loads, loads + change):
        probe = fresh()
        try:
            probe.step(dt, forces)
            z.append(np.array(probe.wheel_motion()[0], dtype=float))
        except Exception as exc:
            log.info("compliance probe failed: %s", exc)
            return None
        finally:
            probe.close()
    return (z[1] - z[0]) / change


def _explicit_substeps(
    scheme: str, vehicle: Any, contact_stiffness: np.ndarray, dt: float, alpha: float,
    n_steps: int, fresh: Callable[[], Any] | None,
) -> tuple[int | None, str]:  # fmt: skip
    masses = unsprung_masses(vehicle, dt, alpha, fresh)
    if masses is None:
        return None, (
            "its unsprung mass cannot be inferred: the FMU gives no step compliance "
            "(providesDirectionalDerivative with a step-ahead mapping, or canGetAndSetFMUstate "
            "for finite differences)"
        )
    # the fastest contact mode: stiffest contact on the lightest wheel
    k, m = float(np.max(contact_stiffness)), float(np.min(masses))
    n = stable_substeps(scheme, k, m, dt, n_steps, alpha)
    f = math.sqrt(k / m) / (2 * math.pi)
    if n is None:
        return None, f"the wheel-on-contact mode at {f:.0f} Hz needs more than 1000 sub-steps"
    return n, (
        f"wheel-on-contact mode {f:.0f} Hz: explicit coupling grows it by at most "
        f"{GROWTH_BUDGET:g}x over the run with {n} sub-step(s) of {dt / n:.3g} s"
    )


def plan_coupling(
    coupling: Any,
    vehicle: Any,
    contact_stiffness: np.ndarray,
    dt: float,
    alpha: float,
    n_steps: int,
    scheme_is_explicit_choice: bool,
    fresh: Callable[[], Any] | None = None,
) -> CouplingPlan:
    """Decide scheme, acceleration and sub-steps for this vehicle (see the module docstring).

    ``contact_stiffness``: the law's tangent at each wheel's static load (N/m).
    ``scheme_is_explicit_choice``: the scenario names ``coupling.scheme`` itself (then an
    implicit scheme with a vehicle that cannot roll back is refused rather than replaced).
    ``fresh``: a factory of new vehicle instances, to probe a vehicle that cannot give its
    step compliance otherwise.

    Raises:
        CouplingConfigError: no stable configuration exists for this vehicle.
    """
    name = coupling.scheme
    reason = ""
    if name == "implicit":
        if vehicle.capabilities.can_rollback:
            return CouplingPlan("implicit", coupling.acceleration, 1, "")
        if scheme_is_explicit_choice:
            raise CouplingConfigError(
                "coupling.scheme = 'implicit' needs a vehicle FMU that can roll back "
                "(canGetAndSetFMUstate is false); leave coupling.scheme out to let the master "
                "choose a stable explicit configuration"
            )
        name = "gauss-seidel"
        reason = "the vehicle FMU cannot roll back (canGetAndSetFMUstate is false)"
    n, why = _explicit_substeps(name, vehicle, contact_stiffness, dt, alpha, n_steps, fresh)
    if n is None:
        lead = reason or f"coupling.scheme = {name!r}"
        raise CouplingConfigError(f"{lead}: no stable explicit coupling: {why}")
    requested = coupling.substeps
    if requested is not None and requested != n:
        if requested < n:
            # The undamped model is conservative: a damped vehicle may be stable with fewer.
            # The user's choice stands; the divergence guard stops the run if it is not.
            why = (
                f"coupling.substeps = {requested} is below the {n} the undamped stability "
                f"model asks for ({why}); the divergence guard watches the run"
            )
            log.warning("coupling: %s", why)
        else:
            why = f"coupling.substeps = {requested} (at least {n} needed: {why})"
        n = requested
    return CouplingPlan(name, None, n, "; ".join(r for r in (reason, why) if r))


def build_scheme(
    plan: CouplingPlan,
    coupling: Any,
    vehicle: Any,
    bridge: Any,
    interface: Any,
    speed: Callable[[float], float],
    alpha: float,
):
    """The scheme object of ``plan`` for this vehicle's port kind."""
    port = PORTS[vehicle.capabilities.port](vehicle, bridge, interface, speed, alpha)
    if plan.scheme != "implicit":
        return SCHEMES[plan.scheme](port)
    tol = coupling.tolerance
    measures = [
        AbsRelMeasure("force", tol.force_abs, tol.force_rel),
        AbsRelMeasure(port.displacement_name, tol.displacement_abs, tol.displacement_rel),
    ]
    return ImplicitScheme(
        port, ACCELERATIONS[coupling.acceleration](coupling), measures, coupling.max_iterations
    )
