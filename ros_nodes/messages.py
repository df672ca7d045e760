"""Turn observer samples into ROS messages (no I/O here): Imu, Clock, DiagnosticArray, topics."""

from __future__ import annotations

import re

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

from ros_nodes.errors import RosGraphError
from ros_nodes.source import StepDiagnostics

_NAME_OK = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def ros_name(name: str) -> str:
    """A point name as a ROS name token: every character outside [A-Za-z0-9_] becomes '_'.

    ``'point-1'`` -> ``'point_1'``; raises RosGraphError when nothing valid remains.
    """
    token = re.sub(r"[^A-Za-z0-9_]", "_", name)
    if not _NAME_OK.match(token):
        raise RosGraphError(f"observation point {name!r} gives the invalid ROS name {token!r}")
    return token


def point_topic(name: str) -> str:
    """Topic of an observation point: ``/bridge/<point>/imu``."""
    return f"/bridge/{ros_name(name)}/imu"


def point_frame(name: str) -> str:
    """Default frame of an observation point's sensor: ``<point>_imu``."""
    return f"{ros_name(name)}_imu"


def car_topic(k: int) -> str:
    """Topic of car k's body IMU: ``/train/car<k>/imu``."""
    return f"/train/car{k}/imu"


def car_frame(k: int) -> str:
    """Default frame of car k's body sensor."""
    return f"car{k}_body_imu"


def stamp(t_ns: int) -> Time:
    """builtin_interfaces/Time from integer ns (t >= 0)."""
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nsec)


def to_ns(t: float) -> int:
    """Simulated time in s -> integer ns, rounded to the nearest ns."""
    return round(t * 1e9)


def clock(t_ns: int) -> Clock:
    """rosgraph_msgs/Clock at t_ns."""
    return Clock(clock=stamp(t_ns))


def imu(t_ns: int, frame_id: str, acc: tuple[float, float, float], variance: float) -> Imu:
    """sensor_msgs/Imu with linear acceleration only.

    Orientation and angular velocity are not measured: their covariance[0] = -1 (REP-145).
    The linear-acceleration covariance is diagonal with the sensor model's per-axis variance
    (all zeros, "unknown", for an ideal sensor).
    """
    msg = Imu()
    msg.header.stamp = stamp(t_ns)
    msg.header.frame_id = frame_id
    msg.orientation_covariance[0] = -1.0
    msg.angular_velocity_covariance[0] = -1.0
    msg.linear_acceleration.x = float(acc[0])
    msg.linear_acceleration.y = float(acc[1])
    msg.linear_acceleration.z = float(acc[2])
    if variance > 0.0:
        cov = msg.linear_acceleration_covariance
        cov[0] = cov[4] = cov[8] = variance
    return msg


def diagnostics(t_ns: int, diag: StepDiagnostics) -> DiagnosticArray:
    """diagnostic_msgs/DiagnosticArray with one status ``cosim/coupling`` for the step.

    Level WARN when wheel-rail contacts were lost during the step, OK otherwise.
    """
    status = DiagnosticStatus(
        level=DiagnosticStatus.WARN if diag.contact_losses > 0 else DiagnosticStatus.OK,
        name="cosim/coupling",
        hardware_id="cosim",
        message="contact lost" if diag.contact_losses > 0 else "converged",
        values=[
            KeyValue(key="iterations", value=str(int(diag.iterations))),
            KeyValue(key="residual", value=repr(float(diag.residual))),
            KeyValue(key="contact_losses", value=str(int(diag.contact_losses))),
        ],
    )
    array = DiagnosticArray(status=[status])
    array.header.stamp = stamp(t_ns)
    return array
