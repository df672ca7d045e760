"""Per-step cost of the coupled loop: the compiled driver against the Python loop.

For each case the same run is prepared twice (fresh FMU and bridge) and its coupling loop
(no observers: the arithmetic of the coupled steps and the prescribed path) is timed with
the Python loop (``coupling.driver = "python"``) and the compiled driver, side by side. Printed
per case: steps, iterations per step, CPU and wall time per step for both paths, their ratio,
wall / simulated time, and the flop count of one coupled step as the driver does it (counted
from the sizes: modes, wheels on the bridge, distinct contacts, iterations) with the floor
it implies (modal bridges; "-" for a bridge with its track, whose count is not modelled).

``reference`` is the reference case (since issue 13 on the slab track); ``viaduct-*`` are
the direct rail's (``shinkansen-viaduct-direct.toml``, the reference before), and
``viaduct-ballasted`` that case on the ballasted track (its default values).

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_driver.py            # all cases
    python benchmarks/bench_driver.py --case reference --steps 3000

The machine is shared: compare the two columns of one run (they ran one after the other);
the load average is printed with the figures.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from cosim.coupling.config import build_scheme
from cosim.coupling.driver import BlockDriver
from cosim.coupling.loop import LoopSettings, run_loop
from cosim.runner import _initial_forces, prepare_run
from cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"

CASES: dict[str, tuple[str, dict]] = {
    "reference": ("shinkansen-viaduct.toml", {}),
    "quick": ("quick.toml", {}),
    "viaduct-1-car": ("shinkansen-viaduct-direct.toml", {"vehicle.cars": 1}),
    "viaduct-16-cars": ("shinkansen-viaduct-direct.toml", {}),
    "viaduct-ballasted": ("shinkansen-viaduct-direct.toml", {"track.structure.kind": "ballasted"}),
    "viaduct-32-cars": (
        "shinkansen-viaduct-direct.toml",
        {"vehicle.cars": 32, "track.approach_length": 1000.0, "track.exit_length": 1000.0},
    ),
    "ttb-2d": ("ttb-2d.toml", {}),
    "ttb-1-car": ("ttb-2d.toml", {"vehicle.cars": 1}),
    "ttb-32-cars": (
        "ttb-2d.toml",
        {"vehicle.cars": 32, "track.approach_length": 840.0, "track.exit_length": 900.0},
    ),
}


class _Counter:
    """Observer counting iterations (cheap), and after the run the wheels on the bridge per
    step (for the flop count)."""

    def __init__(self) -> None:
        self.iterations = 0
        self.steps = 0
        self.xs: list[np.ndarray] = []

    def record_block(self, block) -> None:
        self.steps += block.rows
        self.iterations += int(block.iterations.sum())
        self.xs.append(block.x)

    def contacts(self, interface, group_of) -> tuple[float, float, float]:
        """Means per step: wheels on the bridge, distinct contact positions among them (an
        axle's wheels on rails of one line share their mode shapes: contacts.c), wheels in
        the groups (cars) the bridge couples."""
        active = distinct = coupled = 0
        size = np.bincount(group_of)
        for x in np.concatenate(self.xs):
            act = interface.on_bridge(x)
            active += act.size
            distinct += np.unique(x[act]).size
            coupled += int(size[np.unique(group_of[act])].sum())
        return active / self.steps, distinct / self.steps, coupled / self.steps


def _prepared(name: str, driver: str):
    file, sets = CASES[name]
    sc = load_scenario(SCENARIOS / file, {**sets, "coupling.driver": driver})
    return prepare_run(sc)


def _loop(prepared, use_driver: bool, steps: int | None, count: bool):
    sc = prepared.scenario
    integ = sc.integrator
    bridge, vehicle, interface = prepared.bridge, prepared.vehicle, prepared.interface
    f0 = _initial_forces(sc, vehicle, bridge, interface, prepared.fmu)
    scheme = build_scheme(prepared.plan, sc.coupling, vehicle, bridge, interface,
                          lambda t: float(prepared.motion.speed(t)), integ.alpha)  # fmt: skip
    n = prepared.n_steps if steps is None else min(steps, prepared.n_steps)
    settings = LoopSettings(integ.dt, n, sc.coupling.extrapolation, f0, 1)
    driver = BlockDriver(scheme, vehicle, bridge, interface, settings) if use_driver else None
    counter = _Counter() if count else None
    observers = [counter] if counter is not None else []
    c0, w0 = time.process_time(), time.perf_counter()
    run_loop(vehicle, bridge, interface, scheme, settings, observers, None, driver)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    sizes = None
    if driver is not None and not driver.tracked:
        flex = scheme.port._linearisation_for(integ.dt).flexibility
        sizes = (flex.group_of, len(flex.groups), max(g.size for g in flex.groups),
                 fmu_step_flops(vehicle))  # fmt: skip
    m = getattr(bridge, "n_modes", None)
    return n, cpu, wall, counter, m, interface.wheels.n, integ.dt, interface, sizes


def fmu_step_flops(vehicle) -> float:
    """Flops of one fmi2DoStep of the built-in train (train_fmu/src/train.c hht_substeps),
    from its matrices: per DOF the predictor (12) and the update (6), the CSR product with
    K and C (4 per non-zero), the banded Cholesky solve (4 per band entry), the wheel loads
    (16 per wheelset)."""
    m = vehicle.slave
    from train_fmu.matrices import export_matrices

    mat = export_matrices(m.dll, m.component, whole_train=True, label="bench")
    pattern = (mat.K != 0) | (mat.C != 0)
    rows, cols = np.nonzero(pattern)
    n_dof = mat.K.shape[0]
    band = int(np.max(np.abs(rows - cols), initial=0))
    return n_dof * (12 + 6) + 4 * rows.size + 4 * n_dof * band + 16 * 4 * mat.n_cars


def flops_per_step(m: int, n: int, n_groups: int, group: int, active: float,
                   distinct: float, it: float, fmu: float, coupled: float) -> float:  # fmt: skip
    """Flops of one coupled step as driver.c does it (means per step; the observers' d, v, a
    at the observation points are not counted).

    Per step: the mode shapes at the distinct contacts (8 m each; an axle's wheels on rails
    of one line share theirs), scaled by sqrt(flex) (m each), G_rail over the distinct pairs
    (2 m each, dsyrk), the prediction of the forces (3 n). Per iteration: the FMU's step
    (``fmu``), the modal load (2 m per distinct contact), the HHT update (30 m), the rail
    response (2 m per distinct contact), penetration, law and the two measures (~14 n). Per
    Newton update (all but the last iteration): LU of the coupled block (c = ``coupled``
    wheels: 2/3 c^3 + 2 c^2), the free groups' kept factors applied (2 g^2 each), the update
    and the prediction (2 g n + 2 active^2 + 4 n).
    """
    k = distinct
    per_step = 9 * m * k + 2 * m * k * (k + 1) / 2 + 3 * n
    per_iter = fmu + 4 * m * k + 30 * m + 14 * n
    free = max(n_groups - coupled / group, 0.0)
    newton = 2 / 3 * coupled**3 + 2 * coupled**2 + free * 2 * group**2 + 2 * group * n
    newton += 2 * active**2 + 4 * n
    return per_step + it * per_iter + max(it - 1.0, 0.0) * newton


def _whole_runs(cases: list[str]) -> None:
    """The loop of a whole run (``run_scenario``: results recorder with its writer thread,
    divergence guard) per step, both drivers: the run's own ``wall_time_s`` and the CPU
    time of the process over it (both threads)."""
    import h5py

    from cosim.runner import run_scenario

    print(f"whole runs (load {os.getloadavg()[0]:.1f}): case, driver, loop wall us/step, "
          "process CPU us/step, wall / simulated")  # fmt: skip
    for name in cases:
        file, sets = CASES[name]
        for driver in ("python", "compiled"):
            sc = load_scenario(SCENARIOS / file, {**sets, "coupling.driver": driver})
            with tempfile.TemporaryDirectory() as tmp:
                c0 = time.process_time()
                outcome = run_scenario(sc, Path(tmp) / "run", report=False)
                cpu = time.process_time() - c0
                with h5py.File(outcome.results) as f:
                    wall, n = float(f.attrs["wall_time_s"]), int(f.attrs["steps_completed"])
            dt = sc.integrator.dt
            print(f"  {name:16} {driver:8} {wall / n * 1e6:8.1f} {cpu / n * 1e6:8.1f} "
                  f"{wall / (n * dt):6.3f}")  # fmt: skip


def _peak_flops() -> float:
    """The floor's rate: 4 double flops per cycle (a 2-wide SSE2 multiply and add, what the
    portable build, without -march, can issue) at the core's clock (/proc/cpuinfo)."""
    mhz = 2500.0
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("cpu MHz"):
                mhz = float(line.split(":")[1])
                break
    except (OSError, ValueError):
        pass
    return 4.0 * mhz * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", action="append", choices=sorted(CASES))
    ap.add_argument("--steps", type=int, default=None, help="at most this many steps per case")
    ap.add_argument("--runs", action="store_true",
                    help="also whole runs (results file, guard; no report)")  # fmt: skip
    args = ap.parse_args()
    cases = args.case or list(CASES)
    print(f"load average {os.getloadavg()[0]:.1f}; OPENBLAS_NUM_THREADS="
          f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}")  # fmt: skip
    print(f"{'case':17} {'steps':>6} {'it/st':>5} {'py us/st':>9} {'C us/st':>8} "
          f"{'C wall':>7} {'ratio':>6} {'C w/sim':>7} {'kflop/st':>9} {'floor us':>8} "
          f"{'C/floor':>7}")
    for name in cases:
        py = _prepared(name, "python")
        try:
            n, cpu_py, *_ = _loop(py, False, args.steps, False)
        finally:
            py.close()
        cc = _prepared(name, "compiled")
        try:
            n, cpu_c, wall_c, counter, m, nw, dt, interface, sizes = _loop(
                cc, True, args.steps, True
            )
        finally:
            cc.close()
        it = counter.iterations / counter.steps
        flops = "        -        -       -"
        if sizes is not None:
            group_of, n_groups, group, fmu = sizes
            active, distinct, coupled = counter.contacts(interface, group_of)
            fl = flops_per_step(m, nw, n_groups, group, active, distinct, it, fmu, coupled)
            floor_us = fl / _peak_flops() * 1e6
            flops = f"{fl / 1e3:9.1f} {floor_us:8.1f} {cpu_c / n * 1e6 / floor_us:7.1f}"
        print(f"{name:17} {n:6d} {it:5.2f} {cpu_py / n * 1e6:9.1f} {cpu_c / n * 1e6:8.1f} "
              f"{wall_c / n * 1e6:7.1f} {cpu_py / cpu_c:6.2f} {wall_c / (n * dt):7.3f} "
              f"{flops}")  # fmt: skip
    if args.runs:
        _whole_runs(cases)
    print(f"load average {os.getloadavg()[0]:.1f} (us/st: CPU time of the loop per step; "
          f"floor: the flops at {_peak_flops() / 1e9:.1f} GFlop/s)")


if __name__ == "__main__":
    main()
