"""``cosim record | play | analyze | mcap-recover``: ROS 2 streams and MCAP recordings.

Library work lives in :mod:`ros_nodes`; these commands parse options and report. Errors are
one line without traceback: exit code 2 for a bad input (an unreadable or damaged recording,
a wrong option value), 1 for a failure of the ROS graph (no subscriber, a node that died).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import click

from cosim.commands.common import verbosity_option


def _examples(*lines: str) -> str:
    """A command's epilog: its example command lines."""
    return "\b\nExamples:\n" + "\n".join(f"  {line}" for line in lines)


RECORDING = click.argument(
    "recording", type=click.Path(exists=True, dir_okay=False, path_type=Path)
)
"""The MCAP file a command reads (must exist)."""


def _folder_option(flag: str, name: str, what: str, note: str = ""):
    """``flag DIRECTORY``: a folder for one ``what`` per sensor."""
    return click.option(
        flag, name, type=click.Path(file_okay=False, path_type=Path),
        help=f"Folder for one {what} per sensor{note}.",
    )  # fmt: skip


def _ros_error(exc: Exception) -> click.ClickException:
    error = click.ClickException(str(exc))
    error.exit_code = getattr(exc, "exit_code", 1)
    return error


def _say_if_unfinished(recording: Path) -> None:
    """One line on stderr when the file has no summary (read by streaming instead)."""
    from ros_nodes.reader import recording_state, recover_hint

    state = recording_state(recording)
    if state.exists and not state.closed and state.messages > 0:
        stop = f", stopped at {state.stopped_by}" if state.stopped_by else ""
        click.echo(
            f"{recording}: unfinished recording (no summary): reading by streaming, "
            f"{state.messages} messages{stop}; {recover_hint(recording)}",
            err=True,
        )


@click.command(
    "record",
    epilog=_examples(
        "cosim record /clock /bridge/point_1/imu -o run.mcap",
        "cosim record --regex '^/bridge/' -o bridge.mcap",
        "cosim record --all -o all.mcap",
    ),
)
@click.argument("topics", nargs=-1)
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(dir_okay=False, path_type=Path),
    help="MCAP file to create (never overwritten).",
)
@click.option("--regex", help="Also record topics whose name matches this expression.")
@click.option("--all", "all_topics", is_flag=True, help="Record every topic but /rosout etc.")
@verbosity_option
def record_cmd(topics: tuple[str, ...], output: Path, regex: str | None, all_topics: bool) -> None:
    """Record TOPICS (NAME or NAME:pkg/msg/Type) of the running ROS 2 graph until Ctrl-C.

    Uses ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE from the environment.
    """
    from ros_nodes.errors import RosNodesError
    from ros_nodes.launch import with_fastdds_defaults
    from ros_nodes.recorder import StopFlag, TopicRequest, record

    with_fastdds_defaults(os.environ)
    stop = StopFlag()
    stop.install()
    try:
        summary = record(
            output,
            [TopicRequest.parse(t) for t in topics],
            regex=regex,
            all_topics=all_topics,
            should_stop=stop,
            on_ready=lambda: click.echo(f"recording to {output}; Ctrl-C to stop", err=True),
        )
    except RosNodesError as exc:
        raise _ros_error(exc) from None
    for topic, count in summary.counts.items():
        click.echo(f"{topic}: {count}")
    click.echo(f"{output}: {summary.total} messages")


