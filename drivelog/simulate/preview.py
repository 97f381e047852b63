"""``--preview``: a PNG strip of frames around each junction of a run.

One row per turn: the first and last frame of the straight's end (the 15 frames before the turn
begins), the turn's middle, and the turn's last frame (the end of the turn section), left eye at
half size, each labelled with its frame index; the row is labelled with the section numbers and
the turn's direction. It shows at a glance what the model will have to recognise.

A session of laps (``--laps``) first gets one row per complete lap: the frames 10 before its
start, its first frame (at the lap start place), 10 after, and its middle, so the lap starts
can be seen to be one place.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Final

import numpy as np

from drivelog.io.atomic import atomic_open

if TYPE_CHECKING:
    from pathlib import Path

    from drivelog.contracts.drive_log import GroundTruthSection

END_FRAMES: Final = 15  # docs/spec.md §2's section end
LABEL_ROWS: Final = 22


def preview_rows(
    ground_truth: tuple[GroundTruthSection, ...],
    laps: tuple[tuple[int, int], ...] = (),
) -> list[tuple[str, list[int]]]:
    """(row label, frame indexes) for every complete lap of a session, then every turn."""
    last = ground_truth[-1].stop - 1 if ground_truth else 0
    rows = [
        (
            f"lap {k}: frames {start}..{stop - 1}",
            [max(start - 10, 0), start, min(start + 10, last), (start + stop) // 2],
        )
        for k, (start, stop) in enumerate(laps)
    ]
    for k, section in enumerate(ground_truth):
        if section.direction == "straight" or k == 0:
            continue
        before = ground_truth[k - 1]
        end_start = max(before.start, before.stop - END_FRAMES)
        frames = [
            end_start,
            before.stop - 1,
            (section.start + section.stop) // 2,
            section.stop - 1,
        ]
        rows.append((f"sections {k - 1}->{k}: {section.direction}", frames))
    return rows


def compose_preview(
    rows: list[tuple[str, list[int]]], frames: dict[int, np.ndarray], *, title: str
) -> np.ndarray:
    """The strip image (BGR) from the kept frames (``frames[index]`` = a left-eye image)."""
    import cv2

    if not rows or not frames:
        return np.zeros((LABEL_ROWS, 320, 3), dtype=np.uint8)
    sample = next(iter(frames.values()))
    h, w = sample.shape[:2]
    columns = max(len(r[1]) for r in rows)
    out = np.full((LABEL_ROWS + len(rows) * (h + LABEL_ROWS), columns * w, 3), 24, dtype=np.uint8)
    font = cv2.FONT_HERSHEY_SIMPLEX
    cv2.putText(out, title, (6, 16), font, 0.5, (240, 240, 240), 1, cv2.LINE_AA)
    for r, (label, indexes) in enumerate(rows):
        y0 = LABEL_ROWS + r * (h + LABEL_ROWS)
        cv2.putText(out, label, (6, y0 + 16), font, 0.5, (200, 230, 255), 1, cv2.LINE_AA)
        for c, index in enumerate(indexes):
            image = frames.get(index)
            if image is None:
                continue
            top = y0 + LABEL_ROWS
            out[top : top + h, c * w : (c + 1) * w] = image
            cv2.putText(
                out,
                f"#{index}",
                (c * w + 4, top + h - 6),
                font,
                0.45,
                (255, 255, 255),
                1,
                cv2.LINE_AA,
            )
    return out


def write_preview(path: Path, image: np.ndarray) -> None:
    import cv2

    ok, data = cv2.imencode(".png", image)
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 BGR image
        return
    with atomic_open(path) as handle:
        handle.write(bytes(data))
