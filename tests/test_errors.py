"""`drivelog.errors`: one base, one subclass a stage; the drive-log error is not named like the
base."""

from __future__ import annotations

from drivelog import errors
from drivelog.errors import DrivelogError, DriveLogFileError


def test_the_drive_log_error_is_not_named_like_the_base() -> None:
    assert issubclass(DriveLogFileError, DrivelogError)
    assert DriveLogFileError is not DrivelogError
    assert not hasattr(errors, "DriveLogError")  # the old name, one capital away, is gone
