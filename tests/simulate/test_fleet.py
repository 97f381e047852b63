"""Simulated drive logs: byte-identical for a seed, canonical like ingest's, junctions recognisable.

Images are 168x94 (twice the model size, so frames decode straight to 84x47 in the DCT) and
courses short, to keep this stage's tests fast.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from drivelog.contracts.drive_log import (
    CONTROL_TOPIC,
    calibration_topic,
    image_topic,
)
from drivelog.errors import SimulateError
from drivelog.io.drive_log import DriveLogReader, read_model_frames
from drivelog.label.threshold_rule import split_sections
from drivelog.simulate import Lighting, Perturbations, SimConfig, simulate_fleet
from drivelog.simulate.drive import PWM
from drivelog.simulate.fleet import MANIFEST

SMALL = {"image_width": 168, "image_height": 94}


def _files(root: Path) -> dict[str, bytes]:
    return {
        p.relative_to(root).as_posix(): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def office_runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object]:
    """One office course of 8 sections, 3 runs, with previews."""
    out = tmp_path_factory.mktemp("office")
    config = SimConfig(courses=1, runs=3, seed=5, sections=(8, 8), **SMALL)  # type: ignore[arg-type]
    return out, simulate_fleet(out, config, preview=True)


def test_same_seed_gives_byte_identical_files(tmp_path: Path) -> None:
    config = SimConfig(world="lab", courses=2, runs=1, seed=3, sections=(3, 4), **SMALL)  # type: ignore[arg-type]
    simulate_fleet(tmp_path / "a", config)
    simulate_fleet(tmp_path / "b", config)
    a, b = _files(tmp_path / "a"), _files(tmp_path / "b")
    assert sorted(a) == sorted([MANIFEST, "lab-c00/r0.mcap", "lab-c01/r0.mcap"])
    assert a == b
    other = SimConfig(world="lab", courses=2, runs=1, seed=4, sections=(3, 4), **SMALL)  # type: ignore[arg-type]
    simulate_fleet(tmp_path / "c", other)
    assert _files(tmp_path / "c")["lab-c00/r0.mcap"] != a["lab-c00/r0.mcap"]


@pytest.mark.slow
def test_parallel_runs_write_the_same_bytes(tmp_path: Path) -> None:
    config = SimConfig(world="driveway", courses=1, runs=2, seed=1, sections=(2, 2), **SMALL)  # type: ignore[arg-type]
    serial = simulate_fleet(tmp_path / "serial", config, jobs=1)
    parallel = simulate_fleet(tmp_path / "parallel", config, jobs=2)
    assert [r.frames for r in serial.runs] == [r.frames for r in parallel.runs]
    assert _files(tmp_path / "serial") == _files(tmp_path / "parallel")


def test_drive_logs_are_canonical_with_pwm_steering_and_ground_truth(
    office_runs: tuple[Path, object],
) -> None:
    out, result = office_runs
    run = result.runs[0]  # type: ignore[attr-defined]
    assert run.path == out / "office-c00" / "r0.mcap"
    assert result.paths_by_course() == {"office-c00": result.paths}  # type: ignore[attr-defined]
    with DriveLogReader(run.path) as reader:
        meta = reader.meta
        assert (meta.course_id, meta.run_id, meta.environment) == ("office-c00", "r0", "office")
        assert meta.cameras == ("left", "right")
        assert meta.fps == 30.0
        assert (meta.image_width, meta.image_height) == (168, 94)
        assert meta.steering_calibration == PWM
        assert meta.camera_models["right"].baseline_m == pytest.approx(0.12)
        assert meta.camera_models["left"].fx == pytest.approx(350.0 / 4)
        assert meta.sync.frames_out == meta.frame_count == run.frames
        assert meta.sync.dropped_frames == run.dropped
        assert SimConfig.from_dict(meta.extra["simulator"]).courses == 1
        assert meta.extra["world"] == "office"
        assert meta.extra["course"]["directions"] == list(run.directions)
        counts = reader.topic_counts()
        n = meta.frame_count
        assert (
            counts[image_topic("left")]
            == counts[image_topic("right")]
            == counts[CONTROL_TOPIC]
            == n
        )
        assert counts[calibration_topic("left")] == 1
        controls = reader.controls()
        assert np.array_equal(controls.steering_raw, np.round(controls.steering_raw))
        assert np.allclose(controls.steering_norm, PWM.normalise(controls.steering_raw))
        truth = [(s.direction, s.start, s.stop) for s in meta.ground_truth]
        found = [
            (str(s.direction), s.start, s.stop) for s in split_sections(controls.steering_norm)
        ]
        assert truth == found
        assert truth[-1][2] == n
        first = next(reader.iter_frames(0, 1))
        assert first.images[0][:2] == b"\xff\xd8"  # JPEG
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["world"] == "office"
    assert [r["path"] for r in manifest["runs"]] == [
        "office-c00/r0.mcap",
        "office-c00/r1.mcap",
        "office-c00/r2.mcap",
    ]


def test_previews_are_png_strips(office_runs: tuple[Path, object]) -> None:
    import cv2

    _out, result = office_runs
    for run in result.runs:  # type: ignore[attr-defined]
        assert run.preview is not None
        assert run.preview.name == f"{run.run_id}.preview.png"
        image = cv2.imread(str(run.preview))
        turns = sum(d != "straight" for d in run.directions)
        assert image.shape[1] == 4 * 84
        assert image.shape[0] > turns * 47


def _ends(path: Path) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Per section: its end (last 15 frames) and the start of its body, at 84x47, float."""
    with DriveLogReader(path) as reader:
        truth = reader.meta.ground_truth
    frames = read_model_frames(path, height=47, width=84).astype(np.float32)
    ends = [frames[s.stop - 15 : s.stop] for s in truth]
    bodies = [frames[s.start : s.start + 15] for s in truth]
    return ends, bodies


