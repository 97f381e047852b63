"""`render_contact_sheet`: a few positive and negative pairs as a picture a person can check.

Each pair is two strips of 10 frames (the first camera's image): the reference window above the
test window, titled with its kind, course, section and where each window starts. Frames are read
straight from the frame shards (a few row groups), so no cache is built.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drivelog.contracts.shards import PAIRS_SECTIONS_COLUMNS, PAIRS_SECTIONS_PATH, PairKind, Split
from drivelog.errors import PairsError
from drivelog.io.atomic import atomic_path
from drivelog.io.dataset import read_table
from drivelog.io.shards import REBUILD_HINT, read_pairs_manifest, read_shard_frames

_COLOURS = {
    PairKind.POSITIVE.value: "#1a7f37",
    PairKind.NEGATIVE.value: "#cf222e",
    PairKind.NEAR_NEGATIVE.value: "#bc4c00",
}


@dataclass(frozen=True)
class ContactSheet:
    path: Path
    pair_ids: tuple[int, ...]


def window_strip(frames: np.ndarray) -> np.ndarray:
    """``[10, C, H, W]`` -> ``H x (10W + 9) x 3`` RGB of the first camera, 1-pixel white gaps."""
    images = frames[:, :3].transpose(0, 2, 3, 1)
    gap = np.full((images.shape[1], 1, 3), 255, dtype=np.uint8)
    parts: list[np.ndarray] = []
    for image in images:
        parts.extend((image, gap))
    return np.concatenate(parts[:-1], axis=1)


def render_contact_sheet(
    dataset_root: Path,
    output: Path,
    *,
    positives: int = 3,
    negatives: int = 3,
    split: str = Split.TRAIN.value,
    seed: int = 0,
    dpi: int = 150,
) -> ContactSheet:
    """Draw ``positives`` + ``negatives`` pairs chosen at random (near-negatives among the
    negatives where there are any) into a PNG at ``output``."""
    import pandas as pd
    import pyarrow.parquet as pq
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if split not in {s.value for s in Split}:
        raise PairsError(f"unknown split {split!r}; use train or val")
    root = Path(dataset_root)
    manifest = read_pairs_manifest(root)
    pairs = pd.concat(
        [pq.read_table(manifest.folder / e.path).to_pandas() for e in manifest.shards],
        ignore_index=True,
    )
    pairs = pairs[pairs["split"] == split]
    if pairs.empty:
        raise PairsError(f"{root}: no {split} pairs to show; try --split val or train")
    sections = read_table(root / PAIRS_SECTIONS_PATH, PAIRS_SECTIONS_COLUMNS, REBUILD_HINT)
    direction = {
        (str(c), int(j)): str(d)
        for c, j, d in zip(
            sections["course_id"], sections["section_index"], sections["direction"], strict=True
        )
    }
    rng = np.random.default_rng(seed)

    def pick(frame: pd.DataFrame, n: int) -> pd.DataFrame:
        if frame.empty or n <= 0:
            return frame.iloc[:0]
        return frame.iloc[rng.choice(len(frame), size=min(n, len(frame)), replace=False)]

    near = pairs[pairs["kind"] == PairKind.NEAR_NEGATIVE.value]
    far = pairs[pairs["kind"] == PairKind.NEGATIVE.value]
    n_near = min(len(near), negatives // 2) if len(far) else min(len(near), negatives)
    chosen = pd.concat(
        [
            pick(pairs[pairs["kind"] == PairKind.POSITIVE.value], positives),
            pick(near, n_near),
            pick(far, negatives - n_near),
        ]
    )
    if chosen.empty:
        raise PairsError(f"{root}: no pairs of the asked kinds to show")
    strips = []
    for row in chosen.to_dict("records"):
        course = str(row["course_id"])
        ref_start, test_start = int(row["ref_start"]), int(row["test_start"])
        ref = read_shard_frames(root, course, str(row["ref_run"]), ref_start, ref_start + 10)
        test = read_shard_frames(root, course, str(row["test_run"]), test_start, test_start + 10)
        strips.append((row, window_strip(ref), window_strip(test)))
    height, width = strips[0][1].shape[:2]
    left_in, right_in, top_in = 1.1, 0.2, 0.5
    strip_w = 10.0 - left_in - right_in
    strip_h = strip_w * height / width  # the strips' own aspect
    title_h, inner_gap, pair_gap = 0.3, 0.06, 0.3
    block = title_h + 2 * strip_h + inner_gap + pair_gap
    fig_h = top_in + len(strips) * block
    figure = Figure(figsize=(10.0, fig_h))
    FigureCanvasAgg(figure)
    figure.suptitle(
        f"{root.name}: {split} pairs, reference window above test window (first camera, 10 frames)",
        fontsize=10,
        y=1 - 0.18 / fig_h,
    )
    for k, (row, ref_strip, test_strip) in enumerate(strips):
        y = fig_h - top_in - k * block - title_h  # inches from the bottom: top of the ref strip
        label = str(row["kind"])
        section = direction.get((str(row["course_id"]), int(row["section_index"])), "?")
        figure.text(
            left_in / 10.0,
            (y + 0.07) / fig_h,
            f"pair {row['pair_id']}: {label.upper()}   course {row['course_id']}   "
            f"section {row['section_index']} ({section})   batch {row['batch_id']}",
            color=_COLOURS.get(label, "black"),
            fontsize=9,
        )
        placements = (
            (y - strip_h, ref_strip, "reference", row["ref_run"], row["ref_start"]),
            (y - 2 * strip_h - inner_gap, test_strip, "test", row["test_run"], row["test_start"]),
        )
        for bottom, image, name, run, first in placements:
            ax = figure.add_axes((left_in / 10.0, bottom / fig_h, strip_w / 10.0, strip_h / fig_h))
            ax.imshow(image, interpolation="nearest", aspect="auto")
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_ylabel(
                f"{name}\n{run} @{first}", fontsize=7, rotation=0, ha="right", va="center"
            )
    output = Path(output)
    with atomic_path(output) as tmp:
        figure.savefig(tmp, format="png", dpi=dpi, metadata={"Software": None})
    return ContactSheet(path=output, pair_ids=tuple(int(p) for p in chosen["pair_id"]))
