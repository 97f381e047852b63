"""`drivelog pairs build | stats | show | verify`: training pairs from a labelled dataset."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import typer

from drivelog.pairs.config import PairsConfig

from ..groups import DefaultCommandGroup
from ..options import Quiet


class _PairsGroup(DefaultCommandGroup):
    default_command = "build"


pairs_app = typer.Typer(
    cls=_PairsGroup,
    name="pairs",
    help=(
        "Training pairs (docs/spec.md §5) from a labelled dataset: model-size frame shards, "
        "augmented courses and an index of (reference window, test window, label) pairs.\n\n"
        "`drivelog pairs DATASET` is `drivelog pairs build DATASET`."
    ),
    no_args_is_help=True,
)

_D = PairsConfig()
_PAIRING = "Pairing (docs/spec.md §5 defaults)"
_AUGMENT = "Augmenters (docs/spec.md §3)"
_FRAMES = "Frames and engines"

Dataset = Annotated[
    Path,
    typer.Argument(
        help="A labelled dataset folder (written by `drivelog label`).", show_default=False
    ),
]


@pairs_app.command("build")
def build(  # noqa: PLR0917 - typer maps every flag to an argument
    dataset: Dataset,
    size: Annotated[
        str,
        typer.Option(
            help="Model-size frame HEIGHTxWIDTH per eye; 94x168 is the paper's larger variant. "
            "672x376 sources decode straight to 1/8 (or 1/4) in the DCT.",
            rich_help_panel=_FRAMES,
        ),
    ] = f"{_D.height}x{_D.width}",
    augment: Annotated[
        str,
        typer.Option(
            help="Comma-separated augmenters: mirror, crop, near-neg, jitter, rotate (or none). "
            "mirror and crop add a course each (both: also mirror+crop); jitter and rotate "
            "alter the augmented courses' frames.",
            rich_help_panel=_AUGMENT,
        ),
    ] = ",".join(_D.augment),
    split: Annotated[
        str,
        typer.Option(
            help="Validation split: random (val-fraction of the pairs, the paper's), run (whole "
            "runs of each course held out) or course (whole courses held out).",
            rich_help_panel=_PAIRING,
        ),
    ] = _D.split,
    val_fraction: Annotated[
        float, typer.Option(help="Share held out for validation.", rich_help_panel=_PAIRING)
    ] = _D.val_fraction,
    seed: Annotated[
        int,
        typer.Option(
            help="Seed of negatives, split, batch order and crop boxes.", rich_help_panel=_PAIRING
        ),
    ] = _D.seed,
    negatives_per_positive: Annotated[
        int, typer.Option(help="Negatives drawn per positive.", rich_help_panel=_PAIRING)
    ] = _D.negatives_per_positive,
    near_negative_frames: Annotated[
        int,
        typer.Option(
            help="A negative is 'near' when its last frame lies this close before the buffer.",
            rich_help_panel=_PAIRING,
        ),
    ] = _D.near_negative_frames,
    near_negative_weight: Annotated[
        float,
        typer.Option(
            help="How much more often near-neg draws near-negatives.", rich_help_panel=_AUGMENT
        ),
    ] = _D.near_negative_weight,
    negatives_reach_back: Annotated[
        bool,
        typer.Option(
            "--negatives-reach-back",
            help="Let a negative window start in the previous section (its last frame in this "
            "section's body): gives negatives to sections with a short body.",
            rich_help_panel=_PAIRING,
        ),
    ] = _D.negatives_reach_back,
    positive_lead: Annotated[
        int,
        typer.Option(
            help="Let a positive's test window end up to this many frames before the last "
            "window of the section end (keeping 10 - N frames in it): the live windows of a "
            "vehicle entering the end, which the metric scores. 0 = docs/spec.md §5 (windows "
            "wholly inside the end).",
            rich_help_panel=_PAIRING,
        ),
    ] = _D.positive_lead,
    batch_size: Annotated[
        int, typer.Option(help="Pairs a batch, all of one section.", rich_help_panel=_PAIRING)
    ] = _D.batch_size,
    crop_min_scale: Annotated[
        float, typer.Option(help="crop: smallest box side / frame side.", rich_help_panel=_AUGMENT)
    ] = _D.crop_min_scale,
    crop_max_scale: Annotated[
        float, typer.Option(help="crop: largest box side / frame side.", rich_help_panel=_AUGMENT)
    ] = _D.crop_max_scale,
    jitter_brightness: Annotated[
        float,
        typer.Option(
            help="jitter: max brightness offset, fraction of 255.", rich_help_panel=_AUGMENT
        ),
    ] = _D.jitter_brightness,
    jitter_contrast: Annotated[
        float, typer.Option(help="jitter: max relative contrast change.", rich_help_panel=_AUGMENT)
    ] = _D.jitter_contrast,
    rotation_max_deg: Annotated[
        float,
        typer.Option(help="rotate: max rotation of a course, degrees.", rich_help_panel=_AUGMENT),
    ] = _D.rotation_max_deg,
    frame_zstd_level: Annotated[
        int,
        typer.Option(
            help="zstd level of the frame shards: keep it low (docs/performance.md); 0 = "
            "uncompressed, -1..-7 = zstd's fast levels.",
            rich_help_panel=_FRAMES,
        ),
    ] = _D.frame_zstd_level,
    frame_shard_bytes: Annotated[
        int, typer.Option(help="Target size of a frame shard file.", rich_help_panel=_FRAMES)
    ] = _D.frame_shard_bytes,
    jobs: Annotated[
        int,
        typer.Option(
            "--jobs",
            "-j",
            help="Worker processes for the frames (0 = one per CPU core); with --engine ray, "
            "Ray runs one task per CPU of the cluster instead.",
            rich_help_panel=_FRAMES,
        ),
    ] = 0,
    engine: Annotated[
        str,
        typer.Option(
            help="local (a process pool) or ray (Ray tasks: a local Ray, or the cluster in "
            "RAY_ADDRESS; the dataset must then be on a filesystem all nodes share). Both "
            "write identical shards.",
            rich_help_panel=_FRAMES,
        ),
    ] = "local",
    quiet: Quiet = False,
) -> None:
    """Build frame shards and pair shards for training; a rerun resumes.

    Examples:

        drivelog pairs build data/indoor

        drivelog pairs build data/indoor --augment mirror,crop,near-neg --split run -j 2

        drivelog pairs build data/indoor --size 94x168 --engine ray
    """
    from rich.table import Table

    from drivelog.pairs import build_pairs, parse_augment, parse_size

    from ..progress import RichProgress, stderr, stdout

    height, width = parse_size(size)
    config = PairsConfig(
        height=height,
        width=width,
        augment=parse_augment(augment),
        split=split,
        val_fraction=val_fraction,
        seed=seed,
        negatives_per_positive=negatives_per_positive,
        near_negative_frames=near_negative_frames,
        near_negative_weight=near_negative_weight,
        negatives_reach_back=negatives_reach_back,
        positive_lead=positive_lead,
        batch_size=batch_size,
        crop_min_scale=crop_min_scale,
        crop_max_scale=crop_max_scale,
        jitter_brightness=jitter_brightness,
        jitter_contrast=jitter_contrast,
        rotation_max_deg=rotation_max_deg,
        frame_zstd_level=frame_zstd_level,
        frame_shard_bytes=frame_shard_bytes,
    )
    workers = jobs if jobs > 0 else (os.cpu_count() or 1)
    result = build_pairs(
        dataset, config, jobs=workers, engine=engine, progress=RichProgress(quiet=quiet)
    )
    table = Table(title=f"pairs of {dataset}", show_header=False)
    table.add_row("courses", f"{len(result.courses)} (augmented ones included)")
    table.add_row("runs paired", f"{result.runs} ({len(result.skipped_runs)} not ok, left out)")
    table.add_row(
        "frames",
        f"{result.frames:,} at {config.height}x{config.width}; shards "
        f"{result.frame_shards_written} written, {result.frame_shards_reused} kept",
    )
    table.add_row(
        "pairs",
        f"{result.pairs:,}: {result.positives:,} positive, {result.negatives:,} negative "
        f"({result.near_negatives:,} near)",
    )
    table.add_row(
        "split", f"{config.split}: {result.train_pairs:,} train, {result.val_pairs:,} val"
    )
    table.add_row("batches", f"{result.batches:,} of up to {config.batch_size}")
    table.add_row("time", f"{result.seconds:.1f} s")
    stdout.print(table)
    warnings = result.warnings()
    for line in warnings:
        stderr.print(f"warning: {line}", markup=False, highlight=False, soft_wrap=True)
    if warnings:
        raise typer.Exit(3)


@pairs_app.command("stats")
def stats(
    dataset: Dataset,
    by: Annotated[str, typer.Option(help="section (a row each) or course.")] = "section",
) -> None:
    """Pair counts per course, section and kind, checked against docs/spec.md §5's formula.

    Sections whose body is too short for a negative are listed. Exit 3 when a count differs
    from the formula (positives = (6 x runs)^2, negatives = 2 x positives).

    Examples:

        drivelog pairs stats data/indoor

        drivelog pairs stats data/indoor --by course
    """
    from rich.table import Table

    from drivelog.errors import PairsError
    from drivelog.pairs import pairs_stats

    from ..progress import stderr, stdout

    if by not in ("section", "course"):
        raise PairsError(f"--by {by!r}: use section or course")
    report = pairs_stats(dataset)
    table = Table(title=f"pairs of {dataset}")
    if by == "course":
        for name in (
            "course",
            "runs",
            "sections",
            "positive",
            "negative",
            "near-neg",
            "train",
            "val",
            "expected",
            "ok",
        ):
            table.add_column(name, justify="left" if name == "course" else "right")
        for row in report.by_course():
            table.add_row(
                row["course_id"],
                str(row["runs"]),
                str(row["sections"]),
                f"{row['positives']:,}",
                f"{row['negatives']:,}",
                f"{row['near_negatives']:,}",
                f"{row['train']:,}",
                f"{row['val']:,}",
                f"{row['expected']:,}",
                "yes" if row["matches"] else "NO",
            )
    else:
        for name in (
            "course",
            "section",
            "direction",
            "runs",
            "body",
            "positive",
            "negative",
            "near-neg",
            "train",
            "val",
            "expected",
            "ok",
        ):
            table.add_column(name, justify="left" if name in ("course", "direction") else "right")
        for s in report.sections:
            table.add_row(
                s.course_id,
                str(s.section_index),
                s.direction,
                str(s.runs),
                str(s.longest_body_frames),
                f"{s.positives:,}",
                f"{s.negatives:,}",
                f"{s.near_negatives:,}",
                f"{s.train:,}",
                f"{s.val:,}",
                f"{s.expected_positives:,} + {s.expected_negatives:,}",
                "yes" if s.matches else "NO",
            )
    stdout.print(table)
    stdout.print(
        f"docs/spec.md §5: {report.formula()}", markup=False, highlight=False, soft_wrap=True
    )
    if report.without_negatives:
        stdout.print(
            f"{len(report.without_negatives)} section(s) without negatives (body shorter than "
            "a 10-frame window before the buffer in every run; --negatives-reach-back gives "
            "them some): "
            + ", ".join(f"{s.course_id}#{s.section_index}" for s in report.without_negatives),
            markup=False,
            highlight=False,
            soft_wrap=True,
        )
    if report.mismatches:
        for s in report.mismatches:
            stderr.print(
                f"warning: {s.course_id} section {s.section_index}: {s.positives} positives, "
                f"{s.all_negatives} negatives; docs/spec.md §5 gives {s.expected_positives} and "
                f"{s.expected_negatives}",
                markup=False,
                highlight=False,
                soft_wrap=True,
            )
        raise typer.Exit(3)


@pairs_app.command("show")
def show(  # noqa: PLR0917 - typer maps every flag to an argument
    dataset: Dataset,
    output: Annotated[
        Path, typer.Option("--output", "-o", help="PNG file to write.", show_default=False)
    ],
    positives: Annotated[int, typer.Option(help="Positive pairs to draw.")] = 3,
    negatives: Annotated[int, typer.Option(help="Negative pairs (near ones among them).")] = 3,
    split: Annotated[str, typer.Option(help="train or val.")] = "train",
    seed: Annotated[int, typer.Option(help="Which pairs are drawn.")] = 0,
) -> None:
    """A contact sheet of a few pairs: reference window above test window, labelled.

    Examples:

        drivelog pairs show data/indoor -o pairs.png

        drivelog pairs show data/indoor -o val-pairs.png --split val --positives 4 --negatives 4
    """
    from drivelog.pairs import render_contact_sheet

    from ..progress import stdout

    sheet = render_contact_sheet(
        dataset, output, positives=positives, negatives=negatives, split=split, seed=seed
    )
    stdout.print(
        f"wrote {sheet.path} ({len(sheet.pair_ids)} pairs: "
        f"{', '.join(str(p) for p in sheet.pair_ids)})",
        markup=False,
        highlight=False,
        soft_wrap=True,
    )


@pairs_app.command("verify")
def verify(dataset: Dataset) -> None:
    """Check rows and sha256 of every shard against the manifests; exit 1 naming failures.

    Example:

        drivelog pairs verify data/indoor
    """
    from drivelog.errors import PairsError
    from drivelog.pairs import verify_pairs

    from ..progress import RichProgress, stdout

    report = verify_pairs(dataset, progress=RichProgress())
    for problem in report.problems:
        stdout.print(f"FAIL {problem}", markup=False, highlight=False, soft_wrap=True)
    if not report.ok:
        names = "; ".join(str(p) for p in report.problems[:5])
        more = f" (and {len(report.problems) - 5} more)" if len(report.problems) > 5 else ""
        raise PairsError(
            f"{len(report.problems)} of {report.checked} shard(s) fail verification: {names}"
            f"{more}; rebuild with `drivelog pairs build {dataset}` (it remakes only those)"
        )
    stdout.print(
        f"ok: {report.checked} shards, {report.bytes / 1e6:.1f} MB match the manifests",
        markup=False,
        highlight=False,
        soft_wrap=True,
    )


def register(app: typer.Typer) -> None:
    app.add_typer(pairs_app, name="pairs")
