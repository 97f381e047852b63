"""One run of a course: where the vehicle is at every frame, what it steers, what the camera does.

`plan_run` is pure (no rendering): from the course, the run index and the config it draws the
run's variation, builds the path (`drivelog.simulate.path`), drives it with a speed profile,
samples it at the frame rate, drops the odd frame, and returns a `RunPlan`: per-frame poses,
the noiseless steering, the recorded steering in raw PWM units, the ground-truth sections, the
camera's exposure and the distractors.

Ground truth is the geometry, not the labeller: a frame is in a turn when its path position lies
where the turn's curvature exceeds the labeller's threshold (25 % of full lock); everything else
is straight. Straights never exceed 82 % of full lock and turns hold 93-100 %, so docs/spec.md §2's
rule finds the same sections in the noiseless steering; the recorded steering's jitter is kept from
flipping any frame across the thresholds, so it finds them there too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Final

import numpy as np

from drivelog.contracts.drive_log import GroundTruthSection, SteeringCalibration
from drivelog.errors import SimulateError
from drivelog.simulate.config import Lighting, SteeringStyle
from drivelog.simulate.layout import heading_vector, right_vector
from drivelog.simulate.path import (
    DS_M,
    EDGE_MARGIN_M,
    Bump,
    correction_amplitude,
    integrate,
    shift_amplitude,
    straight_profile,
    turn_profile,
)
from drivelog.simulate.route import LEFT, STRAIGHT
from drivelog.simulate.steering import pulse_train, weak_trace

if TYPE_CHECKING:
    from drivelog.simulate.config import Perturbations, SimConfig, Variation
    from drivelog.simulate.layout import Layout
    from drivelog.simulate.loop import Session
    from drivelog.simulate.route import Course

MIN_TURN_RADIUS_M: Final = 0.6  # the vehicle's radius at full lock
KAPPA_MAX: Final = 1.0 / MIN_TURN_RADIUS_M
TURN_THRESHOLD: Final = 25.0  # docs/spec.md §2, normalised steering
PEAK_THRESHOLD: Final = 90.0
CAMERA_AHEAD_M: Final = 0.15  # the camera sits this far ahead of the rear axle
PWM: Final = SteeringCalibration(raw_left=1000.0, raw_center=1512.0, raw_right=2000.0)
VEHICLE: Final = "simulated 1:10 RC car, ZED-like stereo camera (12 cm baseline)"
BASELINE_M: Final = 0.12
START_TIME_NS: Final = 1_700_000_000_000_000_000
END_STEER_FRACTION: Final = 0.45  # a run that ends in its turn stops when it unwinds to this
GENTLE_PEAK: Final = (0.45, 0.7)  # a sweep's steering, fraction of full lock (drawn per corner)
SHIFT_STEER: Final = 0.3  # a lateral shift on a straight steers at most this much of full lock


def nominal_tangent_m(variation: Variation) -> float:
    """The tangent length of a turn with mid-range parameters (what the route planner uses)."""
    peak = sum(variation.turn_peak) / 200.0
    ramp = sum(variation.turn_ramp_m) / 2.0
    return turn_profile(
        kappa_max=KAPPA_MAX, peak=peak, ramp_in_m=ramp, ramp_out_m=ramp
    ).tangent_in_m


@dataclass(frozen=True, slots=True)
class RunPlan:
    """Everything about one run except its images. Arrays have one entry per written frame."""

    course_id: str
    run_id: str
    run_index: int
    time_ns: np.ndarray  # int64 frame times
    x_m: np.ndarray  # stereo rig midpoint
    y_m: np.ndarray
    yaw_rad: np.ndarray  # camera heading (includes the mount's yaw offset)
    pitch_px: np.ndarray  # horizon bounce, rows at the configured image height
    steering_clean: np.ndarray  # noiseless, normalised -100..100 (+ = right)
    steering_raw: np.ndarray  # as recorded: PWM microseconds
    steering_norm: np.ndarray  # PWM.normalise(steering_raw)
    throttle: np.ndarray
    speed_mps: np.ndarray
    ground_truth: tuple[GroundTruthSection, ...]
    gains: np.ndarray  # (n, 3) per-channel exposure gain per frame (BGR)
    noise_std: float  # sensor noise, 8-bit levels
    dropped: int  # frames dropped (time gaps)
    distractors: tuple[Distractor, ...]
    variation: dict[str, float]  # the run's drawn variation, for the metadata
    session: SessionTruth | None = None  # a session of laps (``config.laps``)
    crossings: tuple[Crossing, ...] = ()  # people walking across once (``config.people``)
    people_frames: tuple[tuple[int, int], ...] = ()  # [start, stop) frames of each crossing
    steering_peak: float = 1.0  # the weak style's peak, fraction of full lock

    @property
    def n_frames(self) -> int:
        return int(self.time_ns.shape[0])


@dataclass(frozen=True, slots=True)
class SessionTruth:
    """Where the laps of a session are (frame indexes of the written drive log)."""

    laps: tuple[tuple[int, int], ...]  # [start, stop) of every complete lap
    speed_factors: tuple[float, ...]  # per complete lap, x the run's pace
    lap_start_m: tuple[float, float]
    lap_start_heading: int
    lap_directions: tuple[str, ...]
    lap_start_along_m: tuple[float, ...]  # camera past the lap start line at each lap's start
    lap_start_lateral_m: tuple[float, ...]  # where it crossed the line (+ = right)
    lead_in_frames: int
    lead_out_frames: int
    lap_position: np.ndarray  # per frame: laps done + fraction of the loop's centre line

    def lap_sections(
        self, ground_truth: tuple[GroundTruthSection, ...]
    ) -> list[list[tuple[str, int, int]]]:
        """Per complete lap: ``ground_truth`` cut at the lap's ends."""
        out = []
        for start, stop in self.laps:
            out.append(
                [
                    (s.direction, max(s.start, start), min(s.stop, stop))
                    for s in ground_truth
                    if s.stop > start and s.start < stop
                ]
            )
        return out


