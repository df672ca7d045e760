"""Coupling throughput: wall time per simulated second, co-simulation vs monolithic, iterations.

Prints (never asserts):
1. wall / simulated time of the quick scenario and of the reference scenario
   (scenarios/shinkansen-viaduct-direct.toml, frame viaduct) at dt = 1 ms and 10 ms, shortened to a
   short stretch of simulated time (--sim-time);
2. implicit co-simulation wall time / monolithic (cosim.monolithic) wall time on the same case;
3. mean and largest iterations per step for each acceleration of the implicit scheme.

The wall time of a run is the loop's own (results.h5 ``wall_time_s``: no bridge assembly, eigen
solution or FMU build); the co-simulation/monolithic ratio compares totals, both of which build
the same objects (bridge, cached modes, FMU). On the shared 2-core machine run it with one
BLAS thread: with the default threads a 514-unknown dense solve took 110 ms instead of 7 ms
(oversubscription).

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_coupling.py [--sim-time 0.4]
"""

from __future__ import annotations

import argparse
import copy
import tempfile
import time
import tomllib
from pathlib import Path

import h5py

from cosim.monolithic import run_monolithic
from cosim.runner import run_scenario
from cosim.scenario import parse_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
ACCELERATIONS = ("constant", "aitken", "iqn-ils", "newton")


def load(name: str) -> dict:
    return tomllib.loads((SCENARIOS / name).read_text())


def shortened(data: dict, sim_time: float, dt: float | None = None, **coupling) -> dict:
    data = copy.deepcopy(data)
    data["integrator"]["end_time"] = sim_time
    if dt is not None:
        data["integrator"]["dt"] = dt
    data.setdefault("coupling", {}).update(coupling)
    data["output"] = {**data.get("output", {}), "mcap": False, "report": False}
    return data


def cosim_run(data: dict, label: str) -> dict:
    """Run through the runner; loop wall time, total wall time and iteration counts."""
    scenario = parse_scenario(data, label, base_dir=SCENARIOS)
    with tempfile.TemporaryDirectory() as tmp:
        started = time.perf_counter()
        outcome = run_scenario(scenario, Path(tmp) / "run", report=False)
        total = time.perf_counter() - started
        with h5py.File(outcome.results, "r") as f:
            it = f["coupling/iterations"][1:]
            loop = float(f.attrs["wall_time_s"])
            sim = float(f["time"][-1])
            status = str(f.attrs["status"])
    return {
        "loop": loop, "total": total, "sim": sim, "mean_it": float(it.mean()),
        "max_it": int(it.max()), "status": status,
    }


def mono_run(data: dict, label: str) -> float:
    scenario = parse_scenario(data, label, base_dir=SCENARIOS)
    started = time.perf_counter()
    run_monolithic(scenario)
    return time.perf_counter() - started


def throughput(name: str, data: dict, sim_time: float) -> None:
    print(f"\n== {name}: wall time per simulated second (implicit, newton), {sim_time} s simulated")
    print(f"{'dt (s)':>8} {'steps':>7} {'loop wall (s)':>14} {'wall/sim':>9} {'mean it':>8}")
    for dt in (0.001, 0.01):
        r = cosim_run(shortened(data, sim_time, dt, acceleration="newton"), f"{name}-{dt}")
        steps = round(r["sim"] / dt)
        print(
            f"{dt:>8g} {steps:>7d} {r['loop']:>14.3f} {r['loop'] / r['sim']:>9.3f} "
            f"{r['mean_it']:>8.2f}   {r['status']}"
        )


def versus_monolithic(name: str, data: dict, sim_time: float) -> None:
    print(f"\n== {name}: implicit co-simulation vs monolithic, dt = 1 ms, {sim_time} s simulated")
    case = shortened(data, sim_time, acceleration="newton")
    r = cosim_run(case, f"{name}-cosim")
    mono = mono_run(case, f"{name}-mono")
    print(f"co-simulation (newton) total {r['total']:.3f} s (loop {r['loop']:.3f} s)")
    print(f"monolithic              total {mono:.3f} s")
    print(f"ratio cosim/monolithic (totals) {r['total'] / mono:.3f}")


def iterations(name: str, data: dict, sim_time: float) -> None:
    print(f"\n== {name}: iterations per step by acceleration (default tolerances), dt = 1 ms")
    print(f"{'acceleration':>13} {'mean it':>8} {'max it':>7} {'loop wall (s)':>14}")
    for acc in ACCELERATIONS:
        r = cosim_run(shortened(data, sim_time, acceleration=acc), f"{name}-{acc}")
        print(f"{acc:>13} {r['mean_it']:>8.2f} {r['max_it']:>7d} {r['loop']:>14.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-time", type=float, default=0.6, help="simulated seconds per run")
    parser.add_argument("--skip-viaduct", action="store_true")
    args = parser.parse_args()
    cases = [("quick", load("quick.toml"))]
    if not args.skip_viaduct:
        try:
            import bridge_solver.models.viaduct_frame  # noqa: F401
        except ImportError:
            print("frame viaduct builder missing: reference scenario skipped")
        else:
            ref = load("shinkansen-viaduct-direct.toml")
            # start with the first car 5 m before the rails (transition at -20 m): the short
            # run then covers the train entering the bridge instead of 75 m of rigid track
            ref["motion"]["start_position"] = -22.0
            cases.append(("shinkansen-viaduct", ref))
    for name, data in cases:
        throughput(name, data, args.sim_time)
        versus_monolithic(name, data, args.sim_time)
        iterations(name, data, args.sim_time)


if __name__ == "__main__":
    main()
