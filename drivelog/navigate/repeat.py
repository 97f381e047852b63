"""`drivelog repeat`: play a drive log through the navigator as if it were the camera.

``repeat_drive_log(RUN, OUT, memory=..., model=..., steer=...)`` feeds every frame of the repeat
run, in order, to a `Navigator` (its JPEG images as the camera gave them, its timestamp) and writes
``OUT``: an MCAP holding every message of the recording byte for byte (camera images, ``/control``
with the human's steering, calibrations, and its ``drivelog`` metadata record, so OUT still reads
as the drive log) plus, one message per input frame, stamped with the frame's time:

- ``/navigator/command`` (`COMMAND_SCHEMA`): the steering command and whether to stop;
- ``/navigator/state`` (`STATE_SCHEMA`): active task, queue entry, MCN probability, switch, and
  the repeat run's own label of the frame (for comparison; the navigator never sees it);

and a ``drivelog-repeat`` metadata record saying what produced it (inputs with their sha256, the
configs, the summary). Written under a temporary name and renamed when complete; the same inputs
give the same bytes.

The summary scores the run against its TRUE sections, from `drivelog.evaluate.sections`: the
sections a labelled dataset holds for the run (``sections=SectionSource.from_dataset(D)``; refined
ends included), else cut by a label rule (the dataset's for the run's course, the given one); by
default the source the memory was taught with (its dataset, else its rule). Where they came from
is in the summary (``sections_source``) and the metadata record:

- task switches, as in `drivelog eval`'s closed loop (`drivelog.evaluate.one_shot.task_switches`):
  the switch out of section j is on time when it fires inside the section's buffer or end,
  frames ``[buffer_start_j, stop_j)`` with E_j its last ``end_frames`` (15) and B_j the
  ``buffer_frames`` (15) before (docs/spec.md §8); else early, late, missed or not reached; its
  offset is the frame the next task starts at minus the frame the next section starts at (< 0:
  early);
- steering MAE against the human's steering per section, on the -100..100 scale, over all of the
  section's frames (whatever task was active; after the queue ran out the command is 0) and over
  the frames where the active task was the section's own (the task network's error alone);
- **pass/fail** [choice]: a section passes when its switch is on time AND its steering MAE is at
  most ``max_mae`` (default 20). The run passes when every section does.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, Final

import numpy as np

from drivelog import __version__
from drivelog.contracts.drive_log import CONTROL_TOPIC, image_topic
from drivelog.errors import DriveLogFileError, NavigateError
from drivelog.evaluate.metric import MetricConfig
from drivelog.evaluate.one_shot import SwitchTiming, TaskSwitch, task_switches
from drivelog.evaluate.sections import SectionSource
from drivelog.io.atomic import atomic_open, sha256_file
from drivelog.io.memory import Memory, read_memory
from drivelog.model.channels import channel_mismatch
from drivelog.navigate.config import NavigatorConfig
from drivelog.navigate.navigator import Navigator, NavigatorRecord
from drivelog.progress import NULL_PROGRESS, Progress

if TYPE_CHECKING:
    from collections.abc import Iterator

    from drivelog.contracts.sections import Section

COMMAND_TOPIC: Final = "/navigator/command"
STATE_TOPIC: Final = "/navigator/state"
COMMAND_SCHEMA_NAME: Final = "drivelog.NavigatorCommand"
STATE_SCHEMA_NAME: Final = "drivelog.NavigatorState"
REPEAT_METADATA_NAME: Final = "drivelog-repeat"
REPEAT_FORMAT: Final = "drivelog-repeat"
REPEAT_FORMAT_VERSION: Final = 1
CHUNK_SIZE_BYTES: Final = 4 * 1024 * 1024

COMMAND_SCHEMA: Final[dict[str, Any]] = {
    "title": COMMAND_SCHEMA_NAME,
    "type": "object",
    "properties": {
        "frame_index": {"type": "integer", "description": "the input frame (drive log index)"},
        "steering_norm": {
            "type": "number",
            "description": "commanded steering, -100 (full left) .. +100 (full right); 0 once done",
        },
        "stop": {"type": "boolean", "description": "the memory queue is empty: stop the vehicle"},
        "task": {
            "type": ["string", "null"],
            "description": "the task network that produced the command (null once done)",
        },
    },
    "required": ["frame_index", "steering_norm", "stop", "task"],
}
STATE_SCHEMA: Final[dict[str, Any]] = {
    "title": STATE_SCHEMA_NAME,
    "type": "object",
    "properties": {
        "frame_index": {"type": "integer", "description": "the input frame (drive log index)"},
        "state": {"type": "string", "description": "driving | done"},
        "task": {"type": ["string", "null"], "description": "active task: straight|left|right"},
        "entry": {"type": ["integer", "null"], "description": "memory queue entry compared with"},
        "entries": {"type": "integer", "description": "entries in the memory queue"},
        "probability": {
            "type": ["number", "null"],
            "description": "MCN p that the last 10 frames end the entry's section (null: <10)",
        },
        "switched": {
            "type": "boolean",
            "description": "this frame completed a trigger: the next entry from the next frame",
        },
        "next_task": {"type": ["string", "null"], "description": "the task from the next frame"},
        "true_task": {
            "type": "string",
            "description": "the repeat run's own label of this frame (never seen by the navigator)",
        },
        "true_section": {"type": "integer", "description": "the true section of this frame"},
    },
    "required": ["frame_index", "state", "task", "entry", "probability", "switched"],
}

_JSON = json.JSONEncoder(separators=(",", ":"))


@dataclass(frozen=True, slots=True)
class RepeatConfig:
    """`drivelog repeat`: how the navigator drives and how the run is scored."""

    navigator: NavigatorConfig = field(default_factory=NavigatorConfig)
    """The trigger rule (5 frames above 0.5) and the networks' layout."""
    end_frames: int = 15
    """E_j: a section's last frames (docs/spec.md §8); a switch in B_j or E_j is on time."""
    buffer_frames: int = 15
    """B_j: the frames before E_j (docs/spec.md §8: the end's length)."""
    max_mae: float = 20.0
    """A section passes only with a steering MAE of at most this (-100..100 scale)."""
    threads: int | None = 1
    """torch CPU threads (the vehicle's budget: 1; None = torch's default)."""

    def __post_init__(self) -> None:
        if self.end_frames < 1 or self.buffer_frames < 0:
            raise NavigateError(
                f"repeat config: end_frames must be >= 1 and buffer_frames >= 0, got "
                f"{self.end_frames} and {self.buffer_frames}"
            )
        if self.max_mae < 0:
            raise NavigateError(f"repeat config: max_mae must be >= 0, got {self.max_mae}")
        if self.threads is not None and self.threads < 1:
            raise NavigateError(f"repeat config: threads must be >= 1, got {self.threads}")

    @property
    def metric(self) -> MetricConfig:
        nav = self.navigator
        return MetricConfig(
            end_frames=self.end_frames,
            buffer_frames=self.buffer_frames,
            trigger_frames=nav.trigger_frames,
            threshold=nav.threshold,
        )

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "navigator": self.navigator.to_dict()}


