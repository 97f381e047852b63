"""`drivelog ingest`, `drivelog info` and `drivelog doctor`."""

from __future__ import annotations

import json
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from drivelog.contracts.drive_log import CHUNK_COMPRESSIONS, DEFAULT_JPEG_QUALITY
from drivelog.ingest.config import (
    DEFAULT_REORDER_WINDOW_S,
    FORMATS,
    IngestConfig,
    TopicMapping,
    load_mapping_file,
    parse_calibration,
    parse_cameras,
)

from ..options import Quiet

if TYPE_CHECKING:
    from drivelog.ingest.convert import IngestResult

Format = StrEnum("Format", {f.replace("-", "_"): f for f in FORMATS})  # type: ignore[misc]
Compression = StrEnum("Compression", {c: c for c in CHUNK_COMPRESSIONS})  # type: ignore[misc]


class JpegCheck(StrEnum):
    STRUCTURE = "structure"
    DECODE = "decode"
    NONE = "none"


class TimeSource(StrEnum):
    HEADER = "header"
    LOG = "log"


_MAP = "Mapping (default: auto-detect; a mapping file, then these flags)"
_IDS = "Names"
_SYNC = "Synchronisation (docs/spec.md §1)"
_OUT = "Output"

INGEST_HELP = (
    "Turn recordings into canonical drive logs: one MCAP file per run.\n\n"
    "Reads MCAP files (foxglove or ROS images), ROS 1 .bag files, ROS 2 bag folders, Donkey Car "
    "tubs (v1 and v2), Udacity simulator logs and HDF5 recordings; a folder of recordings "
    "stands for the recordings in it. Writes OUT_DIR/<course>/<run>.mcap: each camera's images "
    "as foxglove.CompressedImage (JPEG passes through byte for byte, raw frames "
    "are encoded once), a /control topic with the steering as recorded, the steering normalised "
    "to -100..+100 (+ = right) and the throttle, and a `drivelog` metadata record (calibration, "
    "sync statistics, the config used). In Foxglove: both cameras in the Image panel, "
    "/control.steering_norm in the Plot panel.\n\n"
    "Cameras: every camera found becomes an eye (left and right; a third is center), unless "
    "--cameras names the ones to keep, each by role (left, right, center) or by topic, tub key, "
    "HDF5 dataset or Udacity column: one name makes a mono drive log (its camera is center), two "
    "a stereo one (left, right in that order). A name the recording lacks is an error listing "
    "the cameras it has.\n\n"
    "Cameras are paired by nearest timestamp (default tolerance: half a frame); each frame takes "
    "the control sample in force at its time (zero-order hold). Unmatched images, frames before "
    "the first control sample, corrupt images and dropped frames are counted in the metadata "
    "and the summary. A re-run skips finished sources (their receipt .<run>.ingest.json) unless "
    "--overwrite; a source whose content changed since (its size or SHA-256 differs from the "
    "receipt's; a touched or moved one has not) is ingested again, and the summary says so."
    "\n\n"
    "Two recordings never share a drive log: sources that map to one course/run id (day1/tub "
    "and day2/tub with --course track, lap1.bag beside lap1.mcap), or a recording whose id "
    "another one already holds in OUT_DIR, are refused with an error naming both. Fix it with "
    "--course (leave it out: each keeps its folder's name) or --run NAME, ingesting them one "
    "at a time; --overwrite replaces the other recording's drive log on purpose.\n\n"
    "Exit status: 0 all clean, 1 a source failed (nothing was written for it), 3 written with "
    "warnings.\n\n"
    "Examples:\n\n"
    "drivelog ingest drive.mcap -o drives\n\n"
    "drivelog ingest ~/mycar/data/ -o drives --course office -j 2\n\n"
    "drivelog ingest run1.bag -o drives --left /zed/left/compressed --right /zed/right/compressed "
    "--steering /rc/steering --calibration 1000,1500,2000\n\n"
    "drivelog ingest tub_3_21-01-12 -o drives --split-gap 5\n\n"
    "drivelog ingest udacity_log/ -o drives --cameras center   # mono: the centre camera only\n\n"
    "drivelog ingest run.mcap -o drives --cameras /cam/front/compressed   # mono, by topic\n\n"
    "drivelog ingest session.h5 -o drives --mapping examples/mapping.toml"
)
_AUTO_FORMAT = Format("auto")
_NO_COMPRESSION = Compression("none")


