"""What the ROS pipeline adds to a run: ``cosim run SCENARIO --no-ros`` against ``--ros``.

Runs the two alternately (warm caches: one untimed run of each first), REPEAT times, and
prints per mode the median wall time, the median loop time (summary.json's wall_time_s) and
the CPU time of the whole process tree, then the ratios ros / no-ros. The target of the
speed issue: the ROS wall time at most 1.25 x the no-ROS one for the README main command.
On a shared machine read the CPU ratio too (it depends less on what others run), and the
ratio of the best (shortest) runs of each mode, the nearest to a quiet machine's figure.

``--against DIR`` (repeatable) also runs the checkout in DIR (e.g. an older commit, from
``git archive``; its own copy of the scenario) the same way, interleaved with this one so
that all see the same load, and prints its figures after these.

Usage: OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_ros_overhead.py
       [scenarios/shinkansen-viaduct.toml] [--repeat 3] [--against DIR ...]
       [--set track.irregularity.seeds=[]]

The reference scenario lists five irregularity seeds, so by default each run is the README's
main command: five coupled runs, the first one published and recorded with ``--ros``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _run(scenario: Path, mode: str, out: Path, tree: Path | None = None,
         sets: tuple[str, ...] = ()) -> tuple[float, float, float]:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    extra = [arg for item in sets if tree is None for arg in ("--set", item)]
    if tree is not None:  # that checkout's code (and no .pyc written into it)
        env.update(PYTHONPATH=str(tree), PYTHONDONTWRITEBYTECODE="1")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(scenario), mode,
                    "--out", str(out), "--quiet", "--json", *extra], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, cwd=tree)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    loop = json.loads((out / "summary.json").read_text())["wall_time_s"]
    shutil.rmtree(out)
    return wall, loop, cpu


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("scenario", nargs="?", default="scenarios/shinkansen-viaduct.toml",
                        type=Path)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--against", type=Path, action="append", default=[],
                        help="another checkout to run the same way, interleaved (repeatable)")
    parser.add_argument("--set", dest="sets", action="append", default=[], metavar="PATH=VALUE",
                        help="a scenario override for this checkout's runs (repeatable), e.g. "
                        "track.irregularity.seeds=[] for the reference's seed 1 alone")
    args = parser.parse_args()
    trees: dict[str, Path | None] = {"this checkout": None}
    for other in args.against:
        trees[f"{other}"] = other.resolve()
    modes = ("--no-ros", "--ros")
    times = {(k, m): [] for k in trees for m in modes}
    with tempfile.TemporaryDirectory() as tmp:
        for tree in trees.values():  # warm the FMU, mode and kernel caches and the imports
            for mode in modes:
                _run(args.scenario, mode, Path(tmp) / "warm", tree, tuple(args.sets))
        for _ in range(args.repeat):
            for name, tree in trees.items():
                for mode in modes:
                    times[name, mode].append(
                        _run(args.scenario, mode, Path(tmp) / "run", tree, tuple(args.sets)))
    for name in trees:
        med = {m: [statistics.median(x[i] for x in times[name, m]) for i in range(3)]
               for m in modes}
        print(f"{name}:")
        for m in modes:
            wall, loop, cpu = med[m]
            print(f"  {m:>8}: wall {wall:6.2f} s, loop {loop:6.2f} s, CPU {cpu:6.2f} s "
                  f"(all: {', '.join(f'{x[0]:.2f}' for x in times[name, m])})")
        w = med["--ros"][0] / med["--no-ros"][0]
        c = med["--ros"][2] / med["--no-ros"][2]
        best = {m: min(x[0] for x in times[name, m]) for m in modes}
        print(f"  ros / no-ros: wall {w:.3f} (target <= 1.25), CPU {c:.3f}; best of "
              f"{args.repeat} each: wall {best['--ros'] / best['--no-ros']:.3f}")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
