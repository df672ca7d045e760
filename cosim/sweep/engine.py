"""The sweep engine: every point is one :func:`cosim.runner.run_scenario` call, run as a task
on a Dask distributed cluster.

- Default: a ``LocalCluster`` of worker processes (one per core, one thread each, BLAS and
  OpenMP threads pinned to 1), started and stopped here; with a scheduler address the same
  sweep runs on an existing cluster (``dask scheduler`` + ``dask worker``, dask-jobqueue,
  Kubernetes: docs/sweeps.md).
- Expensive shared inputs are made once per sweep on the client, not per point: the built-in
  train FMU of each distinct car count (:func:`train_fmu.build.build_fmu`) and the modal basis
  of each distinct bridge model (:func:`bridge_solver.mode_cache.cached_modes`). Both caches
  are content-keyed files; a worker whose cache lacks one gets the file shipped and installed
  (:func:`ship_shared_inputs`) before the points run, so workers on other machines never
  repeat an eigen solution or an FMU build.
- A point whose run raises or ends in error is a row with status ``failed`` and its message;
  the others go on. Each finished point is written to the table (at most every
  ``TABLE_INTERVAL`` s, and at the end); Ctrl-C cancels the pending points, writes the rows
  done so far and re-raises. A rerun skips the points whose key (the content of the point's
  scenario) has an ``ok`` row and runs the rest.
"""

from __future__ import annotations

import logging
import os
import shutil
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.errors import CosimError
from cosim.scenario import BuiltinVehicle, MovingLoadVehicle, Scenario
from cosim.sweep.outputs import point_outputs, static_reference, train_outputs
from cosim.sweep.spec import Point, Sweep
from cosim.sweep.table import TABLE_NAME, read_rows, sweep_metadata, write_table

log = logging.getLogger(__name__)

TABLE_INTERVAL = 2.0
"""Seconds between table writes while points finish."""

THREAD_ENV = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMEXPR_NUM_THREADS": "1",
}
"""One BLAS / OpenMP thread per worker process: the workers are the parallelism."""


class SweepEngineError(CosimError):
    """The cluster could not be reached or started."""


@dataclass(frozen=True)
class PointTask:
    """What a worker needs to run one point."""

    key: str
    scenario: Scenario
    points: tuple[str, ...]
    keep: str
    """``none``, ``netcdf`` or ``run-folders`` (written under ``out_dir/points/<key>``)."""
    out_dir: str


@dataclass
class SweepOutcome:
    """How a sweep ended: rows written, counts and where the table is."""

    table: Path
    rows: list[dict[str, Any]]
    ran: int = 0
    skipped: int = 0
    failed: int = 0
    wall_time_s: float = 0.0
    startup_s: float = 0.0
    """Shared inputs made and shipped, cluster started or reached, workers' imports done:
    before the first point."""
    points_s: float = 0.0
    """From the first point submitted to the last result received."""
    shared_inputs: dict[str, int] = field(default_factory=dict)

    @property
    def ok(self) -> int:
        return sum(1 for r in self.rows if r["status"] == "ok")


def run_point(task: PointTask) -> dict[str, Any]:
    """Run one point on a worker and return its row (outputs, status, message, wall time).

    Never raises for a failing run: the failure is the row's status and message.
    """
    from cosim.runner import run_scenario

    started = time.perf_counter()
    cpu = time.process_time()
    row: dict[str, Any] = {"key": task.key}
    scratch = Path(tempfile.mkdtemp(prefix="cosim-point-"))
    if task.keep == "run-folders":
        run_dir = Path(task.out_dir) / "points" / task.key
        shutil.rmtree(run_dir, ignore_errors=True)
    else:
        run_dir = scratch / "run"
    try:
        outcome = run_scenario(task.scenario, run_dir, report=False)
        if outcome.error is not None:
            row.update(status="failed", message=f"{type(outcome.error).__name__}: {outcome.error}")
        else:
            static = None
            if not isinstance(task.scenario.vehicle, MovingLoadVehicle):
                static = static_reference(task.scenario, outcome.results)
            row.update(point_outputs(outcome.summary, outcome.results, task.points, static))
            row.update(train_outputs(task.scenario))
            row.update(status="ok", message="")
            if task.keep == "netcdf":
                from cosim.sweep.histories import netcdf_bytes

                row["_netcdf"] = netcdf_bytes(outcome.results, task.key)
    except Exception as exc:  # a failed point is a row; the sweep goes on
        log.warning("point %s failed: %s", task.key, exc)
        row.update(status="failed", message=f"{type(exc).__name__}: {exc}")
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    row["wall_time_s"] = time.perf_counter() - started
    row["cpu_time_s"] = time.process_time() - cpu
    return row


@contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None) -> Iterator[Any]:
    """A Dask client: to ``scheduler`` if given, else to a local cluster of ``workers``
    processes (None or 0: one per core) that is stopped on exit."""
    import dask
    from distributed import Client, LocalCluster

    # distributed logs every connection at INFO on its own handler: only what our -v asks
    logging.getLogger("distributed").setLevel(max(logging.WARNING, logging.getLogger().level))

    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise SweepEngineError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        try:
            yield client
        finally:
            client.close()
        return
    n = workers or os.cpu_count() or 1
    with dask.config.set({"distributed.nanny.pre-spawn-environ": THREAD_ENV}):
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",  # a free port: no clash with another cluster
            env=THREAD_ENV,
            silence_logs=logging.ERROR,
        )
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


# --------------------------------------------------------------------------- shared inputs


def shared_input_files(points: list[Point]) -> dict[str, Path]:
    """The content-keyed cache files the points need, made once here on the client:
    ``{"fmu/<name>": path, "modes/<key>.npz": path}`` (names relative to ``~/.cache/cosim``)."""
    from bridge_solver.mode_cache import basis_key, cached_modes
    from bridge_solver.mode_cache import default_cache_dir as modes_dir
    from cosim.bridge_factory import build_bridge
    from train_fmu.build import build_fmu

    files: dict[str, Path] = {}
    for cars in sorted({p.scenario.vehicle.cars for p in points if _builtin(p.scenario)}):
        fmu = build_fmu(cars)
        files[f"fmu/{fmu.name}"] = fmu
    seen: set[str] = set()
    for p in points:
        s = p.scenario
        if s.bridge.solver != "modal":
            continue
        group = s.bridge.model_dump_json() + s.track.model_dump_json(exclude={"irregularity"})
        if group in seen:
            continue
        seen.add(group)
        m = s.bridge.modes
        try:
            model = build_bridge(s)
            cached_modes(model, max_modes=m.max_modes, cutoff_hz=m.cutoff_hz)
        except Exception as exc:  # that point's own run fails and records why
            log.warning("no shared modal basis for point %d: %s", p.index, exc)
            continue
        key = basis_key(model, m.max_modes, m.cutoff_hz)
        files[f"modes/{key}.npz"] = modes_dir() / f"{key}.npz"
    return {name: path for name, path in files.items() if path.is_file()}


def _warm_up() -> None:
    """(On a worker) import the run's modules and load the modal kernel once, before the
    points: start-up work, not a point's."""
    import cosim.coupling.prescribed
    import cosim.runner  # noqa: F401
    from bridge_solver.kernels import contact_kernels

    contact_kernels()


def _builtin(s: Scenario) -> bool:
    return isinstance(s.vehicle, BuiltinVehicle)


def _cache_root() -> Path:
    return Path.home() / ".cache" / "cosim"


def _missing(names: list[str]) -> list[str]:
    """(On a worker) which of the cache files it does not have."""
    root = _cache_root()
    return [n for n in names if not (root / n).is_file()]


def _install(files: dict[str, bytes]) -> int:
    """(On a worker) write cache files atomically; returns how many were written."""
    root = _cache_root()
    for name, data in files.items():
        target = root / name
        target.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=target.parent, delete=False) as tmp:
            tmp.write(data)
        os.replace(tmp.name, target)
    return len(files)


