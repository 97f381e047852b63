"""The `drivelog` command line: a thin typer layer over the library.

Each stage's commands live in their own module and register themselves on the root app. A command
parses its options, builds the stage's config, calls one library function and prints its summary.
A `DrivelogError` becomes one line on stderr and the error's exit code; no traceback. So does an
operating-system error (a full or read-only disk, a permission): one line naming the path and
what to do (`drivelog.io.oserrors.describe_os_error`), exit 1.
"""

from __future__ import annotations

import contextlib
import inspect
import os
import signal
import sys
from typing import Any, Final

import typer
from typer.core import TyperGroup

from drivelog import __version__
from drivelog.errors import DrivelogError

# typer passes a typer.Context; the signatures it overrides name its base, which lives in the
# vendored click (typer._click, private): ``Any`` keeps the overrides compatible without it
Context = Any

# `drivelog --help` lists the commands in the order the data flows through them; a command not
# named here comes after these, in the order it was registered.
COMMAND_ORDER: Final = (
    "ingest",
    "laps",
    "info",
    "doctor",
    "simulate",
    "label",
    "review",
    "plot",
    "pairs",
    "train",
    "teach",
    "eval",
    "study",
    "repeat",
    "export",
    "demo",
    "run",
)


# optional dependencies -> the extra of the distribution that installs them
OPTIONAL_EXTRAS: Final = {
    "torch": "train",
    "onnx": "export",
    "safetensors": "export",
    "onnxruntime": "car",
    "h5py": "hdf5",
    "ray": "ray",
    "matplotlib": "plots",
}


class DrivelogGroup(TyperGroup):
    """The root group: lists its commands in the data's order (`COMMAND_ORDER`) and turns
    drivelog's errors into one-line messages and exit codes."""

    def list_commands(self, ctx: Context) -> list[str]:
        rank = {name: k for k, name in enumerate(COMMAND_ORDER)}
        return sorted(super().list_commands(ctx), key=lambda name: rank.get(name, len(rank)))

    def invoke(self, ctx: Context) -> Any:
        try:
            return super().invoke(ctx)
        except DrivelogError as err:
            message = " ".join(str(err).split())
            typer.echo(f"error: {message}", err=True)
            ctx.exit(err.exit_code)
        except ModuleNotFoundError as err:  # an optional dependency of this command is missing
            extra = OPTIONAL_EXTRAS.get((err.name or "").partition(".")[0])
            if extra is None:
                raise
            typer.echo(
                f"error: this command needs {err.name}, which is not installed; install it with "
                f"pip install 'drivelog[{extra}]'",
                err=True,
            )
            ctx.exit(1)
        except BrokenPipeError:  # `drivelog info ... | head` closed the pipe: nothing to say
            with contextlib.suppress(OSError):
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            ctx.exit(1)
        except OSError as err:
            from drivelog.io.oserrors import describe_os_error

            typer.echo(f"error: {describe_os_error(err)}", err=True)
            ctx.exit(1)
        except KeyboardInterrupt:
            typer.echo("interrupted: nothing half-written was left behind", err=True)
            ctx.exit(130)


app = typer.Typer(
    cls=DrivelogGroup,
    name="drivelog",
    help=(
        "Turn recorded vehicle drives into one-shot path-navigation training sets and models.\n\n"
        "The data's path: ingest (or simulate) -> label -> pairs -> train -> teach / eval "
        "-> repeat. "
        "`drivelog demo` runs all of it on the built-in simulator."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"drivelog {__version__}")
        raise typer.Exit


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    """drivelog: one-shot path navigation from recorded drives."""


def reflow_help(text: str) -> str:
    """A command's help as typer's rich help shows it well: each paragraph's source line breaks
    joined (typer keeps them, so a docstring's 99-column lines broke mid-sentence in an
    80-column terminal), except before a line starting with ``drivelog `` (one example a line)
    and in a ``\\b`` paragraph (kept as written)."""
    paragraphs = []
    for paragraph in inspect.cleandoc(text).split("\n\n"):
        if paragraph.startswith("\b"):
            paragraphs.append(paragraph)
            continue
        lines: list[str] = []
        for line in paragraph.splitlines():
            stripped = line.strip()
            if lines and not stripped.startswith("drivelog "):
                lines[-1] = f"{lines[-1]} {stripped}"
            else:
                lines.append(stripped)
        paragraphs.append("\n".join(lines))
    return "\n\n".join(paragraphs)


def _reflow_commands(typer_app: typer.Typer) -> None:
    for command in typer_app.registered_commands:
        text = command.help if command.help is not None else inspect.getdoc(command.callback)
        if text:
            command.help = reflow_help(text)
    for group in typer_app.registered_groups:
        if group.typer_instance is not None:
            _reflow_commands(group.typer_instance)


def _register() -> None:
    from . import commands

    for module in commands.MODULES:
        module.register(app)
    _reflow_commands(app)


_register()


def main() -> None:
    """Entry point of the installed `drivelog` command."""
    try:
        app()
    finally:
        # the command has finished (or said why not): a Ctrl-C landing while Python shuts down
        # would print a traceback from its exit handlers, and there is nothing left to stop
        signal.signal(signal.SIGINT, signal.SIG_IGN)
