"""Cost of the track structure on the reference case: per bridge step, and per coupled step.

1. The bridge stepper alone (``scenarios/shinkansen-viaduct-direct.toml``: 3-block frame viaduct,
   modal to 100 Hz) with each ``track.structure.kind``: microseconds per ``step``,
   ``contact_flexibility`` and ``rail_response`` for the wheels of the 16-car train that are on
   the rails when the first axle is at x = 80 m, moving 75 mm a step, and per coupled step
   (the calls the master makes in one step of two Newton iterations: the repeated step of the
   tracked stepper is lazy); best of 5 runs, and the ratio to the direct rail measured in the
   same run; with the load average.
2. The reference run through the runner (no ROS, MCAP, report) for ``--sim-time`` simulated
   seconds (the train enters the bridge at 1 s), the track kinds interleaved ``--repeat``
   times: loop wall time per simulated time and per step (results.h5 ``wall_time_s``), and the
   median ratio to the direct rail.

The machine is shared: run with one BLAS thread and read the ratios:

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_track.py [--sim-time 2.0]
        [--repeat 2] [--kinds direct slab ballasted]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
import tomllib
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np

from cosim import runner
from cosim.bridge_factory import build_bridge, build_stepper
from cosim.scenario import parse_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
REFERENCE = "shinkansen-viaduct-direct.toml"
KINDS = ("direct", "slab", "ballasted")


def reference(kind: str, sim_time: float | None = None) -> dict:
    """The reference scenario with track ``kind``, without MCAP and report."""
    data = tomllib.loads((SCENARIOS / REFERENCE).read_text())
    data["track"]["structure"] = {**data["track"].get("structure", {}), "kind": kind}
    data["output"] = {**data.get("output", {}), "mcap": False, "report": False}
    if sim_time is not None:
        data["integrator"]["end_time"] = sim_time
    return data


def train_on_rails(front: float, x_lo: float, x_hi: float) -> tuple[np.ndarray, np.ndarray]:
    """Positions and rails of the reference train's wheels between x_lo and x_hi."""
    car = np.array([0.0, 2.5, 17.5, 20.0]) + 2.5
    axles = front - (car[None, :] + 25.0 * np.arange(16)[:, None]).ravel()
    x = np.concatenate([axles, axles])
    rail = np.repeat([0, 1], axles.size)
    on = (x > x_lo) & (x < x_hi)
    return x[on], rail[on]


def best_us(fn: Callable[[int], object], n: int, repeat: int = 5) -> float:
    """Best of ``repeat`` runs of ``n`` calls, microseconds per call."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for k in range(n):
            fn(k)
        best = min(best, time.perf_counter() - t0)
    return best / n * 1e6


def coupled_step(stepper, x: np.ndarray, r: np.ndarray, f: np.ndarray) -> None:
    """The bridge's calls of one coupled step of the master (interface Newton, converged in
    two iterations): flexibility, save, step, rail response, restore, step with other forces,
    rail response, observation."""
    stepper.contact_flexibility(x, r)
    state = stepper.save_state()
    stepper.step(x, r, f)
    stepper.rail_response(x, r)
    stepper.restore_state(state)
    stepper.step(x, r, 1.01 * f)
    stepper.rail_response(x, r)
    stepper.observe()


def _calls(stepper, xs: list[np.ndarray], r: np.ndarray, f: np.ndarray) -> tuple[float, ...]:
    """us per step, contact_flexibility and rail_response along positions ``xs`` (each call at
    new positions), and per coupled step (:func:`coupled_step`)."""
    return (
        best_us(lambda k: stepper.step(xs[k], r, f), 400),
        best_us(lambda k: stepper.contact_flexibility(xs[k], r), 100),
        best_us(lambda k: stepper.rail_response(xs[k], r), 400),
        best_us(lambda k: coupled_step(stepper, xs[k], r, f), 400),
    )


def step_costs(kinds: tuple[str, ...]) -> None:
    """Part 1: the bridge stepper's calls per track kind."""
    print("== bridge stepper alone, reference viaduct (us per call, best of 5); load average "
          + " ".join(f"{x:.2f}" for x in os.getloadavg()))  # fmt: skip
    print(f"{'track':<10} {'coords':>7} {'step':>8} {'flex':>8} {'resp':>8} {'coupled':>8}"
          "  ratios to direct")  # fmt: skip
    base: tuple[float, ...] | None = None
    for kind in kinds:
        scenario = parse_scenario(reference(kind), REFERENCE, base_dir=SCENARIOS)
        model = build_bridge(scenario)
        stepper = build_stepper(scenario, model, scenario.integrator)
        x0, r = train_on_rails(80.0, -19.9, model.length + 19.9)
        f = np.full(x0.size, -55.5e3)
        us = _calls(stepper, [x0 + 0.075 * k for k in range(400)], r, f)
        base = base or us
        n = getattr(stepper, "n_dof", getattr(stepper, "n_modes", 0))
        ratios = " ".join(f"{a / b:5.2f}" for a, b in zip(us, base, strict=True))
        print(f"{kind:<10} {n:>7d} {us[0]:8.1f} {us[1]:8.1f} {us[2]:8.1f} {us[3]:8.1f}  {ratios}"
              f"   ({x0.size} wheels on the rails)")  # fmt: skip


def run_once(data: dict) -> tuple[float, float, int]:
    """Loop wall time (s), simulated time (s) and steps of one run."""
    scenario = parse_scenario(data, REFERENCE, base_dir=SCENARIOS)
    with tempfile.TemporaryDirectory() as tmp:
        outcome = runner.run_scenario(scenario, Path(tmp) / "run", report=False)
        with h5py.File(outcome.results, "r") as f:
            return float(f.attrs["wall_time_s"]), float(f["time"][-1]), int(
                f.attrs["steps_completed"])  # fmt: skip


def run_costs(kinds: tuple[str, ...], sim_time: float, repeat: int) -> None:
    """Part 2: the coupled reference run per track kind, interleaved."""
    print(f"\n== reference run, {sim_time:g} s simulated (loop only, no ROS / report); "
          "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg()))  # fmt: skip
    per: dict[str, list[float]] = {k: [] for k in kinds}
    for rep in range(repeat):
        for kind in kinds:
            wall, sim, steps = run_once(reference(kind, sim_time))
            per[kind].append(wall / steps * 1e6)
            print(f"run {rep + 1} {kind:<10} wall/sim {wall / sim:6.3f}  {1e6 * wall / steps:8.1f}"
                  " us/step")  # fmt: skip
    base = statistics.median(per[kinds[0]])
    for kind in kinds:
        med = statistics.median(per[kind])
        print(f"median {kind:<10} {med:8.1f} us/step, {med / base:5.2f} x {kinds[0]}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-time", type=float, default=2.0, help="simulated s (0: skip)")
    parser.add_argument("--repeat", type=int, default=2, help="runs per track kind")
    parser.add_argument("--kinds", nargs="+", default=list(KINDS), choices=KINDS)
    args = parser.parse_args()
    kinds = tuple(args.kinds)
    step_costs(kinds)
    if args.sim_time > 0:
        run_costs(kinds, args.sim_time, args.repeat)


if __name__ == "__main__":
    main()
