"""The sweep engine on a real multi-process Dask cluster: a scheduler and two workers started
as separate processes on this machine (random ports), reached through ``--scheduler``.

The rows must equal the same points run one by one in this process (bit-identical outputs:
each point is the pure run function of its scenario); a failing point is a row and the
others go on; a rerun skips the points done; an interrupted sweep leaves a readable table.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from cosim.cli import main
from cosim.sweep.engine import PointTask, run_point, run_sweep
from cosim.sweep.spec import expand
from cosim.sweep.table import read_rows, write_table

BEAM = """
name = "beam"
[bridge]
kind = "simply-supported"
span = 20.0
EI = 1.5e10
mass_per_length = 1.5e4
elements_per_span = 16
damping_ratio = 0.01
modes = { cutoff_hz = 30.0 }
[track]
approach_length = 10.0
exit_length = 10.0
transition_length = 0.0
[vehicle]
kind = "moving-load"
train = "HSLM-A1"
[motion]
start_position = 0.0
speed = 60.0
[integrator]
free_vibration_time = 0.2
[[observation]]
name = "mid"
x = 10.0
[output]
mcap = false
"""

SWEEP = """
name = "small"
base = "base.toml"
[[axis]]
path = "vehicle.train"
values = ["HSLM-A1", "HSLM-A4"]
[[axis]]
path = "motion.speed"
values = [250.0, 300.0]
unit = "km/h"
"""


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A ``dask scheduler`` and two ``dask worker`` processes; yields the scheduler address."""
    folder = tmp_path_factory.mktemp("dask")
    info = folder / "scheduler.json"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    env["PYTHONPATH"] = os.pathsep.join([str(Path(__file__).parents[3]), env.get("PYTHONPATH", "")])
    # the workers' home (and so their ~/.cache/cosim) is not the client's: like workers on
    # other machines, they get the shared inputs shipped
    worker_env = {**env, "HOME": str(folder / "worker-home")}
    common = ["--no-dashboard"]
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--port", "0",
             "--scheduler-file", str(info), *common],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=folder,
        )
    ]  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while not info.is_file() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(info.read_text())["address"]
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    [sys.executable, "-m", "distributed.cli.dask_worker", address,
                     "--nthreads", "1", "--nworkers", "1", *common],
                    env=worker_env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                    cwd=folder,
                )
            )  # fmt: skip
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    (tmp_path / "base.toml").write_text(BEAM)
    (tmp_path / "sweep.toml").write_text(SWEEP)
    return tmp_path


def _same(a: object, b: object) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def test_rows_equal_points_run_one_by_one(
    folder: Path, scheduler: str, capsys: pytest.CaptureFixture
) -> None:
    out = folder / "out"
    code = main(["sweep", str(folder / "sweep.toml"), "--out", str(out),
                 "--scheduler", scheduler, "--json", "--no-report"])  # fmt: skip
    assert code == 0
    # the one modal basis of the sweep, made on the client, installed on both workers
    outcome = json.loads(capsys.readouterr().out)
    assert outcome["shared_inputs"] == {"files": 1, "shipped": 2}
    # the two phases the overhead figures of docs/sweeps.md are computed from, within the whole
    assert 0 < outcome["startup_s"] and 0 < outcome["points_s"]
    assert outcome["startup_s"] + outcome["points_s"] <= outcome["wall_time_s"]
    rows = {r["point"]: r for r in read_rows(out / "sweep.parquet")}
    sweep = expand(folder / "sweep.toml")
    assert sorted(rows) == [p.index for p in sweep.points]
    for p in sweep.points:
        alone = run_point(PointTask(p.key, p.scenario, (), "none", str(folder)))
        row = rows[p.index]
        assert row["status"] == alone["status"] == "ok"
        timing = ("key", "status", "message", "wall_time_s", "cpu_time_s")
        outputs = [k for k in alone if k not in timing]
        assert outputs and all(_same(row[k], alone[k]) for k in outputs), p.index
        assert row["vehicle.train"] == p.scenario.vehicle.train
        assert row["motion.speed"] == p.scenario.motion.speed


def test_failed_point_is_a_row_and_a_rerun_fills_the_rest(folder: Path, scheduler: str) -> None:
    # max_modes beyond the model's DOFs: a valid scenario whose run fails (the eigen solver
    # refuses), so that point's row says why and the other points still run
    (folder / "sweep.toml").write_text(
        SWEEP.replace('values = [250.0, 300.0]\nunit = "km/h"',
                      'values = [250.0]\nunit = "km/h"\n[[axis]]\npath = "bridge.modes.max_modes"'
                      '\nvalues = [4, 100000]')
    )  # fmt: skip
    sweep = expand(folder / "sweep.toml")
    out = folder / "out"
    first = run_sweep(sweep, out, scheduler=scheduler)
    assert (first.ran, first.failed) == (4, 2)
    rows = read_rows(out / "sweep.parquet")
    failed = [r for r in rows if r["status"] == "failed"]
    assert len(failed) == 2 and all("max_modes" in r["message"] for r in failed)
    # drop one ok row, as if the sweep had been interrupted before it: the rerun runs it and
    # the failed ones again, and skips the other ok point
    ok = [r for r in rows if r["status"] == "ok"]
    write_table(out / "sweep.parquet", ok[1:], {})
    second = run_sweep(sweep, out, scheduler=scheduler)
    assert (second.ran, second.skipped) == (3, 1)
    again = {r["point"]: r for r in read_rows(out / "sweep.parquet")}
    assert again[ok[0]["point"]]["mid.acc_max"] == ok[0]["mid.acc_max"]


