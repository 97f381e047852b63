"""Simulate a fleet of runs: plan every course, render and record every run, in parallel.

Output layout::

    OUT/simulate.json                  the config, the courses' routes and every run written
    OUT/<course_id>/<run_id>.mcap      one canonical drive log per run (`DriveLogWriter`)
    OUT/<course_id>/<run_id>.preview.png   with ``preview=True``: frames around each junction

Drive logs carry raw PWM steering with its calibration, both cameras' intrinsics, the ground
truth sections and, in ``extra``, the `SimConfig`, the course's route and the run's drawn
variation. Same config => byte-identical files, whatever ``jobs`` is.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from drivelog.contracts.drive_log import CameraModel, DriveLogMeta, SyncStats
from drivelog.errors import SimulateError
from drivelog.progress import NULL_PROGRESS
from drivelog.simulate.config import PRESETS, SteeringStyle
from drivelog.simulate.drive import BASELINE_M, PWM, VEHICLE, nominal_tangent_m, plan_run
from drivelog.simulate.route import Course, plan_course
from drivelog.simulate.worlds import (
    WORLDS,
    build_world,
    corridor_mask,
    lookalike_corridors,
    world_layout,
)

if TYPE_CHECKING:
    from collections.abc import Callable

    from drivelog.progress import Progress
    from drivelog.simulate.config import SimConfig
    from drivelog.simulate.drive import RunPlan
    from drivelog.simulate.render import Renderer

MANIFEST: Final = "simulate.json"
SOURCE_FORMAT: Final = "drivelog-simulator"
NOISE_PAD: Final = 16
PROGRESS_EVERY: Final = 16  # frames between progress reports from a worker


@dataclass(frozen=True, slots=True)
class RunResult:
    course_id: str
    run_id: str
    path: Path
    frames: int
    dropped: int
    directions: tuple[str, ...]
    preview: Path | None
    laps: int = 0  # complete laps of a session (0: an open route)


@dataclass(frozen=True, slots=True)
class SimResult:
    """What `simulate_fleet` wrote."""

    out_dir: Path
    world: str
    courses: tuple[Course, ...]
    runs: tuple[RunResult, ...]
    manifest: Path

    @property
    def paths(self) -> list[Path]:
        return [r.path for r in self.runs]

    def paths_by_course(self) -> dict[str, list[Path]]:
        out: dict[str, list[Path]] = {}
        for run in self.runs:
            out.setdefault(run.course_id, []).append(run.path)
        return out

    @property
    def frames(self) -> int:
        return sum(r.frames for r in self.runs)


def camera_models(config: SimConfig) -> dict[str, CameraModel]:
    """Pinhole intrinsics of both eyes (or of the one camera of a mono preset): ~88 degrees
    across, scaled with the image size."""
    w, h = config.image_width, config.image_height
    fx = 350.0 * w / 672.0
    fy = 350.0 * h / 376.0
    left = CameraModel(width=w, height=h, fx=fx, fy=fy, cx=w / 2, cy=h / 2)
    if config.mono:
        return {config.cameras[0]: left}
    right = CameraModel(width=w, height=h, fx=fx, fy=fy, cx=w / 2, cy=h / 2, baseline_m=BASELINE_M)
    return {"left": left, "right": right}


def plan_courses(config: SimConfig) -> tuple[Course, ...]:
    """Every course's route (raises `SimulateError` when the world cannot hold one); with
    ``config.laps`` every course is a loop (`drivelog.simulate.loop.plan_loop`)."""
    tangent = nominal_tangent_m(config.variation)
    if config.laps:
        from drivelog.simulate.loop import plan_loop

        return tuple(plan_loop(config, k, tangent_m=tangent) for k in range(config.courses))
    return tuple(plan_course(config, k, tangent_m=tangent) for k in range(config.courses))


def run_path(out_dir: Path, course_id: str, run_id: str) -> Path:
    return out_dir / course_id / f"{run_id}.mcap"


def simulate_fleet(
    out_dir: Path,
    config: SimConfig,
    *,
    jobs: int = 1,
    preview: bool = False,
    progress: Progress = NULL_PROGRESS,
) -> SimResult:
    """Write ``config.courses`` x ``config.runs`` drive logs of ``config.world`` under ``out_dir``.

    ``jobs`` runs are simulated at once in worker processes (1 = in this process); each worker
    renders on one core. ``preview`` also writes a PNG strip of the frames around each junction
    of every run.
    """
    from drivelog.io.atomic import write_json_atomic

    if jobs < 1:
        raise SimulateError(f"jobs must be at least 1, got {jobs}")
    out_dir = Path(out_dir)
    courses = plan_courses(config)
    tasks = [(course, r) for course in courses for r in config.run_indexes()]
    plans = [plan_run(world_layout(config.world, c.building), c, r, config) for c, r in tasks]
    laps = {(p.course_id, p.run_id): p.session.laps for p in plans if p.session is not None}
    total = sum(p.n_frames for p in plans)
    results: list[RunResult] = []
    with progress.task(f"simulate {config.world}: {len(tasks)} runs", total=total) as bar:
        if jobs == 1 or len(tasks) == 1:
            for course, r in tasks:
                results.append(
                    simulate_run(out_dir, config, course, r, preview=preview, advance=bar.advance)
                )
        else:
            results = _run_pool(
                out_dir, config, tasks, jobs=jobs, preview=preview, advance=bar.advance
            )
    manifest = out_dir / MANIFEST
    write_json_atomic(
        manifest,
        {
            "format": "drivelog-simulation",
            "version": 1,
            "world": config.world,
            "world_description": WORLDS[config.world],
            "config": config.to_dict(),
            "courses": [c.to_dict() for c in courses],
            "runs": [
                {
                    "course_id": r.course_id,
                    "run_id": r.run_id,
                    "path": r.path.relative_to(out_dir).as_posix(),
                    "frames": r.frames,
                    "dropped": r.dropped,
                    "sections": list(r.directions),
                    **(
                        {"laps": [list(lap) for lap in laps[(r.course_id, r.run_id)]]}
                        if (r.course_id, r.run_id) in laps
                        else {}
                    ),
                }
                for r in results
            ],
        },
    )
    progress.log(
        f"simulated {len(results)} runs of {len(courses)} courses in world {config.world!r}: "
        f"{sum(r.frames for r in results)} frames"
    )
    return SimResult(
        out_dir=out_dir, world=config.world, courses=courses, runs=tuple(results), manifest=manifest
    )


# -- one run -------------------------------------------------------------------------------
class CameraEffects:
    """Sensor noise on the side-by-side stereo buffer, from two banks at random offsets."""

    def __init__(self, shape: tuple[int, int, int], noise_std: float, seed: int) -> None:
        rng = np.random.default_rng(seed)
        h, w, c = shape
        self._rng = rng
        self._banks: list[tuple[np.ndarray, np.ndarray]] = []
        if noise_std > 0:
            for _ in range(2):
                noise = rng.normal(0.0, noise_std, (h + NOISE_PAD, w + NOISE_PAD, c))
                pos = np.clip(np.round(noise), 0, 255).astype(np.uint8)
                neg = np.clip(np.round(-noise), 0, 255).astype(np.uint8)
                self._banks.append((pos, neg))
        self._shape = shape

    def apply(self, frame: np.ndarray) -> None:
        """Add the sensor noise (the exposure is applied by the renderer's shading)."""
        import cv2

        if not self._banks:
            return
        h, w = self._shape[:2]
        pos, neg = self._banks[int(self._rng.integers(len(self._banks)))]
        dy, dx = (int(v) for v in self._rng.integers(0, NOISE_PAD, 2))
        cv2.add(frame, pos[dy : dy + h, dx : dx + w], dst=frame)
        dy, dx = (int(v) for v in self._rng.integers(0, NOISE_PAD, 2))
        cv2.subtract(frame, neg[dy : dy + h, dx : dx + w], dst=frame)


def _moving_sprites(plan: RunPlan, renderer: Renderer, t_s: float) -> Any:
    from drivelog.simulate.scene import Sprites

    scene = renderer.scene
    if not (plan.distractors or plan.crossings) or not scene.distractor_textures:
        return None
    xy, sizes, textures = [], [], []
    for d in plan.distractors:
        k = d.texture % len(scene.distractor_textures)
        xy.append(d.position(t_s))
        sizes.append(scene.distractor_sizes_m[k])
        textures.append(scene.distractor_textures[k])
    for c in plan.crossings:
        where = c.position(t_s)
        if where is None:
            continue
        k = c.texture % len(scene.distractor_textures)
        xy.append(where)
        sizes.append(scene.distractor_sizes_m[k])
        textures.append(scene.distractor_textures[k])
    if not xy:
        return None
    return Sprites(np.array(xy), np.array(sizes), np.array(textures, dtype=np.int64))


def simulate_run(
    out_dir: Path,
    config: SimConfig,
    course: Course,
    run_index: int,
    *,
    preview: bool = False,
    advance: Callable[[float], None] | None = None,
) -> RunResult:
    """Render and record one run of ``course`` into its drive log."""
    from drivelog.io.atomic import atomic_path
    from drivelog.io.drive_log import CameraImage, DriveLogWriter
    from drivelog.io.images import encode_jpeg
    from drivelog.simulate.preview import compose_preview, preview_rows, write_preview
    from drivelog.simulate.render import Pose, Renderer

    world = build_world(config.world, course.building, config.lookalike)
    perturb = config.perturbed(run_index)
    plan = plan_run(world.layout, course, run_index, config, distractor_count=perturb.distractors)
    models = camera_models(config)
    cameras = config.cameras
    renderer = Renderer(world.scene, models[cameras[0]], baseline_m=BASELINE_M, eyes=len(cameras))
    effects = CameraEffects(
        renderer.frame.shape,
        plan.noise_std,
        seed=int(
            np.random.default_rng([config.seed, 303, course.index, run_index]).integers(2**63)
        ),
    )
    path = run_path(out_dir, course.course_id, plan.run_id)
    w = config.image_width
    laps = plan.session.laps if plan.session is not None else ()
    rows = preview_rows(plan.ground_truth, laps) if preview else []
    wanted = {i for _, frames in rows for i in frames}
    kept: dict[int, np.ndarray] = {}
    t0 = int(plan.time_ns[0])
    pending = 0
    with (
        atomic_path(path) as tmp,
        DriveLogWriter(
            tmp, cameras=cameras, camera_models=models, steering_calibration=PWM
        ) as writer,
    ):
        for k in range(plan.n_frames):
            t_ns = int(plan.time_ns[k])
            pose = Pose(
                float(plan.x_m[k]),
                float(plan.y_m[k]),
                float(plan.yaw_rad[k]),
                float(plan.pitch_px[k]),
            )
            gains = plan.gains[k]
            frame = renderer.render(
                pose,
                _moving_sprites(plan, renderer, (t_ns - t0) / 1e9),
                gains_bgr=(float(gains[0]), float(gains[1]), float(gains[2])),
            )
            effects.apply(frame)
            left = encode_jpeg(frame[:, :w], config.jpeg_quality)
            images = [CameraImage(t_ns, left)]
            if not config.mono:
                images.append(CameraImage(t_ns, encode_jpeg(frame[:, w:], config.jpeg_quality)))
            writer.add_frame(
                images,
                log_time_ns=t_ns,
                steering_raw=float(plan.steering_raw[k]),
                steering_norm=float(plan.steering_norm[k]),
                throttle=round(float(plan.throttle[k]), 4),
                control_time_ns=t_ns,
            )
            if k in wanted:
                import cv2

                kept[k] = cv2.resize(
                    frame[:, :w], (w // 2, config.image_height // 2), interpolation=cv2.INTER_AREA
                )
            pending += 1
            if advance is not None and pending >= PROGRESS_EVERY:
                advance(pending)
                pending = 0
        writer.finish(_meta(config, course, plan))
    if advance is not None and pending:
        advance(pending)
    preview_path = None
    if preview:
        preview_path = path.with_suffix(".preview.png")
        title = f"{course.course_id}/{plan.run_id} ({config.world}): {' '.join(course.directions)}"
        write_preview(preview_path, compose_preview(rows, kept, title=title))
    return RunResult(
        course_id=course.course_id,
        run_id=plan.run_id,
        path=path,
        frames=plan.n_frames,
        dropped=plan.dropped,
        directions=tuple(s.direction for s in plan.ground_truth),
        preview=preview_path,
        laps=len(laps),
    )


def _meta(config: SimConfig, course: Course, plan: RunPlan) -> DriveLogMeta:
    n = plan.n_frames
    perturb = config.perturbed(plan.run_index)
    cameras = config.cameras
    return DriveLogMeta(
        course_id=course.course_id,
        run_id=plan.run_id,
        fps=config.fps,
        cameras=cameras,
        steering_calibration=PWM,
        source_file=f"simulate://{config.world}/{course.course_id}/{plan.run_id}",
        source_format=SOURCE_FORMAT,
        vehicle=VEHICLE if config.preset == "stereo" else PRESETS[config.preset].vehicle,
        environment=config.world,
        image_width=config.image_width,
        image_height=config.image_height,
        sync=SyncStats(
            images_in=dict.fromkeys(cameras, n),
            frames_out=n,
            control_samples=n,
            dropped_frames=plan.dropped,
            gaps=plan.dropped,
            tolerance_ns=round(0.5e9 / config.fps),
        ),
        camera_models=camera_models(config),
        ground_truth=plan.ground_truth,
        extra={
            "simulator": config.to_dict(),
            "world": config.world,
            "world_description": WORLDS[config.world],
            "course": course.to_dict(),
            "run_index": plan.run_index,
            "run_variation": plan.variation,
            "perturbations_in_force": {
                "lighting": str(perturb.lighting),
                "yaw_offset_deg": perturb.yaw_offset_deg,
                "speed_scale": perturb.speed_scale,
                "distractors": perturb.distractors,
            },
            "sensor_noise_std": plan.noise_std,
            **_truth_extra(config, course, plan),
        },
    )


def _ranges(mask: np.ndarray) -> list[list[int]]:
    """[start, stop) of every maximal run of True."""
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(np.int8), [0]))))
    return [[int(a), int(b)] for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _truth_extra(config: SimConfig, course: Course, plan: RunPlan) -> dict[str, Any]:
    """The ground truth of the later conditions (sessions, people, steering styles); empty
    when they are off, so today's drive logs keep their metadata byte for byte. The keys and
    their meaning are documented in `drivelog.simulate.config`."""
    out: dict[str, Any] = {}
    session = plan.session
    if session is not None:
        out["ground_truth_laps"] = [list(lap) for lap in session.laps]
        out["ground_truth_lap_speed_factors"] = list(session.speed_factors)
        out["ground_truth_lap_sections"] = [
            [list(s) for s in lap] for lap in session.lap_sections(plan.ground_truth)
        ]
        out["session"] = {
            "laps": len(session.laps),
            "lap_start_m": list(session.lap_start_m),
            "lap_start_heading_deg": session.lap_start_heading * 90,
            "lap_directions": list(session.lap_directions),
            "lead_in_frames": session.lead_in_frames,
            "lead_out_frames": session.lead_out_frames,
            "lap_start_along_m": list(session.lap_start_along_m),
            "lap_start_lateral_m": list(session.lap_start_lateral_m),
        }
        out["ground_truth_lap_position"] = [round(float(v), 5) for v in session.lap_position]
    if config.people:
        out["ground_truth_people"] = [list(f) for f in plan.people_frames]
    if config.lookalike:
        alike = lookalike_corridors(config.world, course.building, config.lookalike)
        inside = corridor_mask(
            world_layout(config.world, course.building), alike, plan.x_m, plan.y_m
        )
        out["ground_truth_lookalike"] = _ranges(inside)
    if config.steering_style != SteeringStyle.ANALOG:
        out["steering_style"] = {
            "style": str(config.steering_style),
            "peak": round(plan.steering_peak, 6),
        }
    return out


# -- the pool ------------------------------------------------------------------------------
_QUEUE: Any = None


def _init_worker(queue: Any) -> None:
    """A worker process (drivelog's own): its progress queue and one OpenCV thread (the
    processes are the parallelism)."""
    import cv2

    global _QUEUE  # noqa: PLW0603 - one queue per worker process, set once
    _QUEUE = queue
    cv2.setNumThreads(1)


def _report(n: float) -> None:
    if _QUEUE is not None:
        _QUEUE.put(n)


def _worker(
    out_dir: Path, config: SimConfig, course: Course, run_index: int, preview: bool
) -> RunResult:
    return simulate_run(out_dir, config, course, run_index, preview=preview, advance=_report)


def _run_pool(
    out_dir: Path,
    config: SimConfig,
    tasks: list[tuple[Course, int]],
    *,
    jobs: int,
    preview: bool,
    advance: Callable[[float], None],
) -> list[RunResult]:
    import queue as queue_module
    from concurrent.futures.process import BrokenProcessPool

    from drivelog.process_pool import pool_context, run_pool

    context = pool_context("spawn")
    queue = context.Queue()
    try:
        return run_pool(
            _worker,
            [(out_dir, config, course, r, preview) for course, r in tasks],
            jobs=jobs,
            context=context,
            initializer=_init_worker,
            initargs=(queue,),
            poll_s=0.2,
            on_poll=lambda: _drain(queue, advance, queue_module),
        )
    except BrokenProcessPool as err:
        raise SimulateError(
            "a simulator worker process died; run with -j 1 to see why (from "
            "a Python script, simulate_fleet(jobs > 1) needs the script's code "
            "under `if __name__ == '__main__':`)"
        ) from err


def _drain(queue: Any, advance: Callable[[float], None], queue_module: Any) -> None:
    while True:
        try:
            n = queue.get_nowait()
        except queue_module.Empty:
            return
        advance(n)
