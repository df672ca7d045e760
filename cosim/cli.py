"""The ``cosim`` command line: parses arguments, calls library functions, prints results.

click is used for its composable command groups, generated help with per-command epilogs
(our examples) and its testing runner; it is the only place in the project that prints.
Every failure is one line on standard error, never a traceback; exit codes (docs/reliability.md):

- 0: done; 1: the run failed or stopped (results so far are kept), or an internal error (its
  traceback goes to a log file the message names); 2: invalid input (scenario field, FMU,
  mapping, file, option); 130: interrupted (Ctrl-C / SIGINT; SIGTERM gives 143).
"""

from __future__ import annotations

import signal
import sys
from pathlib import Path

import click

from cosim import __version__
from cosim.commands.common import set_verbosity, verbosity_option
from cosim.errors import CosimError, ScenarioError, Terminated

EXAMPLES = """\b
Examples:
  cosim validate scenarios/quick.toml
  cosim run scenarios/shinkansen-viaduct.toml          # the reference case, with run.mcap
  cosim run scenarios/quick.toml --no-ros --json
  cosim run scenarios/quick.toml --no-ros --set motion.speed=80
  cosim eigen scenarios/shinkansen-viaduct.toml --block 1 --modes 20 --json
  cosim build-fmu --cars 16 --out train.fmu
  cosim check-fmu train.fmu
  cosim analyze logs/shinkansen-viaduct-*/seed-1/run.mcap --lowpass 40
  cosim sweep scenarios/viaduct-hslm-sample.toml --workers 2
  cosim record /bridge/point_1/imu /clock -o capture.mcap
  cosim play logs/shinkansen-viaduct-*/seed-1/run.mcap --rate 1.0
  cosim mcap-recover logs/shinkansen-viaduct-*/seed-1/run.mcap   # closed copy of an unfinished file
  cosim ambient scenarios/shm-ambient.toml --duration 60
  cosim oma logs/shm-viaduct-ambient-*/run.mcap --fmax 12
  cosim traffic scenarios/traffic-day.toml
"""


@click.group(
    context_settings={
        "help_option_names": ["-h", "--help"],
        "max_content_width": 110,
        "terminal_width": 110,
    },
    epilog=EXAMPLES,
)
@click.version_option(__version__, "-V", "--version", prog_name="cosim")
@click.option("-v", "--verbose", count=True, help="Log progress (-v) or details (-vv).")
def cli(verbose: int) -> None:
    """Co-simulation of train-bridge interaction: vehicle FMU + FE bridge, ROS 2 / MCAP sensors."""
    set_verbosity(verbose)


@cli.command(
    epilog="\b\nExamples:\n  cosim validate scenarios/shinkansen-viaduct.toml\n"
    "  cosim validate scenarios/quick.toml --set integrator.dt=0.001 --json"
)
@click.argument("scenario", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--set",
    "assignments",
    multiple=True,
    metavar="PATH=VALUE",
    help="Override a scenario field by dotted path (as in cosim run).",
)
@click.option(
    "--schema-only",
    is_flag=True,
    help="Check the file alone (fast): skip building the bridge, its modes and the FMU.",
)
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
@verbosity_option
def validate(
    scenario: Path, assignments: tuple[str, ...], schema_only: bool, as_json: bool
) -> None:
    """Check a scenario as `cosim run` would, before anything runs, and summarise it.

    Builds the bridge (and its modes, cached), the vehicle FMU and the track, then checks what
    needs them: the train stays on the track, dt resolves the contact and the modes kept, the
    results fit on disk, and which coupling will run.
    """
    import json

    from cosim.commands.run import parse_assignments
    from cosim.scenario import load_scenario, summary

    loaded = load_scenario(scenario, parse_assignments(assignments))
    lines = summary(loaded)
    result: dict[str, object] = {"scenario": str(scenario), "valid": True, "summary": lines}
    from cosim.scenario import MovingLoadVehicle

    if not schema_only and not isinstance(loaded.vehicle, MovingLoadVehicle):
        from cosim.runner import prepare_run

        prepared = prepare_run(loaded)
        prepared.close()
        lines.append(f"coupling   will run {prepared.plan.describe()}")
        lines.append(f"steps      {prepared.n_steps} of {loaded.integrator.dt:g} s")
        lines.extend(f"check      {note}" for note in prepared.notes)
        result.update(coupling=prepared.plan.describe(), steps=prepared.n_steps)
    if as_json:
        click.echo(json.dumps(result, indent=2))
        return
    for line in lines:
        click.echo(line)
    click.echo(f"{scenario}: valid")


