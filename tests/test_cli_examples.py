"""Every example in ``cosim --help``, each subcommand's ``--help`` and the README's ``sh``
blocks runs, verbatim, and does what it says.

Each example runs as a shell command line (globs, quotes, ``&&`` and comments as a user's
shell reads them) in a fresh folder that holds the shipped ``scenarios/`` and ``.venv`` (this
interpreter's environment), so ``cosim ...`` and ``.venv/bin/cosim ...`` both resolve. An
example that reads what another documented example writes (``logs/shinkansen-viaduct-*/
run.mcap``, ``train.fmu``, ...) gets a copy of that example's output: the writing example runs
once per session (:class:`Makers`) and its own test checks it. The recording examples run
together, during the README's live run on domain 42; ``cosim play ... --loop`` is stopped with
Ctrl-C after one loop. Every example must exit 0 without a traceback; a ``--json`` one prints
JSON; every file or folder it names after ``-o``/``--out``/``--plots``/``--csv``/``--plot``
exists afterwards; a recording or a replay has messages. The parse test below is the fast
check of the same list.
"""

from __future__ import annotations

import itertools
import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import click
import pytest

from cosim.cli import cli

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT = 1800.0
"""s: an example that takes longer than this has hung."""


def _help_examples() -> list[str]:
    found: list[str] = []
    texts = [cli.epilog or ""] + [c.epilog or "" for c in cli.commands.values()]
    for text in texts:
        for line in text.splitlines():
            line = line.strip()
            if line.startswith("cosim "):
                found.append(line)
    return found


def _readme_examples() -> list[str]:
    text = (ROOT / "README.md").read_text()
    return [
        line.strip()
        for block in re.findall(r"```sh\n(.*?)```", text, re.S)
        for line in block.splitlines()
        if line.strip().startswith(".venv/bin/cosim ")
    ]


def _normal(example: str) -> str:
    """The command line without its comment and its ``.venv/bin/`` prefix: one key per
    distinct command (the README and the help may show the same one)."""
    words = shlex.split(example, comments=True)
    if words and words[0] == ".venv/bin/cosim":
        words[0] = "cosim"
    return shlex.join(words)


def _commands(example: str) -> list[list[str]]:
    """The cosim invocations of one example line (``a && b`` gives two; comments dropped)."""
    words = shlex.split(example, comments=True)
    out, current = [], []
    for w in words:
        if w == "&&":
            out.append(current)
            current = []
        else:
            current.append(w)
    out.append(current)
    return [c[1:] for c in out if c and c[0] in ("cosim", ".venv/bin/cosim")
            and c[1:2] != ["--help"]]  # fmt: skip


ALL_EXAMPLES = _help_examples() + _readme_examples()
EXAMPLES: dict[str, str] = {}
"""Normal form -> the example line as shown (the first place that shows it)."""
for _line in ALL_EXAMPLES:
    EXAMPLES.setdefault(_normal(_line), _line)

_AMBIENT = "cosim ambient scenarios/shm-ambient.toml --duration 60"
_AMBIENT_600 = "cosim ambient scenarios/shm-ambient.toml --duration 600"
_SWEEP = "cosim sweep scenarios/viaduct-hslm-sample.toml --workers 2"
MADE_BY = {
    "logs/shinkansen-viaduct-*/seed-1/run.mcap": "cosim run scenarios/shinkansen-viaduct.toml",
    "logs/shm-viaduct-ambient-*/run.mcap": _AMBIENT,
    "logs/shm-viaduct-ambient-*/results.h5": _AMBIENT,
    "logs/sweep-viaduct-hslm-sample/sweep.parquet": _SWEEP,
    "run.mcap": "cosim record /clock /bridge/point_1/imu -o run.mcap",
    "train.fmu": "cosim build-fmu --cars 16 --out train.fmu",
}
"""Files the examples read -> the documented example that writes them (normal form)."""
READS_FROM = {
    "cosim oma 'logs/shm-viaduct-ambient-*/run.mcap' --window 20:300 --window 320:600":
        _AMBIENT_600,
}  # fmt: skip
"""Examples that read a file of MADE_BY from another example than the usual one (the README's
windows before and after the damage at 300 s need the 600 s record)."""

