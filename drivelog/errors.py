"""One error base for drivelog; one subclass a stage.

Every message says what failed, where (file, topic, frame) and what to do. The CLI prints
``str(error)`` on one line and exits with ``error.exit_code``.
"""

from __future__ import annotations


class DrivelogError(Exception):
    """Base of every error drivelog raises on purpose."""

    exit_code: int = 1


class ContractError(DrivelogError):
    """A file does not match the data contract it claims (format, version, columns)."""


class FormatVersionError(ContractError):
    """A file was written by a format version this drivelog cannot read."""

    def __init__(self, path: object, kind: str, found: object, expected: object, fix: str) -> None:
        super().__init__(
            f"{path}: {kind} format version {found} is not supported "
            f"(this drivelog reads version {expected}); {fix}"
        )


class DriveLogFileError(DrivelogError):
    """A drive log file (canonical MCAP) is unreadable, damaged or incomplete, or cannot be
    written as asked. (Not `DrivelogError`, the base of every drivelog error.)"""


class IngestError(DrivelogError):
    """A recording could not be turned into a drive log."""


class SimulateError(DrivelogError):
    """The simulator was asked for something it cannot build."""


class LabelError(DrivelogError):
    """Sections could not be labelled from the steering."""


class PairsError(DrivelogError):
    """Frame or pair shards could not be built or read."""


class TrainError(DrivelogError):
    """A model could not be trained, saved or loaded."""


class EvalError(DrivelogError):
    """Teach, evaluation or a study could not run."""


class NavigateError(DrivelogError):
    """The navigator was fed something it cannot use."""


class ExportError(DrivelogError):
    """A model could not be exported for the vehicle, or an export cannot be run."""


class PipelineError(DrivelogError):
    """The end-to-end job (demo, run) could not run a stage."""
