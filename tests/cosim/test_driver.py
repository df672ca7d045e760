"""The compiled coupled-step driver (cosim.coupling.driver) against the Python loop.

Both solve the same discrete equations with the same iteration in the same order; they differ
only in the order of a few sums (a modal load, a dot product, an LU with pivoting instead of
LAPACK's blocked one), so every signal of a run must agree to round-off: 1e-9 of the signal's
largest magnitude is about 1e5 times the double precision epsilon, room for the round-off of
a few thousand steps of a stable recursion, and far below the coupling tolerance (1e-3 N in
forces of ~6e4 N: 1.7e-8). Iteration counts must be identical. The driver's faults must give
the Python loop's messages at the same step. The co-simulation against the monolithic
solution (tests/cosim/test_coupling.py) runs the compiled driver for its modal newton cases:
checked here too.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import h5py
import numpy as np
import pytest

from bridge_solver.modal import ModalStepper
from cosim.errors import ScenarioError
from cosim.runner import run_scenario
from cosim.scenario import parse_scenario
from tests.cosim.conftest import MODELS

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
QUICK = SCENARIOS / "quick.toml"
REL = 1e-9
"""Largest difference between the drivers relative to a signal's largest magnitude (see the
module docstring)."""


def _quick(**changes) -> dict:
    data = tomllib.loads(QUICK.read_text())
    data["output"] = {"mcap": False, "report": False}
    for key, value in changes.items():
        data[key] = {**data.get(key, {}), **value}
    return data


def _viaduct_two_cars(structure: str | None = None) -> dict:
    """2 cars onto the 3-block frame viaduct of the reference case, 40 modes, irregular rail
    (the case of tests/cosim/test_coupling.py), the rail on the deck (the direct rail's
    scenario) or on a track ``structure`` (its default values)."""
    data = tomllib.loads((SCENARIOS / "shinkansen-viaduct-direct.toml").read_text())
    if structure is not None:
        data["track"]["structure"] = {"kind": structure}
    data["vehicle"]["cars"] = 2
    data["bridge"]["modes"] = {"max_modes": 40}
    data["motion"]["start_position"] = -22.0
    data["integrator"]["end_time"] = 0.6
    data["output"] = {"mcap": False, "report": False}
    return data


def _run(data: dict, out: Path, driver: str):
    data = json.loads(json.dumps(data))
    data.setdefault("coupling", {})["driver"] = driver
    outcome = run_scenario(parse_scenario(data, f"test-{driver}", base_dir=SCENARIOS), out,
                           report=False)  # fmt: skip
    with h5py.File(outcome.results) as f:
        values = {}
        f.visititems(
            lambda name, obj: values.__setitem__(name, obj[()])
            if isinstance(obj, h5py.Dataset) and obj.dtype.kind in "fiu"
            else None
        )
        attrs = dict(f.attrs)
    return outcome, values, attrs


def _assert_same_run(compiled: dict, python: dict) -> None:
    assert compiled.keys() == python.keys()
    np.testing.assert_array_equal(compiled["coupling/iterations"], python["coupling/iterations"])
    for name, ref in python.items():
        got = compiled[name]
        assert got.shape == ref.shape, name
        if name == "coupling/residual":
            # the last force change of a converged step: itself round-off of ~1e5 N forces
            assert np.max(np.abs(got - ref), initial=0.0) < 1e-6, name
            continue
        scale = np.max(np.abs(ref), initial=0.0, where=np.isfinite(ref))
        diff = np.max(np.abs(got - ref), initial=0.0, where=np.isfinite(ref))
        assert diff <= REL * scale, (name, diff, scale)
        np.testing.assert_array_equal(np.isfinite(got), np.isfinite(ref), err_msg=name)


CASES = {
    "quick": lambda: _quick(),
    "quick-hertz": lambda: _quick(contact={"law": "hertz", "wheel_radius": 0.43}),
    "quick-linear-bump": lambda: _quick(
        contact={"law": "linear", "stiffness": 1.0e9},
        # a 0.2 mm, 1 m bump at midspan: forces swing, no wheel lifts off
        track={"irregularity": {"kind": "bump", "position": 12.0, "length": 1.0,
                                "height": 2e-4}},
    ),
    "viaduct-2-cars": _viaduct_two_cars,
    # the tracked modal stepper: a full step, lazy repeats, the correction after convergence
    "viaduct-2-cars-slab": lambda: _viaduct_two_cars("slab"),
    "viaduct-2-cars-ballasted": lambda: _viaduct_two_cars("ballasted"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_compiled_driver_equals_the_python_loop(case: str, tmp_path: Path) -> None:
    data = CASES[case]()
    out_c, compiled, attrs_c = _run(data, tmp_path / "compiled", "compiled")
    out_p, python, attrs_p = _run(data, tmp_path / "python", "python")
    assert out_c.error is None and out_p.error is None
    assert attrs_c["coupling_driver"] == "compiled" and attrs_p["coupling_driver"] == "python"
    assert attrs_c["status"] == attrs_p["status"] == "completed"
    # the case exercises the coupling: wheels on the bridge, forces away from static
    assert np.ptp(python["contact/force"]) > 1e3
    _assert_same_run(compiled, python)


def test_auto_runs_the_compiled_driver_for_the_monolithic_equivalence_cases(tmp_path):
    # tests/cosim/test_coupling.py compares the newton runs of its modal cases with the
    # monolithic solution (1e-6): those runs are the compiled driver's
    data = _quick()
    data["integrator"]["end_time"] = 0.05
    _, _, attrs = _run(data, tmp_path / "run", "auto")
    assert attrs["coupling_driver"] == "compiled"


def test_a_third_party_fmi2_fmu_in_kn_and_mm_runs_compiled_as_in_python(
    pythonfmu_fmus: dict[str, Path], tmp_path: Path
) -> None:
    data = _quick()
    data["vehicle"] = {"kind": "fmu", "path": str(pythonfmu_fmus["quarter_car"]),
                       "mapping": str(MODELS / "quarter_car.toml")}  # fmt: skip
    data["contact"] = {"law": "linear", "stiffness": 5.0e7}
    data["integrator"]["end_time"] = 0.6
    out_c, compiled, attrs = _run(data, tmp_path / "compiled", "compiled")
    out_p, python, _ = _run(data, tmp_path / "python", "python")
    assert out_c.error is None and out_p.error is None and attrs["coupling_driver"] == "compiled"
    assert np.ptp(python["contact/wheel_z"]) > 1e-4  # m: the hub moves on the span
    _assert_same_run(compiled, python)


def test_configurations_it_does_not_cover_run_in_python_and_say_why(tmp_path: Path) -> None:
    data = _quick(coupling={"acceleration": "aitken"})
    data["integrator"]["end_time"] = 0.05
    _, _, attrs = _run(data, tmp_path / "auto", "auto")
    assert attrs["coupling_driver"] == "python"
    assert "aitken" in attrs["coupling_driver_reason"]
    with pytest.raises(ScenarioError, match=r"coupling\.driver.*aitken"):
        _run(data, tmp_path / "compiled", "compiled")


def test_a_full_order_bridge_with_its_track_runs_in_python_and_says_why(tmp_path: Path) -> None:
    data = _quick(bridge={"solver": "full", "rayleigh_frequencies_hz": [5.0, 50.0]},
                  track={"structure": {"kind": "slab"}})  # fmt: skip
    data["integrator"]["end_time"] = 0.05
    _, _, attrs = _run(data, tmp_path / "auto", "auto")
    assert attrs["coupling_driver"] == "python"
    assert "full-order bridge with its track" in attrs["coupling_driver_reason"]


# --------------------------------------------------------------------------- faults


def _same_failure(data: dict, tmp_path: Path) -> str:
    out_c, compiled, attrs_c = _run(data, tmp_path / "compiled", "compiled")
    out_p, python, attrs_p = _run(data, tmp_path / "python", "python")
    assert out_c.error is not None and out_p.error is not None
    assert type(out_c.error) is type(out_p.error)
    assert str(out_c.error) == str(out_p.error)
    assert attrs_c["status"] == attrs_p["status"]
    assert attrs_c["steps_completed"] == attrs_p["steps_completed"] > 0
    _assert_same_run(compiled, python)
    return str(out_c.error)


def test_non_convergence_stops_both_drivers_at_the_same_step(tmp_path: Path) -> None:
    # one iteration cannot meet the tolerance once a wheel is on the span (t > 0.167 s)
    data = _quick(coupling={"max_iterations": 1})
    data["integrator"]["end_time"] = 0.4
    assert "did not converge at step" in _same_failure(data, tmp_path)


def test_non_convergence_on_a_tracked_bridge_stops_both_drivers_at_the_same_step(tmp_path):
    # on the slab track the wheels reach the modelled rails at 0.03 s: one iteration is
    # not enough there (the repeat that would converge is lazy)
    data = _viaduct_two_cars("slab")
    data["coupling"] = {**data["coupling"], "max_iterations": 1}
    assert "did not converge at step" in _same_failure(data, tmp_path)


def test_the_divergence_guard_stops_both_drivers_at_the_same_step(tmp_path: Path) -> None:
    # the quick case's midspan reaches ~0.8 m/s^2 (83 Gal): a 0.3 m/s^2 bound is passed
    # mid-block, so the observers after the guard must not see that step either
    data = _quick(coupling={"guard": {"max_acceleration": 0.3}})
    assert "diverged at t = " in _same_failure(data, tmp_path)


def test_non_finite_rail_motion_stops_both_drivers_at_the_same_step(tmp_path, monkeypatch):
    original = ModalStepper.__init__

    def poisoned(self, *args, **kwargs):
        original(self, *args, **kwargs)
        # NaN mode shapes along the elements from x = 12 m: the first wheel to get there
        # has a non-finite rail displacement (the kernels read these coefficients)
        _, x0_rows, _, _ = self._rails.search_table
        self._poly[x0_rows >= 12.0] = np.nan

    monkeypatch.setattr(ModalStepper, "__init__", poisoned)
    msg = _same_failure(_quick(), tmp_path)
    assert "non-finite wheel or rail displacement at t = " in msg


def test_non_finite_rail_motion_on_a_tracked_bridge_stops_both_drivers_at_the_same_step(
    tmp_path, monkeypatch
):
    from bridge_solver.tracked import TrackedStepper

    original = TrackedStepper.__init__

    def poisoned(self, *args, **kwargs):
        original(self, *args, **kwargs)
        # NaN Hermite coefficients of the track's rail elements from x = 12 m (the driver
        # locates the contacts with these tables too)
        _, x0_rows, _, _ = self._rails.search_table
        self._rails.local_power_coefficients[x0_rows >= 12.0] = np.nan

    monkeypatch.setattr(TrackedStepper, "__init__", poisoned)
    msg = _same_failure(_viaduct_two_cars("slab"), tmp_path)
    assert "non-finite wheel or rail displacement at t = " in msg


# --------------------------------------------------------------------------- observers


class _StepObserver:
    """A per-step observer (no record_block): what it sees of every step."""

    def __init__(self) -> None:
        self.steps: list[int] = []
        self.cars: list[np.ndarray] = []
        self.obs: list[np.ndarray] = []

    def record(self, step, time, x, result, bridge, vehicle) -> None:
        self.steps.append(step)
        self.cars.append(vehicle.car_accelerations())
        self.obs.append(bridge.observe()[2])


def test_per_step_observers_see_every_step_of_a_block(tmp_path: Path) -> None:
    data = _quick()
    data["integrator"]["end_time"] = 0.4
    data["coupling"] = {"driver": "compiled"}
    observer = _StepObserver()
    outcome = run_scenario(parse_scenario(data, "obs", base_dir=SCENARIOS), tmp_path / "c",
                           report=False, extra_observers=[observer])  # fmt: skip
    assert outcome.error is None
    with h5py.File(outcome.results) as f:
        assert f.attrs["coupling_driver"] == "compiled"
        n = f["time"].size - 1
        np.testing.assert_array_equal(np.array(observer.cars), f["vehicle/car_acceleration"][1:])
        np.testing.assert_array_equal(np.array(observer.obs)[:, 0],
                                      f["observation/midspan/acceleration"][1:])  # fmt: skip
    assert observer.steps == list(range(1, n + 1))
    # under "auto" such an observer needs the Python loop
    data["coupling"] = {"driver": "auto"}
    run_scenario(parse_scenario(data, "obs", base_dir=SCENARIOS), tmp_path / "a",
                 report=False, extra_observers=[_StepObserver()])  # fmt: skip
    with h5py.File(tmp_path / "a" / "results.h5") as f:
        assert f.attrs["coupling_driver"] == "python"
        assert "_StepObserver" in f.attrs["coupling_driver_reason"]


@pytest.mark.parametrize(
    ("parameter", "words"),
    [("nan_after", "is not finite"), ("fail_after", "fmi2DoStep at t = 0.1 s returned")],
)
def test_a_failing_third_party_fmu_stops_both_drivers_with_its_own_message(
    pythonfmu_fmus: dict[str, Path], tmp_path: Path, parameter: str, words: str
) -> None:
    # the quarter car's test switches (fmu_models/quarter_car.py): a NaN output, or a step
    # that returns fmi2Discard, from t = 0.1 s on
    data = _quick()
    data["vehicle"] = {"kind": "fmu", "path": str(pythonfmu_fmus["quarter_car"]),
                       "mapping": str(MODELS / "quarter_car.toml"),
                       "parameters": {parameter: 0.1}}  # fmt: skip
    data["contact"] = {"law": "linear", "stiffness": 5.0e7}
    data["integrator"]["end_time"] = 0.3
    assert words in _same_failure(data, tmp_path)


def test_validate_says_which_driver_will_run(capsys) -> None:
    from cosim.cli import main

    assert main(["validate", str(QUICK)]) == 0
    assert "coupling driver: compiled" in capsys.readouterr().out
    assert main(["validate", str(QUICK), "--set", "coupling.acceleration='aitken'"]) == 0
    out = capsys.readouterr().out
    assert "coupling driver: python (the compiled driver does not cover acceleration" in out


def test_the_recorder_writes_the_same_file_from_blocks_as_from_steps(tmp_path: Path) -> None:
    from bridge_solver.model import ObservationPoint
    from cosim.coupling.driver import RowBridge, RowVehicle, StepBlock
    from cosim.results import ResultsRecorder
    from tests.cosim.results_synthetic import train_wheels

    wheels = train_wheels(2)
    points = (ObservationPoint("a", 12.0, 0.0, 0.0, 0), ObservationPoint("b", 6.0, 0.0, 0.0, 1))
    n, w, rng = 300, wheels.n, np.random.default_rng(7)
    times = np.arange(1, n + 1) * 1e-3
    forces = wheels.static_loads * (1.0 + 0.5 * rng.standard_normal((n, w)))
    forces = np.maximum(forces, 0.0)  # some wheels off: contact-loss events
    block = StepBlock(
        1, times, rng.standard_normal((n, w)), forces, rng.standard_normal((n, w)) * 1e-5,
        rng.standard_normal((n, w)), rng.standard_normal((n, w)), rng.standard_normal((n, w)),
        rng.integers(1, 5, n), rng.random(n), rng.standard_normal((n, 3, 2)),
        rng.standard_normal((n, 2, 3)),
    )  # fmt: skip
    assert np.any(forces == 0.0)
    files = {}
    for how in ("steps", "blocks"):
        # 16-row buffers: the blocks of 37 cross the recorder's buffer boundaries
        rec = ResultsRecorder(tmp_path / f"{how}.h5", n, wheels, points, 2, {}, block_bytes=1)
        rec.set_initial(np.zeros(w), np.zeros(w))
        if how == "steps":
            for i in range(n):
                rec.record(i + 1, float(times[i]), block.x[i], block.result(i),
                           RowBridge(block, i), RowVehicle(block, i))  # fmt: skip
        else:
            for start in range(0, n, 37):
                rec.record_block(block.rows_slice(start, min(start + 37, n)))
        assert rec.completed == n and rec.total_iterations == int(block.iterations.sum())
        files[how] = rec.close("completed")
    with h5py.File(files["steps"]) as a, h5py.File(files["blocks"]) as b:
        names = []
        a.visititems(lambda name, obj: names.append(name) if isinstance(obj, h5py.Dataset)
                     else None)  # fmt: skip
        assert "contact/loss_events" in names and a["contact/loss_events"].size > 0
        for name in names:
            np.testing.assert_array_equal(a[name][()], b[name][()], err_msg=name)