AFTER = {"cosim sweep scenarios/viaduct-hslm-sample.toml --json": _SWEEP}
"""Examples that continue another one's work ("again: every point is done"): they run in a
copy of that example's folder."""

LIVE_RUN = "cosim run scenarios/quick.toml --ros --ros-domain 42 --ros-real-time 1"
"""Paced at real time: the compiled driver runs the quick case in a tenth of a second, before
the recorders started beside it have discovered the node."""
"""The README's live run: the recording examples record it (ROS_DOMAIN_ID=42)."""
RECORDERS = sorted(n for n in EXAMPLES if n.startswith("cosim record "))
_MAKERS = {*MADE_BY.values(), *READS_FROM.values(), *RECORDERS, LIVE_RUN}
"""Examples whose outcome others reuse: each runs once, in the session's fixture."""
LOOPING = "--loop"
"""Examples with this option run until Ctrl-C: stopped after their first loop."""

SLOW = (
    "scenarios/shinkansen-viaduct.toml",  # the reference case (runs, eigen)
    "scenarios/shinkansen-viaduct-direct.toml",  # the same on the direct rail
    "cosim sweep",
    "cosim traffic",
    "logs/shm-viaduct-ambient-",
    "--duration 600",
    "logs/sweep-viaduct-hslm-sample",
    "logs/shinkansen-viaduct-",
    "cosim check-fmu",
)
ROS = ("cosim record", "cosim play", "--ros ", "logs/shinkansen-viaduct-")


def _needs(normal: str) -> list[str]:
    """The makers whose output ``normal`` reads."""
    return sorted({maker for maker, _top in _reads(normal)})


def _reads(normal: str) -> list[tuple[str, str]]:
    """(maker, top-level path it wrote) for each file of MADE_BY that ``normal`` reads, and
    the folder of the example it continues (AFTER)."""
    words = shlex.split(normal)
    found = {(READS_FROM.get(normal, maker), Path(pattern).parts[0])
             for pattern, maker in MADE_BY.items() if pattern in words and maker != normal}
    if normal in AFTER:
        found.add((AFTER[normal], "logs"))
    return sorted(found)


def _uses_ros(normal: str) -> bool:
    if normal.startswith("cosim run scenarios/shinkansen-viaduct") and "--no-ros" not in normal:
        return True  # ROS is on unless --no-ros
    return any(k in normal + " " for k in ROS) and "--no-ros" not in normal


BROKEN: dict[str, str] = {}
"""Examples that fail for a known bug (strict: the test fails once it is fixed, to be removed
from here)."""


def _marks(normal: str) -> list[pytest.MarkDecorator]:
    """slow / ros for an example that is slow or uses ROS, or reads what such a one wrote."""
    marks = []
    if normal in BROKEN:
        marks.append(pytest.mark.xfail(reason=BROKEN[normal], strict=True))
    chain = [normal, *_needs(normal)]
    live = [n for n in chain if n in RECORDERS or n == LIVE_RUN]
    if any(k in n for n in chain for k in SLOW) or live:
        marks.append(pytest.mark.slow)
    if any(_uses_ros(n) for n in chain) or live:
        marks.append(pytest.mark.ros)
    return marks


@dataclass
class Outcome:
    """What one example did: its folder, exit code and output."""

    normal: str
    cwd: Path
    returncode: int
    stdout: str
    stderr: str


def _workspace(path: Path) -> Path:
    """A fresh folder with the shipped scenarios and ``.venv`` (this environment)."""
    path.mkdir(parents=True)
    (path / "scenarios").symlink_to(ROOT / "scenarios")
    (path / ".venv").symlink_to(Path(sys.prefix))
    return path


_DOMAIN: list[str] = []


