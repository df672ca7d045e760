"""Prescribed longitudinal motion of the train front, in closed form.

Positions are the front axle's (or the train front's: whatever reference the scenario's axle
offsets are measured from) coordinate ``x`` along the track, in the bridge's frame (m, 0 at
the start of the bridge, negative on the approach); time ``t`` in s from the start of the run.

Kinds: :class:`ConstantSpeed`; :class:`Braking` at constant deceleration from a given time or
position down to standstill (the speed never becomes negative; the train then stays where it
stopped). Both evaluate position and speed vectorised and invert position to time, which gives
the end time of a run (:func:`last_axle_leaves`, :func:`end_time`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosim.track.errors import MotionError


class TrainMotion(Protocol):
    """Closed-form front position and speed."""

    def position(self, t: ArrayLike) -> NDArray[np.float64]:
        """Front position (m) at times ``t`` (s)."""
        ...

    def speed(self, t: ArrayLike) -> NDArray[np.float64]:
        """Speed (m/s, >= 0) at times ``t`` (s)."""
        ...

    def time_at(self, x: float) -> float:
        """First time (s) at which the front reaches position ``x`` (m)."""
        ...


def _number(name: str, value: float, *, positive: bool = False, nonneg: bool = False) -> float:
    v = float(value)
    if not math.isfinite(v) or (positive and v <= 0.0) or (nonneg and v < 0.0):
        cond = " and > 0" if positive else " and >= 0" if nonneg else ""
        msg = f"{name} = {value!r}: must be finite{cond}"
        raise MotionError(msg)
    return v


@dataclass(frozen=True)
class ConstantSpeed:
    """``x(t) = x0 + v t``."""

    speed0: float
    x0: float

    def __post_init__(self) -> None:
        _number("speed", self.speed0, positive=True)
        _number("x0", self.x0)

    def position(self, t: ArrayLike) -> NDArray[np.float64]:
        """``x0 + v t``."""
        return self.x0 + self.speed0 * np.asarray(t, dtype=float)

    def speed(self, t: ArrayLike) -> NDArray[np.float64]:
        """``v`` at every time."""
        return np.full(np.shape(t), self.speed0)

    def time_at(self, x: float) -> float:
        """``(x - x0) / v``; raises if ``x`` lies behind the start position."""
        if x < self.x0:
            msg = f"position {x!r} m lies behind the train's start x0 = {self.x0!r} m"
            raise MotionError(msg)
        return (x - self.x0) / self.speed0


@dataclass(frozen=True)
class Braking:
    """Constant speed ``speed0`` from ``x0``, then deceleration ``deceleration`` to standstill.

    Braking starts at ``t_brake`` (s) or when the front reaches ``x_brake`` (m): give exactly
    one. With ``tau = t - t_b`` after the start of braking::

        x = x_b + v0 tau - a tau^2 / 2,  v = v0 - a tau     for 0 <= tau <= v0 / a
        x = x_b + v0^2 / (2 a),          v = 0              afterwards
    """

    speed0: float
    x0: float
    deceleration: float
    t_brake: float | None = None
    x_brake: float | None = None

    def __post_init__(self) -> None:
        _number("speed", self.speed0, positive=True)
        _number("x0", self.x0)
        _number("deceleration", self.deceleration, positive=True)
        if (self.t_brake is None) == (self.x_brake is None):
            msg = "braking: give exactly one of t_brake (s) or x_brake (m)"
            raise MotionError(msg)
        if self.t_brake is not None:
            _number("t_brake", self.t_brake, nonneg=True)
        else:
            xb = _number("x_brake", self.x_brake)  # type: ignore[arg-type]
            if xb < self.x0:
                msg = f"x_brake = {xb!r} m: must be >= the start position x0 = {self.x0!r} m"
                raise MotionError(msg)

    @property
    def brake_time(self) -> float:
        """Time (s) at which braking starts."""
        if self.t_brake is not None:
            return float(self.t_brake)
        return (float(self.x_brake) - self.x0) / self.speed0  # type: ignore[arg-type]

    @property
    def brake_position(self) -> float:
        """Front position (m) at which braking starts."""
        return self.x0 + self.speed0 * self.brake_time

    @property
    def stop_time(self) -> float:
        """Time (s) of standstill: ``t_b + v0 / a``."""
        return self.brake_time + self.speed0 / self.deceleration

    @property
    def stop_position(self) -> float:
        """Front position (m) at standstill: ``x_b + v0^2 / (2 a)``."""
        return self.brake_position + self.speed0**2 / (2.0 * self.deceleration)

    def _tau(self, t: ArrayLike) -> NDArray[np.float64]:
        return np.clip(
            np.asarray(t, dtype=float) - self.brake_time, 0.0, self.speed0 / self.deceleration
        )

    def position(self, t: ArrayLike) -> NDArray[np.float64]:
        """Constant speed before braking, parabola while braking, stop position after."""
        ta = np.asarray(t, dtype=float)
        tau = self._tau(ta)
        before = self.x0 + self.speed0 * np.minimum(ta, self.brake_time)
        return before + self.speed0 * tau - 0.5 * self.deceleration * tau**2

    def speed(self, t: ArrayLike) -> NDArray[np.float64]:
        """``v0`` before braking, ``v0 - a tau`` while braking, 0 after the stop."""
        return self.speed0 - self.deceleration * self._tau(t)

    def time_at(self, x: float) -> float:
        """First time at which the front reaches ``x``.

        Raises:
            MotionError: ``x`` behind the start or beyond the stop position.
        """
        if x < self.x0:
            msg = f"position {x!r} m lies behind the train's start x0 = {self.x0!r} m"
            raise MotionError(msg)
        if x <= self.brake_position:
            return (x - self.x0) / self.speed0
        if x > self.stop_position:
            msg = (
                f"position {x!r} m is never reached: the train stops at "
                f"{self.stop_position!r} m at t = {self.stop_time!r} s"
            )
            raise MotionError(msg)
        s = x - self.brake_position
        v0, a = self.speed0, self.deceleration
        # root of a tau^2/2 - v0 tau + s = 0 in the cancellation-free form
        tau = 2.0 * s / (v0 + math.sqrt(max(v0 * v0 - 2.0 * a * s, 0.0)))
        return self.brake_time + tau


def last_axle_leaves(motion: TrainMotion, last_axle_offset: float, bridge_end: float) -> float:
    """Time (s) at which the last axle passes ``bridge_end`` (m).

    ``last_axle_offset`` (m, >= 0) is the distance from the reference point of ``motion`` back
    to the last axle, so that axle is at ``x_front - last_axle_offset``.

    Raises:
        MotionError: the train stops before its last axle leaves the bridge.
    """
    offset = _number("last_axle_offset", last_axle_offset, nonneg=True)
    try:
        return motion.time_at(float(bridge_end) + offset)
    except MotionError as exc:
        msg = f"the last axle never leaves the bridge (end {bridge_end!r} m): {exc}"
        raise MotionError(msg) from None


def end_time(
    motion: TrainMotion, last_axle_offset: float, bridge_end: float, free_vibration: float
) -> float:
    """Run end time: the last axle leaves the bridge, then ``free_vibration`` s (>= 0)."""
    extra = _number("free_vibration", free_vibration, nonneg=True)
    return last_axle_leaves(motion, last_axle_offset, bridge_end) + extra


#: Scenario name -> motion class.
MOTIONS: dict[str, type[ConstantSpeed] | type[Braking]] = {
    "constant": ConstantSpeed,
    "braking": Braking,
}
