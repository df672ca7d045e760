"""``cosim run --ros``: the run publishes its sensor streams while a recorder writes MCAP.

The co-simulation runs in this process exactly as without ROS (same code, same results, same
errors); an observer hands each step's accelerations to the simulation node's process through
a pipe, in batches (``ros_nodes.feed``). The node (sensor models, publishing) and the recorder
(``run.mcap``) are separate processes, so publishing and recording overlap with stepping
(``ros_nodes.launch.RosLaunch``). If the node or the recorder fails, the run goes on and keeps
its results; the failure is reported with what ``run.mcap`` holds.
"""

from __future__ import annotations

import functools
import logging
import multiprocessing
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cosim.errors import CosimError
from cosim.scenario import BuiltinVehicle, RosSettings, Scenario, SensorModel

log = logging.getLogger(__name__)


class RosRunError(CosimError):
    """The ROS side of a run failed (the run itself may have completed); one line."""

    exit_code = 1


class RosRunInterrupted(RosRunError):
    """SIGINT/SIGTERM stopped a ``--ros`` run; results and MCAP keep what was computed."""

    exit_code = 130


def sensor_specs(scenario: Scenario) -> dict:
    """The scenario's sensor model for every observation point (and car body), in ros_nodes'
    terms; frame ids are ``<point>_imu`` and ``car<k>_body_imu`` (ros_nodes.messages)."""
    from ros_nodes.messages import car_frame, point_frame
    from ros_nodes.sensor import STANDARD_GRAVITY, SensorSpec

    s: SensorModel = scenario.output.sensor

    def spec(frame: str, seed: int) -> SensorSpec:
        return SensorSpec(
            frame_id=frame,
            rate_hz=s.rate_hz,
            noise_density_ug=s.noise_density / (STANDARD_GRAVITY * 1e-6),
            bias_m_s2=(0.0, 0.0, s.bias),
            full_scale_m_s2=s.range,
            bits=s.bits or None,
            dropout_probability=s.dropout,
            seed=seed,
        )

    points = scenario.observation
    specs = {o.name: spec(point_frame(o.name), s.seed + i) for i, o in enumerate(points)}
    for k in _car_indices(scenario):
        specs[f"car{k}"] = spec(car_frame(k), s.seed + len(points) + k - 1)
    return specs


def _car_indices(scenario: Scenario) -> list[int]:
    v = scenario.vehicle
    if not scenario.output.ros.publish_cars or not isinstance(v, BuiltinVehicle):
        return []
    return list(range(1, v.cars + 1))


class FeedObserver:
    """Run-loop observer: each converged step's observation-point (and car-body) vertical
    accelerations and coupling figures go to the node's feed. If the node stops reading, the
    run goes on and :attr:`lost_at` is the simulated time of the first step not sent."""

    def __init__(self, writer: Any, with_cars: bool, latch: Any) -> None:
        self._writer = writer
        self._cars = with_cars
        self._latch = latch
        self.lost_at: float | None = None

    def record(self, step, time, x, result, bridge, vehicle) -> None:
        from ros_nodes.feed import FeedClosed

        if self.lost_at is not None:
            return
        cars = vehicle.car_accelerations()[:, 0] if self._cars else None
        latch = self._latch
        latch.armed = False  # a signal during the send is taken at the next step
        try:
            self._writer.push(float(time), bridge.observe()[2], cars, int(result.iterations),
                              float(result.residual), int(np.count_nonzero(result.forces <= 0.0)))
        except FeedClosed:
            first = self._writer.unsent_from_t
            self.lost_at = float(time) if first is None else first
            log.warning("the ROS simulation node stopped reading at t = %.6g s", self.lost_at)
        if latch.received:
            raise KeyboardInterrupt(latch.signalled)
        latch.armed = True

    def loop_finished(self, status: str) -> None:
        """The loop is over (the runner calls this before the report): a completed run's last
        steps and the end marker go to the node now, so publishing the rest, the
        acknowledgements and the recorder's close overlap the report instead of following it.
        Any other end is left to :func:`run_with_recording`, which knows how it ended."""
        if status != "completed" or self.lost_at is not None:
            return
        latch = self._latch
        armed, latch.armed = latch.armed, False  # a signal now is taken after the report
        self._writer.finish("completed")
        latch.armed = armed and not latch.received

    def record_block(self, block) -> None:
        """:meth:`record` for a block of steps (the compiled driver's), sent as one slice."""
        from ros_nodes.feed import FeedClosed

        if self.lost_at is not None or block.rows == 0:
            return
        rows = slice(0, block.rows)
        latch = self._latch
        latch.armed = False  # a signal during the send is taken after the block
        try:
            self._writer.push_block(
                block.times[rows], block.observation[rows, 2],
                block.car_acceleration[rows, :, 0] if self._cars else None,
                block.iterations[rows], block.residual[rows],
                np.count_nonzero(block.forces[rows] <= 0.0, axis=1),
            )  # fmt: skip
        except FeedClosed:
            first = self._writer.unsent_from_t
            self.lost_at = float(block.times[0]) if first is None else first
            log.warning("the ROS simulation node stopped reading at t = %.6g s", self.lost_at)
        if latch.received:
            raise KeyboardInterrupt(latch.signalled)
        latch.armed = True


