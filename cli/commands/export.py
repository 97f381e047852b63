"""Commands of the export stage: `drivelog export onnx` (the vehicle's graphs)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ..options import Quiet

EXPORT_HELP = (
    "Export trained models and files for other tools: the car's ONNX graphs, a Foxglove layout, "
    "a LeRobot dataset."
)
ONNX_HELP = (
    "Export a trained detector (best.pt, or an ensemble's ensemble.json) and the task networks "
    "of `drivelog train steer` (--steer) for the vehicle: ONNX graphs split the way the "
    "navigator streams (a per-frame extractor, a per-window head, one steering graph a task), "
    "weights for release in safetensors with their config JSON beside them, and a manifest "
    "(drivelog-onnx.json) that `drivelog.runtime.RuntimeNavigator` reads with onnxruntime "
    "alone (the `car` extra of the package: no torch).\n\n"
    "The export runs the graphs with onnxruntime on seeded frames and compares with torch: the "
    "largest differences go into the manifest, and an export that differs by more than "
    "--rtol x |torch| + --atol is refused.\n\n"
    "Examples:\n\n"
    "drivelog export onnx runs/mcn/best.pt --steer runs/steer/best.pt -o car/\n\n"
    "drivelog export onnx runs/mcn/ensemble.json --steer runs/steer/best.pt -o car/ --opset 17"
)

export_app = typer.Typer(
    name="export",
    help=EXPORT_HELP,
    no_args_is_help=True,
    context_settings={"help_option_names": ["-h", "--help"]},
)


@export_app.callback()
def _export_group() -> None:
    """Export trained models and files for other tools."""


@export_app.command("onnx", help=ONNX_HELP)
def export_onnx_command(  # noqa: PLR0917 - typer maps every flag to an argument
    model: Annotated[
        Path,
        typer.Argument(
            help="A trained detector: best.pt of `drivelog train`, or its ensemble.json.",
            exists=True,
            dir_okay=False,
        ),
    ],
    output: Annotated[
        Path, typer.Option("--output", "-o", help="The export folder (replaced when complete).")
    ],
    steer: Annotated[
        Path | None,
        typer.Option(
            help="The task networks: best.pt of `drivelog train steer` (the runtime needs them).",
            exists=True,
            dir_okay=False,
            show_default=False,
        ),
    ] = None,
    opset: Annotated[int, typer.Option(help="ONNX opset of the graphs.", min=13, max=21)] = 17,
    check_frames: Annotated[
        int, typer.Option(help="Seeded frames the onnxruntime-vs-torch check runs.", min=1)
    ] = 16,
    rtol: Annotated[float, typer.Option(help="The check's relative tolerance.", min=0)] = 1e-4,
    atol: Annotated[float, typer.Option(help="The check's absolute tolerance.", min=0)] = 1e-5,
    seed: Annotated[int, typer.Option(help="Seed of the check's frames.")] = 0,
) -> None:
    from drivelog.export.onnx import OnnxExportConfig, export_onnx

    config = OnnxExportConfig(
        opset=opset, check_frames=check_frames, rtol=rtol, atol=atol, seed=seed
    )
    result = export_onnx(model, output, steer=steer, config=config)
    check = result.manifest["check"]
    steering = check["steering_max_abs_diff"]
    typer.echo(f"exported {result.manifest['detector']['name']} -> {result.out_dir}")
    typer.echo(
        f"onnxruntime matches torch on {check['frames']} frames: embeddings within "
        f"{check['embeddings_max_abs_diff']:.2g}, probabilities within "
        f"{check['probability_max_abs_diff']:.2g}"
        + ("" if steering is None else f", steering within {steering:.2g}")
    )


LAYOUT_HELP = (
    "Write a Foxglove layout for drive logs and their label files (`drivelog label "
    "--foxglove`): an Image panel a camera, steering and throttle plots, the section states "
    "(direction, role, section) over time and the section log. In Foxglove open RUN.mcap and "
    "RUN.labels.mcap together (File, Open local file), then import the layout (Layouts, Import "
    "from file). The cameras are read from the drive logs given, or named with --camera.\n\n"
    "Examples:\n\n"
    "drivelog export foxglove-layout drives/c1-r0.mcap -o c1.layout.json\n\n"
    "drivelog export foxglove-layout --camera left --camera right -o stereo.layout.json"
)


@export_app.command("foxglove-layout", help=LAYOUT_HELP)
def export_foxglove_layout_command(
    drive_logs: Annotated[
        list[Path] | None,
        typer.Argument(
            help="Drive logs whose cameras the layout shows.",
            exists=True,
            dir_okay=False,
            show_default=False,
        ),
    ] = None,
    output: Annotated[
        Path, typer.Option("--output", "-o", help="The layout file to write (JSON).")
    ] = Path("foxglove-layout.json"),
    camera: Annotated[
        list[str] | None,
        typer.Option(help="A camera name (repeat for several), instead of drive logs."),
    ] = None,
) -> None:
    from drivelog.errors import ExportError
    from drivelog.io.drive_log import DriveLogReader
    from drivelog.label.foxglove_layout import write_foxglove_layout

    cameras = list(camera or [])
    for path in drive_logs or []:
        with DriveLogReader(path) as reader:
            cameras += [c for c in reader.meta.cameras if c not in cameras]
    if not cameras:
        raise ExportError(
            "no cameras: give the drive logs to show (drivelog export foxglove-layout RUN.mcap) "
            "or name them with --camera"
        )
    written = write_foxglove_layout(output, cameras)
    typer.echo(f"foxglove layout: {written} (cameras: {', '.join(cameras)})")


LEROBOT_HELP = (
    "Write a labelled dataset (`drivelog label`) as a LeRobot dataset (codebase v3.0) that "
    "`lerobot.datasets.lerobot_dataset.LeRobotDataset(repo_id, root=OUT)` opens: one episode a "
    "run, one row a labelled frame with its camera pictures (observation.images.CAMERA, the "
    "drive log's JPEGs, LeRobot's image storage), action = (steering, throttle) (steering "
    "-1 left .. +1 right), observation.state = the previous frame's action, the section labels "
    "(section.index, section.direction, section.role, section.in_end) and the direction as the "
    "frame's task (go straight, turn left, turn right); meta/stats.json for normalisation. The "
    "folder appears only when complete; the same dataset gives the same bytes.\n\n"
    "Examples:\n\n"
    "drivelog export lerobot dataset/ -o lerobot/drivelog-course\n\n"
    "drivelog export lerobot dataset/ -o lerobot/all-runs --runs labelled --overwrite"
)


@export_app.command("lerobot", help=LEROBOT_HELP)
def export_lerobot_command(  # noqa: PLR0917 - typer maps every flag to an argument
    dataset: Annotated[
        Path,
        typer.Argument(help="A labelled dataset (the -o folder of `drivelog label`)."),
    ],
    output: Annotated[
        Path, typer.Option("--output", "-o", help="The LeRobot dataset folder to write.")
    ],
    runs: Annotated[
        str,
        typer.Option(
            help="Which runs become episodes: ok (the ones pairing uses) or labelled (the "
            "inconsistent ones too)."
        ),
    ] = "ok",
    robot_type: Annotated[str, typer.Option(help="LeRobot's robot_type field.")] = "donkeycar",
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="Replace OUTPUT when it exists.")
    ] = False,
    quiet: Quiet = False,
) -> None:
    from drivelog.export.lerobot import LeRobotExportConfig, export_lerobot

    from ..progress import RichProgress

    config = LeRobotExportConfig(runs=runs, robot_type=robot_type)
    result = export_lerobot(
        dataset, output, config=config, overwrite=overwrite, progress=RichProgress(quiet=quiet)
    )
    typer.echo(
        f"lerobot dataset: {result.out_dir} ({result.episodes} episodes, {result.frames} "
        f"frames, cameras: {', '.join(result.cameras)}, {result.data_files} data files)"
    )


def register(app: typer.Typer) -> None:
    app.add_typer(export_app, name="export")