@dataclass(frozen=True, slots=True)
class Crossing:
    """A person walking once from ``a_m`` to ``b_m`` between ``start_s`` and ``stop_s``."""

    texture: int  # index into the scene's distractor textures (people come first)
    a_m: tuple[float, float]
    b_m: tuple[float, float]
    start_s: float  # seconds after the run's first frame
    stop_s: float

    def position(self, t_s: float) -> tuple[float, float] | None:
        """Where the person is at ``t_s``, or None when not crossing."""
        if not self.start_s <= t_s <= self.stop_s:
            return None
        u = (t_s - self.start_s) / (self.stop_s - self.start_s)
        return (
            self.a_m[0] + (self.b_m[0] - self.a_m[0]) * u,
            self.a_m[1] + (self.b_m[1] - self.a_m[1]) * u,
        )


@dataclass(frozen=True, slots=True)
class Distractor:
    """A moving object: a back-and-forth walk between two points."""

    texture: int  # index into the scene's distractor textures
    a_m: tuple[float, float]
    b_m: tuple[float, float]
    period_s: float
    phase: float

    def position(self, t_s: float) -> tuple[float, float]:
        u = (t_s / self.period_s + self.phase) % 1.0
        tri = 2 * u if u < 0.5 else 2 - 2 * u
        return (
            self.a_m[0] + (self.b_m[0] - self.a_m[0]) * tri,
            self.a_m[1] + (self.b_m[1] - self.a_m[1]) * tri,
        )


def _smooth_noise(rng: np.random.Generator, n: int, correlation: float) -> np.ndarray:
    """Zero-mean, unit-ish noise correlated over ``correlation`` samples (Gaussian-filtered)."""
    if n == 0:
        return np.zeros(0)
    pad = int(3 * correlation) + 1
    white = rng.standard_normal(n + 2 * pad)
    kernel = np.exp(-0.5 * (np.arange(-pad, pad + 1) / max(correlation, 1e-6)) ** 2)
    kernel /= np.sqrt((kernel**2).sum())
    return np.convolve(white, kernel, mode="same")[pad : pad + n]


@dataclass(frozen=True, slots=True)
class _Pieces:
    kappa: np.ndarray  # per sample
    is_turn: np.ndarray  # bool per sample: inside a turn piece
    x0: float
    y0: float
    heading0: float


def _gentle_corners(config: SimConfig, course: Course) -> dict[tuple[int, int], float]:
    """The corners of ``course`` taken as wide sweeps (``config.gentle_turns`` of its turns):
    (junction, heading in) -> the sweep's peak steering, a fraction of full lock. A property
    of the course: every run and every lap sweeps the same corners alike."""
    if config.gentle_turns <= 0:
        return {}
    out = {}
    for move in course.turns:
        rng = np.random.default_rng(
            [config.seed, 171, course.index, move.junction, move.heading_in]
        )
        if rng.random() < config.gentle_turns:
            out[(move.junction, move.heading_in)] = float(rng.uniform(*GENTLE_PEAK))
    return out


