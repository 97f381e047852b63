"""Look at drive logs: `info.describe_drive_log` (what is in one) and `doctor.check_drive_log`
(what is wrong with one). Both read a file in one streaming pass (`scan`)."""
