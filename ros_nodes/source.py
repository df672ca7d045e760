"""The protocol between a running co-simulation and the simulation node, plus a synthetic source.

A *sample source* is what the master co-simulation hands to the ROS side: an iterable that
yields one :class:`Sample` per accepted solver step, in increasing simulated time, and says up
front which observation points (and car bodies) it will report so that publishers can be
created and matched before the first message.

Accelerations are *kinematic* accelerations of the material point in the sensor frame
(x along the track, y lateral, z up), in m/s^2, without gravity: the sensor model adds the
specific-force contribution of gravity (see :mod:`ros_nodes.sensor`).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from typing import NamedTuple, Protocol, runtime_checkable

Vector3 = tuple[float, float, float]


class StepDiagnostics(NamedTuple):
    """Convergence figures of one coupled step, published on /diagnostics."""

    iterations: int
    residual: float
    contact_losses: int


class Sample(NamedTuple):
    """Everything the simulation node publishes for one solver step.

    Attributes:
        t: simulated time in s (strictly increasing from one sample to the next).
        points: observation-point name -> (ax, ay, az) in m/s^2, gravity excluded.
        car_bodies: car index k (1-based) -> car-body (ax, ay, az) in m/s^2, or None.
        diagnostics: coupling figures of this step, or None.
    """

    t: float
    points: Mapping[str, Vector3]
    car_bodies: Mapping[int, Vector3] | None = None
    diagnostics: StepDiagnostics | None = None


@runtime_checkable
class SampleSource(Protocol):
    """What the simulation node consumes; the master's run implements it.

    ``point_names`` and ``car_indices`` must be known before iteration starts and every
    yielded sample must report exactly these points (and these cars, when it reports cars).
    """

    @property
    def dt(self) -> float:
        """Nominal solver step in s (the input rate of the sensors' anti-alias filters)."""
        ...

    @property
    def point_names(self) -> Sequence[str]: ...

    @property
    def car_indices(self) -> Sequence[int]: ...

    def __iter__(self) -> Iterator[Sample]: ...


class SineComponent(NamedTuple):
    """One term ``amplitude * sin(2 pi frequency t + phase)`` of a synthetic vertical signal."""

    amplitude: float
    frequency: float
    phase: float = 0.0


class SineSource:
    """Synthetic source: vertical accelerations as sums of sinusoids, fixed solver step.

    Used by tests and benchmarks in place of a real run; a pure function of its arguments.

    Args:
        components: point name -> sinusoidal terms of its vertical acceleration (m/s^2, Hz, rad).
        dt: solver step in s.
        n_steps: number of steps; sample i is at t = (i + 1) * dt.
        car_indices: cars whose body acceleration is reported (a 1 Hz, 0.1 m/s^2 sine).
        diagnostics: attach synthetic StepDiagnostics to each sample.
    """

    def __init__(
        self,
        components: Mapping[str, Sequence[SineComponent]],
        *,
        dt: float,
        n_steps: int,
        car_indices: Sequence[int] = (),
        diagnostics: bool = False,
    ) -> None:
        if not components:
            raise ValueError("SineSource.components is empty: give at least one point")
        if not dt > 0.0:
            raise ValueError(f"SineSource.dt = {dt!r}, must be > 0")
        if n_steps < 1:
            raise ValueError(f"SineSource.n_steps = {n_steps!r}, must be >= 1")
        self._components = {k: tuple(SineComponent(*c) for c in v) for k, v in components.items()}
        self._dt = dt
        self.n_steps = n_steps
        self._cars = tuple(car_indices)
        self._diagnostics = diagnostics

    @property
    def dt(self) -> float:
        return self._dt

    @property
    def point_names(self) -> Sequence[str]:
        return tuple(self._components)

    @property
    def car_indices(self) -> Sequence[int]:
        return self._cars

    def vertical(self, name: str, t: float) -> float:
        """Closed-form vertical acceleration of point ``name`` at time ``t``."""
        return sum(
            c.amplitude * math.sin(2.0 * math.pi * c.frequency * t + c.phase)
            for c in self._components[name]
        )

    def __iter__(self) -> Iterator[Sample]:
        for i in range(self.n_steps):
            t = (i + 1) * self._dt
            points = {name: (0.0, 0.0, self.vertical(name, t)) for name in self._components}
            cars = None
            if self._cars:
                az = 0.1 * math.sin(2.0 * math.pi * 1.0 * t)
                cars = {k: (0.0, 0.0, az) for k in self._cars}
            diag = StepDiagnostics(3, 1e-9, 0) if self._diagnostics else None
            yield Sample(t, points, cars, diag)
