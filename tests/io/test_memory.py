"""The memory file (`contracts.memory`) round-trips, is byte-stable and rejects what it is not."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from drivelog.contracts.dataset import Direction
from drivelog.contracts.memory import MEMORY_KEYS, MEMORY_KEYS_V1
from drivelog.errors import ContractError, FormatVersionError
from drivelog.io.memory import Memory, read_memory, write_memory


def memory(seed: int = 0) -> Memory:
    rng = np.random.default_rng(seed)
    return Memory(
        frames=rng.integers(0, 256, (3, 10, 6, 5, 7), dtype=np.uint8),
        directions=(Direction.STRAIGHT, Direction.LEFT, Direction.STRAIGHT),
        section_ranges=np.array([[0, 30], [30, 55], [55, 86]], dtype=np.int64),
        meta={"teach_path": "a.mcap", "height": 5, "width": 7},
    )


def test_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "m.npz"
    original = memory()
    write_memory(path, original)
    back = read_memory(path)
    np.testing.assert_array_equal(back.frames, original.frames)
    assert back.directions == original.directions
    np.testing.assert_array_equal(back.section_ranges, original.section_ranges)
    assert back.meta["teach_path"] == "a.mcap"
    assert back.meta["format"] == "drivelog-memory"
    assert back.meta["format_version"] == 1
    assert back.sequence == ("straight", "left", "straight")
    assert back.frame_shape == (6, 5, 7)
    assert back.window == 10
    # a plain numpy user reads it without pickles, members in the contract's order
    with np.load(path, allow_pickle=False) as archive:
        assert tuple(archive.files) == MEMORY_KEYS_V1
        assert archive["directions"].dtype == np.dtype("<U8")
        assert archive["section_ranges"].dtype == np.int64
        assert json.loads(str(archive["meta"][()]))["width"] == 7


def test_same_memory_same_bytes(tmp_path: Path) -> None:
    write_memory(tmp_path / "a.npz", memory())
    write_memory(tmp_path / "b.npz", memory())
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    with zipfile.ZipFile(tmp_path / "a.npz") as archive:
        assert {i.date_time for i in archive.infolist()} == {(1980, 1, 1, 0, 0, 0)}
    write_memory(tmp_path / "c.npz", memory(seed=1))
    assert (tmp_path / "c.npz").read_bytes() != (tmp_path / "a.npz").read_bytes()


def test_interrupted_write_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []

    def fail_on_second(*args: object, **kwargs: object) -> None:
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(np.lib.format, "write_array", fail_on_second)
    with pytest.raises(KeyboardInterrupt):
        write_memory(tmp_path / "m.npz", memory())
    assert list(tmp_path.iterdir()) == []


def test_errors_name_the_file_and_the_fix(tmp_path: Path) -> None:
    with pytest.raises(ContractError, match=r"no such memory file; re-teach it with `drivelog"):
        read_memory(tmp_path / "missing.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(ContractError, match=r"junk.npz: not a readable .npz memory file"):
        read_memory(junk)
    # np.load took any non-zip file for a pickle: "If you trust the file ... allow_pickle="
    for content in (b"hello\n", b"", b"\x93NUMPY"):
        junk.write_bytes(content)
        with pytest.raises(ContractError, match=r"junk.npz: .*not a zip archive") as err:
            read_memory(junk)
        assert "pickle" not in str(err.value)
    cut = tmp_path / "cut.npz"
    write_memory(cut, memory())
    cut.write_bytes(cut.read_bytes()[:200])
    with pytest.raises(ContractError, match=r"cut.npz: not a readable .npz memory file"):
        read_memory(cut)
    partial = tmp_path / "partial.npz"
    np.savez(partial, frames=np.zeros(1))
    with pytest.raises(ContractError, match="missing directions, section_ranges, meta"):
        read_memory(partial)
    path = tmp_path / "m.npz"
    write_memory(path, memory())
    arrays = dict(np.load(path))
    for meta, error, pattern in (
        ({"format": "other"}, ContractError, "format is 'other'"),
        ({"format": "drivelog-memory", "format_version": 9}, FormatVersionError, "version 9"),
    ):
        np.savez(path, **{**arrays, "meta": np.array(json.dumps(meta))})
        with pytest.raises(error, match=pattern):
            read_memory(path)
    with pytest.raises(ContractError, match=r"section_ranges must be \[S=3, 2\]"):
        Memory(
            frames=memory().frames,
            directions=memory().directions,
            section_ranges=np.zeros((2, 2), np.int64),
            meta={},
        )


def tracked(seed: int = 0) -> Memory:
    """Version 2: with the progress features of teach frames 0..85 and a gate."""
    plain = memory(seed)
    track = np.random.default_rng(seed).normal(size=(86, 4)).astype(np.float32)
    meta = {**plain.meta, "track": {"start": 0, "features": "f"}, "gate": {"open_frames": 40}}
    return Memory(plain.frames, plain.directions, plain.section_ranges, meta, track=track)


def test_version_2_round_trips_with_its_track(tmp_path: Path) -> None:
    path = tmp_path / "m.npz"
    original = tracked()
    write_memory(path, original)
    back = read_memory(path)
    assert back.meta["format_version"] == 2
    assert back.track is not None
    assert original.track is not None
    np.testing.assert_array_equal(back.track, original.track)
    np.testing.assert_array_equal(back.section_track(1), original.track[30:55])
    assert back.gate == {"open_frames": 40}
    with np.load(path, allow_pickle=False) as archive:
        assert tuple(archive.files) == MEMORY_KEYS
    # version 1 (no track) is still read, without a gate
    write_memory(path, memory())
    old = read_memory(path)
    assert old.meta["format_version"] == 1
    assert old.track is None
    assert old.gate is None
    with pytest.raises(ContractError, match="holds no track"):
        old.section_track(0)


def test_a_version_2_memory_needs_a_track_that_covers_its_sections(tmp_path: Path) -> None:
    path = tmp_path / "m.npz"
    write_memory(path, tracked())
    arrays = dict(np.load(path))
    del arrays["track"]
    np.savez(path, **arrays)
    with pytest.raises(ContractError, match="version 2 memory without its track"):
        read_memory(path)
    plain = memory()
    with pytest.raises(ContractError, match=r"does not cover the sections' frames 0..85"):
        Memory(plain.frames, plain.directions, plain.section_ranges, {}, track=np.zeros((50, 4)))
