"""Every command of the CLI has help text, and `--help` works everywhere."""

from __future__ import annotations

import re

import typer.main
from typer import _click as click
from typer.core import TyperGroup
from typer.testing import CliRunner

from cli.app import COMMAND_ORDER, app


def _walk(
    command: click.Command, path: tuple[str, ...] = ()
) -> list[tuple[tuple[str, ...], click.Command]]:
    found = [(path, command)]
    if isinstance(command, TyperGroup):
        for name, sub in command.commands.items():
            found.extend(_walk(sub, (*path, name)))
    return found


def test_every_command_has_help_text() -> None:
    root = typer.main.get_command(app)
    commands = _walk(root)
    missing = [" ".join(p) for p, c in commands if p and not (c.help or "").strip()]
    assert missing == []
    runner = CliRunner()
    for path, _command in commands:
        result = runner.invoke(app, [*path, "--help"])
        assert result.exit_code == 0, (path, result.output)
        assert "Usage" in result.output


def test_version() -> None:
    result = CliRunner().invoke(app, ["--version"])
    assert result.exit_code == 0
    assert "drivelog" in result.output


def test_root_help_lists_commands_in_the_data_order() -> None:
    root = typer.main.get_command(app)
    listed = root.list_commands(click.Context(root))
    assert sorted(listed) == sorted(root.commands)  # every command, once
    expected = ["ingest", "info", "doctor", "simulate", "label", "plot", "pairs", "train"]
    expected += ["teach", "eval", "study", "repeat", "demo", "run"]
    assert listed == [name for name in expected if name in root.commands]
    assert set(listed) <= set(COMMAND_ORDER)  # a new command must be given its place
    output = CliRunner().invoke(app, ["--help"]).output
    shown = [m[1] for line in output.splitlines() if (m := re.match(r"\W ([a-z]+)\s", line))]
    assert [name for name in shown if name in listed] == listed
