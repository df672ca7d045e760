"""Tests of cosim.track.motion against the closed forms of uniform and braked motion."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.track import MOTIONS, Braking, ConstantSpeed, MotionError, end_time, last_axle_leaves

# Reference case (shinkansen-case.md): 75 m/s, the train front 75 m before the 74 m bridge.
V0, X0, BRIDGE = 75.0, -75.0, 74.0
# Last axle behind the train front: 15 cars of 25 m plus, in the 16th car, the rear axle at
# c + x1 + x2 = 12.5 + 8.75 + 1.25 = 22.5 m behind the car front (Table 1): 397.5 m.
LAST_AXLE = 15 * 25.0 + 22.5


def test_constant_speed() -> None:
    m = ConstantSpeed(V0, X0)
    t = np.array([0.0, 1.0, 2.5])
    np.testing.assert_allclose(m.position(t), [-75.0, 0.0, 112.5])
    np.testing.assert_array_equal(m.speed(t), V0)
    assert m.time_at(BRIDGE) == pytest.approx(149.0 / 75.0)


def test_last_axle_leaves_reference_case() -> None:
    # Front must reach 74 + 397.5 = 471.5 m: t = (471.5 + 75) / 75 = 7.28667 s ("the 16 cars
    # cross in about seven seconds").
    m = ConstantSpeed(V0, X0)
    assert last_axle_leaves(m, LAST_AXLE, BRIDGE) == pytest.approx(546.5 / 75.0, rel=1e-14)
    assert end_time(m, LAST_AXLE, BRIDGE, 2.0) == pytest.approx(546.5 / 75.0 + 2.0, rel=1e-14)


def test_braking_from_time_closed_form() -> None:
    # Brake at a = 1.2 m/s^2 from t_b = 2 s: x_b = -75 + 150 = 75 m; s = v0 tau - a tau^2/2;
    # stop after v0/a = 62.5 s at x_b + v0^2/(2a) = 75 + 2343.75 = 2418.75 m.
    a, tb = 1.2, 2.0
    m = Braking(V0, X0, a, t_brake=tb)
    tau = np.array([0.0, 1.0, 10.0, 30.0, 62.5])
    np.testing.assert_allclose(m.position(tb + tau), 75.0 + V0 * tau - 0.5 * a * tau**2)
    np.testing.assert_allclose(m.speed(tb + tau), V0 - a * tau, atol=1e-12)
    assert m.stop_time == pytest.approx(tb + V0 / a)
    assert m.stop_position == pytest.approx(2418.75)
    after = np.array([64.5, 100.0, 1e4])
    np.testing.assert_allclose(m.position(after), 2418.75)
    np.testing.assert_array_equal(m.speed(after), 0.0)
    np.testing.assert_allclose(m.position(np.array([0.0, 1.0])), [-75.0, 0.0])


def test_braking_from_position() -> None:
    # Brake at x_b = 0 (bridge start): t_b = 75/75 = 1 s.
    m = Braking(V0, X0, 2.0, x_brake=0.0)
    assert m.brake_time == pytest.approx(1.0)
    assert m.position(1.0 + 5.0) == pytest.approx(75.0 * 5.0 - 0.5 * 2.0 * 25.0)
    assert m.stop_time == pytest.approx(1.0 + 37.5)


def test_speed_is_derivative_of_position() -> None:
    m = Braking(V0, X0, 1.5, t_brake=0.7)
    t = np.linspace(0.05, 60.0, 400)
    h = 1e-5  # position is piecewise quadratic: central differences are exact off the kinks
    fd = (m.position(t + h) - m.position(t - h)) / (2 * h)
    away = (np.abs(t - m.brake_time) > h) & (np.abs(t - m.stop_time) > h)
    np.testing.assert_allclose(fd[away], m.speed(t)[away], atol=1e-6)
    assert np.all(m.speed(np.linspace(-1, 200, 1000)) >= 0.0)


def test_time_at_inverts_position() -> None:
    m = Braking(V0, X0, 0.8, x_brake=30.0)
    x = np.array([-75.0, 0.0, 30.0, 100.0, 1000.0, m.stop_position])
    t = np.array([m.time_at(xi) for xi in x])
    np.testing.assert_allclose(m.position(t), x, rtol=1e-12, atol=1e-9)


def test_train_stopping_on_bridge_has_no_exit_time() -> None:
    # Stops 75^2 / (2 * 10) = 281.25 m after braking at 0: the last axle (397.5 m behind) never
    # passes 74 m.
    m = Braking(V0, X0, 10.0, x_brake=0.0)
    with pytest.raises(MotionError, match=r"last axle never leaves the bridge .* stops at 281.25"):
        last_axle_leaves(m, LAST_AXLE, BRIDGE)


def test_motion_errors() -> None:
    with pytest.raises(MotionError, match=r"speed = 0.0: must be finite and > 0"):
        ConstantSpeed(0.0, X0)
    with pytest.raises(MotionError, match=r"exactly one of t_brake"):
        Braking(V0, X0, 1.0)
    with pytest.raises(MotionError, match=r"exactly one of t_brake"):
        Braking(V0, X0, 1.0, t_brake=1.0, x_brake=0.0)
    with pytest.raises(MotionError, match=r"deceleration = -1.0"):
        Braking(V0, X0, -1.0, t_brake=1.0)
    with pytest.raises(MotionError, match=r"x_brake = -100.0 m: must be >= the start"):
        Braking(V0, X0, 1.0, x_brake=-100.0)
    with pytest.raises(MotionError, match=r"free_vibration = -1.0"):
        end_time(ConstantSpeed(V0, X0), LAST_AXLE, BRIDGE, -1.0)
    with pytest.raises(MotionError, match=r"behind the train's start"):
        ConstantSpeed(V0, X0).time_at(-80.0)
    assert set(MOTIONS) == {"constant", "braking"}
