"""From the scenario's bridge and track settings to an assembled model and its stepper."""

from __future__ import annotations

import logging

from bridge_solver.model import BridgeModel
from bridge_solver.models.rail import RailSpec
from cosim.errors import NotImplementedYetError, ScenarioError
from cosim.scenario import (
    ContinuousBridge,
    Integrator,
    Scenario,
    SimplySupportedBridge,
    ViaductBridge,
)

log = logging.getLogger(__name__)


def rail_spec(scenario: Scenario) -> RailSpec:
    """The rail section, embankment foundation and transition length of the scenario."""
    t = scenario.track
    return RailSpec(
        E=t.rail.E,
        area=t.rail.area,
        mass_per_length=t.rail.mass_per_length,
        I=t.rail.inertia,
        foundation_modulus=t.foundation_modulus,
        transition_length=t.transition_length,
    )


def build_bridge(scenario: Scenario, block: int | None = None) -> BridgeModel:
    """Assemble the scenario's bridge with its observation points (``block``: one viaduct block)."""
    b = scenario.bridge
    named = {o.name: o.x for o in scenario.observation if o.x is not None}
    if isinstance(b, SimplySupportedBridge | ContinuousBridge):
        from bridge_solver.models.beams import continuous_beam

        return continuous_beam(
            list(b.spans),
            b.EI,
            b.mass_per_length,
            n_elements=b.elements_per_span * len(b.spans),
            damping_ratio=b.damping_ratio,
            observation_x=named,
            transition=rail_spec(scenario) if scenario.track.transition_length > 0 else None,
            name=scenario.name,
        )
    if isinstance(b, ViaductBridge):
        return _build_viaduct(scenario, b, named, block)
    raise NotImplementedYetError("bridge.kind", b.kind)  # pragma: no cover - schema guards


def _build_viaduct(
    scenario: Scenario, b: ViaductBridge, named: dict[str, float], block: int | None
) -> BridgeModel:
    try:
        if b.model == "frame":
            from bridge_solver.models.viaduct_frame import viaduct_frame as builder
        else:
            from bridge_solver.models.viaduct_solid import viaduct_solid as builder
    except ImportError:
        raise NotImplementedYetError("bridge.model", b.model) from None
    kwargs = {
        "blocks": b.blocks if block is None else 1,
        "damping_ratio": b.damping_ratio,
        "rail": rail_spec(scenario),
        "extra_observation_x": named,
    }
    if b.model == "solid":
        kwargs["mesh_size"] = b.mesh_size
    model = builder(**kwargs)
    if abs(model.length - b.length) > 1e-9 and block is None:
        raise ScenarioError(
            "bridge",
            [("bridge.block_length", f"the design gives {model.length} m, scenario {b.length} m")],
        )
    return model


def build_stepper(scenario: Scenario, model: BridgeModel, integrator: Integrator):
    """The bridge stepper the scenario asks for (modal or full order), at rest at t = 0."""
    b = scenario.bridge
    if b.solver == "modal":
        from bridge_solver.modal import ModalStepper

        return ModalStepper(
            model,
            integrator.dt,
            integrator.alpha,
            max_modes=b.modes.max_modes,
            cutoff_hz=b.modes.cutoff_hz,
            damping_ratio=b.damping_ratio,
        )
    from bridge_solver.full import FullOrderStepper

    return FullOrderStepper(
        model,
        integrator.dt,
        integrator.alpha,
        rayleigh_frequencies_hz=b.rayleigh_frequencies_hz,
        damping_ratio=b.damping_ratio,
    )