def _build_path(
    layout: Layout,
    course: Course,
    variation: Variation,
    rng: np.random.Generator,
    *,
    gentle: dict[tuple[int, int], float] | None = None,
) -> tuple[_Pieces, dict[str, float]]:
    """Concatenate straights and turns along the course with this run's variation; the
    corners in ``gentle`` are swept at their peak (varied from run to run by as much, in
    proportion, as a sharp turn's)."""
    turns = course.turns
    # lateral offsets (+ = right of the heading): the start, and where each straight aims
    n_straights = len(turns) + 1
    limit = 0.3  # metres: the driver keeps clear of the walls and what stands by them
    offsets = np.clip(rng.normal(0.0, variation.lateral_offset_m, 2 * n_straights), -limit, limit)
    heading = course.start_heading
    fx, fy = heading_vector(heading)
    rx, ry = right_vector(heading)
    x0 = course.start_m[0] + offsets[0] * rx
    y0 = course.start_m[1] + offsets[0] * ry
    heading0 = heading * math.pi / 2
    pos = np.array([x0, y0])
    theta = heading0
    kappas: list[np.ndarray] = []
    turn_flags: list[np.ndarray] = []
    drawn = {"turn_peaks": 0.0, "corrections": 0.0}
    tangent = nominal_tangent_m(variation)
    previous: tuple[float, float] | None = None  # the last turn's junction centre
    for k in range(n_straights):
        h = heading
        fx, fy = heading_vector(h)
        rx, ry = right_vector(h)
        # where the car is across the corridor now, and where it aims to be at the next turn
        if previous is None:
            o_in = float(offsets[0])
        else:
            o_in = float((pos[0] - previous[0]) * rx + (pos[1] - previous[1]) * ry)
        o_out = float(offsets[2 * k + 1])
        if k < len(turns):
            move = turns[k]
            j = layout.junctions[move.junction]
            peak = float(rng.uniform(*variation.turn_peak)) / 100.0
            ramp_in = float(rng.uniform(*variation.turn_ramp_m))
            ramp_out = float(rng.uniform(*variation.turn_ramp_m))
            sweep = None if gentle is None else gentle.get((move.junction, move.heading_in))
            if sweep is not None:
                peak = sweep * peak / (sum(variation.turn_peak) / 200.0)
            turn = turn_profile(
                kappa_max=KAPPA_MAX, peak=peak, ramp_in_m=ramp_in, ramp_out_m=ramp_out
            )
            drawn["turn_peaks"] += peak * 100.0
            # a driver starts turning at about the same point before the corner every time;
            # where the car ends up across the next corridor follows from the turn
            onset = tangent + float(rng.normal(0.0, variation.turn_onset_m))
            if sweep is not None:  # a sweep starts earlier: its own tangent
                onset += turn.tangent_in_m - tangent
            target = np.array([j.x_m + o_out * rx - onset * fx, j.y_m + o_out * ry - onset * fy])
            forward = float((target - pos) @ np.array([fx, fy]))
            previous = (j.x_m, j.y_m)
        elif course.moves:
            turn = None
            forward = course.end_distance_m - _along(pos, course, layout)
        else:  # a one-section course
            turn = None
            forward = _single_straight_length(course, layout)
        forward = max(forward, 2 * EDGE_MARGIN_M + DS_M)
        bumps = _straight_bumps(
            forward, o_in=o_in, o_out=o_out, variation=variation, rng=rng, drawn=drawn
        )
        kappa, _theta = straight_profile(forward_m=forward, bumps=bumps, kappa_max=KAPPA_MAX)
        kappas.append(kappa)
        turn_flags.append(np.zeros(kappa.shape[0], dtype=bool))
        # advance pos/theta over the straight
        heading_s, xs, ys = integrate(kappa, theta)
        theta = float(heading_s[-1] + kappa[-1] * DS_M)
        last_mid = (heading_s[-1] + theta) / 2
        pos = pos + np.array(
            [xs[-1] + math.cos(last_mid) * DS_M, ys[-1] + math.sin(last_mid) * DS_M]
        )
        if turn is None:
            break
        sign = 1.0 if turns[k].turn == LEFT else -1.0
        kappa_t = sign * turn.kappa
        last_turn = k == len(turns) - 1
        if last_turn and course.ends_in_turn:
            # stop while the steering unwinds, still beyond the threshold
            peak_at = int(np.argmax(np.abs(kappa_t)))
            after = np.flatnonzero(np.abs(kappa_t[peak_at:]) < END_STEER_FRACTION * KAPPA_MAX)
            stop = peak_at + (int(after[0]) if after.size else kappa_t.shape[0] - peak_at)
            kappa_t = kappa_t[:stop]
        kappas.append(kappa_t)
        turn_flags.append(np.ones(kappa_t.shape[0], dtype=bool))
        heading_s, xs, ys = integrate(kappa_t, theta)
        theta = float(heading_s[-1] + kappa_t[-1] * DS_M)
        last_mid = (heading_s[-1] + theta) / 2
        pos = pos + np.array(
            [xs[-1] + math.cos(last_mid) * DS_M, ys[-1] + math.sin(last_mid) * DS_M]
        )
        heading = turns[k].heading_out
        if last_turn and course.ends_in_turn:
            break
    pieces = _Pieces(
        kappa=np.concatenate(kappas),
        is_turn=np.concatenate(turn_flags),
        x0=float(x0),
        y0=float(y0),
        heading0=heading0,
    )
    drawn["turn_peaks"] /= max(len(turns), 1)
    drawn["lateral_offset_std_m"] = float(np.std(offsets))
    return pieces, drawn


