"""`--check-ends`: a run whose section end lies elsewhere than the course's other runs' is left
out. The pure core on frames that are a function of the place, and the real Donkey tub of four
passes (tests/fixtures/real/donkey-room-4passes, MIT) with its last pass cut 30 frames short, as
a recorder stopped mid sweep would leave it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from cli.app import app
from drivelog.contracts.dataset import RunStatus
from drivelog.io.dataset import read_dataset
from drivelog.label import LabelConfig, label_drives
from drivelog.label.end_check import course_offsets, normalised
from drivelog.label.refine import EndClip, best_match

TUB = Path(__file__).resolve().parents[1] / "fixtures" / "real" / "donkey-room-4passes"
runner = CliRunner()


WORLD = np.random.default_rng(42).uniform(0, 255, (400, 3, 4, 8)).astype(np.float32)


def _place_frames(n: int, seed: int, first_place: int = 0) -> np.ndarray:
    """Frames whose content is a function of the place (first_place + index), plus noise."""
    rng = np.random.default_rng(seed)
    world = WORLD[first_place : first_place + n]
    return np.clip(world + rng.normal(0, 8, world.shape), 0, 255).astype(np.float32)


def test_normalised_ignores_brightness_and_contrast() -> None:
    frames = _place_frames(10, 0)
    assert np.allclose(normalised(frames), normalised(0.5 * frames + 40), atol=1e-4)
    assert normalised(frames).shape == (10, 32)


def _run(frames: np.ndarray) -> EndClip:
    """One run's end at its last frame, a match allowed from its 15th frame on."""
    features = normalised(frames)
    return EndClip(features, 0, len(features), 15, len(features))


def _shift(a: EndClip, b: EndClip) -> int | None:
    """Where ``a`` sees ``b``'s end window, from ``a``'s own end."""
    match = best_match(a, b, end_frames=15, search=45, low=a.low)
    return None if match is None else match[0]


def test_end_offset_finds_where_another_run_sees_the_end() -> None:
    full = _run(_place_frames(100, 1))
    short = _run(_place_frames(74, 2))  # stopped 26 places early
    assert _shift(full, short) == -26
    # a run that began 4 places on: the full run's end is 4 frames before its own
    late = _run(_place_frames(100, 3, first_place=4))
    assert _shift(late, full) == -4


def test_course_offsets_single_out_the_odd_run() -> None:
    windows = [_run(_place_frames(100, k)) for k in range(3)]
    short = _run(_place_frames(70, 9))  # stops 30 places short
    assert course_offsets([*windows, short], end_frames=15, search=45) == [0, 0, 0, -30]
    # one that goes on 25 places further: the others' end lies in its frames, 25 before its own
    longer = _run(_place_frames(125, 8))
    assert course_offsets([*windows, longer], end_frames=15, search=45) == [0, 0, 0, 25]


@pytest.fixture(scope="module")
def passes(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tub's four passes as laps, the last one cut 30 frames before its end."""
    root = tmp_path_factory.mktemp("ends")
    ingest = ["ingest", str(TUB), "-o", str(root / "s"), "--course", "room", "--run", "s", "-q"]
    assert runner.invoke(app, ingest).exit_code == 3  # written; its time gaps are a warning
    cut = ["laps", str(root / "s" / "room" / "s.mcap"), "--cuts", "0,95,178,262,324"]
    result = runner.invoke(app, [*cut, "-o", str(root / "laps"), "-q"])
    assert result.exit_code in (0, 3), result.output
    return root / "laps"


def test_a_pass_that_stops_short_is_left_out(passes: Path, tmp_path: Path) -> None:
    heading = LabelConfig(rule="heading")  # type: ignore[arg-type]
    plain = label_drives([passes], tmp_path / "plain", heading)
    assert {r.run_id: r.status for r in plain.runs} == dict.fromkeys(
        ["s-l00", "s-l01", "s-l02", "s-l03"], RunStatus.OK
    )  # the short pass labels S R like the others: the steering cannot tell
    checked = label_drives(
        [passes],
        tmp_path / "checked",
        LabelConfig(rule="heading", check_ends=True),  # type: ignore[arg-type]
    )
    status = {r.run_id: r.status for r in checked.runs}
    assert status["s-l03"] is RunStatus.INCONSISTENT
    assert [status[f"s-l0{k}"] for k in range(3)] == [RunStatus.OK] * 3
    data = read_dataset(tmp_path / "checked")
    reason = data.drives.set_index("run_id").reason["s-l03"]
    assert reason == (
        "section 1 (right) ends 26 frames before where the course's other 3 runs end, so it "
        "stops short (median; --check-ends): it is no repeat of the course"
    )
    assert any(w.startswith("course room run s-l03: section 1 (right)") for w in checked.warnings)
    offsets = data.info["courses"]["room"]["end_offsets"]
    assert offsets["s-l03"][1] == -26
    assert all(abs(o) <= 5 for r in ("s-l00", "s-l01", "s-l02") for o in offsets[r])
    assert data.info["option_changes"]["check_ends"] == 1
    assert "end_offsets" not in read_dataset(tmp_path / "plain").info["courses"]["room"]
    # a looser limit keeps it; the CLI says how many runs were left out
    loose = ["label", str(passes), "-o", str(tmp_path / "cli"), "--rule", "heading", "-q"]
    result = runner.invoke(app, [*loose, "--check-ends", "--check-ends-frames", "30"])
    assert result.exit_code == 0, result.output
    assert "--check-ends left out 0 runs" in " ".join(result.stdout.split())
    info = json.loads((tmp_path / "cli" / "meta" / "info.json").read_text())
    assert len(info["courses"]["room"]["ok_runs"]) == 4