@dataclass(frozen=True, slots=True)
class SectionResult:
    """One true section of the repeat run: its switch, its steering error, pass or fail."""

    switch: TaskSwitch
    mae: float  # |command - human| over the section's frames, -100..100 scale
    mae_on_task: float | None  # over the frames its own task steered (None: none did)
    frames_on_task: int
    passed: bool

    def to_dict(self) -> dict[str, Any]:
        return {
            **self.switch.to_dict(),
            "mae": self.mae,
            "mae_on_task": self.mae_on_task,
            "frames_on_task": self.frames_on_task,
            "passed": self.passed,
        }


@dataclass(frozen=True, slots=True)
class RepeatResult:
    """What `repeat_drive_log` wrote and how the navigator did."""

    run: Path
    output: Path
    memory: str
    detector: str
    steer: str
    n_frames: int
    commands: int  # navigator messages written (one per input frame)
    sections: tuple[SectionResult, ...]
    emptied_frame: int | None  # the frame whose trigger emptied the queue (None: never)
    mae: float  # over the whole run
    seconds: float  # wall time of the navigator's steps (decode + both networks)
    config: RepeatConfig
    warnings: tuple[str, ...] = ()
    sections_source: str = ""  # where the true sections came from

    @property
    def passed(self) -> bool:
        return bool(self.sections) and all(s.passed for s in self.sections)

    @property
    def frames_per_s(self) -> float:
        return self.n_frames / self.seconds if self.seconds > 0 else 0.0

    def summary(self) -> dict[str, Any]:
        """The scored outcome (no timings: it goes into the file, which must be reproducible)."""
        return {
            "run": str(self.run),
            "memory": self.memory,
            "detector": self.detector,
            "steer": self.steer,
            "n_frames": self.n_frames,
            "commands": self.commands,
            "sections_source": self.sections_source,
            "passed": self.passed,
            "sections_passed": sum(s.passed for s in self.sections),
            "switches_on_time": sum(s.switch.timing is SwitchTiming.ON_TIME for s in self.sections),
            "emptied_frame": self.emptied_frame,
            "mae": self.mae,
            "sections": [s.to_dict() for s in self.sections],
            "warnings": list(self.warnings),
        }

    def to_dict(self) -> dict[str, Any]:
        return {
            **self.summary(),
            "output": str(self.output),
            "seconds": self.seconds,
            "frames_per_s": self.frames_per_s,
            "config": self.config.to_dict(),
        }