@click.command("play", epilog=_examples("cosim play run.mcap --rate 2 --loop"))
@RECORDING
@click.option(
    "--rate",
    default=1.0,
    show_default=True,
    type=click.FloatRange(min=0, min_open=True),
    help="Speed factor on the recorded simulated time (header stamps).",
)
@click.option(
    "--by-log-time",
    is_flag=True,
    help="Pace by the recording's receive times (its wall clock) instead of the stamps.",
)
@click.option("--afap", is_flag=True, help="As fast as possible (ignores --rate).")
@click.option("--loop", is_flag=True, help="Start again at the end until Ctrl-C.")
@click.option("--topic", "topics", multiple=True, help="Only these topics (repeatable).")
@click.option("--no-clock", is_flag=True, help="Do not publish /clock.")
@click.option(
    "--wait-subscribers",
    default=0,
    show_default=True,
    type=click.IntRange(min=0),
    help="Wait until every topic has this many subscribers.",
)
@verbosity_option
def play_cmd(
    recording: Path,
    rate: float,
    by_log_time: bool,
    afap: bool,
    loop: bool,
    topics: tuple[str, ...],
    no_clock: bool,
    wait_subscribers: int,
) -> None:
    """Publish RECORDING again (raw CDR, recorded types and QoS, with /clock)."""
    from ros_nodes.errors import RosNodesError
    from ros_nodes.launch import with_fastdds_defaults
    from ros_nodes.player import play
    from ros_nodes.recorder import StopFlag

    with_fastdds_defaults(os.environ)  # prompt final acknowledgements (50 ms heartbeat)
    _say_if_unfinished(recording)
    stop = StopFlag()
    stop.install()
    try:
        summary = play(
            recording,
            rate=None if afap else rate,
            loop=loop,
            topics=list(topics) or None,
            publish_clock=not no_clock,
            wait_subscribers=wait_subscribers,
            should_stop=stop,
            on_loop=lambda k: click.echo(f"loop {k} done", err=True),
            timeline="log" if by_log_time else "stamp",
        )
    except RosNodesError as exc:
        raise _ros_error(exc) from None
    for topic, count in summary.published.items():
        click.echo(f"{topic}: {count}")
    click.echo(
        f"{recording}: {summary.total} messages in {summary.wall_time_s:.3f} s, "
        f"{summary.loops} complete loop(s), paced by "
        f"{'simulated time' if summary.timeline == 'stamp' else 'log time'}"
    )