def _along(pos: np.ndarray, course: Course, layout: Layout) -> float:
    """How far ``pos`` is past the last junction's centre along the route's final heading."""
    last = course.moves[-1]
    j = layout.junctions[last.junction]
    fx, fy = heading_vector(last.heading_out)
    return float((pos[0] - j.x_m) * fx + (pos[1] - j.y_m) * fy)


def _single_straight_length(course: Course, layout: Layout) -> float:
    """For a one-section course: the straight's length (start to its stop before a junction)."""
    fx, fy = heading_vector(course.start_heading)
    best = math.inf
    for j in layout.junctions:
        along = (j.x_m - course.start_m[0]) * fx + (j.y_m - course.start_m[1]) * fy
        across = abs((j.x_m - course.start_m[0]) * fy - (j.y_m - course.start_m[1]) * fx)
        if along > 0 and across < 1e-6:
            best = min(best, along)
    return best + course.end_distance_m


def _straight_bumps(
    forward: float,
    *,
    o_in: float,
    o_out: float,
    variation: Variation,
    rng: np.random.Generator,
    drawn: dict[str, float],
) -> list[Bump]:
    bumps: list[Bump] = []
    usable = forward - 2 * EDGE_MARGIN_M
    if usable <= 0.2:
        return bumps
    # the lateral shift from the entry offset to the exit offset (left = +), long enough that
    # it steers at most SHIFT_STEER of full lock (a short straight shifts less)
    shift = -(o_out - o_in)
    needed = math.sqrt(2 * math.pi * abs(shift) / (SHIFT_STEER * KAPPA_MAX))
    length = min(usable, max(needed, 1.0, usable * float(rng.uniform(0.5, 0.9))))
    shift = float(
        np.clip(
            shift, *(np.array([-1.0, 1.0]) * SHIFT_STEER * KAPPA_MAX * length**2 / (2 * math.pi))
        )
    )
    start = EDGE_MARGIN_M + float(rng.uniform(0.0, usable - length))
    bumps.append(Bump("shift", start, length, shift_amplitude(shift, length)))
    # slow heading wobble, bump after bump
    if variation.wobble_deg > 0:
        s = EDGE_MARGIN_M
        while True:
            length = variation.wobble_period_m * float(rng.uniform(0.6, 1.4))
            if s + length > forward - EDGE_MARGIN_M:
                break
            amplitude = math.radians(variation.wobble_deg) * float(rng.uniform(0.4, 1.0))
            bumps.append(Bump("wobble", s, length, amplitude * float(rng.choice([-1.0, 1.0]))))
            s += length
    # quick corrections
    count = int(rng.poisson(variation.corrections_per_m * forward))
    for _ in range(count):
        length = float(rng.uniform(0.6, 1.1))
        if usable < length:
            break
        start = EDGE_MARGIN_M + float(rng.uniform(0.0, usable - length))
        peak = float(rng.uniform(*variation.correction_peak)) / 100.0
        amplitude = correction_amplitude(peak, length, KAPPA_MAX)
        bumps.append(Bump("correction", start, length, amplitude * float(rng.choice([-1.0, 1.0]))))
        drawn["corrections"] += 1
    return bumps


