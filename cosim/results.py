"""The results file of a run: HDF5 (h5py), one self-describing file per run.

HDF5 because it holds many large numeric arrays with their units and metadata in one file,
is written incrementally without loading everything, and is read by h5py, MATLAB, pandas and
HDFView alike. Layout (every dataset has a ``unit`` attribute):

- ``/time`` (s); root attributes: scenario name and text, versions, git revision, status.
- ``/observation/<point>/{displacement,velocity,acceleration}`` with x, y, z attributes.
- ``/contact/{force,penetration,wheel_z,wheel_vz,rail_w,position}`` (steps x wheels),
  ``/contact/loss_events`` (time, wheel, duration, largest gap), ``load_reduction_max``.
- ``/wheels/{offset,rail,static_load}``; ``/vehicle/car_acceleration`` (steps x cars x 3).
- ``/coupling/{iterations,residual}`` per step.

The recorder keeps arrays in memory and writes them on ``close``, which the runner calls in a
``finally``: a run that fails mid-way leaves a valid file with every completed step and
``status`` saying what happened.
"""

from __future__ import annotations

import datetime as _dt
import subprocess
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from numpy.typing import NDArray

from bridge_solver.model import ObservationPoint
from bridge_solver.stepping import BridgeStepper
from cosim.contact import ContactLossRecorder
from cosim.coupling.schemes import StepResult
from cosim.coupling.sides import ForceDrivenVehicle, Wheels


def git_revision(root: Path | None = None) -> str:
    """The code's git revision (with ``-dirty`` when modified), or ``unknown``."""
    root = root or Path(__file__).resolve().parents[1]
    try:
        rev = subprocess.run(
            ["git", "-C", str(root), "describe", "--always", "--dirty", "--abbrev=12"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return rev or "unknown"


class ResultsRecorder:
    """Observer of the coupling loop that collects every step and writes the HDF5 file."""

    def __init__(
        self,
        path: Path,
        n_steps: int,
        wheels: Wheels,
        points: tuple[ObservationPoint, ...],
        n_cars: int,
        metadata: dict[str, Any],
    ) -> None:
        self.path = path
        self.wheels = wheels
        self.points = points
        self.metadata = metadata
        n, w, p = n_steps + 1, wheels.n, len(points)
        self.time = np.zeros(n)
        self.obs = np.zeros((3, n, p))
        self.force = np.zeros((n, w))
        self.force[0] = wheels.static_loads
        self.penetration = np.zeros((n, w))
        self.wheel_z = np.zeros((n, w))
        self.wheel_vz = np.zeros((n, w))
        self.rail_w = np.zeros((n, w))
        self.position = np.zeros((n, w))
        self.car_acc = np.zeros((n, n_cars, 3))
        self.iterations = np.zeros(n, dtype=np.int32)
        self.residual = np.zeros(n)
        self.losses = ContactLossRecorder(wheels.static_loads)
        self.completed = 0

    def set_initial(
        self,
        x0: NDArray,
        penetration0: NDArray,
        forces0: NDArray | None = None,
        bridge: BridgeStepper | None = None,
    ) -> None:
        """The state at t = 0 (step 0): positions, penetrations, forces, bridge response."""
        self.position[0] = x0
        self.penetration[0] = penetration0
        if forces0 is not None:
            self.force[0] = forces0
        if bridge is not None and self.points:
            d, v, a = bridge.observe()
            self.obs[0, 0], self.obs[1, 0], self.obs[2, 0] = d, v, a

    def record(
        self,
        step: int,
        time: float,
        x: NDArray,
        result: StepResult,
        bridge: BridgeStepper,
        vehicle: ForceDrivenVehicle,
    ) -> None:
        self.time[step] = time
        if self.points:
            d, v, a = bridge.observe()
            self.obs[0, step], self.obs[1, step], self.obs[2, step] = d, v, a
        self.force[step] = result.forces
        self.penetration[step] = result.penetration
        self.wheel_z[step] = result.z_wheel
        self.wheel_vz[step] = result.v_wheel
        self.rail_w[step] = result.w_rail
        self.position[step] = x
        self.car_acc[step] = vehicle.car_accelerations()
        self.iterations[step] = result.iterations
        self.residual[step] = result.residual
        self.losses.record(time, result.forces, result.penetration)
        self.completed = step

    def close(self, status: str) -> Path:
        """Write everything recorded so far; ``status`` says how the run ended."""
        n = self.completed + 1
        events = self.losses.finish()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with h5py.File(self.path, "w") as f:
            for key, value in self.metadata.items():
                f.attrs[key] = value
            f.attrs["status"] = status
            f.attrs["steps_completed"] = self.completed
            f.attrs["written"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
            _put(f, "time", self.time[:n], "s")
            for j, point in enumerate(self.points):
                g = f.create_group(f"observation/{point.name}")
                g.attrs.update({"x": point.x, "y": point.y, "z": point.z})
                for k, (quantity, unit) in enumerate(
                    (("displacement", "m"), ("velocity", "m/s"), ("acceleration", "m/s^2"))
                ):
                    _put(g, quantity, self.obs[k, :n, j], unit)
            c = f.create_group("contact")
            _put(c, "force", self.force[:n], "N")
            _put(c, "penetration", self.penetration[:n], "m")
            _put(c, "wheel_z", self.wheel_z[:n], "m")
            _put(c, "wheel_vz", self.wheel_vz[:n], "m/s")
            _put(c, "rail_w", self.rail_w[:n], "m")
            _put(c, "position", self.position[:n], "m")
            reduction = np.maximum(self.losses.max_load_reduction, 0.0)
            _put(c, "load_reduction_max", reduction, "1")
            table = np.array(
                [(e.t_loss, e.wheel, e.duration, e.max_gap) for e in events],
                dtype=[("time", "f8"), ("wheel", "i4"), ("duration", "f8"), ("largest_gap", "f8")],
            )
            c.create_dataset("loss_events", data=table)
            w = f.create_group("wheels")
            _put(w, "offset", self.wheels.offsets, "m")
            _put(w, "rail", self.wheels.rails, "1")
            _put(w, "static_load", self.wheels.static_loads, "N")
            _put(f, "vehicle/car_acceleration", self.car_acc[:n], "m/s^2")
            _put(f, "coupling/iterations", self.iterations[:n], "1")
            _put(f, "coupling/residual", self.residual[:n], "N")
        return self.path


def _put(group: h5py.Group, name: str, data: NDArray, unit: str) -> None:
    ds = group.create_dataset(name, data=data, compression="gzip", compression_opts=1, shuffle=True)
    ds.attrs["unit"] = unit
