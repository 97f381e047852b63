"""Click groups the stage modules build on (kept out of `cli.app`, which imports every stage)."""

from __future__ import annotations

from typer import _click as click  # typer >= 0.20 vendors click; its Context is this one
from typer.core import TyperGroup


class DefaultCommandGroup(TyperGroup):
    """A group that runs its ``default_command`` when the first argument names no subcommand.

    ``drivelog train DATASET`` runs ``drivelog train mcn DATASET``; ``drivelog train steer DATASET``
    runs the steering trainer.
    """

    default_command = ""

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        if (
            self.default_command
            and args
            and args[0] not in self.commands
            and args[0] not in ("--help", "-h")
        ):
            args = [self.default_command, *args]
        return super().parse_args(ctx, args)