def ship_shared_inputs(client: Any, files: dict[str, Path]) -> int:
    """Install each cache file on every worker that lacks it; returns the files shipped."""
    if not files:
        return 0
    missing = client.run(_missing, sorted(files))
    shipped = 0
    for worker, names in missing.items():
        if names:
            payload = {n: files[n].read_bytes() for n in names}
            shipped += client.run(_install, payload, workers=[worker])[worker]
    return shipped


# --------------------------------------------------------------------------- the sweep


def run_sweep(
    sweep: Sweep,
    out: Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Callable[[int, int, int], None] | None = None,
) -> SweepOutcome:
    """Run every point of ``sweep`` not already done in ``out/sweep.parquet``.

    ``progress(done, failed, total)`` after each finished point (total: points to run now).
    """
    from distributed import as_completed

    started = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    table = out / TABLE_NAME
    by_key: dict[str, list[Point]] = {}
    for p in sweep.points:
        by_key.setdefault(p.key, []).append(p)
    previous = {r["key"]: r for r in read_rows(table) if r.get("status") == "ok"}
    rows: dict[int, dict[str, Any]] = {}
    for key, pts in by_key.items():
        if key in previous:
            for p in pts:
                rows[p.index] = _row(p, previous[key])
    todo = [k for k in by_key if k not in previous]
    outcome = SweepOutcome(table, [], skipped=len(by_key) - len(todo))
    meta = _metadata(sweep)
    keep = sweep.spec.outputs.time_histories
    if keep == "netcdf":
        (out / "histories").mkdir(exist_ok=True)
    if not todo:
        outcome.rows = list(rows.values())
        write_table(table, outcome.rows, meta)
        return outcome
    names = sweep.spec.outputs.points
    tasks = [PointTask(k, by_key[k][0].scenario, names, keep, str(out.resolve())) for k in todo]
    files = shared_input_files([by_key[k][0] for k in todo])
    with dask_client(workers, scheduler) as client:
        outcome.shared_inputs = {"files": len(files), "shipped": ship_shared_inputs(client, files)}
        client.run(_warm_up)
        outcome.startup_s = time.perf_counter() - started
        log.info("start-up %.1f s (cluster, shared inputs, workers' imports)", outcome.startup_s)
        futures = client.map(run_point, tasks, key=[f"cosim-point-{k}" for k in todo])
        last_write = time.perf_counter()
        done = failed = 0
        try:
            for future in as_completed(futures):
                result = future.result()
                future.release()
                netcdf = result.pop("_netcdf", None)
                if netcdf is not None:
                    (out / "histories" / f"{result['key']}.nc").write_bytes(netcdf)
                for p in by_key[result["key"]]:
                    rows[p.index] = _row(p, result)
                done += 1
                failed += result["status"] != "ok"
                if progress is not None:
                    progress(done, failed, len(todo))
                if time.perf_counter() - last_write > TABLE_INTERVAL:
                    write_table(table, list(rows.values()), meta)
                    last_write = time.perf_counter()
        except BaseException:
            client.cancel(futures)
            write_table(table, list(rows.values()), meta)
            raise
        outcome.points_s = time.perf_counter() - started - outcome.startup_s
        log.info("%d points in %.1f s after the start-up", done, outcome.points_s)
    outcome.rows = list(rows.values())
    outcome.ran, outcome.failed = done, failed
    write_table(table, outcome.rows, meta)
    outcome.wall_time_s = time.perf_counter() - started
    return outcome


def _row(point: Point, result: dict[str, Any]) -> dict[str, Any]:
    """The table row of ``point`` from its run's result (axis values from the point)."""
    row: dict[str, Any] = {"point": point.index, "key": point.key}
    row.update({k: v for k, v in result.items() if k not in ("point", "key")})
    for path, value in point.overrides.items():
        row[path] = value
    for label, value in point.given.items():
        row[label] = value
    return row


def _metadata(sweep: Sweep) -> dict[str, str]:
    axes = [{"path": a.path, "unit": a.unit, "zip": a.zip, "values": a.given()} for a in sweep.axes]
    first = sweep.points[0].scenario if sweep.points else None
    names = list(sweep.spec.outputs.points) or (
        [o.name for o in first.observation] if first is not None else []
    )
    return sweep_metadata(sweep.spec.name, axes, names)