def plan_run(
    layout: Layout,
    course: Course,
    run_index: int,
    config: SimConfig,
    *,
    distractor_count: int = 0,
) -> RunPlan:
    """The run ``r<run_index>`` of ``course``: a pure function of its arguments."""
    perturb = config.perturbed(run_index)
    variation = config.variation
    rng = np.random.default_rng([config.seed, 202, course.index, run_index])
    session = None
    path_course = course
    if course.closed:  # a loop: this run is a session of config.laps laps around it
        from drivelog.simulate.loop import session_course

        session = session_course(layout, course, config, run_index)
        path_course = session.course
    pieces, drawn = _build_path(
        layout,
        path_course,
        variation,
        np.random.default_rng(rng.integers(2**63)),
        gentle=_gentle_corners(config, course),
    )
    n = pieces.kappa.shape[0]
    heading, xs, ys = integrate(pieces.kappa, pieces.heading0)
    xs = xs + pieces.x0
    ys = ys + pieces.y0
    # speed along the path: the run's pace, slow variation, slower in turns
    srng = np.random.default_rng(rng.integers(2**63))
    pace = config.speed_mps * perturb.speed_scale
    pace *= 1.0 + float(srng.uniform(-variation.speed_spread, variation.speed_spread))
    wobble = _smooth_noise(srng, n, correlation=1.5 / DS_M)
    wobble = np.clip(
        wobble * variation.speed_wobble / 2.0, -variation.speed_wobble, variation.speed_wobble
    )
    turn_window = np.convolve(
        pieces.is_turn.astype(np.float64), np.hanning(int(1.2 / DS_M)) / (0.6 / DS_M), mode="same"
    )
    turn_factor = 1.0 - (1.0 - variation.turn_speed_factor) * np.clip(turn_window, 0.0, 1.0)
    speed = pace * (1.0 + wobble) * turn_factor
    lap_factors = np.ones(0)
    if session is not None:
        crossed = _line_crossings(xs, ys, heading, session.lap_start_m, session.lap_start_heading)[
            0
        ]
        if crossed.shape[0] != session.laps + 1:
            raise SimulateError(
                f"internal: course {course.course_id} run {run_index} passes its lap start "
                f"{crossed.shape[0]} times, not {session.laps + 1}"
            )
        lrng = np.random.default_rng([config.seed, 131, course.index, run_index])
        lap_factors = lrng.uniform(1.0, 1.0 + config.lap_speed_spread, session.laps + 2)
        speed = speed * _lap_speed(lap_factors, crossed, n)
    t_of_s = np.concatenate(([0.0], np.cumsum(DS_M / speed)))[:-1]
    s_samples = np.arange(n) * DS_M
    duration = float(t_of_s[-1])
    fps = config.fps
    n_frames = int(duration * fps) + 1
    frame_t = np.arange(n_frames) / fps
    frame_s = np.interp(frame_t, t_of_s, s_samples)
    idx = np.minimum((frame_s / DS_M).astype(np.int64), n - 1)
    frac = frame_s / DS_M - idx
    nxt = np.minimum(idx + 1, n - 1)
    x = xs[idx] + (xs[nxt] - xs[idx]) * frac
    y = ys[idx] + (ys[nxt] - ys[idx]) * frac
    theta = heading[idx] + (heading[nxt] - heading[idx]) * frac
    kappa = pieces.kappa[idx] + (pieces.kappa[nxt] - pieces.kappa[idx]) * frac
    in_turn_piece = pieces.is_turn[idx]
    speed_f = np.interp(frame_t, t_of_s, speed)
    # drop the odd frame (never the first or last two, never two in a row)
    drng = np.random.default_rng(rng.integers(2**63))
    keep = np.ones(n_frames, dtype=bool)
    if variation.drop_rate > 0 and n_frames > 6:
        candidates = drng.random(n_frames) < variation.drop_rate
        candidates[:2] = candidates[-2:] = False
        for i in np.flatnonzero(candidates):
            if keep[i - 1]:
                keep[i] = False
    steering_clean = -100.0 * kappa / KAPPA_MAX  # + = right; left turns curve counter-clockwise
    # ground truth from the geometry: a frame is in a turn when its path position lies in a turn
    # piece and the turn's curvature there is beyond the labeller's threshold
    clean = steering_clean[keep]
    turn_mask = in_turn_piece[keep] & (np.abs(clean) > TURN_THRESHOLD)
    ground_truth = _sections(clean, turn_mask)
    # camera: mount yaw, vibration, pitch bounce
    crng = np.random.default_rng(rng.integers(2**63))
    fx_h, fy_h = np.cos(theta), np.sin(theta)
    cam_x = x + CAMERA_AHEAD_M * fx_h
    cam_y = y + CAMERA_AHEAD_M * fy_h
    vibration = _smooth_noise(crng, n_frames, correlation=2.0) * math.radians(0.15)
    yaw = theta + math.radians(perturb.yaw_offset_deg) + vibration
    bounce_scale = config.image_height / 376.0
    pitch = (
        _smooth_noise(crng, n_frames, correlation=3.0)
        * variation.camera_bounce_px
        * bounce_scale
        / 1.5
    )
    # recorded steering: jitter that never moves a frame across a threshold, in PWM microseconds
    nrng = np.random.default_rng(rng.integers(2**63))
    jitter = nrng.normal(0.0, variation.steering_noise, n_frames) + _smooth_noise(
        nrng, n_frames, correlation=6.0
    ) * (variation.steering_noise / 2)
    peak = 1.0
    if config.steering_style == SteeringStyle.ANALOG:
        recorded = np.clip(steering_clean + jitter, -100.0, 100.0)[keep]
        raw = _to_raw(recorded)
        norm = PWM.normalise(raw)
        raw, norm = _keep_labels(raw, norm, clean)
    elif config.steering_style == SteeringStyle.WEAK:
        peak = float(
            np.random.default_rng([config.seed, 141, course.index]).uniform(*config.weak_peak)
        )
        raw = _weak_raw(weak_trace(steering_clean + jitter, peak)[keep], peak)
        norm = PWM.normalise(raw)
    else:
        taps = pulse_train(
            clean,
            turn_mask,
            np.random.default_rng([config.seed, 151, course.index, run_index]),
        )
        raw = _to_raw(taps)
        norm = PWM.normalise(raw)
    throttle = np.clip(0.12 + speed_f[keep] / 4.0 + nrng.normal(0, 0.01, keep.sum()), 0.0, 1.0)
    gains, noise_std = _exposure(
        n_frames, variation, perturb, np.random.default_rng(rng.integers(2**63))
    )
    time_ns = START_TIME_NS + course.index * 3_600_000_000_000 + run_index * 600_000_000_000
    frame_ns = (time_ns + np.round(frame_t * 1e9)).astype(np.int64)
    distractors = _distractors(
        xs,
        ys,
        heading,
        count=distractor_count,
        perturb=perturb,
        rng=np.random.default_rng(rng.integers(2**63)),
    )
    kept_t = frame_t[keep]
    truth = None
    if session is not None:
        truth = _session_truth(
            session,
            layout,
            course,
            lap_factors,
            x=cam_x[keep],
            y=cam_y[keep],
            heading=theta[keep],
        )
    crossings, people_frames = _people(
        xs,
        ys,
        heading,
        t_of_s=t_of_s,
        frame_t=kept_t,
        count=config.people,
        rng=np.random.default_rng([config.seed, 161, course.index, run_index]),
    )
    drawn.update(
        {
            "pace_mps": pace,
            "duration_s": duration,
            "exposure_gain": float(np.exp(np.log(gains[:, 1]).mean())),
        }
    )
    return RunPlan(
        course_id=course.course_id,
        run_id=f"r{run_index}",
        run_index=run_index,
        time_ns=frame_ns[keep],
        x_m=cam_x[keep],
        y_m=cam_y[keep],
        yaw_rad=yaw[keep],
        pitch_px=pitch[keep],
        steering_clean=clean,
        steering_raw=raw,
        steering_norm=norm,
        throttle=throttle,
        speed_mps=speed_f[keep],
        ground_truth=ground_truth,
        gains=gains[keep],
        noise_std=noise_std,
        dropped=int((~keep).sum()),
        distractors=distractors,
        variation={k: round(float(v), 6) for k, v in drawn.items()},
        session=truth,
        crossings=crossings,
        people_frames=people_frames,
        steering_peak=peak,
    )