def _config(
    *,
    mapping_file: Path | None,
    mapping: TopicMapping,
    calibration: str | None,
    **options: Any,
) -> IngestConfig:
    base = TopicMapping()
    file_calibration = None
    if mapping_file is not None:
        loaded = load_mapping_file(mapping_file)
        base, file_calibration = loaded.mapping, loaded.calibration
    chosen = parse_calibration(calibration) if calibration else file_calibration
    return IngestConfig(mapping=base.merged(mapping), calibration=chosen, **options)


def ingest_command(  # noqa: PLR0917 - typer maps every flag to an argument
    sources: Annotated[
        list[Path],
        typer.Argument(help="Recordings (files or folders), or folders of them.", metavar="SRC"),
    ],
    output: Annotated[
        Path, typer.Option("--output", "-o", help="Folder for the drive logs (OUT_DIR).")
    ],
    source_format: Annotated[
        Format,
        typer.Option("--format", help="Source format; auto detects it from the file or folder."),
    ] = _AUTO_FORMAT,
    mapping_file: Annotated[
        Path | None,
        typer.Option(
            "--mapping",
            help="TOML file naming topics/fields and the calibration (examples/mapping.toml).",
            rich_help_panel=_MAP,
        ),
    ] = None,
    left: Annotated[
        str, typer.Option(help="Left camera topic/key/dataset/column.", rich_help_panel=_MAP)
    ] = "",
    right: Annotated[
        str, typer.Option(help="Right camera topic/key/dataset/column.", rich_help_panel=_MAP)
    ] = "",
    center: Annotated[
        str,
        typer.Option(help="The one camera of a mono recording, or a third.", rich_help_panel=_MAP),
    ] = "",
    cameras: Annotated[
        str,
        typer.Option(
            help="The drive log's cameras, comma-separated, each a role or a topic/key/"
            "dataset/column: center = mono, left,right = stereo (default: every camera found).",
            rich_help_panel=_MAP,
            metavar="NAMES",
        ),
    ] = "",
    steering: Annotated[
        str,
        typer.Option(
            help="Steering topic (Donkey: record key, HDF5: dataset).", rich_help_panel=_MAP
        ),
    ] = "",
    steering_field: Annotated[
        str,
        typer.Option(
            help="Dotted field in the steering message, e.g. data or drive.steering_angle.",
            rich_help_panel=_MAP,
        ),
    ] = "",
    throttle: Annotated[str, typer.Option(help="Throttle topic.", rich_help_panel=_MAP)] = "",
    throttle_field: Annotated[
        str, typer.Option(help="Dotted field in the throttle message.", rich_help_panel=_MAP)
    ] = "",
    time_field: Annotated[
        str,
        typer.Option(
            help="Time key/dataset of table-like sources (Donkey, HDF5).", rich_help_panel=_MAP
        ),
    ] = "",
    calibration: Annotated[
        str | None,
        typer.Option(
            help="Raw steering at full LEFT,CENTER,RIGHT, e.g. 1000,1500,2000 (default: the "
            "format's, Donkey/Udacity -1,0,1; else -1,0,1 with a warning).",
            rich_help_panel=_MAP,
        ),
    ] = None,
    course: Annotated[
        str,
        typer.Option(help="Course id (default: the source's parent folder).", rich_help_panel=_IDS),
    ] = "",
    run: Annotated[
        str, typer.Option(help="Run id (default: the source's name).", rich_help_panel=_IDS)
    ] = "",
    vehicle: Annotated[
        str, typer.Option(help="Vehicle, stored in the metadata.", rich_help_panel=_IDS)
    ] = "unknown",
    environment: Annotated[
        str, typer.Option(help="Environment, stored in the metadata.", rich_help_panel=_IDS)
    ] = "unknown",
    fps: Annotated[
        float,
        typer.Option(help="Nominal frame rate; 0 = estimate it.", rich_help_panel=_SYNC, min=0),
    ] = 0.0,
    stereo_tolerance_ms: Annotated[
        float,
        typer.Option(
            help="Most a camera may be off the left one; 0 = half a frame period.",
            rich_help_panel=_SYNC,
            min=0,
        ),
    ] = 0.0,
    split_gap: Annotated[
        float,
        typer.Option(
            help="Split a source into runs at time gaps longer than SECONDS; 0 = never.",
            rich_help_panel=_SYNC,
            min=0,
        ),
    ] = 0.0,
    time_source: Annotated[
        TimeSource,
        typer.Option(
            help="header: the capture stamp in each message (else its log time); log: log time.",
            rich_help_panel=_SYNC,
        ),
    ] = TimeSource.HEADER,
    reorder_window: Annotated[
        float,
        typer.Option(
            help="Seconds samples may arrive out of time order.", rich_help_panel=_SYNC, min=0.001
        ),
    ] = DEFAULT_REORDER_WINDOW_S,
    drop_center: Annotated[
        bool,
        typer.Option(
            "--drop-center",
            help="Drop a third (centre) camera; --cameras left,right says the same for any source.",
        ),
    ] = False,
    jpeg_quality: Annotated[
        int,
        typer.Option(help="JPEG quality for raw frames.", rich_help_panel=_OUT, min=1, max=100),
    ] = DEFAULT_JPEG_QUALITY,
    jpeg_check: Annotated[
        JpegCheck,
        typer.Option(
            help="structure: markers and size (~1 us a frame); decode: decode every frame "
            "(~1 ms); none.",
            rich_help_panel=_OUT,
        ),
    ] = JpegCheck.STRUCTURE,
    compression: Annotated[
        Compression,
        typer.Option(help="MCAP chunk compression (JPEG does not compress).", rich_help_panel=_OUT),
    ] = _NO_COMPRESSION,
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="Ingest again what was ingested before.")
    ] = False,
    jobs: Annotated[
        int, typer.Option("--jobs", "-j", help="Sources ingested at once (processes).", min=1)
    ] = 1,
    quiet: Quiet = False,
) -> None:
    from drivelog.allocator import keep_freed_memory
    from drivelog.ingest.convert import ingest_sources

    from ..progress import RichProgress

    keep_freed_memory()  # this process's allocator: the CLI's to set (docs/performance.md)

    config = _config(
        mapping_file=mapping_file,
        mapping=TopicMapping(
            left=left,
            right=right,
            center=center,
            steering=steering,
            steering_field=steering_field,
            throttle=throttle,
            throttle_field=throttle_field,
            time=time_field,
            cameras=parse_cameras(cameras),
        ),
        calibration=calibration,
        format=str(source_format),
        course=course,
        run=run,
        vehicle=vehicle,
        environment=environment,
        fps=fps,
        stereo_tolerance_ms=stereo_tolerance_ms,
        split_gap_s=split_gap,
        drop_center=drop_center,
        jpeg_quality=jpeg_quality,
        jpeg_check=str(jpeg_check),
        time_source=str(time_source),
        reorder_window_s=reorder_window,
        chunk_compression=str(compression),
    )
    result = ingest_sources(
        sources, output, config, jobs=jobs, progress=RichProgress(quiet=quiet), overwrite=overwrite
    )
    _print_ingest(result, failures_shown=not quiet)
    if result.exit_code:
        raise typer.Exit(result.exit_code)


