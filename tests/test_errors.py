"""`drivelog.errors`: one base, one subclass a stage; the drive-log error's old name still works."""

from __future__ import annotations

import pytest

from drivelog import errors
from drivelog.errors import DrivelogError, DriveLogFileError


def test_the_drive_log_error_is_not_named_like_the_base_and_the_old_name_still_catches() -> None:
    assert issubclass(DriveLogFileError, DrivelogError)
    assert DriveLogFileError is not DrivelogError
    with pytest.raises(errors.DriveLogError, match=r"x.mcap: cut short"):
        raise DriveLogFileError("x.mcap: cut short")