# --- the pure core ----------------------------------------------------------------------------


def score_sections(
    sections: tuple[Section, ...] | list[Section],
    switch_frames: list[int],
    *,
    command_norm: np.ndarray,
    human_norm: np.ndarray,
    active_task: np.ndarray,
    config: RepeatConfig,
) -> tuple[SectionResult, ...]:
    """Per true section: the switch against its buffer + end, the steering MAE, pass/fail.

    ``command_norm`` / ``human_norm``: steering per frame (-100..100); ``active_task``: the task
    that steered each frame (str, "" once done).
    """
    loop = task_switches(switch_frames, list(sections), config.metric)
    results = []
    for section, switch in zip(sections, loop.switches, strict=True):
        span = slice(section.start, section.stop)
        error = np.abs(command_norm[span] - human_norm[span])
        own = active_task[span] == str(section.direction)
        mae = float(error.mean())
        results.append(
            SectionResult(
                switch=switch,
                mae=mae,
                mae_on_task=float(error[own].mean()) if own.any() else None,
                frames_on_task=int(own.sum()),
                passed=switch.timing is SwitchTiming.ON_TIME and mae <= config.max_mae,
            )
        )
    return tuple(results)


def command_message(record: NavigatorRecord) -> bytes:
    return _JSON.encode(
        {
            "frame_index": record.frame_index,
            "steering_norm": record.steering_norm,
            "stop": record.stop,
            "task": record.task,
        }
    ).encode()


def state_message(
    record: NavigatorRecord, entries: int, true_task: str, true_section: int
) -> bytes:
    return _JSON.encode(
        {
            "frame_index": record.frame_index,
            "state": str(record.state),
            "task": record.task,
            "entry": record.entry,
            "entries": entries,
            "probability": record.probability,
            "switched": record.switched,
            "next_task": record.next_task,
            "true_task": true_task,
            "true_section": true_section,
        }
    ).encode()


# --- the run ---------------------------------------------------------------------------------


@dataclass
class _Frame:
    index: int
    time_ns: int
    images: list[bytes | None]
    control: bool = False

    @property
    def complete(self) -> bool:
        return self.control and all(i is not None for i in self.images)

    def encoded(self) -> list[bytes]:
        return [i for i in self.images if i is not None]


