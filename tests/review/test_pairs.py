"""`drivelog review`'s pairs panel and model-size frames, over real HTTP on a dataset whose pairs
were built by the CLI; once a correction is labelled in, the page says to build them again."""

from __future__ import annotations

import json
import re
import socket
from typing import TYPE_CHECKING
from urllib.parse import urlsplit

import numpy as np
import pandas as pd
import pytest

from drivelog.contracts.shards import PAIRS_DIR, WINDOW_FRAMES
from drivelog.io.drive_log import read_model_frames
from drivelog.io.images import decode_bgr
from drivelog.io.shards import read_shard_frames
from tests.review.conftest import label
from tests.review.test_api import COURSE, _moved_document, get_json, request

if TYPE_CHECKING:
    from pathlib import Path


def _pairs_table(dataset: Path) -> pd.DataFrame:
    files = sorted((dataset / PAIRS_DIR).glob("chunk-*/*.parquet"))
    return pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)


def _image(body: bytes) -> np.ndarray:
    return decode_bgr(body)[:, :, ::-1]  # RGB


def test_without_pairs_the_panel_says_how_to_build_them(served: str) -> None:
    data = get_json(served, f"/api/runs/{COURSE}/r0/pairs?section=1")
    assert data["built"] is False
    assert "drivelog pairs build" in data["hint"]
    status, _kind, body = request(served, "GET", "/api/pairs/0.png")
    assert status == 404
    assert "drivelog pairs build" in json.loads(body)["error"]


def test_a_sections_pairs_are_counted_and_listed_this_runs_first(
    paired_served: str, paired_workspace: Path
) -> None:
    table = _pairs_table(paired_workspace / "ds")
    data = get_json(paired_served, f"/api/runs/{COURSE}/r1/pairs?section=2&shown=3")
    assert data["built"] is True
    mine = table[(table.course_id == COURSE) & (table.section_index == 2)]
    assert data["total"] == len(mine)
    for kind, by_split in data["counts"].items():
        for split, n in by_split.items():
            assert n == int(((mine.kind == kind) & (mine.split == split)).sum())
    mirrored = table[(table.course_id == f"{COURSE}+mirror") & (table.section_index == 2)]
    assert data["augmented"] == {f"{COURSE}+mirror": len(mirrored)}
    listed = data["pairs"]
    for kind in ("positive", "negative", "near-negative"):
        of_kind = [p for p in listed if p["kind"] == kind]
        assert 0 < len(of_kind) <= 3
        assert all("r1" in (p["ref_run"], p["test_run"]) for p in of_kind)
    assert {p["section_index"] for p in listed} == {2}
    positive = next(p for p in listed if p["kind"] == "positive")
    row = table[table.pair_id == positive["pair_id"]].iloc[0]
    assert (row.ref_run, int(row.ref_start)) == (positive["ref_run"], positive["ref_start"])


def test_a_pair_image_is_its_two_windows_at_model_size_from_the_shards(
    paired_served: str, paired_workspace: Path
) -> None:
    dataset = paired_workspace / "ds"
    pair = get_json(paired_served, f"/api/runs/{COURSE}/r0/pairs?section=1")["pairs"][0]
    status, kind, body = request(paired_served, "GET", pair["image"])
    assert (status, kind) == (200, "image/png")
    image = _image(body)
    ref = read_shard_frames(
        dataset, COURSE, pair["ref_run"], pair["ref_start"], pair["ref_start"] + WINDOW_FRAMES
    )
    test = read_shard_frames(
        dataset, COURSE, pair["test_run"], pair["test_start"], pair["test_start"] + WINDOW_FRAMES
    )
    height, width = ref.shape[2:]
    assert image.shape == (2 * height + 3, WINDOW_FRAMES * (width + 1) - 1, 3)
    for k in range(WINDOW_FRAMES):  # lossless: every frame's pixels as the network sees them
        x = k * (width + 1)
        assert np.array_equal(image[:height, x : x + width], ref[k, :3].transpose(1, 2, 0))
        bottom = image[height + 3 :, x : x + width]
        assert np.array_equal(bottom, test[k, :3].transpose(1, 2, 0))


