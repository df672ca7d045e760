"""``cosim run``: one co-simulation run of a scenario, with a progress bar and a summary."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from cosim.commands.common import verbosity_option
from cosim.errors import CosimError


class RunFailed(CosimError):
    """The run stopped before its end; its results so far are on disk."""

    exit_code = 1


@click.command(
    "run",
    epilog="\b\nExamples:\n  cosim run scenarios/quick.toml --no-ros\n"
    "  cosim run scenarios/quick.toml --no-ros --set motion.speed=80 --json\n"
    "  cosim run scenarios/quick.toml --no-ros --out logs/quick-run --overwrite\n"
    "  cosim run scenarios/shinkansen-viaduct-direct.toml --dt 0.002 --acceleration iqn-ils --json",
)
@click.argument("scenario", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    help="Run folder (default: output.directory/<name>-<UTC time>); must be new or empty.",
)
@click.option(
    "--overwrite", is_flag=True, help="Let --out name an earlier run's folder: its files go first."
)
@click.option(
    "--set",
    "assignments",
    multiple=True,
    metavar="PATH=VALUE",
    help="Override a scenario field by dotted path, e.g. motion.speed=80 or "
    "observation[0].x=6 (repeatable; values are TOML).",
)
@click.option("--dt", type=float, help="Override integrator.dt (s).")
@click.option(
    "--scheme",
    type=click.Choice(["implicit", "jacobi", "gauss-seidel"]),
    help="Override coupling.scheme.",
)
@click.option(
    "--acceleration",
    type=click.Choice(["constant", "aitken", "iqn-ils", "newton"]),
    help="Override coupling.acceleration (implicit scheme).",
)
@click.option(
    "--allow-coarse-step",
    is_flag=True,
    help="Run a dt too coarse for the contact or the highest mode (time-step studies only).",
)
@click.option(
    "--ros/--no-ros",
    default=None,
    help="Publish the sensor streams on ROS 2 and record them to run.mcap "
    "(default: the scenario's output.mcap).",
)
@click.option(
    "--ros-domain",
    type=click.IntRange(0, 232),
    help="ROS_DOMAIN_ID of a --ros run (default: output.ros.domain, else ROS_DOMAIN_ID, "
    "else a free isolated one; always printed).",
)
@click.option(
    "--ros-qos",
    type=click.Choice(["reliable", "sensor-data"]),
    help="QoS of the sensor streams (default: output.ros.qos, reliable).",
)
@click.option(
    "--ros-real-time",
    "ros_real_time",
    type=click.FloatRange(min=0, min_open=True),
    help="Publish paced at this factor of real time (default: output.ros.real_time_factor).",
)
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@verbosity_option
def run_cmd(
    scenario: Path,
    out: Path | None,
    overwrite: bool,
    assignments: tuple[str, ...],
    dt: float | None,
    scheme: str | None,
    acceleration: str | None,
    allow_coarse_step: bool,
    ros: bool | None,
    ros_domain: int | None,
    ros_qos: str | None,
    ros_real_time: float | None,
    as_json: bool,
    quiet: bool,
) -> None:
    """Run a scenario: results, report and (with output.mcap) an MCAP log in a run folder."""
    from cosim.runner import run_scenario
    from cosim.scenario import load_scenario
    from cosim.seeds import seed_scenarios

    overrides = _overrides(assignments, dt, scheme, acceleration, allow_coarse_step)
    loaded = load_scenario(scenario, overrides)
    text = "" if overrides else scenario.read_text()
    use_ros = loaded.output.mcap if ros is None else ros
    if not quiet:
        click.echo(
            "building the bridge model, the train FMU and the modal basis (the first run of a "
            "bridge solves its eigenproblem: seconds for the frame viaduct, a minute or more "
            "for a fine solid model; cached afterwards)",
            err=True,
        )
    if seed_scenarios(loaded):
        _run_seeds(loaded, out, overwrite, text, use_ros, (ros_domain, ros_qos, ros_real_time),
                   as_json, quiet)  # fmt: skip
        return
    bar = _ProgressBar(loaded.integrator.dt, show=not quiet and sys.stderr.isatty())
    try:
        if use_ros:
            outcome = _run_with_ros(
                loaded, out, text, bar.progress, ros_domain, ros_qos, ros_real_time, overwrite
            )
        else:
            outcome = run_scenario(loaded, out, scenario_text=text, progress=bar.progress,
                                   overwrite=overwrite, overlap_report=True)  # fmt: skip
    finally:
        bar.close()
    summary = outcome.summary
    summary["run_dir"] = str(outcome.run_dir)
    if as_json:
        click.echo(json.dumps(summary, indent=2))
    else:
        _echo_outcome(outcome, summary)
    if outcome.error is not None:
        log_file = outcome.run_dir / "run.log"
        more = f"; traceback in {log_file}" if log_file.is_file() else ""
        raise RunFailed(f"{outcome.error} (results so far in {outcome.results}{more})")


def _overrides(assignments: tuple[str, ...], dt: float | None, scheme: str | None,
               acceleration: str | None, allow_coarse_step: bool) -> dict[str, object]:  # fmt: skip
    """``--set`` assignments, then the shorthand options (which win), by dotted path."""
    overrides = parse_assignments(assignments)
    for path, value in (
        ("integrator.dt", dt),
        ("coupling.scheme", scheme),
        ("coupling.acceleration", acceleration),
        ("integrator.allow_coarse_step", True if allow_coarse_step else None),
    ):
        if value is not None:
            overrides[path] = value
    return overrides


class _ProgressBar:
    """A tqdm bar on stderr (made at the first step; none when not ``show``): steps,
    simulated time and mean coupling iterations, refreshed every 50 steps."""

    def __init__(self, dt: float, *, show: bool) -> None:
        self.dt = dt
        self.show = show
        self.bar = None

    def progress(self, k: int, n: int, mean_iterations: float) -> None:
        if not self.show:
            return
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(total=n, unit="step", file=sys.stderr, dynamic_ncols=True)
        if k % 50 == 0 or k == n:
            self.bar.update(k - self.bar.n)
            self.bar.set_postfix_str(
                f"t={k * self.dt:.3f} s, iterations {mean_iterations:.2f}", refresh=False
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _echo_outcome(outcome, summary: dict) -> None:
    """The run's lines for a terminal: folder, steps, coupling, each point, report, MCAP."""
    click.echo(f"run folder  {outcome.run_dir}")
    click.echo(
        f"steps {summary['steps']}, mean iterations {summary['mean_iterations']:.2f}, "
        f"wall {summary['wall_time_s']:.1f} s, contact losses {summary['contact_loss_count']}"
    )
    if "coupling" in summary:
        driver = summary.get("coupling_driver")
        click.echo(f"coupling    {summary['coupling']}"
                   + (f", {driver} driver" if driver else ""))  # fmt: skip
    for name, p in summary["points"].items():
        freqs = ", ".join(f"{f:.1f}" for f in p["dominant_frequencies_hz"][:3])
        click.echo(
            f"{name:>10}: max {p['max_abs_gal']:8.2f} Gal  RMS {p['rms_gal']:7.2f} Gal  "
            f"peaks {freqs} Hz"
        )
    if outcome.report is not None:
        click.echo(f"report      {outcome.report}")
    if (outcome.run_dir / "run.mcap").is_file():
        click.echo(f"mcap        {outcome.run_dir / 'run.mcap'}")