@dataclass
class RosRunSettings:
    """Choices of one ``--ros`` run that are not part of the scenario's physics."""

    domain: Any
    """ros_nodes.launch.DomainChoice."""
    settings: RosSettings


def resolve_settings(
    scenario: Scenario,
    domain: int | None = None,
    qos: str | None = None,
    real_time_factor: float | None = None,
) -> RosRunSettings:
    """The scenario's ``output.ros`` with the command line's overrides, and the domain."""
    from ros_nodes.launch import resolve_domain

    ros = scenario.output.ros
    changes: dict[str, Any] = {}
    if qos is not None:
        changes["qos"] = qos
    if real_time_factor is not None:
        changes["real_time_factor"] = real_time_factor
    if changes:
        ros = ros.model_copy(update=changes)
    return RosRunSettings(resolve_domain(domain, ros.domain), ros)


def run_with_recording(
    scenario: Scenario,
    run_dir: Path,
    scenario_text: str,
    choice: RosRunSettings,
    *,
    progress: Callable[[int, int, float], None] | None = None,
) -> tuple[Any, Any]:
    """Run ``scenario`` into ``run_dir`` while the node publishes and the recorder writes
    ``run.mcap``; return (cosim.runner.RunOutcome, ros_nodes.launch.RosRunResult).

    Raises:
        RosRunInterrupted: SIGINT/SIGTERM; results.h5 and run.mcap keep what was computed.
        ros_nodes.errors.LaunchError: the node or the recorder could not start.
        KeyboardInterrupt is never raised; other errors of the run propagate as without ROS.
    """
    from cosim.runner import run_scenario
    from ros_nodes.feed import FeedSource, FeedWriter, feed_pipe
    from ros_nodes.launch import RosLaunch, SignalLatch
    from ros_nodes.node_config import SimulationConfig

    ros = choice.settings
    names = [o.name for o in scenario.observation]
    cars = _car_indices(scenario)
    mcap = run_dir / "run.mcap"
    receive, send = feed_pipe(multiprocessing.get_context("spawn"),
                              large=ros.real_time_factor is None)
    # a partial of a ros_nodes class: unpickling it in the node's process imports nothing of
    # cosim (this module's scenario types cost that process ~0.15 s of CPU to import)
    source = functools.partial(FeedSource, receive, scenario.integrator.dt, names, cars)
    config = SimulationConfig(sensors=sensor_specs(scenario), publish_cars=bool(cars),
                              real_time_factor=ros.real_time_factor, qos=ros.qos,
                              sensor_subscribers=ros.sensor_subscribers)
    launch = RosLaunch(source, mcap, config=config, domain=choice.domain,
                       discovery=ros.discovery, recorder_log=run_dir / "recorder.log",
                       topic_types=_topic_types(names, cars) if ros.qos == "reliable" else None)
    writer = FeedWriter(send, len(names), len(cars))
    outcome = None
    with SignalLatch() as latch:
        launch.start(wait_ready=False)
        receive.close()  # the node's process holds its own copy
        observer = FeedObserver(writer, bool(cars), latch)
        status = "failed before its first step"  # an exception of the run's set-up propagates
        try:
            if latch.received:
                status = "interrupted"
            else:
                latch.armed = True
                # the report's own process imports while the run steps, as without ROS
                outcome = run_scenario(scenario, run_dir=run_dir, scenario_text=scenario_text,
                                       progress=progress, extra_observers=[observer],
                                       overlap_report=True)
                status = "completed" if outcome.error is None else f"failed: {outcome.error}"
        except KeyboardInterrupt:
            status = "interrupted"
        finally:
            latch.armed = False
            writer.finish(status)
            seen = len(latch.received)
            if status != "interrupted":  # the node publishes what it has (paced: in time)
                launch.wait(should_stop=lambda: len(latch.received) > seen)
            stopping = status == "interrupted" or len(latch.received) > seen
            result = launch.stop(grace_s=2.0 if stopping else 30.0)
    if status == "interrupted" or latch.received:
        results = run_dir / "results.h5"
        kept = f"results so far in {results}" if results.is_file() else "no results written"
        error = RosRunInterrupted(f"interrupted by {latch.signalled or 'SIGINT'}: {kept}; "
                                f"{result.describe()}")
        error.exit_code = 143 if latch.signalled == "SIGTERM" else 130  # as without ROS
        raise error
    if observer.lost_at is not None:
        result.problems.insert(0, f"publishing stopped at t = {observer.lost_at:.6g} s")
    log.info("recorded %s: %s", mcap, result.simulation.published)
    return outcome, result


def _topic_types(names: list[str], cars: list[int]) -> dict[str, str]:
    """Every topic the node publishes for these points and cars, and its type."""
    from ros_nodes.messages import car_topic, point_topic
    from ros_nodes.node_config import CLOCK_TOPIC, DIAGNOSTICS_TOPIC

    imu = "sensor_msgs/msg/Imu"
    return {CLOCK_TOPIC: "rosgraph_msgs/msg/Clock", **{point_topic(n): imu for n in names},
            **{car_topic(k): imu for k in cars},
            DIAGNOSTICS_TOPIC: "diagnostic_msgs/msg/DiagnosticArray"}


__all__ = ["FeedObserver", "RosRunError", "RosRunInterrupted", "resolve_settings",
           "run_with_recording", "sensor_specs"]
