"""The JSON API of `drivelog review`, independent of the HTTP server that carries it.

`ReviewApi.handle(method, path, body)` answers one request with a `Response`. Routes::

    GET  /api/dataset                      courses, their runs (status, sequence, corrected?)
    GET  /api/runs/COURSE/RUN              steering, thresholds, sections, the run's correction
    GET  /api/runs/COURSE/RUN/frames/N.jpg frame N's image (camera ?camera=K), JPEG from the log;
                                           ?size=model: a PNG at the model's size (what it sees)
    GET  /api/runs/COURSE/RUN/pairs        the pairs of section ?section=K (``pairs build``)
    GET  /api/pairs/ID.png                 pair ID: reference window above test window
    GET  /api/overrides                    meta/overrides.json (an empty one where there is none)
    PUT  /api/overrides                    validate and save it (atomically); 422 says what is wrong
    GET  /api/consistency                  every course's sequences with the saved corrections
    GET  /api/eval                         the eval folder's results (``--eval``), with scores
    GET  /api/eval/SET/runs/DETECTOR/PAIR  one result: p per frame, false alarms and misses
    GET  /api/eval/SET/runs/DETECTOR/PAIR/frames/N.jpg  frame N of that result's repeat run
                                           (the drive log it names; in the dataset or not)
    POST /api/consistency                  the same for a draft overrides document (live view)

Every error is ``{"error": "one line"}`` with a 4xx status. Run ids from a URL go through
`check_name`; a drive log is only ever the one ``meta/drives.parquet`` names for that run;
frames are read on demand, one at a time, never preloaded.
"""

from __future__ import annotations

import json
import math
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any
from urllib.parse import parse_qs, unquote, urlsplit

import numpy as np

from drivelog.contracts.dataset import INFO_PATH, Direction, RunStatus
from drivelog.contracts.overrides import OVERRIDES_PATH, Overrides, OverridesError, RunOverride
from drivelog.errors import DrivelogError
from drivelog.io.paths import UnsafePathError, check_name, resolve_inside
from drivelog.label.consistency import format_sequence, majority_sequence
from drivelog.label.overrides import (
    overrides_bytes,
    parse_overrides,
    read_overrides,
    write_overrides,
)
from drivelog.review.pairs import DEFAULT_SHOWN, MAX_SHOWN, PairsView

if TYPE_CHECKING:
    from drivelog.io.dataset import Dataset
    from drivelog.io.drive_log import DriveLogReader

MAX_BODY_BYTES = 16 << 20
_OPEN_READERS = 8


@dataclass(frozen=True, slots=True)
class Response:
    status: int
    content_type: str
    body: bytes
    headers: tuple[tuple[str, str], ...] = ()

    @property
    def json(self) -> Any:
        return json.loads(self.body)


def _pair_name(data: dict[str, Any], path: Path) -> str:
    """An eval result's (teach, repeat) pair as words: ``lab-c00: r0 -> r1`` (the drive logs'
    course folder and run names), else its file name."""
    teach, repeat = (Path(str(data.get(k) or "")) for k in ("teach", "repeat"))
    if teach.name and repeat.name:
        runs = f"{teach.stem} -> {repeat.stem}"
        return f"{repeat.parent.name}: {runs}" if repeat.parent.name else runs
    return path.stem.replace("_to_", " -> ")