def test_interrupted_sweep_leaves_a_readable_table(folder: Path, scheduler: str) -> None:
    sweep = expand(folder / "sweep.toml")
    out = folder / "out"

    def stop(done: int, failed: int, total: int) -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(sweep, out, scheduler=scheduler, progress=stop)
    rows = read_rows(out / "sweep.parquet")
    assert len(rows) == 1 and rows[0]["status"] == "ok"
    rerun = run_sweep(sweep, out, scheduler=scheduler)
    assert (rerun.ran, rerun.skipped) == (3, 1)


def test_bad_sweep_file_is_one_line_per_problem(
    folder: Path, capsys: pytest.CaptureFixture
) -> None:
    (folder / "sweep.toml").write_text(SWEEP.replace("motion.speed", "motion.speeed"))
    assert main(["sweep", str(folder / "sweep.toml"), "--out", str(folder / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 4 and all("motion.speeed: unknown key" in line for line in err)
    assert not (folder / "o").exists()


def test_ctrl_c_exits_130_and_keeps_a_consistent_table(folder: Path, scheduler: str) -> None:
    # 120 points: the cluster's workers, warm from earlier tests, must not finish them all
    # before the signal lands (24 points once did, and the signal met the exiting process)
    (folder / "sweep.toml").write_text(
        SWEEP.replace("values = [250.0, 300.0]", "values = [" + ", ".join(
            str(v) for v in range(120, 420, 5)) + "]")
    )  # fmt: skip
    out = folder / "out"
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    env["PYTHONPATH"] = os.pathsep.join([str(Path(__file__).parents[3]), env.get("PYTHONPATH", "")])
    proc = subprocess.Popen(
        [sys.executable, "-m", "cosim.cli", "sweep", str(folder / "sweep.toml"), "--out",
         str(out), "--scheduler", scheduler, "--no-report", "--json"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while not (out / "sweep.parquet").is_file() and time.monotonic() < deadline:
            time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 130
    finally:
        if proc.poll() is None:
            proc.kill()
    rows = read_rows(out / "sweep.parquet")
    assert 0 < len(rows) < 120 and all(r["status"] == "ok" for r in rows)
    assert len({r["point"] for r in rows}) == len(rows)


def test_netcdf_histories_come_back_from_the_workers(folder: Path, scheduler: str) -> None:
    import h5py
    import numpy as np
    import xarray as xr

    (folder / "sweep.toml").write_text(
        SWEEP.replace("values = [250.0, 300.0]", "values = [250.0]").replace(
            '"HSLM-A1", "HSLM-A4"', '"HSLM-A1"'
        )
        + '[outputs]\ntime_histories = "netcdf"\n'
    )
    sweep = expand(folder / "sweep.toml")
    run_sweep(sweep, folder / "out", scheduler=scheduler)
    point = sweep.points[0]
    alone = folder / "alone"
    from cosim.runner import run_scenario

    results = run_scenario(point.scenario, alone, report=False).results
    with xr.open_dataset(folder / "out" / "histories" / f"{point.key}.nc", engine="h5netcdf") as ds:
        with h5py.File(results, "r") as f:
            assert np.array_equal(ds["time"].values, f["time"][()])
            acc = f["observation/mid/acceleration"][()]
            assert np.array_equal(ds["mid.acceleration"].values, acc)
        assert ds["mid.acceleration"].attrs["units"] == "m/s^2"


def test_local_cluster_is_the_default_engine(folder: Path, capsys: pytest.CaptureFixture) -> None:
    (folder / "sweep.toml").write_text(
        SWEEP.replace("values = [250.0, 300.0]", "values = [250.0]").replace(
            '"HSLM-A1", "HSLM-A4"', '"HSLM-A4"'
        )
    )
    out = folder / "out"
    assert main(["sweep", str(folder / "sweep.toml"), "--out", str(out), "--workers", "1",
                 "--json"]) == 0  # fmt: skip
    result = json.loads(capsys.readouterr().out)
    assert (result["ran"], result["ok"], result["failed"]) == (1, 1, 0)
    assert (out / "sweep-report.md").is_file()
    point = expand(folder / "sweep.toml").points[0]
    alone = run_point(PointTask(point.key, point.scenario, (), "none", str(folder)))
    row = read_rows(out / "sweep.parquet")[0]
    assert row["mid.acc_max"] == alone["mid.acc_max"]
