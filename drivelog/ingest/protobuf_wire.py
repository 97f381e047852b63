"""Moved to `drivelog.io.protobuf_wire` (the wire codec sits below every stage that uses it).

This name stays for the modules not yet changed to import it from there; new code imports
`drivelog.io.protobuf_wire`.
"""

from drivelog.io.protobuf_wire import WireFormatError, WireImage, read_compressed_image

__all__ = ["WireFormatError", "WireImage", "read_compressed_image"]