def repeat_drive_log(
    run: Path,
    output: Path,
    *,
    memory: Path | Memory,
    model: Path,
    steer: Path,
    config: RepeatConfig | None = None,
    sections: SectionSource | None = None,
    progress: Progress = NULL_PROGRESS,
) -> RepeatResult:
    """Play ``run`` through the navigator into ``output`` and score it (module docstring).

    ``sections``: where the run's true sections come from (default: the memory's source)."""
    from drivelog.io.drive_log import DriveLogReader

    config = config or RepeatConfig()
    run, output = Path(run), Path(output)
    if output.resolve() == run.resolve():
        raise NavigateError(f"{output}: is the input drive log; write the repeat elsewhere")
    memory_path = "" if isinstance(memory, Memory) else str(memory)
    memory = memory if isinstance(memory, Memory) else read_memory(Path(memory))
    navigator = Navigator.from_files(
        memory, Path(model), Path(steer), config=config.navigator, threads=config.threads
    )
    with DriveLogReader(run) as reader:
        meta = reader.meta
        human = reader.controls().steering_norm
    channels = navigator.frame_shape[0]
    if 3 * len(meta.cameras) != channels:
        raise NavigateError(
            channel_mismatch(
                f"the model {model} (and memory {memory_path or memory.source})",
                channels,
                f"the drive log {run}",
                3 * len(meta.cameras),
                meta.cameras,
            )
        )
    drive = (sections or SectionSource.from_memory_meta(memory.meta)).sections_of(run)
    true_sections = drive.sections
    warnings: list[str] = []
    sequence = drive.sequence
    if sequence != memory.sequence:
        warnings.append(
            f"the repeat run's sections ({' '.join(sequence)}) differ from the memory's "
            f"({' '.join(memory.sequence)}): not two drives of the same path? switches are "
            f"compared entry by entry with the run's sections"
        )
    n = int(human.shape[0])
    true_section = np.zeros(n, dtype=np.int64)
    for k, section in enumerate(true_sections):
        true_section[section.start : section.stop] = k
    true_task = [sequence[k] for k in true_section]
    command = np.zeros(n, dtype=np.float64)
    active = np.full(n, "", dtype=object)
    switch_frames: list[int] = []
    seconds = 0.0
    written = 0
    cameras = tuple(meta.cameras)
    with (
        atomic_open(output, "wb") as handle,
        run.open("rb") as source,
        progress.task(f"repeat {run.name}", total=n) as bar,
    ):
        writer, summary, channel_map, nav_channels = _start_output(handle, source, run)
        for frame, messages in _frames(source, summary, run, cameras, channel_map):
            for channel, message in messages:
                writer.add_message(
                    channel, message.log_time, message.data, message.publish_time, message.sequence
                )
            if frame is None:
                continue
            if frame.index >= n:
                raise DriveLogFileError(f"{run}: frame {frame.index} has no control sample")
            tick = time.perf_counter()
            record = navigator.step(frame.encoded(), frame.time_ns)
            seconds += time.perf_counter() - tick
            command[frame.index] = record.steering_norm
            active[frame.index] = record.task or ""
            if record.switched:
                switch_frames.append(frame.index)
            t = frame.time_ns
            writer.add_message(nav_channels[0], t, command_message(record), t, frame.index)
            state = state_message(
                record, len(memory), true_task[frame.index], int(true_section[frame.index])
            )
            writer.add_message(nav_channels[1], t, state, t, frame.index)
            written += 1
            bar.advance()
        if written != n:
            raise DriveLogFileError(
                f"{run}: {written} complete frames for {n} control samples; check it with "
                f"`drivelog doctor {run}`"
            )
        results = score_sections(
            true_sections,
            switch_frames,
            command_norm=command,
            human_norm=human,
            active_task=active.astype(str),
            config=config,
        )
        result = RepeatResult(
            run=run,
            output=output,
            memory=memory_path or memory.source,
            detector=navigator.detector_name,
            steer=navigator.steer_config.name,
            n_frames=n,
            commands=written,
            sections=results,
            emptied_frame=switch_frames[-1] if len(switch_frames) >= len(memory) else None,
            mae=float(np.abs(command - human).mean()) if n else 0.0,
            seconds=seconds,
            config=config,
            warnings=tuple(warnings),
            sections_source=drive.source,
        )
        writer.add_metadata(
            REPEAT_METADATA_NAME,
            _metadata(result, memory_path, Path(model), Path(steer), navigator),
        )
        writer.finish()
    return result