def _register_optional_commands() -> None:
    """Add the subcommands that live in their own modules under ``cosim/commands``."""
    from importlib import import_module

    for module_name, attrs in _COMMAND_MODULES:
        try:
            module = import_module(f"cosim.commands.{module_name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"cosim.commands.{module_name}":
                continue  # not landed yet
            raise
        for attr in attrs:
            cli.add_command(getattr(module, attr))


_COMMAND_MODULES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("run", ("run_cmd",)),
    ("eigen", ("eigen_cmd",)),
    ("fmu", ("build_fmu_cmd",)),
    ("check_fmu", ("check_fmu_cmd",)),
    ("ros", ("record_cmd", "play_cmd", "analyze_cmd", "mcap_recover_cmd")),
    ("sweep", ("sweep_cmd",)),
    ("shm", ("ambient_cmd", "oma_cmd", "traffic_cmd")),
)

_register_optional_commands()


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script: run the CLI, turn every failure into one line."""
    previous = _terminate_as_interrupt()
    try:
        cli.main(args=argv, prog_name="cosim", standalone_mode=False)
    except click.exceptions.Abort as exc:
        return _interrupted(exc.__context__)
    except KeyboardInterrupt as exc:
        return _interrupted(exc)
    except click.ClickException as exc:
        exc.show()
        return exc.exit_code
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except ScenarioError as exc:
        click.echo(str(exc), err=True)
        return 2
    except CosimError as exc:
        click.echo(f"error: {exc}", err=True)
        return getattr(exc, "exit_code", 1)
    except Exception as exc:  # a bug or an unforeseen fault: one line, traceback to a file
        code = getattr(exc, "exit_code", None)
        if isinstance(code, int) and type(exc).__module__.startswith("ros_nodes"):
            click.echo(f"error: {exc}", err=True)  # ros_nodes' typed errors carry their code
            return code
        where = _write_traceback(exc)
        click.echo(
            f"error: internal error: {type(exc).__name__}: {exc} (traceback in {where})", err=True
        )
        return 1
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    return 0


def _terminate_as_interrupt():
    """SIGTERM stops a command as Ctrl-C does (files written, one line); the old handler."""

    def handler(signum, frame):
        raise Terminated()

    handler.interrupt_only = True  # type: ignore[attr-defined]  # ROS launch may take it over

    try:
        return signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread (e.g. called from a test's worker thread)
        return None


def _interrupted(exc: BaseException | None) -> int:
    """One line for Ctrl-C / SIGTERM; exit 130 or 143."""
    results = getattr(exc, "results", None)
    kept = f": results so far in {results}" if results else ""
    if isinstance(exc, Terminated):
        click.echo(f"terminated (SIGTERM){kept}", err=True)
        return 143
    click.echo(f"interrupted{kept}", err=True)
    return 130


def _write_traceback(exc: BaseException) -> Path | str:
    """The traceback of ``exc`` in ``<cache>/logs/`` (or, failing that, a note why not)."""
    import datetime as dt
    import traceback

    from cosim.paths import cache_dir

    try:
        folder = cache_dir() / "logs"
        folder.mkdir(parents=True, exist_ok=True)
        stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%S%f")
        path = folder / f"error-{stamp}.log"
        path.write_text("".join(traceback.format_exception(exc)))
        return path
    except OSError as err:
        return f"nowhere: {err.strerror}"


if __name__ == "__main__":
    sys.exit(main())