def _env() -> dict[str, str]:
    """The examples' environment: this interpreter's ``cosim`` first on the PATH, and ROS on
    a free domain of this session with localhost discovery (other runs on the machine keep
    theirs)."""
    if not _DOMAIN:
        from ros_nodes.launch import free_domain_id

        _DOMAIN.append(str(free_domain_id()))
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    env.update(ROS_DOMAIN_ID=_DOMAIN[0], ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("ROS_STATIC_PEERS", None)
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


def _run(line: str, cwd: Path, *, env: dict[str, str] | None = None) -> Outcome:
    done = subprocess.run(
        ["bash", "-c", line], cwd=cwd, env=env or _env(), capture_output=True, text=True,
        timeout=TIMEOUT, check=False,
    )  # fmt: skip
    return Outcome(_normal(line), cwd, done.returncode, done.stdout, done.stderr)


def _start(line: str, cwd: Path, env: dict[str, str], name: str) -> tuple[subprocess.Popen, Path]:
    """Start ``line`` in its own process group; its stderr goes to a file (returned)."""
    err = cwd / f".{name}.stderr"
    out = cwd / f".{name}.stdout"
    proc = subprocess.Popen(
        ["bash", "-c", line], cwd=cwd, env=env, stdout=out.open("w"), stderr=err.open("w"),
        start_new_session=True, text=True,
    )  # fmt: skip
    return proc, err


def _wait_for(path: Path, text: str, proc: subprocess.Popen, seconds: float) -> None:
    deadline = time.monotonic() + seconds
    while text not in path.read_text():
        if proc.poll() is not None or time.monotonic() > deadline:
            raise AssertionError(f"no {text!r} from {proc.args}: {path.read_text()[-2000:]}")
        time.sleep(0.2)


def _interrupt(proc: subprocess.Popen, name: str, cwd: Path) -> Outcome:
    """Ctrl-C to ``proc``'s group, as a terminal sends it; its outcome."""
    os.killpg(proc.pid, signal.SIGINT)
    proc.wait(timeout=120)
    return Outcome(name, cwd, proc.returncode, (cwd / f".{name}.stdout").read_text(),
                   (cwd / f".{name}.stderr").read_text())  # fmt: skip


class Makers:
    """Runs each example that others depend on once per session, in its own folder."""

    def __init__(self, base: Path) -> None:
        self.base = base
        self.done: dict[str, Outcome] = {}

    def outcome(self, normal: str) -> Outcome:
        if normal not in self.done:
            if normal in RECORDERS or normal == LIVE_RUN:
                self._live()
            else:
                cwd = _workspace(self.base / f"maker-{len(self.done)}")
                self.done[normal] = _run(EXAMPLES[normal], cwd)
        return self.done[normal]

    def _live(self) -> None:
        """Every recording example, recording the README's live run on domain 42."""
        cwd = _workspace(self.base / "live")
        env = {**_env(), "ROS_DOMAIN_ID": "42"}  # the live run's --ros-domain 42
        recorders = []
        for k, normal in enumerate(RECORDERS):
            proc, err = _start(EXAMPLES[normal], cwd, env, f"rec{k}")
            recorders.append((normal, proc, err))
        for _normal_name, proc, err in recorders:
            _wait_for(err, "Ctrl-C to stop", proc, 120.0)
        self.done[LIVE_RUN] = _run(EXAMPLES[LIVE_RUN], cwd, env=env)
        time.sleep(2.0)  # the last messages reach the recorders
        for k, (normal, proc, _err) in enumerate(recorders):
            self.done[normal] = _interrupt(proc, f"rec{k}", cwd)
            self.done[normal].normal = normal

    def copy_into(self, cwd: Path, normal: str, top: str) -> None:
        """What ``normal``'s example wrote at ``top`` (a file or folder), copied into ``cwd``."""
        made = self.outcome(normal)
        assert made.returncode == 0, f"{normal} (needed) failed: {made.stderr[-2000:]}"
        source = made.cwd / top
        if source.is_dir():
            shutil.copytree(source, cwd / top, symlinks=True, dirs_exist_ok=True)
        else:
            shutil.copy2(source, cwd / top)


@pytest.fixture(scope="session")
def makers(tmp_path_factory: pytest.TempPathFactory) -> Makers:
    return Makers(tmp_path_factory.mktemp("examples"))


def _named_outputs(words: list[str]) -> list[str]:
    """Paths given to the output options of one invocation."""
    options = {"-o", "--output", "--out", "--plots", "--csv", "--plot"}
    return [b for a, b in itertools.pairwise(words) if a in options]


def _check(outcome: Outcome, shown: str) -> None:
    assert outcome.returncode == 0, (
        f"{shown}: exit {outcome.returncode}\n{outcome.stdout[-1500:]}\n{outcome.stderr[-3000:]}"
    )
    assert "Traceback" not in outcome.stderr, f"{shown}: {outcome.stderr[-3000:]}"
    commands = _commands(shown)
    for args in commands:
        for path in _named_outputs(args):
            assert (outcome.cwd / path).exists(), f"{shown}: wrote no {path}"
    if commands and "--json" in commands[-1]:
        json.loads(outcome.stdout)
    if commands and commands[-1][0] in ("record", "play"):  # "<file>: N messages ..."
        total = re.search(r": (\d+) messages", outcome.stdout)
        assert total and int(total.group(1)) > 0, f"{shown}: {outcome.stdout[-1500:]}"


@pytest.mark.parametrize(
    "normal", [pytest.param(n, marks=_marks(n), id=n) for n in sorted(EXAMPLES)]
)
def test_example_runs_verbatim(normal: str, makers: Makers, tmp_path: Path) -> None:
    shown = EXAMPLES[normal]
    if normal in _MAKERS:
        outcome = makers.outcome(normal)
    elif LOOPING in shlex.split(normal):
        cwd = _workspace(tmp_path / "ws")
        for maker, top in _reads(normal):
            makers.copy_into(cwd, maker, top)
        proc, err = _start(shown, cwd, _env(), "loop")
        _wait_for(err, "loop 1 done", proc, 300.0)
        outcome = _interrupt(proc, "loop", cwd)
    else:
        cwd = _workspace(tmp_path / "ws")
        for maker, top in _reads(normal):
            makers.copy_into(cwd, maker, top)
        outcome = _run(shown, cwd)
    _check(outcome, shown)


def test_every_reader_has_a_documented_writer() -> None:
    for pattern, maker in MADE_BY.items():
        assert maker in EXAMPLES, f"no example makes {pattern} ({maker})"
    for after, first in [*AFTER.items(), *READS_FROM.items()]:
        assert after in EXAMPLES and first in EXAMPLES, (after, first)
    assert LIVE_RUN in EXAMPLES and RECORDERS


def test_there_are_examples_for_every_subcommand() -> None:
    named = {c[0] for e in ALL_EXAMPLES for c in _commands(e) if c}
    assert set(cli.commands) <= named, set(cli.commands) - named


@pytest.mark.parametrize("example", sorted(EXAMPLES))
def test_example_parses_and_names_shipped_scenarios(
    example: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "scenarios").symlink_to(ROOT / "scenarios")
    monkeypatch.chdir(tmp_path)
    # stand-ins, so that click's existence checks pass
    for made in [*MADE_BY, "run-closed.mcap"]:
        path = tmp_path / made.replace("*", "x")
        path.parent.mkdir(parents=True, exist_ok=True)
        path.touch()
    for args in _commands(EXAMPLES[example]):
        args = [a.replace("*", "x") for a in args]
        command = cli.commands[args[0]]
        # click parses without running: unknown options, missing or extra arguments raise
        with command.make_context(args[0], args[1:], resilient_parsing=False) as ctx:
            assert ctx.command is command
        for word in args[1:]:
            if word.startswith("scenarios/"):
                assert (ROOT / word).is_file(), f"{example}: {word} is not shipped"


def test_examples_parse_errors_would_be_caught() -> None:
    # the check above must be able to fail: a misspelt option is a usage error
    command = cli.commands["run"]
    with pytest.raises(click.UsageError):
        command.make_context("run", ["scenarios/quick.toml", "--no-such-option"])