def _print_ingest(result: IngestResult, *, failures_shown: bool = False) -> None:
    """The summary table, then one line per skipped source, warning and failure on stderr;
    ``failures_shown``: the failures were already logged as they happened (the progress lines),
    so each is printed once."""
    from rich.table import Table

    from ..progress import stdout

    if result.outputs:
        table = Table(title="drive logs", title_justify="left")
        table.add_column("drive log", overflow="fold")
        for name in ("frames", "s", "fps", "unmatched", "no ctrl", "corrupt", "dropped"):
            table.add_column(name, justify="right")
        table.add_column("")
        for out in result.outputs:
            sync = out.sync
            status = "skip" if out.skipped else ("warn" if out.warnings else "ok")
            table.add_row(
                str(out.path),
                str(out.frames),
                f"{out.duration_s:.1f}",
                f"{out.fps:.1f}",
                str(sum(sync.unmatched.values())),
                str(sync.frames_without_control),
                str(sync.corrupt_images),
                str(sync.dropped_frames),
                status,
            )
        stdout.print(table)
    # one line each, never wrapped, so scripts can grep them
    for source in result.sources:
        if source.skipped:
            typer.echo(
                f"{source.source}: ingested before, skipped (--overwrite redoes it)", err=True
            )
    for line in result.warnings:
        typer.echo(f"warning: {line}", err=True)
    if not failures_shown:
        for failure in result.failures:
            typer.echo(f"error: {failure.message}", err=True)


