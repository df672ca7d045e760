"""Throughput of simulation node -> recorder process -> MCAP, with a zero-loss check.

Prints published and recorded messages per second (target >= 3000 msg/s on 2 cores).
Usage: .venv/bin/python benchmarks/bench_ros_throughput.py [--steps N] [--points P]
"""

from __future__ import annotations

import argparse
import functools
import sys
import tempfile
import time
from pathlib import Path

from ros_nodes.launch import run_with_ros
from ros_nodes.reader import iter_raw, read_topics
from ros_nodes.source import SineSource


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--points", type=int, default=3)
    args = parser.parse_args()
    comps = {f"point-{k + 1}": [(0.5, 17.3 + k)] for k in range(args.points)}
    factory = functools.partial(SineSource, comps, dt=1e-3, n_steps=args.steps,
                                diagnostics=True)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        wall0 = time.monotonic()
        result = run_with_ros(factory, path)
        wall = time.monotonic() - wall0
        recorded = {t.topic: t.message_count for t in read_topics(path)}
        size = path.stat().st_size
        log_times = [m.log_time_ns for m in iter_raw(path)]
        record_span = (max(log_times) - min(log_times)) * 1e-9
    sim = result.simulation
    published = sim.total_messages
    total_recorded = sum(recorded.values())
    lost = {t: n - recorded.get(t, 0) for t, n in sim.published.items() if n != recorded.get(t)}
    print(f"topics: {len(sim.published)}, steps: {sim.steps}, messages: {published}")
    print(f"published: {published / sim.wall_time_s:,.0f} msg/s "
          f"(publishing loop incl. final acknowledgements, {sim.wall_time_s:.2f} s)")
    print(f"recorded:  {total_recorded:,} messages, lost: {sum(lost.values())} {lost or ''}")
    print(f"recorder sustained: {total_recorded / record_span:,.0f} msg/s "
          f"(first to last receive time, {record_span:.2f} s)")
    print(f"end to end (process start to closed file): {total_recorded / wall:,.0f} msg/s, "
          f"{wall:.2f} s; MCAP {size / 1e6:.2f} MB")
    return 0 if not lost else 1


if __name__ == "__main__":
    sys.exit(main())
