"""`drivelog simulate`: record simulated drives (drivelog's built-in default data)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from drivelog.errors import SimulateError
from drivelog.simulate.config import PRESETS, Lighting, Perturbations, SimConfig, SteeringStyle
from drivelog.simulate.worlds import WORLDS

from ..options import Quiet

if TYPE_CHECKING:
    from drivelog.simulate.fleet import SimResult

_D = SimConfig()
_P = Perturbations()

SIMULATE_HELP = (
    "Simulate drives: COURSES courses x RUNS runs of one world, one canonical drive log a run "
    "(the same topics and metadata as `drivelog ingest` writes), with known ground truth.\n\n"
    "Each run is a stereo camera (672x376 per eye, 12 cm baseline, 30 fps, JPEG) on an RC car "
    "driving a route of 8-12 sections (straight, left, right) through the world's junctions. "
    "Steering is recorded in raw PWM microseconds with its calibration, so labelling "
    "normalises it for real; the true sections are in the metadata. Runs of a course differ "
    "the way a human's do (lateral offset, heading wobble, speed +-30 %, small steering "
    "corrections, exposure, sensor noise, the odd dropped frame).\n\n"
    "Worlds: " + "; ".join(f"{name}: {text}" for name, text in WORLDS.items()) + ".\n\n"
    "Writes OUT/<course>/<run>.mcap (course ids like office-c00, runs r0, r1, ...) and "
    "OUT/simulate.json; the same options write byte-identical files.\n\n"
    "Examples:\n\n"
    "drivelog simulate -o sim/train --world office --courses 4 --runs 3 -j 2\n\n"
    "drivelog simulate -o sim/test --world lab --courses 2 --runs 2 --seed 7 --preview\n\n"
    "drivelog simulate -o sim/hard --world lab --courses 2 --runs 2 --lighting dim "
    "--yaw-offset-deg 5 --distractors 4 --perturb-from-run 1\n\n"
    "Real small-car conditions (all off by default): --preset small-car is one camera "
    "(drive log camera 'center'), 160x120, 20 fps, 1.0 m/s; --steering pulsed records "
    "keyboard taps of 1-5 frames at full lock, --steering weak a car that never reaches "
    "full lock; --laps N makes every course a closed loop and every run one continuous "
    "session of N complete laps with partial laps at both ends; --lap-speed-spread 1 drives "
    "each lap at 1-2x the speed; --gentle-turns 0.5 sweeps half the corners at 45-70 % "
    "of lock; --people K sends K people across the corridor; "
    "--lookalike 0.5 makes half the corridors look alike. The lap and turn ground truth is "
    "in each drive log's metadata (extra ground_truth_laps, "
    "ground_truth_lap_sections, ground_truth_lap_speed_factors, session, ground_truth_people, "
    "ground_truth_lookalike; see "
    "drivelog.simulate.config).\n\n"
    "drivelog simulate -o sim/laps --preset small-car --laps 5 --steering pulsed "
    "--courses 1 --runs 2\n\n"
    "drivelog simulate -o sim/weak --preset small-car --laps 3 --steering weak "
    "--lap-speed-spread 1 --people 3"
)
_ROUTE = "Courses and runs"
_CAMERA = "Camera and recording"
_PERTURB = "Perturbations (hard evaluation)"
_REAL = "Small cars and sessions of laps"


def _range(text: str, name: str) -> tuple[int, int]:
    """``"8-12"`` or ``"10"`` as (low, high)."""
    parts = text.replace(" ", "").split("-")
    try:
        values = [int(p) for p in parts]
    except ValueError as err:
        raise SimulateError(f"--{name} {text!r} must be N or MIN-MAX, e.g. 8-12") from err
    if len(values) == 1:
        return values[0], values[0]
    if len(values) == 2:
        return values[0], values[1]
    raise SimulateError(f"--{name} {text!r} must be N or MIN-MAX, e.g. 8-12")


def _size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError as err:
        raise SimulateError(f"--image-size {text!r} must be WIDTHxHEIGHT, e.g. 672x376") from err
    return width, height


def _fraction_range(text: str, name: str) -> tuple[float, float]:
    """``"0.3-0.5"`` or ``"0.4"`` as (low, high)."""
    parts = text.replace(" ", "").split("-")
    try:
        values = [float(p) for p in parts]
    except ValueError as err:
        raise SimulateError(f"--{name} {text!r} must be X or MIN-MAX, e.g. 0.3-0.5") from err
    if len(values) == 1:
        return values[0], values[0]
    if len(values) == 2:
        return values[0], values[1]
    raise SimulateError(f"--{name} {text!r} must be X or MIN-MAX, e.g. 0.3-0.5")


def _base_config(path: Path | None) -> SimConfig:
    if path is None:
        return SimConfig()
    try:
        data = json.loads(path.read_text())
    except OSError as err:
        raise SimulateError(f"{path}: cannot read the simulator config ({err})") from err
    except json.JSONDecodeError as err:
        raise SimulateError(f"{path}: not JSON ({err.msg} at line {err.lineno})") from err
    if isinstance(data, dict) and "config" in data and "world" in data.get("config", {}):
        data = data["config"]  # a simulate.json manifest
    return SimConfig.from_dict(data)


def simulate(  # noqa: PLR0917 - typer maps every flag to an argument
    output: Annotated[
        Path,
        typer.Option("--output", "-o", help="The folder to write into.", show_default=False),
    ],
    world: Annotated[
        str,
        typer.Option(help=f"The world: {', '.join(WORLDS)}.", rich_help_panel=_ROUTE),
    ] = _D.world,
    courses: Annotated[
        int, typer.Option(help="Courses (routes) to draw.", rich_help_panel=_ROUTE)
    ] = _D.courses,
    runs: Annotated[int, typer.Option(help="Runs per course.", rich_help_panel=_ROUTE)] = _D.runs,
    buildings: Annotated[
        int,
        typer.Option(
            help="Spread the courses over this many buildings of the world's kind (course k "
            "drives building k mod N; building 0 is the world itself, the others are laid out "
            "and painted anew from the world's style): domain randomisation for training "
            "fleets.",
            rich_help_panel=_ROUTE,
        ),
    ] = _D.buildings,
    seed: Annotated[
        int,
        typer.Option(
            help="Picks the routes and the runs' variation (the worlds never change).",
            rich_help_panel=_ROUTE,
        ),
    ] = _D.seed,
    sections: Annotated[
        str,
        typer.Option(
            help="Sections per route, N or MIN-MAX (drawn per course).", rich_help_panel=_ROUTE
        ),
    ] = f"{_D.sections[0]}-{_D.sections[1]}",
    first_run: Annotated[
        int,
        typer.Option(
            help="Index of the first run written (add runs to a course later: --first-run 3).",
            rich_help_panel=_ROUTE,
        ),
    ] = _D.first_run,
    straight_frames: Annotated[
        str,
        typer.Option(
            help="Straight sections the route planner accepts, MIN-MAX frames at the nominal "
            "speed (turns take 20-45 frames).",
            rich_help_panel=_ROUTE,
        ),
    ] = f"{_D.straight_frames[0]}-{_D.straight_frames[1]}",
    speed: Annotated[
        float | None,
        typer.Option(
            help=f"Nominal speed on straights, m/s [default: the preset's, {_D.speed_mps:g}]",
            rich_help_panel=_ROUTE,
            show_default=False,
        ),
    ] = None,
    variation: Annotated[
        float,
        typer.Option(
            help="Scale every run-to-run variation (0 = identical runs, 1 = a human driver).",
            rich_help_panel=_ROUTE,
        ),
    ] = 1.0,
    fps: Annotated[
        float | None,
        typer.Option(
            help=f"Frame rate [default: the preset's, {_D.fps:g}]",
            rich_help_panel=_CAMERA,
            show_default=False,
        ),
    ] = None,
    image_size: Annotated[
        str | None,
        typer.Option(
            help="Per-eye image size, WIDTHxHEIGHT [default: the preset's, "
            f"{_D.image_width}x{_D.image_height}]",
            rich_help_panel=_CAMERA,
            show_default=False,
        ),
    ] = None,
    jpeg_quality: Annotated[
        int, typer.Option(help="JPEG quality, 1-100.", rich_help_panel=_CAMERA)
    ] = _D.jpeg_quality,
    lighting: Annotated[
        Lighting,
        typer.Option(
            help="Change the light: dim (55 %, more noise), bright (145 %), warm (tungsten), "
            "flicker (pulsing -30 %).",
            case_sensitive=False,
            rich_help_panel=_PERTURB,
        ),
    ] = _P.lighting,
    yaw_offset_deg: Annotated[
        float,
        typer.Option(
            help="Mount the camera turned by this much (+ = left), degrees.",
            rich_help_panel=_PERTURB,
        ),
    ] = _P.yaw_offset_deg,
    speed_scale: Annotated[
        float,
        typer.Option(help="Multiply every speed (fewer frames if > 1).", rich_help_panel=_PERTURB),
    ] = _P.speed_scale,
    distractors: Annotated[
        int,
        typer.Option(
            help="Moving objects (people, boxes, balls) near the route, per run.",
            rich_help_panel=_PERTURB,
        ),
    ] = _P.distractors,
    perturb_from_run: Annotated[
        int,
        typer.Option(
            help="Apply the perturbations only to runs with this index or higher "
            "(1 = a clean teach run r0, perturbed repeats).",
            rich_help_panel=_PERTURB,
        ),
    ] = _P.from_run,
    preset: Annotated[
        str | None,
        typer.Option(
            help="The vehicle and camera rig: "
            + "; ".join(f"{name}: {p.description}" for name, p in PRESETS.items())
            + ". Sets the frame rate, image size and speed unless those are given "
            f"[default: {_D.preset}]",
            rich_help_panel=_REAL,
            show_default=False,
        ),
    ] = None,
    steering: Annotated[
        SteeringStyle,
        typer.Option(
            "--steering",
            help="How the steering is recorded: analog (a proportional stick), pulsed "
            "(keyboard taps of 1-5 frames at full lock), weak (never beyond --weak-peak of "
            "full lock). The car drives the same path; the ground truth is the path's.",
            case_sensitive=False,
            rich_help_panel=_REAL,
        ),
    ] = _D.steering_style,
    weak_peak: Annotated[
        str,
        typer.Option(
            help="With --steering weak: the peak steering, a fraction of full lock, X or "
            "MIN-MAX (drawn per course).",
            rich_help_panel=_REAL,
        ),
    ] = f"{_D.weak_peak[0]:g}-{_D.weak_peak[1]:g}",
    laps: Annotated[
        int,
        typer.Option(
            help="0: open routes. N: every course is a closed loop through the world's "
            "junctions and every run ONE continuous session of N complete laps, starting and "
            "stopping part-way; --sections then counts one lap's sections (9 around a block).",
            rich_help_panel=_REAL,
        ),
    ] = _D.laps,
    lap_speed_spread: Annotated[
        float,
        typer.Option(
            help="With --laps: each lap at the run's speed x U(1, 1 + SPREAD), SPREAD <= 1.",
            rich_help_panel=_REAL,
        ),
    ] = _D.lap_speed_spread,
    gentle_turns: Annotated[
        float,
        typer.Option(
            help="Sweep this share (0-1) of a course's corners at 45-70 % of full lock instead "
            "of a sharp turn (the same corners in every run and lap): turns docs/spec.md's rule "
            "misses.",
            rich_help_panel=_REAL,
        ),
    ] = _D.gentle_turns,
    people: Annotated[
        int,
        typer.Option(
            help="People who each walk once across the corridor in front of the car, at "
            "random times of every run.",
            rich_help_panel=_REAL,
        ),
    ] = _D.people,
    lookalike: Annotated[
        float,
        typer.Option(
            help="Make this fraction (0-1) of the world's corridors look alike: one wall "
            "scheme, the same doors at the same spacing, no landmarks before the junctions "
            "(indoor worlds).",
            rich_help_panel=_REAL,
        ),
    ] = _D.lookalike,
    config_file: Annotated[
        Path | None,
        typer.Option(
            "--config",
            help="A JSON SimConfig (or a simulate.json) to start from, e.g. to set single "
            "variation knobs; options that differ from their defaults override it.",
            show_default=False,
        ),
    ] = None,
    preview: Annotated[
        bool,
        typer.Option(
            "--preview", help="Also write <run>.preview.png: frames around each junction."
        ),
    ] = False,
    jobs: Annotated[
        int, typer.Option("--jobs", "-j", help="Runs simulated at once (one core each).")
    ] = 1,
    quiet: Quiet = False,
) -> None:
    """Simulate drives (help text: `SIMULATE_HELP`)."""
    from drivelog.simulate.fleet import simulate_fleet

    from ..progress import RichProgress

    base = _base_config(config_file)
    if preset is not None:
        base = base.with_preset(preset)
    explicit: dict[str, Any] = {}
    if image_size is not None:
        explicit["image_width"], explicit["image_height"] = _size(image_size)
    if fps is not None:
        explicit["fps"] = fps
    if speed is not None:
        explicit["speed_mps"] = speed
    flags: dict[str, Any] = {
        "world": world,
        "courses": courses,
        "runs": runs,
        "buildings": buildings,
        "seed": seed,
        "sections": _range(sections, "sections"),
        "first_run": first_run,
        "straight_frames": _range(straight_frames, "straight-frames"),
        "jpeg_quality": jpeg_quality,
        "steering_style": steering,
        "weak_peak": _fraction_range(weak_peak, "weak-peak"),
        "laps": laps,
        "lap_speed_spread": lap_speed_spread,
        "gentle_turns": gentle_turns,
        "people": people,
        "lookalike": lookalike,
    }
    changed = {k: v for k, v in flags.items() if v != getattr(_D, k)} | explicit
    perturb_flags: dict[str, Any] = {
        "lighting": lighting,
        "yaw_offset_deg": yaw_offset_deg,
        "speed_scale": speed_scale,
        "distractors": distractors,
        "from_run": perturb_from_run,
    }
    perturb = dataclasses.replace(
        base.perturb, **{k: v for k, v in perturb_flags.items() if v != getattr(_P, k)}
    )
    config = dataclasses.replace(
        base,
        **changed,
        perturb=perturb,
        variation=base.variation.scaled(variation) if variation != 1.0 else base.variation,
    )
    import cv2

    cv2.setNumThreads(1)  # one OpenCV thread draws the small frames fastest: the CLI's to set
    result = simulate_fleet(
        output, config, jobs=jobs, preview=preview, progress=RichProgress(quiet=quiet)
    )
    _print_summary(result)


def _print_summary(result: SimResult) -> None:
    from rich.table import Table

    from ..progress import stdout

    table = Table(title=f"drivelog simulate -> {result.out_dir}", title_justify="left")
    sessions = any(run.laps for run in result.runs)
    columns = ["course", "run", "frames", "dropped", "sections", "route", "file"]
    if sessions:  # a session's route is its laps: show one lap and how many
        columns[5:6] = ["laps", "lap"]
    for column in columns:
        table.add_column(column, overflow="fold")
    lap_routes = {c.course_id: c.directions for c in result.courses}
    for run in result.runs:
        route = lap_routes[run.course_id] if sessions else run.directions
        cells = [
            run.course_id,
            run.run_id,
            str(run.frames),
            str(run.dropped),
            str(len(run.directions)),
            " ".join(d[0].upper() for d in route),
            run.path.relative_to(result.out_dir).as_posix(),
        ]
        if sessions:
            cells[5:5] = [str(run.laps)]
        table.add_row(*cells)
    stdout.print(table)
    stdout.print(
        f"wrote {len(result.runs)} drive logs of world {result.world!r} "
        f"({result.frames} frames) and {result.manifest.name}",
        markup=False,
        highlight=False,
    )
    for run in result.runs:
        if run.preview is not None:
            stdout.print(f"preview: {run.preview}", markup=False, highlight=False)


def register(app: typer.Typer) -> None:
    app.command("simulate", help=SIMULATE_HELP)(simulate)