INFO_HELP = (
    "Show what drive logs hold: duration, frames, fps (median and range), topics with counts, "
    "steering and throttle ranges, gaps, stereo offsets and the metadata.\n\n"
    "Examples:\n\n"
    "drivelog info drives/office/run1.mcap\n\n"
    "drivelog info drives/*/*.mcap --json | jq '.[].frames'"
)


def info_command(
    files: Annotated[list[Path], typer.Argument(help="Drive logs (.mcap).")],
    as_json: Annotated[
        bool, typer.Option("--json", help="Print a JSON list (one object per file) for scripts.")
    ] = False,
) -> None:
    from drivelog.errors import DrivelogError
    from drivelog.examine.info import describe_drive_log

    from ..progress import stdout

    described: list[dict[str, Any]] = []
    failed = False
    for path in files:
        try:
            described.append(describe_drive_log(path))
        except DrivelogError as err:
            failed = True
            typer.echo(f"error: {' '.join(str(err).split())}", err=True)
    if as_json:
        typer.echo(json.dumps(described, indent=2, sort_keys=True))
    else:
        for info in described:
            stdout.print(_labels_table(info) if info.get("kind") == "labels" else _info_table(info))
    if failed:
        raise typer.Exit(1)


def _fmt(value: Any, spec: str = ".3g") -> str:
    return "-" if value is None else format(value, spec)


def _info_table(info: dict[str, Any]) -> Any:
    from rich.table import Table

    table = Table(title=info["path"], title_justify="left", show_header=False)
    table.add_column("key", style="bold")
    table.add_column("value")
    fps = info["fps"]
    gaps = info["gaps"]
    sync = info["sync"]
    cal = info["steering_calibration"]
    rows = [
        ("course / run", f"{info['course_id']} / {info['run_id']}"),
        ("vehicle / environment", f"{info['vehicle']} / {info['environment']}"),
        ("cameras", ", ".join(info["cameras"]) + " ({}x{})".format(*info["image_size"])),
        ("frames", str(info["frames"])),
        ("duration", f"{info['duration_s']:.2f} s"),
        (
            "fps",
            (
                f"{_fmt(fps['median'], '.2f')} median, {_fmt(fps['min'], '.2f')}.."
                f"{_fmt(fps['max'], '.2f')} (metadata {fps['metadata']:.2f})"
            ),
        ),
        ("topics", ", ".join(f"{t} {n}" for t, n in info["topics"].items())),
        ("steering raw", _span(info["steering_raw"])),
        ("steering norm", _span(info["steering_norm"])),
        ("throttle", _span(info["throttle"])),
        (
            "calibration",
            f"left {cal['raw_left']:g}, center {cal['raw_center']:g}, right {cal['raw_right']:g}",
        ),
        (
            "gaps",
            (
                f"{gaps['count']} (about {gaps['dropped_frames']} dropped frames, longest "
                f"{gaps['longest_s']:.2f} s)"
            ),
        ),
        (
            "stereo offset",
            (
                f"{_fmt(info['stereo_offset_ms']['median'])} ms median, "
                f"{_fmt(info['stereo_offset_ms']['max'])} ms max"
            ),
        ),
        (
            "sync at ingest",
            (
                f"unmatched {sync.get('unmatched', {})}, without control "
                f"{sync.get('frames_without_control', 0)}, corrupt "
                f"{sync.get('corrupt_images', 0)}, tolerance "
                f"{sync.get('tolerance_ns', 0) / 1e6:.1f} ms"
            ),
        ),
        ("source", f"{info['source']['file']} ({info['source']['format']})"),
        ("format / drivelog", f"v{info['format_version']} / {info['drivelog_version']}"),
    ]
    for key, value in rows:
        table.add_row(key, value)
    return table