def _run_seeds(scenario, out, overwrite, text, use_ros, ros_options, as_json, quiet) -> None:
    """One run per irregularity seed into ``<run folder>/seed-<k>/`` and the statistics over
    them (cosim.seeds). With ROS, the first seed's run publishes and records run.mcap."""
    from cosim.runner import make_run_dir, run_scenario, write_scenario_file
    from cosim.seeds import run_seeds

    run_dir = make_run_dir(scenario, out, overwrite)
    write_scenario_file(run_dir / "scenario.toml", scenario, text)

    def one(seed_scenario, folder: Path, index: int):
        if not quiet:
            click.echo(f"seed run {index + 1}: {folder}", err=True)
        if use_ros and index == 0:
            return _run_with_ros(seed_scenario, folder, "", None, *ros_options)
        return run_scenario(seed_scenario, folder)

    aggregate, outcomes = run_seeds(scenario, run_dir, one)
    aggregate["run_dir"] = str(run_dir)
    if as_json:
        click.echo(json.dumps(aggregate, indent=2))
    else:
        click.echo(f"run folder  {run_dir} ({len(outcomes)} seeds: {aggregate['seeds']})")
        for name, stats in aggregate["statistics"].items():
            m, r = stats["max_abs_gal"], stats["rms_gal"]
            click.echo(
                f"{name:>10}: max {m['mean']:8.2f} +/- {m['std']:6.2f} Gal (largest "
                f"{m['max']:.2f})  RMS {r['mean']:7.2f} +/- {r['std']:5.2f} Gal"
            )
        click.echo(f"report      {run_dir / 'report.md'}")
    failed = [o for o in outcomes if o.error is not None]
    if failed:
        raise RunFailed(
            f"{len(failed)} of {len(outcomes)} seed runs failed: {failed[0].error} "
            f"(results so far in {failed[0].results})"
        )


def parse_assignments(assignments: tuple[str, ...]) -> dict[str, object]:
    """``--set PATH=VALUE`` options as an overrides mapping (a bad one is a usage error)."""
    from cosim.scenario import parse_override

    overrides: dict[str, object] = {}
    for item in assignments:
        try:
            path, value = parse_override(item)
        except ValueError as exc:
            raise click.BadParameter(str(exc), param_hint="--set") from None
        overrides[path] = value
    return overrides


def _run_with_ros(
    scenario,
    out: Path | None,
    text: str,
    progress=None,
    domain: int | None = None,
    qos: str | None = None,
    real_time_factor: float | None = None,
    overwrite: bool = False,
):
    """The run in this process, its sensor streams published by a ROS 2 node process and
    recorded to run.mcap by a recorder process (cosim.ros_run). A failure of the run is
    reported exactly as without ROS; a failure of the ROS side after a completed run as one
    line saying what run.mcap holds (exit 1); SIGINT/SIGTERM as one line (exit 130)."""
    import importlib.util

    if importlib.util.find_spec("rclpy") is None:
        raise RunFailed("--ros / output.mcap needs the ROS 2 packages (rclpy is not importable: "
                        "pip install -e '.[ros]'); use --no-ros")
    from cosim.ros_run import RosRunError, resolve_settings, run_with_recording
    from cosim.runner import make_run_dir
    from ros_nodes.errors import RosNodesError

    try:
        choice = resolve_settings(scenario, domain, qos, real_time_factor)
        click.echo(
            f"ROS domain {choice.domain.domain_id} ({choice.domain.origin}), discovery "
            f"{choice.settings.discovery}, QoS {choice.settings.qos}",
            err=True,
        )
        run_dir = make_run_dir(scenario, out, overwrite)
        outcome, ros = run_with_recording(scenario, run_dir, text, choice, progress=progress)
    except RosNodesError as exc:  # e.g. a bad sensor parameter (2), a node that cannot start
        error = RosRunError(str(exc))
        error.exit_code = exc.exit_code
        raise error from None
    if outcome.error is None and not ros.ok:
        outcome.error = RosRunError(ros.describe())
    return outcome