@click.command(
    "analyze",
    epilog=_examples(
        "cosim analyze run.mcap",
        "cosim analyze run.mcap --lowpass 40 --plots out/ --csv out/ --json",
    ),
)
@RECORDING
@click.option(
    "--lowpass",
    "lowpass_hz",
    type=click.FloatRange(min=0, min_open=True),
    help="Also report values after a zero-phase 4th-order Butterworth low-pass (Hz).",
)
@click.option(
    "--rms-window",
    "rms_window_s",
    type=click.FloatRange(min=0, min_open=True),
    help="Max running RMS over this window (s) instead of the whole record.",
)
@click.option(
    "--gravity",
    type=click.Choice(["z", "mean", "none"]),
    default="z",
    show_default=True,
    help="How gravity is removed (z: subtract 9.80665 on z).",
)
@click.option("--topic", "topics", multiple=True, help="Only these Imu topics (repeatable).")
@_folder_option("--plots", "plots", "PNG", " (time history, PSD, spectrogram)")
@_folder_option("--csv", "csv_dir", "CSV")
@_folder_option("--parquet", "parquet_dir", "Parquet file", " (needs pyarrow)")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@verbosity_option
def analyze_cmd(
    recording: Path,
    lowpass_hz: float | None,
    rms_window_s: float | None,
    gravity: str,
    topics: tuple[str, ...],
    plots: Path | None,
    csv_dir: Path | None,
    parquet_dir: Path | None,
    as_json: bool,
) -> None:
    """Per topic: count, rate, gaps; per Imu sensor: max/RMS in Gal, Welch PSD peaks.

    A sweep table (``sweep.parquet`` of ``cosim sweep``): its envelope and worst cases."""
    if recording.suffix == ".parquet":
        from cosim.commands.sweep import analyze_sweep_table

        return analyze_sweep_table(recording, plots, as_json)
    import numpy as np  # here: every other command would pay for it

    from ros_nodes.analysis import AnalysisOptions, sensor_stats, summary_dict, topic_stats
    from ros_nodes.errors import RosNodesError
    from ros_nodes.export import export_csv, export_parquet
    from ros_nodes.reader import iter_raw, read_imu, read_topics

    _say_if_unfinished(recording)
    try:
        options = AnalysisOptions(gravity=gravity, rms_window_s=rms_window_s, lowpass_hz=lowpass_hz)
        series = read_imu(recording, list(topics) or None)
        stats = []
        imu_stamps = {t: s.stamp_ns for t, s in series.items()}
        times: dict[str, list[int]] = {
            t.topic: [] for t in read_topics(recording) if t.topic not in imu_stamps
        }
        for m in iter_raw(recording, list(times)):
            times[m.topic].append(m.publish_time_ns)
        for t, ts in {
            **{k: np.asarray(v, np.int64) for k, v in times.items()},
            **imu_stamps,
        }.items():
            stats.append(topic_stats(t, ts, options.gap_factor))
        sensors, arrays = {}, {}
        for topic, s in series.items():
            sensors[topic], arrays[topic] = sensor_stats(s, options)
        written: list[Path] = []
        if plots is not None:
            from ros_nodes.plots import sensor_figure

            plots.mkdir(parents=True, exist_ok=True)
            for topic in sensors:
                name = topic.strip("/").replace("/", "__") + ".png"
                written.append(sensor_figure(sensors[topic], arrays[topic], plots / name))
        if csv_dir is not None:
            written += export_csv(series, csv_dir)
        if parquet_dir is not None:
            written += export_parquet(series, parquet_dir)
    except RosNodesError as exc:
        raise _ros_error(exc) from None
    summary = summary_dict(str(recording), stats, sensors, options)
    if as_json:
        click.echo(json.dumps(summary, indent=2))
    else:
        click.echo(f"{recording}  (gravity removed: {gravity}; 1 Gal = 0.01 m/s^2)")
        for t in sorted(stats, key=lambda x: x.topic):
            click.echo(
                f"  {t.topic}: {t.count} msgs, {t.rate_hz:.1f} Hz, {t.gaps} gaps "
                f"(max {t.max_gap_s * 1e3:.1f} ms, ~{t.missing_estimate} missing)"
            )
        for topic, s in sensors.items():
            line = (
                f"  {topic} [{s.frame_id}]: z max {s.max_abs_gal[2]:.3f} Gal, "
                f"RMS {s.rms_gal[2]:.3f} Gal ({s.rms_window})"
            )
            if s.lowpass_hz is not None:
                line += (
                    f"; low-pass {s.lowpass_hz:g} Hz: max {s.max_abs_gal_filtered[2]:.3f}, "
                    f"RMS {s.rms_gal_filtered[2]:.3f} Gal"
                )
            click.echo(line)
            peaks = ", ".join(f"{p['frequency_hz']:.2f} Hz" for p in s.psd_peaks_z)
            click.echo(f"    PSD peaks (z): {peaks}")
    for path in written:
        click.echo(f"wrote {path}", err=True)


@click.command(
    "mcap-recover",
    epilog=_examples(
        "cosim mcap-recover logs/shinkansen-viaduct-*/seed-1/run.mcap",
        "cosim mcap-recover run.mcap -o run-closed.mcap && cosim analyze run-closed.mcap",
    ),
)
@RECORDING
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=Path),
    help="File to write (default: RECORDING with .recovered.mcap; never overwritten).",
)
@verbosity_option
def mcap_recover_cmd(recording: Path, output: Path | None) -> None:
    """Write a closed copy of an unfinished or damaged MCAP recording (recorder killed, disk
    full): every readable message, with summary and indexes, for tools that need them."""
    from ros_nodes.errors import RosNodesError
    from ros_nodes.recover import recover

    try:
        result = recover(recording, output)
    except RosNodesError as exc:
        raise _ros_error(exc) from None
    for topic, count in sorted(result.counts.items()):
        click.echo(f"{topic}: {count}")
    notes = []
    if result.stopped_by:
        notes.append(f"source ends in a truncated record ({result.stopped_by})")
    if result.skipped_chunks:
        notes.append(f"{result.skipped_chunks} damaged chunk(s) skipped")
    click.echo(
        f"{result.output}: {result.messages} messages recovered from {recording}"
        + (f" ({'; '.join(notes)})" if notes else "")
    )