def test_a_junction_looks_alike_across_runs_and_unlike_other_junctions(
    office_runs: tuple[Path, object],
) -> None:
    """Mean absolute pixel difference (0..255) at 84x47 between section ends.

    Measured with these settings (168x94, seed 5): the same end across runs 22.3 (median 20.5),
    different ends of one run 48.9 (25th percentile 38.0), an end against the start of its own
    section's body 46.0. At 672x376 over 2 courses x 3 runs: office 20.6 / 45.8 / 44.0, lab
    25.9 / 50.6 / 47.5, driveway 22.2 / 53.4 / 37.4. The asserts leave a margin of about 1.5x.
    """
    _out, result = office_runs
    runs = [_ends(r.path) for r in result.runs]  # type: ignore[attr-defined]
    n = len(runs[0][0])
    same, different, body = [], [], []
    for a in range(len(runs)):
        ends, bodies = runs[a]
        for b in range(a + 1, len(runs)):
            same += [float(np.abs(ends[j] - runs[b][0][j]).mean()) for j in range(n)]
        different += [
            float(np.abs(ends[j] - ends[k]).mean()) for j in range(n) for k in range(n) if j != k
        ]
        body += [float(np.abs(ends[j] - bodies[j]).mean()) for j in range(n) if j > 0]
    assert np.mean(same) < 0.7 * np.mean(different)
    assert np.mean(same) < 0.8 * np.mean(body)
    assert np.median(same) < np.percentile(different, 25)


def test_perturbations_are_recorded_and_change_the_images(tmp_path: Path) -> None:
    base = SimConfig(world="office", courses=1, runs=2, seed=2, sections=(2, 2), **SMALL)  # type: ignore[arg-type]
    hard = SimConfig(
        world="office",
        courses=1,
        runs=2,
        seed=2,
        sections=(2, 2),
        perturb=Perturbations(lighting=Lighting.DIM, distractors=3, from_run=1),
        **SMALL,  # type: ignore[arg-type]
    )
    clean = simulate_fleet(tmp_path / "clean", base)
    dim = simulate_fleet(tmp_path / "dim", hard)
    # r0 is untouched: the same images and steering (its metadata records the config)
    with DriveLogReader(clean.runs[0].path) as a, DriveLogReader(dim.runs[0].path) as b:
        assert [f.images for f in a.iter_frames()] == [f.images for f in b.iter_frames()]
        assert np.array_equal(a.controls().steering_raw, b.controls().steering_raw)
    with DriveLogReader(dim.runs[1].path) as reader:
        assert reader.meta.extra["perturbations_in_force"]["lighting"] == "dim"
        assert reader.meta.extra["perturbations_in_force"]["distractors"] == 3
    bright = read_model_frames(clean.runs[1].path, height=47, width=84, stop=20)
    dark = read_model_frames(dim.runs[1].path, height=47, width=84, stop=20)
    assert dark.mean() < 0.75 * bright.mean()


def test_other_buildings_are_other_places(tmp_path: Path) -> None:
    """--buildings: course 1 drives building 1, recorded in its metadata, and looks unlike the
    world itself; course 0 is the same drive log as without the option (its config aside)."""
    config = SimConfig(courses=2, runs=1, buildings=2, seed=2, sections=(2, 2), **SMALL)  # type: ignore[arg-type]
    spread = simulate_fleet(tmp_path / "spread", config)
    plain = simulate_fleet(
        tmp_path / "plain",
        SimConfig(courses=1, runs=1, seed=2, sections=(2, 2), **SMALL),  # type: ignore[arg-type]
    )
    with DriveLogReader(spread.runs[1].path) as reader:
        assert reader.meta.extra["course"]["building"] == 1
        assert reader.meta.extra["simulator"]["buildings"] == 2
    with DriveLogReader(spread.runs[0].path) as a, DriveLogReader(plain.runs[0].path) as b:
        assert a.meta.extra["course"]["building"] == 0
        assert [f.images for f in a.iter_frames()] == [f.images for f in b.iter_frames()]
    home = read_model_frames(spread.runs[0].path, height=47, width=84, stop=30).astype(float)
    other = read_model_frames(spread.runs[1].path, height=47, width=84, stop=30).astype(float)
    assert np.abs(home.mean(axis=0) - other.mean(axis=0)).mean() > 10.0


def test_bad_jobs_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(SimulateError, match="jobs must be at least 1"):
        simulate_fleet(tmp_path, SimConfig(courses=1, runs=1, **SMALL), jobs=0)  # type: ignore[arg-type]