LAP_LINE_HALF_M: Final = 1.2  # the lap start line reaches this far either side of its place
LAP_SPEED_RAMP_M: Final = 2.0  # a lap's speed changes over this much path around its start
PEOPLE_TEXTURES: Final = 4  # the first distractor textures of every world are people


def _line_crossings(
    x: np.ndarray,
    y: np.ndarray,
    heading: np.ndarray,
    place: tuple[float, float],
    place_heading: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(indexes i where the track passes the line across ``place`` between samples i-1 and i,
    along-track distance past the line per sample, lateral offset per sample (+ = right))."""
    fx, fy = heading_vector(place_heading)
    rx, ry = right_vector(place_heading)
    along = (x - place[0]) * fx + (y - place[1]) * fy
    lateral = (x - place[0]) * rx + (y - place[1]) * ry
    h = place_heading * math.pi / 2
    aligned = np.cos(heading - h) > 0.5
    hit = (along[:-1] < 0) & (along[1:] >= 0) & (np.abs(lateral[1:]) < LAP_LINE_HALF_M)
    return np.flatnonzero(hit & aligned[1:]) + 1, along, lateral


def _lap_speed(factors: np.ndarray, crossed: np.ndarray, n: int) -> np.ndarray:
    """Per path sample: the speed factor of the lap it lies in, ramped around each lap start."""
    lap_of = np.searchsorted(crossed, np.arange(n), side="right")
    step = factors[lap_of]
    width = max(int(LAP_SPEED_RAMP_M / DS_M), 3)
    kernel = np.ones(width) / width
    padded = np.concatenate([np.full(width, step[0]), step, np.full(width, step[-1])])
    return np.convolve(padded, kernel, mode="same")[width : width + n]


def _session_truth(
    session: Session,
    layout: Layout,
    loop: Course,
    lap_factors: np.ndarray,
    *,
    x: np.ndarray,
    y: np.ndarray,
    heading: np.ndarray,
) -> SessionTruth:
    """The complete laps of a session from the camera's track (written frames)."""
    crossed, along, lateral = _line_crossings(
        x, y, heading, session.lap_start_m, session.lap_start_heading
    )
    if crossed.shape[0] != session.laps + 1:
        raise SimulateError(
            f"internal: the camera of course {loop.course_id} passes its lap start "
            f"{crossed.shape[0]} times, not {session.laps + 1}"
        )
    position = _lap_position(layout, loop, x, y)
    # complete lap k is [k, k + 1): shift so that the first lap starts at 0
    position -= round(float(position[crossed[0]]))
    before, after = along[crossed - 1], along[crossed]
    u = -before / (after - before)
    crossing_lateral = lateral[crossed - 1] + u * (lateral[crossed] - lateral[crossed - 1])
    starts = [int(c) for c in crossed]
    return SessionTruth(
        laps=tuple((starts[k], starts[k + 1]) for k in range(session.laps)),
        speed_factors=tuple(round(float(f), 6) for f in lap_factors[1 : session.laps + 1]),
        lap_start_m=session.lap_start_m,
        lap_start_heading=session.lap_start_heading,
        lap_directions=loop.directions,
        lap_start_along_m=tuple(round(float(a), 6) for a in after[: session.laps]),
        lap_start_lateral_m=tuple(round(float(v), 6) for v in crossing_lateral[: session.laps]),
        lead_in_frames=starts[0],
        lead_out_frames=int(x.shape[0]) - starts[-1],
        lap_position=position,
    )


def _lap_position(layout: Layout, loop: Course, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Per point: where it is along the loop's centre line (the polygon from the lap start
    place through the junction centres back to it), as a fraction of the loop, plus one per
    lap completed since the first point (unwrapped: it grows by one a lap)."""
    vertices = [loop.start_m]
    vertices += [
        (layout.junctions[m.junction].x_m, layout.junctions[m.junction].y_m) for m in loop.moves
    ]
    vertices.append(loop.start_m)
    v = np.array(vertices)
    a, b = v[:-1], v[1:]
    seg = b - a
    length = np.hypot(seg[:, 0], seg[:, 1])
    cumulative = np.concatenate(([0.0], np.cumsum(length)))
    p = np.stack([x, y], axis=1)[:, None, :]
    t = np.clip(((p - a[None]) * seg[None]).sum(-1) / length[None] ** 2, 0.0, 1.0)
    nearest = a[None] + t[..., None] * seg[None]
    distance = np.hypot(*(p - nearest).transpose(2, 0, 1))
    best = np.argmin(distance, axis=1)
    rows = np.arange(x.shape[0])
    fraction = (cumulative[best] + t[rows, best] * length[best]) / cumulative[-1]
    fraction = np.mod(fraction, 1.0)
    wraps = np.concatenate(([0], np.cumsum(np.diff(fraction) < -0.5)))
    unwrapped: np.ndarray = fraction + wraps
    return unwrapped


def _people(
    xs: np.ndarray,
    ys: np.ndarray,
    heading: np.ndarray,
    *,
    t_of_s: np.ndarray,
    frame_t: np.ndarray,
    count: int,
    rng: np.random.Generator,
) -> tuple[tuple[Crossing, ...], tuple[tuple[int, int], ...]]:
    """People who each walk once across the corridor 1.8-3.5 m in front of the car, at random
    times (person k in the k-th of ``count`` equal stretches of the run, so they rarely meet);
    with the written frames each is crossing in."""
    n = xs.shape[0]
    duration = float(t_of_s[-1])
    if count <= 0 or duration < 4.0:
        return (), ()
    out = []
    frames = []
    slot = (duration - 4.0) / count
    for k in range(count):
        t_mid = 1.5 + float(rng.uniform(k * slot, (k + 1) * slot))
        i = int(np.searchsorted(t_of_s, t_mid))
        ahead = int(float(rng.uniform(1.8, 3.5)) / DS_M)
        j = min(i + ahead, n - 1)
        h = float(heading[j])
        rx, ry = math.sin(h), -math.cos(h)
        side = float(rng.choice([-1.0, 1.0]))
        half = float(rng.uniform(0.8, 1.0))
        a = (float(xs[j] + side * half * rx), float(ys[j] + side * half * ry))
        b = (float(xs[j] - side * half * rx), float(ys[j] - side * half * ry))
        walk_s = 2 * half / float(rng.uniform(0.8, 1.4))
        start_s, stop_s = t_mid - walk_s / 2, t_mid + walk_s / 2
        out.append(
            Crossing(
                texture=int(rng.integers(PEOPLE_TEXTURES)),
                a_m=a,
                b_m=b,
                start_s=start_s,
                stop_s=stop_s,
            )
        )
        first = int(np.searchsorted(frame_t, start_s, side="left"))
        last = int(np.searchsorted(frame_t, stop_s, side="right"))
        frames.append((first, last))
    return tuple(out), tuple(frames)


def _weak_raw(recorded: np.ndarray, peak: float) -> np.ndarray:
    """Weak steering in PWM microseconds, kept inside the peak after rounding."""
    raw = _to_raw(recorded)
    c = PWM.raw_center
    high = math.floor(c + peak * (PWM.raw_right - c))
    low = math.ceil(c - peak * (c - PWM.raw_left))
    clipped: np.ndarray = np.clip(raw, low, high)
    return clipped


def _sections(steering: np.ndarray, turn_mask: np.ndarray) -> tuple[GroundTruthSection, ...]:
    """Ground-truth sections: maximal runs of turn frames (signed) and straight frames."""
    codes = np.where(turn_mask, np.sign(steering), 0).astype(np.int64)
    names = {0: STRAIGHT, -1: "left", 1: "right"}
    out = []
    start = 0
    for i in range(1, codes.shape[0] + 1):
        if i == codes.shape[0] or codes[i] != codes[start]:
            out.append(GroundTruthSection(names[int(codes[start])], start, i))
            start = i
    return tuple(out)


def _to_raw(norm: np.ndarray) -> np.ndarray:
    """Normalised steering to PWM microseconds, rounded as a receiver reports them."""
    c = PWM.raw_center
    raw = np.where(
        norm >= 0,
        c + norm / 100.0 * (PWM.raw_right - c),
        c + norm / 100.0 * (c - PWM.raw_left),
    )
    return np.round(raw)


def _side(values: np.ndarray) -> np.ndarray:
    """Which side of the labeller's thresholds a value lies on: -2, -1, 0, 1, 2."""
    side = np.zeros(values.shape[0], dtype=np.int64)
    side[values > TURN_THRESHOLD] = 1
    side[values >= PEAK_THRESHOLD] = 2
    side[values < -TURN_THRESHOLD] = -1
    side[values <= -PEAK_THRESHOLD] = -2
    return side


def _keep_labels(
    raw: np.ndarray, norm: np.ndarray, clean: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Move recorded samples back to the clean sample's side of every threshold (1 us steps)."""
    want = _side(clean)
    for _ in range(8):
        wrong = np.flatnonzero(_side(norm) != want)
        if wrong.size == 0:
            break
        target = _to_raw(clean[wrong])
        raw[wrong] = target
        norm[wrong] = PWM.normalise(raw[wrong])
        still = wrong[_side(norm[wrong]) != want[wrong]]
        # nudge by a microsecond towards the clean value's side
        step = np.sign(clean[still] - norm[still])
        raw[still] += step * np.sign(PWM.raw_right - PWM.raw_left)
        norm[still] = PWM.normalise(raw[still])
    return raw, norm


def _exposure(
    n: int, variation: Variation, perturb: Perturbations, rng: np.random.Generator
) -> tuple[np.ndarray, float]:
    """Per-frame BGR gains: run exposure, slow drift, white balance, the lighting preset."""
    log_gain = rng.normal(0.0, variation.exposure) + _smooth_noise(rng, n, 90.0) * (
        variation.exposure / 2
    )
    balance = np.exp(rng.normal(0.0, variation.white_balance, 3))
    gains = np.exp(log_gain)[:, None] * balance[None, :]
    noise = variation.sensor_noise
    lighting = perturb.lighting
    if lighting == Lighting.DIM:
        gains *= 0.55
        noise *= 2.0
    elif lighting == Lighting.BRIGHT:
        gains *= 1.45
    elif lighting == Lighting.WARM:
        gains *= 0.85 * np.array([0.78, 1.0, 1.15])  # BGR: blue down, red up
    elif lighting == Lighting.FLICKER:
        pulse = np.clip(np.abs(_smooth_noise(rng, n, 2.0)), 0, 1.5) / 1.5
        gains *= (1.0 - 0.3 * pulse)[:, None]
    return gains, float(noise)


def _distractors(
    xs: np.ndarray,
    ys: np.ndarray,
    heading: np.ndarray,
    *,
    count: int,
    perturb: Perturbations,
    rng: np.random.Generator,
) -> tuple[Distractor, ...]:
    """Objects that walk across or along the route, placed along its path."""
    del perturb
    if count <= 0 or xs.shape[0] < 2:
        return ()
    out = []
    n = xs.shape[0]
    for _ in range(count):
        i = int(rng.integers(int(1.5 / DS_M), max(n - 1, int(1.5 / DS_M) + 1)))
        i = min(i, n - 1)
        h = float(heading[i])
        fx, fy = math.cos(h), math.sin(h)
        rx, ry = math.sin(h), -math.cos(h)
        side = float(rng.choice([-1.0, 1.0]))
        if rng.random() < 0.5:  # across the corridor
            a = (xs[i] + side * 0.75 * rx, ys[i] + side * 0.75 * ry)
            b = (xs[i] - side * 0.55 * rx, ys[i] - side * 0.55 * ry)
            speed = float(rng.uniform(0.4, 1.0))
        else:  # along it, beside the route
            off = side * float(rng.uniform(0.45, 0.7))
            a = (xs[i] + off * rx, ys[i] + off * ry)
            length = float(rng.uniform(1.5, 3.0))
            b = (a[0] + length * fx, a[1] + length * fy)
            speed = float(rng.uniform(0.6, 1.2))
        distance = math.hypot(b[0] - a[0], b[1] - a[1])
        out.append(
            Distractor(
                texture=int(rng.integers(1 << 30)),
                a_m=(float(a[0]), float(a[1])),
                b_m=(float(b[0]), float(b[1])),
                period_s=2 * distance / speed,
                phase=float(rng.random()),
            )
        )
    return tuple(out)
