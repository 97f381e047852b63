"""The one interface every source adapter implements, and the samples it streams.

An adapter (``drivelog.ingest.sources.<format>``) opens a recording, resolves which of its
streams are the cameras, the steering and the throttle (`SourceLayout`), and then streams
`ImageSample` and `ControlSample` records roughly in time order (within the configured reorder
window). It never synchronises, checks or writes anything: that is the pipeline's job, the same for
every format. Adapters never import each other; they share only this module.

Samples are NamedTuples: ingest creates a few per frame and a tuple is the cheapest record Python
has.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple, Protocol, Self

if TYPE_CHECKING:
    from collections.abc import Iterator
    from pathlib import Path

    from drivelog.contracts.drive_log import CameraModel, SteeringCalibration


class RawPixels(NamedTuple):
    """An unencoded image (foxglove.RawImage, sensor_msgs/Image, an HDF5 array row)."""

    width: int
    height: int
    encoding: str  # rgb8, bgr8, rgba8, bgra8, mono8
    step: int  # bytes per row
    data: bytes | memoryview
    big_endian: bool = False


class ImageSample(NamedTuple):
    """One camera image: encoded bytes (JPEG/PNG, passed through) or `RawPixels` (encoded once)."""

    camera: int  # index into SourceLayout.cameras
    time_ns: int  # capture time, int64 nanoseconds
    data: bytes | memoryview | RawPixels  # a view into the message where the adapter can
    format: str  # "jpeg", "png" or "raw"


class ControlSample(NamedTuple):
    """One control reading; a source whose steering and throttle come apart sends None for one."""

    time_ns: int
    steering: float | None
    throttle: float | None


class MissingImage(NamedTuple):
    """An image the source lists but cannot deliver (a missing or unreadable file): it counts as a
    corrupt image, so the loss is visible."""

    camera: int
    time_ns: int
    reason: str


Sample = ImageSample | ControlSample | MissingImage


@dataclass(frozen=True, slots=True)
class SourceLayout:
    """What an opened source holds and how its streams map onto a drive log."""

    format: str
    cameras: tuple[str, ...]  # output camera names in channel order
    streams: dict[str, str]  # role -> the source's name for it ("left" -> "/zed/left/...")
    has_throttle: bool
    declared_counts: dict[str, int] = field(default_factory=dict)  # role -> count it states
    default_calibration: SteeringCalibration | None = None
    calibration_from_source: SteeringCalibration | None = None  # stored in the recording itself
    camera_models: dict[str, CameraModel] = field(default_factory=dict)
    frames_hint: int | None = None  # frames to expect (for progress), when known
    vehicle: str = ""
    environment: str = ""


@dataclass(slots=True)
class ReadReport:
    """What an adapter read, filled in while `Source.samples` runs."""

    counts: dict[str, int] = field(default_factory=dict)  # role -> samples delivered
    warnings: list[str] = field(default_factory=list)
    recovered: bool = False  # a damaged source was read up to its first unreadable byte

    def count(self, role: str, n: int = 1) -> None:
        self.counts[role] = self.counts.get(role, 0) + n


class ClosingSource:
    """The context-manager part of `Source` for adapters: ``with`` calls `close`, which does
    nothing unless the adapter holds a file open between reads (then it overrides `close`)."""

    def close(self) -> None:
        """Nothing stays open between reads."""

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Source(Protocol):
    """An opened recording. Use as a context manager; `samples` may be iterated once."""

    path: Path
    layout: SourceLayout
    report: ReadReport

    def samples(self) -> Iterator[Sample]: ...

    def close(self) -> None: ...

    def __enter__(self) -> Self: ...

    def __exit__(self, *exc: object) -> None: ...