class ApiError(DrivelogError):
    """A request the API refuses: its HTTP status and a one-line message."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status


def _ranges(frames: list[int]) -> list[list[int]]:
    """Consecutive frames as ``[start, stop)`` ranges."""
    out: list[list[int]] = []
    for f in frames:
        if out and out[-1][1] == f:
            out[-1][1] = f + 1
        else:
            out.append([f, f + 1])
    return out


def json_response(data: Any, status: int = 200) -> Response:
    return Response(status, "application/json", json.dumps(data).encode())


@dataclass(frozen=True, slots=True)
class DriveRow:
    """One row of ``meta/drives.parquet``, typed."""

    course_id: str
    run_id: str
    path: str
    n_frames: int
    fps: float
    cameras: tuple[str, ...]
    status: str
    reason: str
    sequence: tuple[str, ...]

    @classmethod
    def from_record(cls, record: dict[Any, Any]) -> DriveRow:
        return cls(
            course_id=str(record["course_id"]),
            run_id=str(record["run_id"]),
            path=str(record["path"]),
            n_frames=int(record["n_frames"]),
            fps=float(record["fps"]),
            cameras=tuple(c for c in str(record["cameras"]).split(",") if c),
            status=str(record["status"]),
            reason=str(record["reason"]),
            sequence=tuple(str(record["sequence"]).split()),
        )


@dataclass
class _Loaded:
    stamp: float
    dataset: Dataset
    drives: list[DriveRow]


@dataclass
class ReviewApi:
    """The API over one dataset folder (read again whenever ``drivelog label`` rewrote it)."""

    root: Path
    eval_dir: Path | None = None  # an eval folder (`drivelog eval -o`, a demo's eval/)
    _loaded: _Loaded | None = None
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _readers: dict[tuple[str, str], tuple[threading.Lock, DriveLogReader]] = field(
        default_factory=dict
    )
    _pairs: PairsView | None = None

    def __post_init__(self) -> None:
        self.root = Path(self.root).resolve()
        if self.eval_dir is not None:
            self.eval_dir = Path(self.eval_dir).resolve()
            if not self.eval_dir.is_dir():
                raise ApiError(404, f"{self.eval_dir}: no such eval folder; pass --eval EVAL_DIR")
        self.dataset()  # a folder that is no dataset fails here, before the server starts
        self._pairs = PairsView(self.root)

    # -- the dataset -------------------------------------------------------------------------
    def dataset(self) -> Dataset:
        from drivelog.io.dataset import read_dataset

        info = self.root / INFO_PATH
        stamp = info.stat().st_mtime if info.is_file() else -1.0
        with self._lock:
            if self._loaded is None or self._loaded.stamp != stamp:
                dataset = read_dataset(self.root)
                rows = [DriveRow.from_record(r) for r in dataset.drives.to_dict("records")]
                rows.sort(key=lambda r: (r.course_id, r.run_id))
                self._loaded = _Loaded(stamp, dataset, rows)
                self._close_readers()
            return self._loaded.dataset

    def drives(self) -> list[DriveRow]:
        self.dataset()
        assert self._loaded is not None  # loaded just above
        return self._loaded.drives

    def close(self) -> None:
        with self._lock:
            self._close_readers()

    def _close_readers(self) -> None:
        for _lock, reader in self._readers.values():
            reader.close()
        self._readers.clear()

    def _drive_row(self, course_id: str, run_id: str) -> DriveRow:
        for value, what in ((course_id, "course id"), (run_id, "run id")):
            try:
                check_name(value, what=what)
            except UnsafePathError as err:
                raise ApiError(400, str(err)) from err
        for row in self.drives():
            if (row.course_id, row.run_id) == (course_id, run_id):
                return row
        raise ApiError(404, f"no run {run_id!r} of course {course_id!r} in {self.root}")

    def _overrides(self) -> Overrides:
        try:
            found = read_overrides(self.root)
        except OverridesError as err:
            raise ApiError(409, str(err)) from err
        return Overrides() if found is None else found.overrides

    # -- routing -----------------------------------------------------------------------------
    def handle(self, method: str, target: str, body: bytes = b"") -> Response:
        """Answer one request; a refused one is a 4xx with ``{"error": ...}``."""
        try:
            return self._route(method, target, body)
        except ApiError as err:
            return json_response({"error": str(err)}, err.status)
        except OverridesError as err:
            return json_response({"error": str(err)}, 422)
        except DrivelogError as err:  # a damaged drive log: say which and why
            return json_response({"error": " ".join(str(err).split())}, 500)

    def _route(self, method: str, target: str, body: bytes) -> Response:  # noqa: PLR0911
        url = urlsplit(target)
        parts = [unquote(p) for p in url.path.split("/") if p]
        query = parse_qs(url.query)
        if parts[:1] != ["api"]:
            raise ApiError(404, f"no such API path {url.path!r}")
        route = parts[1:]
        if route == ["dataset"] and method == "GET":
            return json_response(self.describe_dataset())
        if route == ["overrides"] and method == "GET":
            return json_response(self._overrides().to_dict())
        if route == ["overrides"] and method == "PUT":
            return json_response(self.save_overrides(body))
        if route == ["consistency"] and method == "GET":
            return json_response(self.consistency(self._overrides()))
        if route == ["consistency"] and method == "POST":
            return json_response(self.consistency(self._draft(body)))
        if route == ["eval"] and method == "GET":
            return json_response(self.list_eval())
        if len(route) > 3 and route[0] == "eval" and route[-2] == "frames" and method == "GET":
            return self.eval_frame("/".join(route[1:-2]), route[-1])
        if len(route) > 1 and route[0] == "eval" and method == "GET":
            return json_response(self.eval_result("/".join(route[1:])))
        if len(route) == 3 and route[0] == "runs" and method == "GET":
            return json_response(self.describe_run(route[1], route[2]))
        if len(route) == 5 and route[0] == "runs" and route[3] == "frames" and method == "GET":
            camera = query.get("camera", ["0"])[0]
            size = query.get("size", ["full"])[0]
            return self.frame(route[1], route[2], route[4], camera, size)
        if len(route) == 4 and route[0] == "runs" and route[3] == "pairs" and method == "GET":
            section = query.get("section", ["0"])[0]
            shown = query.get("shown", [str(DEFAULT_SHOWN)])[0]
            return json_response(self.section_pairs(route[1], route[2], section, shown))
        if len(route) == 2 and route[0] == "pairs" and method == "GET":
            return self.pair_image(route[1])
        if route and route[0] in {"dataset", "overrides", "consistency", "runs", "eval", "pairs"}:
            raise ApiError(405, f"{method} is not allowed on {url.path}")
        raise ApiError(404, f"no such API path {url.path!r}")

    # -- answers -----------------------------------------------------------------------------
    def describe_dataset(self) -> dict[str, Any]:
        dataset = self.dataset()
        overrides = self._overrides()
        courses: dict[str, dict[str, Any]] = {}
        recorded = dataset.info.get("courses", {})
        for row in self.drives():
            course = courses.setdefault(
                row.course_id,
                {
                    "course_id": row.course_id,
                    "sequence": recorded.get(row.course_id, {}).get("sequence", []),
                    "runs": [],
                },
            )
            course["runs"].append(
                {
                    "run_id": row.run_id,
                    "status": row.status,
                    "reason": row.reason,
                    "n_frames": row.n_frames,
                    "fps": row.fps,
                    "cameras": list(row.cameras),
                    "sequence": list(row.sequence),
                    "corrected": overrides.get(row.course_id, row.run_id) is not None,
                }
            )
        return {
            "root": str(self.root),
            "name": self.root.name,
            "fps": dataset.info.get("fps"),
            "overrides_path": OVERRIDES_PATH,
            "courses": list(courses.values()),
            "review_command": f"drivelog label DRIVES... -o {self.root}",
        }

    def describe_run(self, course_id: str, run_id: str) -> dict[str, Any]:
        from drivelog.label.config import course_label_config

        row = self._drive_row(course_id, run_id)
        dataset = self.dataset()
        config = course_label_config(dataset.info, course_id)
        frames = dataset.frames
        mine = frames[(frames.course_id == course_id) & (frames.run_id == run_id)]
        mine = mine.sort_values("frame_index")
        sections = dataset.sections
        own = sections[(sections.course_id == course_id) & (sections.run_id == run_id)]
        correction = self._overrides().get(course_id, run_id)
        peak = config.heading_peak if str(config.rule) == "heading" else config.peak_threshold
        return {
            "course_id": course_id,
            "run_id": run_id,
            "status": row.status,
            "reason": row.reason,
            "n_frames": row.n_frames,
            "fps": row.fps,
            "cameras": list(row.cameras),
            "steering_norm": [round(float(v), 3) for v in mine.steering_norm],
            "thresholds": {"turn": config.turn_threshold, "peak": peak, "rule": str(config.rule)},
            "end_frames": config.end_frames,
            "buffer_frames": config.buffer_frames,
            "sections": [
                {
                    "direction": str(s["direction"]),
                    "start_frame": int(s["start_frame"]),
                    "stop_frame": int(s["stop_frame"]),
                }
                for s in own.sort_values("section_index").to_dict("records")
            ],
            "correction": None if correction is None else correction.to_dict(),
        }

    # -- an eval folder: the repeat run's p over time against its sections ----------------------
    def _eval_files(self) -> list[Path]:
        if self.eval_dir is None:
            return []
        found = [*self.eval_dir.glob("runs/*/*.json"), *self.eval_dir.glob("*/runs/*/*.json")]
        return sorted(found)

    def list_eval(self) -> dict[str, Any]:
        """Every (detector, pair) result of the eval folder, with its score."""
        results = []
        for path in self._eval_files():
            try:
                data = json.loads(path.read_text())
            except (OSError, ValueError):
                continue
            if not isinstance(data, dict) or "predictions" not in data:
                continue
            assert self.eval_dir is not None  # _eval_files found files in it
            relative = path.relative_to(self.eval_dir).with_suffix("").as_posix()
            results.append(
                {
                    "id": relative,
                    "set": relative.split("/runs/")[0] if "/runs/" in relative else "",
                    "detector": data.get("detector"),
                    "pair": _pair_name(data, path),
                    "score": data.get("score"),
                    "passed": data.get("passed"),
                }
            )
        return {
            "eval_dir": None if self.eval_dir is None else str(self.eval_dir),
            "results": results,
        }

    def _eval_data(self, relative: str) -> tuple[Path, dict[str, Any]]:
        """An eval result file inside the eval folder, parsed."""
        if self.eval_dir is None:
            raise ApiError(404, "no eval folder; start drivelog review with --eval EVAL_DIR")
        try:
            path = resolve_inside(self.eval_dir, f"{relative}.json", what="eval result")
        except UnsafePathError as err:
            raise ApiError(400, str(err)) from err
        if not path.is_file():
            raise ApiError(404, f"no eval result {relative!r} in {self.eval_dir}")
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError) as err:
            raise ApiError(422, f"{path}: not an eval result drivelog wrote ({err})") from err
        if not isinstance(data, dict):
            raise ApiError(422, f"{path}: not an eval result drivelog wrote (not an object)")
        return path, data

    def eval_frame(self, relative: str, name: str) -> Response:
        """Frame N (first camera) of the repeat run an eval result names, as JPEG: the drive
        log is the one the result file names, never a path from the request."""
        from drivelog.io.drive_log import DriveLogReader

        path, data = self._eval_data(relative)
        stem = name.removesuffix(".jpg")
        if not stem.isdigit():
            raise ApiError(400, f"frame {name!r}: ask for frames/N.jpg with N a frame index")
        repeat = Path(str(data.get("repeat", "")))
        if not repeat.is_absolute():
            repeat = path.parent / repeat
        if not data.get("repeat") or not repeat.is_file():
            raise ApiError(404, f"{path}: its repeat run's drive log {str(repeat)!r} is not here")
        key = ("eval", str(repeat.resolve()))
        with self._lock:
            if key not in self._readers:
                if len(self._readers) >= _OPEN_READERS:
                    self._readers.pop(next(iter(self._readers)))[1].close()
                self._readers[key] = (threading.Lock(), DriveLogReader(repeat.resolve()))
            lock, reader = self._readers[key]
        index = int(stem)
        with lock:
            n_frames = len(reader.controls())
            if index >= n_frames:
                raise ApiError(404, f"{repeat} has frames 0..{n_frames - 1}, not {index}")
            frame = next(reader.iter_frames(index, index + 1))
        image = frame.images[0]
        if not image.startswith(b"\xff\xd8"):  # a PNG drive log: serve it as JPEG all the same
            from drivelog.io.images import decode_bgr, encode_jpeg

            image = encode_jpeg(decode_bgr(image), 90)
        return Response(200, "image/jpeg", image, (("Cache-Control", "max-age=3600"),))

    def eval_result(self, relative: str) -> dict[str, Any]:
        """One result: p per frame, the threshold, and per section its false alarms (p at or
        over the threshold in the body) and whether it triggered (a miss when not)."""
        path, data = self._eval_data(relative)
        try:
            predictions = [math.nan if p is None else float(p) for p in data["predictions"]]
            report = data["report"]
            threshold = float(report["config"]["threshold"])
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise ApiError(422, f"{path}: not an eval result drivelog wrote ({err})") from err
        sections = []
        for section in report["sections"]:
            body = range(int(section["start"]), int(section["buffer_start"]))
            alarms = [f for f in body if predictions[f] >= threshold]
            sections.append(
                {
                    **section,
                    "false_alarm_frames": _ranges(alarms),
                    "missed": not section["trigger_success"],
                }
            )
        return {
            "id": relative,
            "detector": data.get("detector"),
            "teach": data.get("teach"),
            "repeat": data.get("repeat"),
            "repeat_run": self._run_of(str(data.get("repeat", ""))),
            "score": data.get("score"),
            "passed": data.get("passed"),
            "threshold": threshold,
            "predictions": [None if math.isnan(p) else round(p, 4) for p in predictions],
            "sections": sections,
        }

    def _run_of(self, repeat: str) -> dict[str, str] | None:
        """The dataset's run whose drive log is ``repeat`` (so the page can open its frames)."""
        if not repeat:
            return None
        target = Path(repeat).resolve()
        for row in self.drives():
            if (self.root / row.path).resolve() == target:
                return {"course_id": row.course_id, "run_id": row.run_id}
        return None

    # -- the pairs built from the labels (`drivelog pairs build`) ------------------------------
    def _pairs_view(self) -> PairsView:
        assert self._pairs is not None  # made in __post_init__
        return self._pairs

    def section_pairs(
        self, course_id: str, run_id: str, section_text: str, shown_text: str
    ) -> dict[str, Any]:
        """A section's pairs: counts by kind and split, a few of each kind (this run's first),
        ``{"built": false, "hint": ...}`` before `pairs build` (and after a `drivelog label`,
        which removes the pairs of the sections it replaces)."""
        row = self._drive_row(course_id, run_id)
        view = self._pairs_view()
        if not view.built():
            return {
                "built": False,
                "hint": (
                    "no pairs built from these sections yet (`drivelog label` removes the old "
                    f"ones): run `drivelog pairs build {self.root}`"
                ),
            }
        sections = self.dataset().sections
        own = sections[(sections.course_id == course_id) & (sections.run_id == run_id)]
        if not section_text.isdigit() or int(section_text) >= len(own):
            raise ApiError(
                400,
                f"section {section_text!r}: run {run_id} of course {course_id} has sections "
                f"0..{len(own) - 1}",
            )
        if not shown_text.isdigit() or not 0 < int(shown_text) <= MAX_SHOWN:
            raise ApiError(400, f"shown {shown_text!r}: ask for 1..{MAX_SHOWN} pairs of a kind")
        return view.section(row.course_id, row.run_id, int(section_text), int(shown_text))

    def pair_image(self, name: str) -> Response:
        stem = name.removesuffix(".png")
        if not stem.isdigit() or stem == name:
            raise ApiError(400, f"pair {name!r}: ask for /api/pairs/ID.png with ID a pair id")
        view = self._pairs_view()
        if not view.built():
            raise ApiError(404, f"no pairs built yet: run `drivelog pairs build {self.root}`")
        pair = view.pair(int(stem))
        if pair is None:
            raise ApiError(404, f"no pair {stem} in {self.root / 'pairs'}")
        return Response(200, "image/png", view.pair_png(pair), (("Cache-Control", "max-age=60"),))

    def frame(
        self, course_id: str, run_id: str, name: str, camera_text: str, size: str = "full"
    ) -> Response:
        row = self._drive_row(course_id, run_id)
        if size not in {"full", "model"}:
            raise ApiError(400, f"size {size!r}: ask for size=full (JPEG) or size=model (PNG)")
        stem = name.removesuffix(".jpg")
        if not stem.isdigit():
            raise ApiError(400, f"frame {name!r}: ask for frames/N.jpg with N a frame index")
        index, n_frames = int(stem), row.n_frames
        if index >= n_frames:
            raise ApiError(
                404, f"course {course_id} run {run_id} has frames 0..{n_frames - 1}, not {index}"
            )
        cameras = row.cameras
        if not camera_text.isdigit() or int(camera_text) >= len(cameras):
            raise ApiError(
                400, f"camera {camera_text!r}: this run has cameras 0..{len(cameras) - 1}"
            )
        lock, reader = self._reader(course_id, run_id, row)
        with lock:
            frame = next(reader.iter_frames(index, index + 1))
        image = frame.images[int(camera_text)]
        if size == "model":
            return self._model_frame(image, reader)
        if not image.startswith(b"\xff\xd8"):  # a PNG drive log: serve it as JPEG all the same
            from drivelog.io.images import decode_bgr, encode_jpeg

            image = encode_jpeg(decode_bgr(image), 90)
        return Response(200, "image/jpeg", image, (("Cache-Control", "max-age=3600"),))

    def _model_size(self) -> tuple[int, int]:
        """(height, width) the frame shards hold, else the default model size (docs/spec.md §4)."""
        from drivelog.contracts.shards import DEFAULT_HEIGHT, DEFAULT_WIDTH, FRAMES_DIR

        manifest = self.root / FRAMES_DIR / "manifest.json"
        if manifest.is_file():
            try:
                data = json.loads(manifest.read_text())
                return int(data["height"]), int(data["width"])
            except (OSError, ValueError, KeyError, TypeError):
                pass
        return DEFAULT_HEIGHT, DEFAULT_WIDTH

    def _model_frame(self, image: bytes, reader: DriveLogReader) -> Response:
        """One camera image decoded to the model's size, as a lossless PNG."""
        import cv2

        from drivelog.io.images import ImageDecodeError, decode_model_size

        height, width = self._model_size()
        meta = reader.meta
        source = (meta.image_width, meta.image_height) if meta.image_width else None
        try:
            rgb = decode_model_size(image, height, width, source_size=source)
        except ImageDecodeError as err:
            raise ApiError(500, f"{reader.path}: an undecodable image ({err})") from err
        ok, data = cv2.imencode(".png", np.ascontiguousarray(rgb[:, :, ::-1]))
        if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
            raise ApiError(500, "cannot encode the frame as PNG")
        return Response(200, "image/png", bytes(data), (("Cache-Control", "max-age=3600"),))

    def _reader(
        self, course_id: str, run_id: str, row: DriveRow
    ) -> tuple[threading.Lock, DriveLogReader]:
        from drivelog.io.drive_log import DriveLogReader

        key = (course_id, run_id)
        with self._lock:
            if key not in self._readers:
                if len(self._readers) >= _OPEN_READERS:
                    oldest = next(iter(self._readers))
                    self._readers.pop(oldest)[1].close()
                # the path the dataset itself names for this run, never one from the request
                path = (self.root / row.path).resolve()
                self._readers[key] = (threading.Lock(), DriveLogReader(path))
            return self._readers[key]

    def _draft(self, body: bytes) -> Overrides:
        if len(body) > MAX_BODY_BYTES:
            raise ApiError(413, f"the request body is over {MAX_BODY_BYTES >> 20} MiB")
        overrides = parse_overrides(body, where="the overrides sent")
        self._check_fit(overrides)
        return overrides

    def _check_fit(self, overrides: Overrides) -> None:
        frames_of = {(r.course_id, r.run_id): (r.n_frames, r.status) for r in self.drives()}
        problems = []
        for run in overrides.runs:
            if run.key not in frames_of:
                problems.append(f"{run.name}: no such run in this dataset")
                continue
            n_frames, status = frames_of[run.key]
            if run.n_frames != n_frames:
                problems.append(f"{run.name}: n_frames is {run.n_frames}, the run has {n_frames}")
            if run.sections is not None and status == str(RunStatus.UNUSABLE):
                problems.append(f"{run.name}: the run could not be labelled; it has no sections")
        if problems:
            raise ApiError(422, "the overrides sent: " + "; ".join(problems) + "; nothing saved")

    def save_overrides(self, body: bytes) -> dict[str, Any]:
        """Validate a whole overrides document and write it atomically (else nothing changes)."""
        overrides = self._draft(body)
        write_overrides(self.root, overrides)
        return {
            "saved": OVERRIDES_PATH,
            "runs": len(overrides.runs),
            "bytes": len(overrides_bytes(overrides)),
            "overrides": overrides.to_dict(),
            "consistency": self.consistency(overrides),
            "next": f"run `drivelog label` into {self.root} again to apply the corrections",
        }

    def consistency(self, overrides: Overrides) -> dict[str, Any]:
        """Every course's runs' sequences with ``overrides`` in place, and its majority."""
        by_course: dict[str, list[DriveRow]] = {}
        for row in self.drives():
            by_course.setdefault(row.course_id, []).append(row)
        out: dict[str, Any] = {}
        for course_id, drives in by_course.items():
            sequences: dict[str, tuple[Direction, ...]] = {}
            runs: list[dict[str, Any]] = []
            for row in drives:
                run_id = row.run_id
                correction: RunOverride | None = overrides.get(course_id, run_id)
                excluded = bool(correction and correction.excluded) or (
                    row.status == RunStatus.EXCLUDED and correction is None
                )
                if correction is not None and correction.sections is not None:
                    sequence = tuple(s.direction for s in correction.sections)
                else:
                    sequence = tuple(Direction(d) for d in row.sequence)
                usable = row.status != RunStatus.UNUSABLE and not excluded
                if usable:
                    sequences[run_id] = sequence
                runs.append(
                    {
                        "run_id": run_id,
                        "sequence": [str(d) for d in sequence],
                        "excluded": excluded,
                        "usable": usable,
                    }
                )
            majority = majority_sequence(sequences)
            expected = majority.sequence if majority is not None and majority.strict else None
            for run in runs:
                run["agrees"] = bool(
                    run["usable"] and expected is not None and sequences[run["run_id"]] == expected
                )
            out[course_id] = {
                "expected": None if expected is None else [str(d) for d in expected],
                "expected_text": "no majority" if expected is None else format_sequence(expected),
                "majority_runs": 0 if majority is None else majority.runs,
                "usable_runs": len(sequences),
                "runs": runs,
            }
        return out
