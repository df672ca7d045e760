"""The README's two set-up commands stay true: CI runs exactly the test command."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _command_after(marker: str) -> str:
    text = (ROOT / "README.md").read_text()
    match = re.search(rf"<!-- {marker} -->\s*```sh\n(.+?)\n```", text)
    assert match, f"README.md has no command after <!-- {marker} -->"
    return match.group(1).strip()


def test_ci_runs_exactly_the_readme_test_command() -> None:
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert _command_after("test-command") in ci


def test_each_readme_command_is_one_line_that_sets_up_its_own_venv() -> None:
    for marker in ("main-command", "test-command"):
        command = _command_after(marker)
        assert "\n" not in command
        assert command.startswith("python3 -m venv .venv && .venv/bin/pip install")


def test_logs_folder_keeps_runs_out_of_git() -> None:
    ignore = (ROOT / "logs" / ".gitignore").read_text().splitlines()
    assert "*" in ignore and "!.gitignore" in ignore