def _labels_table(info: dict[str, Any]) -> Any:
    from rich.table import Table

    table = Table(title=info["path"], title_justify="left", show_header=False)
    table.add_column("key", style="bold")
    table.add_column("value")
    rows = [
        ("kind", f"a label file (written by `{info['written_by']}`), not a drive log"),
        ("course / run", f"{info['course_id']} / {info['run_id']} (status {info['status']})"),
        ("labels", f"{info['labels']} frames"),
        ("topics", ", ".join(f"{t} {n}" for t, n in info["topics"].items())),
        ("drivelog", info["drivelog_version"]),
    ]
    for key, value in rows:
        table.add_row(key, value)
    return table


def _span(values: dict[str, float | None]) -> str:
    return f"{_fmt(values['min'])} .. {_fmt(values['max'])} (mean {_fmt(values['mean'])})"


DOCTOR_HELP = (
    "Check drive logs; one line per problem (PATH: error|warning: what).\n\n"
    "Checks: integrity (the summary's, the data section's and every chunk's CRC, record "
    "lengths, message indexes; "
    "each damaged part named by its bytes and time span), readable structure (summary and "
    "indexes present), metadata and format version, "
    "required topics, one image per camera and one control message per frame, monotonic time, "
    "the first and last images decode at the metadata's size, stereo sync within tolerance, "
    "gaps, steering within the calibration, and the metadata's fps against the measured one; "
    "--deep also decodes every image. Label files (RUN.labels.mcap, from label --foxglove) are "
    "checked for integrity and named as what they are. Other files (ROS bags, empty files, Git "
    "LFS pointers) are named as what they are.\n\n"
    "Exit status: 0 clean, 1 a file is unusable (any error), 3 usable with warnings.\n\n"
    "Examples:\n\n"
    "drivelog doctor drives/office/run1.mcap\n\n"
    "drivelog doctor drives/*/*.mcap\n\n"
    "drivelog doctor --deep drives/office/run1.mcap"
)


def doctor_command(
    files: Annotated[list[Path], typer.Argument(help="Drive logs (.mcap).")],
    deep: Annotated[
        bool, typer.Option("--deep", help="Also decode every image (slower: ~1,000 images/s).")
    ] = False,
) -> None:
    from drivelog.examine.doctor import NOTE, check_drive_log, exit_code

    every = []
    for path in files:
        problems = check_drive_log(path, deep=deep)
        every.extend(problems)
        notes = [p.message for p in problems if p.severity == NOTE]
        for problem in problems:
            if problem.severity != NOTE:
                typer.echo(problem.line(path))
        if len(notes) == len(problems):
            typer.echo(f"{path}: ok" + "".join(f": {note}" for note in notes))
    code = exit_code(every)
    if code:
        raise typer.Exit(code)


def register(app: typer.Typer) -> None:
    app.command("ingest", help=INGEST_HELP, no_args_is_help=True)(ingest_command)
    app.command("info", help=INFO_HELP, no_args_is_help=True)(info_command)
    app.command("doctor", help=DOCTOR_HELP, no_args_is_help=True)(doctor_command)