def _start_output(
    handle: IO[bytes], source: IO[bytes], run: Path
) -> tuple[Any, Any, dict[int, int], list[int]]:
    """The output writer with the recording's schemas, channels and metadata records copied,
    and the two navigator channels: (writer, the recording's summary, its channel id -> the
    output's, [command channel, state channel])."""
    from mcap.exceptions import McapError
    from mcap.reader import SeekingReader
    from mcap.writer import CompressionType, Writer

    from drivelog.io.drive_log import LIBRARY

    try:
        reader = SeekingReader(source)
        summary = reader.get_summary()
        records = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()]
    except (McapError, ValueError, OSError, EOFError) as err:
        raise DriveLogFileError(f"{run}: not a readable MCAP file ({err})") from err
    if summary is None:
        raise DriveLogFileError(f"{run}: the MCAP has no summary section; re-ingest it")
    writer = Writer(handle, chunk_size=CHUNK_SIZE_BYTES, compression=CompressionType.NONE)
    writer.start(profile="", library=LIBRARY)
    schemas = {
        sid: writer.register_schema(s.name, s.encoding, s.data)
        for sid, s in sorted(summary.schemas.items())
    }
    channel_map = {
        cid: writer.register_channel(
            c.topic, c.message_encoding, schemas.get(c.schema_id, 0), dict(c.metadata)
        )
        for cid, c in sorted(summary.channels.items())
    }
    nav_channels = []
    for topic, name, schema in (
        (COMMAND_TOPIC, COMMAND_SCHEMA_NAME, COMMAND_SCHEMA),
        (STATE_TOPIC, STATE_SCHEMA_NAME, STATE_SCHEMA),
    ):
        sid = writer.register_schema(
            name, "jsonschema", json.dumps(schema, sort_keys=True).encode()
        )
        nav_channels.append(writer.register_channel(topic, "json", sid))
    for name, metadata in records:
        writer.add_metadata(name, metadata)
    return writer, summary, channel_map, nav_channels


def _frames(
    source: IO[bytes],
    summary: Any,
    run: Path,
    cameras: tuple[str, ...],
    channel_map: dict[int, int],
) -> Iterator[tuple[_Frame | None, list[tuple[int, Any]]]]:
    """(a completed frame or None, the messages to copy before it), streaming chunk by chunk.

    Messages come in file order; frames (grouped by the MCAP sequence = frame index) are
    released in index order once each has every camera image and its control.
    """
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

    from drivelog.io.mcap_stream import iter_chunked

    image_slot = {image_topic(c): k for k, c in enumerate(cameras)}
    pending: dict[int, _Frame] = {}
    next_index = 0
    copied: list[tuple[int, Any]] = []
    for channel, message in iter_chunked(source, summary):
        copied.append((channel_map[channel.id], message))
        topic = channel.topic
        if topic != CONTROL_TOPIC and topic not in image_slot:
            continue
        seq = int(message.sequence)
        frame = pending.get(seq)
        if frame is None:
            frame = pending[seq] = _Frame(seq, 0, [None] * len(cameras))
        if topic == CONTROL_TOPIC:
            frame.control, frame.time_ns = True, int(message.log_time)
        else:
            frame.images[image_slot[topic]] = CompressedImage.FromString(message.data).data
        while next_index in pending and pending[next_index].complete:
            yield pending.pop(next_index), copied
            copied = []
            next_index += 1
    yield None, copied
    if pending:
        first = min(pending)
        raise DriveLogFileError(
            f"{run}: frame {first} is incomplete (a camera image or its control is missing); "
            f"check it with `drivelog doctor {run}`"
        )


def _metadata(
    result: RepeatResult, memory_path: str, model: Path, steer: Path, navigator: Navigator
) -> dict[str, str]:
    def dump(value: Any) -> str:
        return json.dumps(value, sort_keys=True, separators=(",", ":"))

    inputs = {
        "run": {"path": str(result.run), "sha256": sha256_file(result.run)},
        "memory": {
            "path": memory_path or navigator.memory.source,
            "sha256": sha256_file(Path(memory_path)) if memory_path else "",
            "teach_sha256": navigator.memory.meta.get("teach_sha256", ""),
        },
        "model": {"path": str(model), "sha256": sha256_file(model)},
        "steer": {"path": str(steer), "sha256": sha256_file(steer)},
    }
    return {
        "format": REPEAT_FORMAT,
        "format_version": str(REPEAT_FORMAT_VERSION),
        "drivelog_version": __version__,
        "inputs": dump(inputs),
        "config": dump(result.config.to_dict()),
        "detector": result.detector,
        "steer_model": dump(navigator.steer_config.to_dict()),
        "label_config": dump(navigator.memory.meta.get("label_config")),
        "sections_source": result.sections_source,
        "summary": dump(result.summary()),
    }
