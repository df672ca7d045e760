"""``cosim run``: one co-simulation run of a scenario, with a progress bar and a summary."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from cosim.errors import CosimError


class RunFailed(CosimError):
    """The run stopped before its end; its results so far are on disk."""

    exit_code = 1


@click.command(
    "run",
    epilog="\b\nExamples:\n  cosim run scenarios/quick.toml\n"
    "  cosim run scenarios/shinkansen-viaduct.toml --dt 0.002 --json",
)
@click.argument("scenario", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), help="Run folder.")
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
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def run_cmd(
    scenario: Path,
    out: Path | None,
    dt: float | None,
    scheme: str | None,
    acceleration: str | None,
    as_json: bool,
    quiet: bool,
) -> None:
    """Run a scenario: results, report and (with output.mcap) an MCAP log in a run folder."""
    from cosim.runner import run_scenario
    from cosim.scenario import load_scenario, parse_scenario

    loaded = load_scenario(scenario)
    overrides = {}
    if dt is not None:
        overrides.setdefault("integrator", {})["dt"] = dt
    if scheme is not None:
        overrides.setdefault("coupling", {})["scheme"] = scheme
    if acceleration is not None:
        overrides.setdefault("coupling", {})["acceleration"] = acceleration
    if overrides:
        data = loaded.model_dump(mode="python", exclude_unset=True)
        for section, values in overrides.items():
            data.setdefault(section, {}).update(values)
        loaded = parse_scenario(data, f"{scenario} (with command-line overrides)")
    bar = None
    if not quiet and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=0, unit="step", file=sys.stderr, dynamic_ncols=True)

    def progress(k: int, n: int) -> None:
        if bar is None:
            return
        if bar.total != n:
            bar.total = n
        if k % 50 == 0 or k == n:
            bar.update(k - bar.n)
            bar.set_postfix_str(f"t={k * loaded.integrator.dt:.3f} s", refresh=False)

    try:
        outcome = run_scenario(loaded, out, scenario_text=scenario.read_text(), progress=progress)
    finally:
        if bar is not None:
            bar.close()
    summary = outcome.summary
    summary["run_dir"] = str(outcome.run_dir)
    if as_json:
        click.echo(json.dumps(summary, indent=2))
    else:
        click.echo(f"run folder  {outcome.run_dir}")
        click.echo(
            f"steps {summary['steps']}, mean iterations {summary['mean_iterations']:.2f}, "
            f"wall {summary['wall_time_s']:.1f} s, contact losses {summary['contact_loss_count']}"
        )
        for name, p in summary["points"].items():
            freqs = ", ".join(f"{f:.1f}" for f in p["dominant_frequencies_hz"][:3])
            click.echo(
                f"{name:>10}: max {p['max_abs_gal']:8.2f} Gal  RMS {p['rms_gal']:7.2f} Gal  "
                f"peaks {freqs} Hz"
            )
        if outcome.report is not None:
            click.echo(f"report      {outcome.report}")
    if outcome.error is not None:
        raise RunFailed(f"{outcome.error} (results so far in {outcome.results})")