def test_a_frame_at_model_size_is_what_pairs_build_decodes(
    paired_served: str, paired_workspace: Path
) -> None:
    status, kind, body = request(
        paired_served, "GET", f"/api/runs/{COURSE}/r2/frames/40.jpg?camera=0&size=model"
    )
    assert (status, kind) == (200, "image/png")
    drive = paired_workspace / "drives" / COURSE / "r2.mcap"
    expected = read_model_frames(drive, height=47, width=84, start=40, stop=41)[0, :3]
    assert np.array_equal(_image(body), expected.transpose(1, 2, 0))


@pytest.mark.parametrize(
    ("path", "status", "match"),
    [
        (f"/api/runs/{COURSE}/r0/pairs?section=99", 400, "has sections 0..\\d+"),
        (f"/api/runs/{COURSE}/r0/pairs?section=-1", 400, "has sections 0..\\d+"),
        (f"/api/runs/{COURSE}/r0/pairs?section=1&shown=0", 400, "1..50 pairs"),
        (f"/api/runs/{COURSE}/r9/pairs?section=1", 404, "no run 'r9'"),
        ("/api/pairs/99999999.png", 404, "no pair 99999999"),
        ("/api/pairs/..%2F..%2Fmeta.png", 400, "ID a pair id"),
        (f"/api/runs/{COURSE}/r0/frames/0.jpg?size=huge", 400, "size=model"),
    ],
)
def test_bad_pairs_requests_get_a_clear_error(
    paired_served: str, path: str, status: int, match: str
) -> None:
    got, kind, body = request(paired_served, "GET", path)
    assert (got, kind) == (status, "application/json")
    assert re.search(match, json.loads(body)["error"]), body


def test_after_labelling_a_correction_in_the_old_pairs_are_gone_and_the_page_says_so(
    paired_served: str, paired_workspace: Path
) -> None:
    assert get_json(paired_served, f"/api/runs/{COURSE}/r2/pairs?section=1")["built"] is True
    document, _new_stop = _moved_document(paired_served, "r2", -4)
    assert request(paired_served, "PUT", "/api/overrides", document)[0] == 200
    label(paired_workspace / "drives", paired_workspace / "ds")
    data = get_json(paired_served, f"/api/runs/{COURSE}/r2/pairs?section=1")
    assert data["built"] is False
    assert f"drivelog pairs build {(paired_workspace / 'ds').resolve()}" in data["hint"]


@pytest.mark.parametrize(
    ("length", "body", "match"),
    [
        (b"abc", b"", "not a byte count"),
        (b"-5", b"", "not a byte count"),
        (b"40", b"{}", "2 of 40"),
    ],
)
def test_a_malformed_request_body_is_refused_and_the_server_goes_on(
    served: str, workspace: Path, length: bytes, body: bytes, match: str
) -> None:
    head = b"PUT /api/overrides HTTP/1.1\r\nHost: x\r\nContent-Length: " + length + b"\r\n\r\n"
    if body:  # a client that sends less than it announced, then stops sending
        head += body
    parts = urlsplit(served)
    with socket.create_connection((parts.hostname or "", parts.port or 80), timeout=30) as sock:
        sock.sendall(head)
        if body:
            sock.shutdown(socket.SHUT_WR)
        data = b""
        while chunk := sock.recv(65536):
            data += chunk
    assert int(data.split(b" ", 2)[1]) == 400
    assert re.search(match, json.loads(data.split(b"\r\n\r\n", 1)[1])["error"])
    assert not (workspace / "ds" / "meta" / "overrides.json").exists()
    assert get_json(served, "/api/dataset")["courses"][0]["course_id"] == COURSE
