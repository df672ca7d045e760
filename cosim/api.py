"""The Python API for notebooks and scripts: load a scenario, override fields, run, read results.

    import cosim

    run = cosim.run("scenarios/quick.toml", set={"motion.speed": 80.0})
    run.summary["points"]["midspan"]["max_abs_gal"]
    run.dataset("observation")          # an xarray.Dataset with named dimensions

A run is a pure function of its scenario: the same scenario and overrides give the same
numbers, whatever ran before in the same process. Errors are the library's typed errors
(:class:`~cosim.errors.ScenarioError` naming the field, :class:`~cosim.errors.CosimError`);
a run that fails mid-way returns a :class:`Run` whose ``error`` is set and whose results hold
every completed step (:meth:`Run.raise_for_status` turns that into an exception).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cosim.errors import CosimError
from cosim.scenario import Scenario, load_scenario

__all__ = ["Run", "RunError", "SeedRuns", "load", "run", "run_seeds", "validate"]


class RunError(CosimError):
    """A run that stopped before its end (its results so far are on disk)."""


@dataclass
class Run:
    """What a run left: its folder, results file, summary and how it ended."""

    run_dir: Path
    results: Path
    report: Path | None
    summary: dict[str, Any]
    error: BaseException | None

    @property
    def status(self) -> str:
        """``"completed"`` or what stopped the run (as in results.h5)."""
        return str(self.summary.get("status", "completed" if self.error is None else self.error))

    def raise_for_status(self) -> Run:
        """Raise :class:`RunError` if the run did not complete; else return the run."""
        if self.error is not None:
            raise RunError(f"{self.error} (results so far in {self.results})") from self.error
        return self

    def dataset(self, group: str = "observation"):
        """One group of the results file as an ``xarray.Dataset`` (``observation``,
        ``contact``, ``vehicle``, ``coupling``, ...)."""
        import xarray as xr

        with xr.open_dataset(self.results, group=group, engine="h5netcdf") as ds:
            return ds.load()


def load(scenario: str | Path | Scenario, set: Mapping[str, Any] | None = None) -> Scenario:
    """A validated scenario from a file (or an existing one), with ``set`` overrides by dotted
    field path (``{"motion.speed": 80.0, "observation[0].x": 6.0}``)."""
    if isinstance(scenario, Scenario):
        if not set:
            return scenario
        from cosim.scenario import apply_overrides, parse_scenario

        data = scenario.model_dump(mode="json", exclude_none=True)
        return parse_scenario(apply_overrides(data, set, scenario.name), scenario.name)
    return load_scenario(scenario, set)


def validate(scenario: str | Path | Scenario, set: Mapping[str, Any] | None = None) -> str:
    """Build and check everything a run needs (as ``cosim validate``); the coupling that will
    run. Raises what :func:`run` would raise before its first step."""
    from cosim.runner import prepare_run

    prepared = prepare_run(load(scenario, set))
    prepared.close()
    return prepared.plan.describe()


def run(
    scenario: str | Path | Scenario,
    *,
    set: Mapping[str, Any] | None = None,
    out: str | Path | None = None,
    overwrite: bool = False,
    ros: bool = False,
    report: bool | None = None,
) -> Run:
    """Run a scenario and return its :class:`Run`.

    Args:
        scenario: a scenario file, or a :class:`~cosim.scenario.Scenario`.
        set: overrides by dotted field path, applied before validation.
        out: the run folder (default ``output.directory/<name>-<UTC time>``); an existing,
            non-empty folder is refused unless ``overwrite``.
        ros: publish the sensor streams on ROS 2 and record ``run.mcap`` (needs the ``ros``
            extra); default off, whatever ``output.mcap`` says.
        report: write ``report.md`` (default: the scenario's ``output.report``).

    Raises:
        ScenarioError: the scenario or an override is invalid (names the field), or it
            lists several irregularity seeds (:func:`run_seeds` runs them).
        CosimError: the run cannot start (no stable coupling, unusable run folder, ...).
    """
    loaded = load(scenario, set)
    irr = loaded.track.irregularity
    if getattr(irr, "seeds", ()):
        from cosim.errors import ScenarioError

        raise ScenarioError(
            loaded.name,
            [(
                "track.irregularity.seeds",
                f"lists {len(irr.seeds)} seeds, one run each: use cosim.run_seeds, or "
                "set={'track.irregularity.seeds': []} to run `seed` alone",
            )],
        )  # fmt: skip
    text = ""
    if isinstance(scenario, str | Path) and not set:
        text = Path(scenario).read_text(encoding="utf-8")
    out_path = None if out is None else Path(out)
    if ros:
        from cosim.commands.run import _run_with_ros

        outcome = _run_with_ros(loaded, out_path, text, overwrite=overwrite)
    else:
        from cosim.runner import run_scenario

        outcome = run_scenario(
            loaded, out_path, scenario_text=text, report=report, overwrite=overwrite
        )
    return Run(outcome.run_dir, outcome.results, outcome.report, outcome.summary, outcome.error)


@dataclass
class SeedRuns:
    """A scenario run once per irregularity seed: the statistics over the seeds (the parent
    folder's ``summary.json``: per point and measure mean, standard deviation and largest
    value) and each seed's :class:`Run` (``run_dir/seed-<k>``)."""

    run_dir: Path
    statistics: dict[str, Any]
    runs: dict[int, Run]

    @property
    def status(self) -> str:
        """``"completed"`` if every seed completed, else which did not and why."""
        return str(self.statistics.get("status", ""))


def run_seeds(
    scenario: str | Path | Scenario,
    *,
    set: Mapping[str, Any] | None = None,
    out: str | Path | None = None,
    overwrite: bool = False,
    report: bool | None = None,
) -> SeedRuns:
    """Run a scenario once for each of its ``track.irregularity.seeds`` (as ``cosim run``
    does) and return the statistics over them with each seed's :class:`Run`.

    A seed that fails is reported in ``statistics["status"]`` and its :class:`Run`; the
    others still run.

    Raises:
        ScenarioError: the scenario or an override is invalid, or it lists no seeds.
    """
    from cosim.errors import ScenarioError
    from cosim.runner import make_run_dir, run_scenario, write_scenario_file
    from cosim.seeds import run_seeds as _run_each

    loaded = load(scenario, set)
    if not getattr(loaded.track.irregularity, "seeds", ()):
        raise ScenarioError(
            loaded.name,
            [("track.irregularity.seeds", "lists no seeds: cosim.run runs this scenario")],
        )
    text = ""
    if isinstance(scenario, str | Path) and not set:
        text = Path(scenario).read_text(encoding="utf-8")
    run_dir = make_run_dir(loaded, None if out is None else Path(out), overwrite)
    write_scenario_file(run_dir / "scenario.toml", loaded, text)

    def one(seed_scenario: Scenario, folder: Path, index: int):
        return run_scenario(seed_scenario, folder, report=report)

    statistics, outcomes = _run_each(loaded, run_dir, one)
    runs = {
        int(o.run_dir.name.removeprefix("seed-")): Run(
            o.run_dir, o.results, o.report, o.summary, o.error
        )
        for o in outcomes
    }
    return SeedRuns(run_dir, statistics, runs)
