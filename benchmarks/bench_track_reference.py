"""The whole reference run on each track, side by side: process wall time, CPU and loop time.

Runs ``cosim run <scenario> --no-ros`` as a separate process (what a user runs: start-up,
model, modes from the cache, loop, results and report) for

- ``direct``: the reference case on the direct rail (``DIRECT``),
- ``slab``: the reference case on the slab track (``SLAB``, the reference since issue 13),
- ``base`` (with ``--base DIR``): the reference scenario of another checkout of this project
  (e.g. 7714e65, whose direct-rail reference run the slab track must stay within 1.5 x of),
  run from there,

interleaved ``--repeat`` times, and prints per run the process wall time, the process CPU
time (user + system of the child) and the loop wall time (results.h5 ``wall_time_s``), then
the medians and their ratios to the first case (``base`` if given, else ``direct``), with the
load average before and after. The machine is shared: read the ratios of one invocation.

Each case first runs ``--warmup`` times untimed (default 1): a checkout's first run may solve
the eigenproblem (its mode cache keys differ between commits) and build its kernels, which
is not what a user's repeated run costs; with 2 repeats the median is the mean, so one cold
run would move it by half its extra time.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_track_reference.py [--repeat 2]
        [--warmup 1] [--base /path/to/other/checkout] [--cases direct slab]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import h5py

ROOT = Path(__file__).resolve().parents[1]
DIRECT = "scenarios/shinkansen-viaduct-direct.toml"
SLAB = "scenarios/shinkansen-viaduct.toml"
REFERENCE = "scenarios/shinkansen-viaduct.toml"  # a --base checkout's reference


def run_case(checkout: Path, scenario: str, out: Path) -> tuple[float, float, float]:
    """Process wall (s), process CPU (s) and loop wall (s) of one ``cosim run``."""
    env = {**os.environ, "PYTHONPATH": str(checkout), "OPENBLAS_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "cosim.cli", "run", scenario, "--no-ros", "--quiet",
           "--out", str(out)]  # fmt: skip
    if checkout == ROOT:  # one run of seed 1 (the reference lists five seeds; older ones none)
        cmd += ["--set", "track.irregularity.seeds=[]"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=checkout, env=env, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    with h5py.File(out / "results.h5", "r") as f:
        loop = float(f.attrs["wall_time_s"])
    return wall, cpu, loop


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=2, help="runs per case (medians)")
    parser.add_argument("--warmup", type=int, default=1,
                        help="untimed runs per case first (mode cache, kernels)")  # fmt: skip
    parser.add_argument("--base", type=Path, default=None, help="another checkout to compare")
    parser.add_argument("--cases", nargs="+", default=["direct", "slab"],
                        choices=["direct", "slab"])  # fmt: skip
    args = parser.parse_args()
    cases: list[tuple[str, Path, str]] = []
    if args.base is not None:
        cases.append(("base", args.base.resolve(), REFERENCE))
    cases += [(c, ROOT, DIRECT if c == "direct" else SLAB) for c in args.cases]
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"{'run':>3} {'case':<8} {'process wall (s)':>16} {'process CPU (s)':>16} "
          f"{'loop wall (s)':>14}")  # fmt: skip
    per: dict[str, list[tuple[float, float, float]]] = {name: [] for name, _, _ in cases}
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.warmup):
            for name, checkout, scenario in cases:
                run_case(checkout, scenario, Path(tmp) / f"warmup-{name}-{rep}")
        print(f"load average after {args.warmup} untimed warm-up run(s) per case: "
              f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")  # fmt: skip
        for rep in range(args.repeat):
            for name, checkout, scenario in cases:
                out = Path(tmp) / f"{name}-{rep}"
                wall, cpu, loop = run_case(checkout, scenario, out)
                per[name].append((wall, cpu, loop))
                print(f"{rep + 1:>3} {name:<8} {wall:>16.2f} {cpu:>16.2f} {loop:>14.2f}")
    first = cases[0][0]
    med = {n: [statistics.median(r[k] for r in runs) for k in range(3)] for n, runs in per.items()}
    print(f"\nmedians and ratios to {first}:")
    for name, (wall, cpu, loop) in med.items():
        b = med[first]
        print(f"{name:<8} process wall {wall:6.2f} s ({wall / b[0]:4.2f} x)  "
              f"CPU {cpu:6.2f} s ({cpu / b[1]:4.2f} x)  loop {loop:6.2f} s ({loop / b[2]:4.2f} x)")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
