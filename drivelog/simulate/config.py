"""`SimConfig`: every parameter of `drivelog simulate`, with documented defaults and units.

The config is frozen and written, as `SimConfig.to_dict`, into the ``extra["simulator"]`` of every
drive log the simulator writes, so a file says exactly how it was made; `SimConfig.from_dict`
reads it back strictly (unknown keys and wrongly typed values are errors).

Three groups:

`SimConfig` itself
    What to simulate: the world, how many courses and runs, the seed, the route length in
    sections, the section-length limits the route planner keeps to, the nominal speed, the image
    size and the JPEG quality.
`Variation`
    How one run of a course differs from another, the way a human's runs do. Every knob scales
    one effect; `Variation.scaled` multiplies them all (0 = identical runs up to the seed-free
    geometry, 1 = the defaults). The defaults were chosen so that the end of a section looks alike
    across runs (the one-shot task stays possible) while no two runs are the same.
`Perturbations`
    Deliberate changes for hard evaluation (lighting, camera yaw, speed, moving distractors),
    applied to runs with index >= ``from_run`` (so one command can write a clean teach run r0
    and perturbed repeat runs r1, r2, ...).

Conditions of real small-car recordings (all off by default; a config that leaves them off
writes byte-identical files to the simulator before they existed, because `SimConfig.to_dict`
leaves out every field of `LATER_FIELDS` that has its default):

``preset``
    The vehicle and camera rig (`PRESETS`). ``stereo`` (default): the paper's RC car with a
    stereo camera (cameras ``left``, ``right``). ``small-car``: a Donkey-like small car with ONE
    camera (the drive log's single camera ``center``: 3 image channels, not 6); its defaults
    (`SimConfig.with_preset`) are 160x120 images, 20 fps and 1.0 m/s.
``steering_style``
    What the recorded steering looks like (`SteeringStyle`); the car drives the same path in
    every style, and the ground truth is the path's. ``analog``: today's (a proportional
    stick). ``pulsed``: keyboard / joystick-button driving, taps of 1-5 frames at full lock
    (exactly -100 or +100, 0 between taps) whose local duty cycle follows the analog steering
    (pulse-density modulation): a turn is a train of taps, a straight's corrections are
    sparse taps of 1-3 frames. ``weak``: a car whose steering never reaches full lock: the
    analog trace scaled by a peak drawn per course from ``weak_peak`` (fractions of full lock),
    so ``|steering_norm| <= 100 x peak``.
``laps``
    0 (default): open routes, one drive a run. N >= 1: every course is a closed loop through
    the world's junctions (`drivelog.simulate.loop`) and every run is one continuous *session*
    that starts somewhere on the loop, drives N complete laps past the lap start place (the
    middle of the loop's longest straight) and stops part-way through the next lap.
    ``sections`` then bounds the sections of one lap (a lap around one block has 9).
``lap_speed_spread``
    With laps: each lap (the partial ones too) is driven at the run's speed x U(1, 1 + spread),
    spread <= 1 (laps up to twice as fast); the speed changes over 2 m around the lap start.
``gentle_turns``
    0 (default) .. 1: this share of a course's corners (drawn per corner from the seed and
    the course, so every run and every lap sweeps the same ones) is driven as a wide sweep at
    45-70 % of full lock instead of a sharp turn at 93-100 %. The ground truth calls a sweep a
    turn; docs/spec.md §2's rule does not (its peak never reaches 90), which is what real courses
    with gentle curves do to it.
``people``
    K people who each walk once across the corridor in front of the car, at random times of the
    run (not the periodic walkers of ``Perturbations.distractors``).
``lookalike``
    0 (default) .. 1: this fraction of the world's corridors (indoor worlds; drawn from the
    building's seed, at least one) look alike: one shared wall scheme, the same doors at the
    same spacing on every stretch, no landmarks before the junctions (the junction squares keep
    theirs), so views change slowly along them and one such corridor looks like another.

Ground truth a drive log carries (`DriveLogMeta.ground_truth` and ``meta.extra``)
-----------------------------------------------------------------------------------
``ground_truth`` (`GroundTruthSection` direction, [start, stop) frames)
    The sections of the whole drive, straight first: a frame is in a turn where the path the
    car drove curves beyond 25 % of full lock inside one of the route's turns. It is the path's
    truth in every steering style: a pulsed driver's correction taps on a straight are no turn,
    and a weak car's turns are turns. In a session the straight through the lap start place is
    ONE section (laps are cut by the keys below, not by the sections).
``extra["ground_truth_laps"]`` (sessions only)
    ``[[start, stop], ...]``: the frame range [start, stop) of every COMPLETE lap, in order.
    ``start`` is the first frame at or past the lap start place (the camera's position crosses
    the line across the corridor there), ``stop`` the next lap's start; frames before the first
    start and from the last stop on are the partial laps.
``extra["ground_truth_lap_speed_factors"]`` (sessions only)
    One float per complete lap: its speed factor (x the run's pace), drawn in
    [1, 1 + lap_speed_spread].
``extra["ground_truth_lap_sections"]`` (sessions only)
    Per complete lap, its sections ``[[direction, start, stop], ...]`` in the drive's frame
    numbers: ``ground_truth`` cut at the lap's ends (straight, turn, ..., straight).
``extra["ground_truth_lap_position"]`` (sessions only)
    One float per frame: where the camera is along the loop, in laps. Complete lap ``i``
    (``ground_truth_laps[i]``) is exactly the frames with ``i <= position < i + 1``; the lead-in
    is negative, the lead-out ``>= laps``. The fraction is the camera's nearest point on the
    loop's centre line (the polygon from the lap start place through the junction centres),
    as a share of its length, so the same place has the same fraction in every lap: to score
    laps cut at any other place, the truth for a place at fraction ``f`` is, per lap ``i``, the
    first frame with ``position >= i + f``.
``extra["session"]`` (sessions only)
    ``laps``, ``lap_start_m`` [x, y], ``lap_start_heading_deg``, ``lap_directions`` (the
    directions of one lap), ``lead_in_frames`` / ``lead_out_frames`` (the partial laps),
    ``lap_start_along_m`` (per complete lap: how far past the lap start line the camera is at
    the lap's first frame, 0 <= x < one frame's travel) and ``lap_start_lateral_m`` (where the
    camera crosses the line, + = right of the centre line).
``extra["ground_truth_people"]`` (with people only)
    ``[[start, stop], ...]``: the frames during which each person is walking across.
``extra["ground_truth_lookalike"]`` (with lookalike only)
    ``[[start, stop], ...]``: the frames whose camera is in the body of a look-alike corridor.
``extra["steering_style"]`` (styles other than analog only)
    ``{"style": ..., "peak": ...}``: the style and, for weak, the drawn peak (fraction of lock).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from enum import StrEnum
from typing import TYPE_CHECKING, Any, Final

from drivelog.config_dict import enum_choice, typed_fields
from drivelog.contracts.drive_log import DEFAULT_JPEG_QUALITY
from drivelog.errors import SimulateError

if TYPE_CHECKING:
    from collections.abc import Mapping

MAX_SECTIONS: Final = 41  # a sanity bound; the world's junctions usually bound it first
MAX_BUILDINGS: Final = 64  # other buildings of a world (domain randomisation), a sanity bound
MAX_LAPS: Final = 50
MAX_PEOPLE: Final = 50


class SteeringStyle(StrEnum):
    """How the recorded steering is driven (`SimConfig.steering_style`)."""

    ANALOG = "analog"  # a proportional stick: today's smooth steering
    PULSED = "pulsed"  # keyboard / buttons: taps of 1-5 frames at full lock
    WEAK = "weak"  # never reaches full lock: the analog trace scaled to 0.3-0.5 of lock


@dataclass(frozen=True, slots=True)
class Preset:
    """A vehicle and camera rig, and the defaults it brings (`SimConfig.with_preset`)."""

    name: str
    description: str
    cameras: tuple[str, ...]  # the drive log's cameras in channel order
    vehicle: str
    fps: float
    image_width: int
    image_height: int
    speed_mps: float


PRESETS: Final[dict[str, Preset]] = {
    "stereo": Preset(
        "stereo",
        "the paper's RC car: a stereo camera, 672x376 per eye, 30 fps, 1.3 m/s",
        ("left", "right"),
        "simulated 1:10 RC car, ZED-like stereo camera (12 cm baseline)",
        30.0,
        672,
        376,
        1.3,
    ),
    "small-car": Preset(
        "small-car",
        "a Donkey-like small car: one camera, 160x120, 20 fps, 1.0 m/s",
        ("center",),
        "simulated small car (Donkey-like), one forward camera",
        20.0,
        160,
        120,
        1.0,
    ),
}


class Lighting(StrEnum):
    """A lighting change against the world's normal light (`Perturbations.lighting`)."""

    NORMAL = "normal"  # the world's own light, with the run-to-run exposure of `Variation`
    DIM = "dim"  # 55 % of the light; the sensor gain rises, so noise doubles
    BRIGHT = "bright"  # 145 % of the light, highlights clip
    WARM = "warm"  # tungsten-like: red up, blue down, 85 % of the light
    FLICKER = "flicker"  # the light pulses by up to -30 % from frame to frame (a failing tube)


@dataclass(frozen=True, slots=True)
class Variation:
    """Run-to-run variation of a human driver and a real camera. Units in the names.

    Section ends stay recognisable across runs with these defaults: the lateral offset and the
    heading wobble move the view by a few pixels at model size, the speed changes how many frames a
    section has (not where it ends), and exposure and noise change the pixel values by a few
    percent. Measured at 84x47 (mean absolute difference, 0..255): the end of a section in two
    runs 21-26, the ends of two different sections of one run 46-53, an end against its own
    section's body 37-48. With ``scaled(0)`` two runs differ by ~2; the lateral offset and the
    exposure are the largest contributions (~7 and ~6 of the 21).
    """

    lateral_offset_m: float = 0.09  # std of where the driver holds the car across a corridor
    wobble_deg: float = 1.2  # amplitude of the slow heading wobble on straights
    wobble_period_m: float = 3.0  # its typical period along the path
    corrections_per_m: float = 0.10  # small steering corrections per metre of straight
    correction_peak: tuple[float, float] = (30.0, 75.0)  # their |steering| peak, normalised
    speed_spread: float = 0.15  # a run's speed is nominal x U(1 - spread, 1 + spread)
    speed_wobble: float = 0.12  # slow speed changes within a run, +- this fraction
    turn_speed_factor: float = 0.85  # speed in turns, a fraction of the straight's speed
    turn_peak: tuple[float, float] = (93.0, 100.0)  # |steering| held in a turn, normalised
    turn_ramp_m: tuple[float, float] = (0.12, 0.30)  # path length of steering into/out of lock
    turn_onset_m: float = 0.04  # std of where a turn starts before its junction, along the track
    steering_noise: float = 1.5  # std of steering jitter, normalised units (labels never flip)
    exposure: float = 0.05  # std of a run's exposure (log gain), plus a slow drift of half that
    white_balance: float = 0.02  # std of a run's per-channel gain
    sensor_noise: float = 2.0  # std of pixel noise, 8-bit levels
    camera_bounce_px: float = 0.8  # amplitude of the pitch bounce, image rows at 672 x 376
    drop_rate: float = 0.003  # probability that a frame is dropped (a time gap in the log)

    def scaled(self, factor: float) -> Variation:
        """All variation multiplied by ``factor`` (ranges shrink towards their midpoint or grow,
        clamped to what keeps turns and straights apart for the labeller)."""

        def span(pair: tuple[float, float], low: float, high: float) -> tuple[float, float]:
            mid = (pair[0] + pair[1]) / 2
            half = (pair[1] - pair[0]) / 2 * factor
            return (max(mid - half, low), min(mid + half, high))

        return dataclasses.replace(
            self,
            lateral_offset_m=min(self.lateral_offset_m * factor, 0.3),
            wobble_deg=self.wobble_deg * factor,
            corrections_per_m=self.corrections_per_m * factor,
            correction_peak=span(self.correction_peak, 0.0, 84.0),
            speed_spread=min(self.speed_spread * factor, 0.5),
            speed_wobble=min(self.speed_wobble * factor, 0.4),
            turn_peak=span(self.turn_peak, 92.0, 100.0),
            turn_ramp_m=span(self.turn_ramp_m, 0.05, 0.6),
            turn_onset_m=min(self.turn_onset_m * factor, 0.2),
            steering_noise=min(self.steering_noise * factor, 3.0),
            exposure=self.exposure * factor,
            white_balance=self.white_balance * factor,
            sensor_noise=self.sensor_noise * factor,
            camera_bounce_px=self.camera_bounce_px * factor,
            drop_rate=min(self.drop_rate * factor, 0.2),
        )

    def problems(self) -> list[str]:
        found = [
            f"variation {f.name} must be >= 0, got {getattr(self, f.name)}"
            for f in dataclasses.fields(self)
            if not isinstance(getattr(self, f.name), tuple) and getattr(self, f.name) < 0
        ]
        low, high = self.correction_peak
        if not 0 <= low <= high < 85:
            found.append(
                f"variation correction_peak {self.correction_peak} must satisfy "
                "0 <= low <= high < 85 (corrections must stay below the turn peak of 90)"
            )
        low, high = self.turn_peak
        if not 92 <= low <= high <= 100:
            found.append(
                f"variation turn_peak {self.turn_peak} must satisfy 92 <= low <= high <= 100 "
                "(a turn must reach the labeller's peak of 90 despite the steering noise)"
            )
        low, high = self.turn_ramp_m
        if not 0.05 <= low <= high <= 0.6:
            found.append(f"variation turn_ramp_m {self.turn_ramp_m} must lie in [0.05, 0.6] m")
        if self.speed_spread >= 0.6 or self.speed_wobble >= 0.5:
            found.append("variation speed_spread must be < 0.6 and speed_wobble < 0.5")
        if not 0.3 <= self.turn_speed_factor <= 1.5:
            found.append(
                f"variation turn_speed_factor must lie in [0.3, 1.5], got {self.turn_speed_factor}"
            )
        if self.steering_noise > 3.0:
            found.append(
                f"variation steering_noise {self.steering_noise} must be <= 3 (normalised units)"
            )
        if self.drop_rate > 0.2:
            found.append(f"variation drop_rate must be <= 0.2, got {self.drop_rate}")
        if self.turn_onset_m > 0.2 or self.lateral_offset_m > 0.3:
            found.append(
                "variation turn_onset_m must be <= 0.2 m and lateral_offset_m <= 0.3 m "
                "(the car must stay clear of the walls)"
            )
        if self.wobble_period_m < 0.5:
            found.append(f"variation wobble_period_m must be >= 0.5, got {self.wobble_period_m}")
        return found


@dataclass(frozen=True, slots=True)
class Perturbations:
    """Deliberate changes for hard evaluation, applied to runs with index >= ``from_run``."""

    lighting: Lighting = Lighting.NORMAL
    yaw_offset_deg: float = 0.0  # the camera is mounted turned by this much (+ = to the left)
    speed_scale: float = 1.0  # every speed multiplied by this (fewer frames per section if > 1)
    distractors: int = 0  # moving objects near the route (people, boxes, balls) per run
    from_run: int = 0  # first run index the perturbations apply to

    def __post_init__(self) -> None:
        lighting: object = self.lighting
        if not isinstance(lighting, Lighting):  # given as text: the enum (frozen: set it once)
            lighting = enum_choice(Lighting, "lighting", lighting, error=SimulateError)
            object.__setattr__(self, "lighting", lighting)

    def problems(self) -> list[str]:
        found = []
        if not -45.0 <= self.yaw_offset_deg <= 45.0:
            found.append(f"yaw_offset_deg must lie in [-45, 45], got {self.yaw_offset_deg}")
        if not 0.3 <= self.speed_scale <= 3.0:
            found.append(f"speed_scale must lie in [0.3, 3], got {self.speed_scale}")
        if not 0 <= self.distractors <= 50:
            found.append(f"distractors must lie in [0, 50], got {self.distractors}")
        if self.from_run < 0:
            found.append(f"perturbation from_run must be >= 0, got {self.from_run}")
        return found


@dataclass(frozen=True, slots=True)
class SimConfig:
    """What `simulate_fleet` writes: ``courses`` courses x ``runs`` runs of one world.

    Course ``k`` is ``<world>-c<kk>``, its route drawn from (``seed``, k); run ``r`` is ``r<r>``,
    its variation drawn from (``seed``, k, r). So adding runs or courses never changes the ones
    already written, and the same config writes byte-identical files.

    With ``buildings`` B > 1 the courses are spread over B buildings of the world's kind (domain
    randomisation, see `drivelog.simulate.worlds`): course k drives building k mod B, where
    building 0 is the world itself.
    """

    world: str = "office"
    courses: int = 4
    runs: int = 3
    buildings: int = 1  # buildings of the world's kind the courses are spread over
    seed: int = 0
    sections: tuple[int, int] = (8, 12)  # sections per route, drawn per course in [min, max]
    first_run: int = 0  # index of the first run written (r<first_run>, ...)
    straight_frames: tuple[int, int] = (45, 120)  # straight sections the planner accepts, frames
    speed_mps: float = 1.3  # nominal speed on straights, metres per second
    fps: float = 30.0
    image_width: int = 672  # per eye; the intrinsics scale with it (horizontal FOV ~88 deg)
    image_height: int = 376
    jpeg_quality: int = DEFAULT_JPEG_QUALITY
    variation: Variation = field(default_factory=Variation)
    perturb: Perturbations = field(default_factory=Perturbations)
    preset: str = "stereo"  # the vehicle and camera rig (`PRESETS`)
    steering_style: SteeringStyle = SteeringStyle.ANALOG
    weak_peak: tuple[float, float] = (0.3, 0.5)  # weak style: peak steering, fraction of lock
    laps: int = 0  # 0: open routes; N: loops, each run a session of N complete laps
    lap_speed_spread: float = 0.0  # each lap's speed x U(1, 1 + spread)
    gentle_turns: float = 0.0  # share of a course's corners swept at 45-70 % of lock
    people: int = 0  # people crossing the corridor in front of the car, per run
    lookalike: float = 0.0  # fraction of the corridors that look alike (indoor worlds)

    def __post_init__(self) -> None:
        from drivelog.simulate.worlds import WORLDS

        style: object = self.steering_style
        if not isinstance(style, SteeringStyle):  # given as text: the enum (frozen: set it once)
            style = enum_choice(SteeringStyle, "steering_style", style, error=SimulateError)
            object.__setattr__(self, "steering_style", style)
        problems = []
        if self.preset not in PRESETS:
            problems.append(f"unknown preset {self.preset!r}; choose one of {', '.join(PRESETS)}")
        low_peak, high_peak = self.weak_peak
        if not 0.05 <= low_peak <= high_peak <= 0.85:
            problems.append(
                f"weak_peak {self.weak_peak} must satisfy 0.05 <= low <= high <= 0.85 "
                "(fractions of full lock; a weak car never reaches the labeller's peak of 90)"
            )
        if not 0 <= self.laps <= MAX_LAPS:
            problems.append(f"laps must lie in 0..{MAX_LAPS}, got {self.laps}")
        if not 0.0 <= self.lap_speed_spread <= 1.0:
            problems.append(
                f"lap_speed_spread must lie in [0, 1] (laps up to 2x faster), "
                f"got {self.lap_speed_spread}"
            )
        if self.lap_speed_spread > 0 and self.laps == 0:
            problems.append("lap_speed_spread needs laps (a session of several laps, --laps N)")
        if not 0 <= self.people <= MAX_PEOPLE:
            problems.append(f"people must lie in 0..{MAX_PEOPLE}, got {self.people}")
        if not 0.0 <= self.gentle_turns <= 1.0:
            problems.append(f"gentle_turns must lie in [0, 1], got {self.gentle_turns}")
        if not 0.0 <= self.lookalike <= 1.0:
            problems.append(f"lookalike must lie in [0, 1], got {self.lookalike}")
        elif self.lookalike > 0 and self.world in WORLDS:
            from drivelog.simulate.worlds import SPECS

            if SPECS[self.world].kind != "indoor":
                problems.append(
                    f"lookalike corridors need an indoor world (office, lab), not {self.world!r}"
                )
        if self.world not in WORLDS:
            problems.append(f"unknown world {self.world!r}; choose one of {', '.join(WORLDS)}")
        if self.courses < 1:
            problems.append(f"courses must be at least 1, got {self.courses}")
        if self.runs < 1:
            problems.append(f"runs must be at least 1, got {self.runs}")
        if not 1 <= self.buildings <= MAX_BUILDINGS:
            problems.append(f"buildings must lie in 1..{MAX_BUILDINGS}, got {self.buildings}")
        if self.first_run < 0:
            problems.append(f"first_run must be >= 0, got {self.first_run}")
        low, high = self.sections
        if not 1 <= low <= high <= MAX_SECTIONS:
            problems.append(
                f"sections {low}..{high} must satisfy 1 <= min <= max <= {MAX_SECTIONS}"
            )
        low, high = self.straight_frames
        if not 10 <= low <= high:
            problems.append(f"straight_frames {low}..{high} must satisfy 10 <= min <= max")
        if not 0.2 <= self.speed_mps <= 5.0:
            problems.append(f"speed_mps must lie in [0.2, 5] m/s, got {self.speed_mps}")
        if not 5.0 <= self.fps <= 120.0:
            problems.append(f"fps must lie in [5, 120], got {self.fps}")
        if not (16 <= self.image_width <= 4096 and 16 <= self.image_height <= 4096):
            problems.append(
                f"image size {self.image_width}x{self.image_height} must lie in 16..4096"
            )
        if not 1 <= self.jpeg_quality <= 100:
            problems.append(f"jpeg_quality must lie in [1, 100], got {self.jpeg_quality}")
        problems.extend(self.variation.problems())
        problems.extend(self.perturb.problems())
        if problems:
            raise SimulateError("simulate: " + "; ".join(problems))

    @property
    def cameras(self) -> tuple[str, ...]:
        """The drive log's cameras (the preset's rig)."""
        return PRESETS[self.preset].cameras

    @property
    def mono(self) -> bool:
        return len(self.cameras) == 1

    def with_preset(self, name: str) -> SimConfig:
        """This config on preset ``name``, with the preset's frame rate, image size and speed."""
        if name not in PRESETS:
            raise SimulateError(
                f"simulate: unknown preset {name!r}; choose one of {', '.join(PRESETS)}"
            )
        p = PRESETS[name]
        return dataclasses.replace(
            self,
            preset=name,
            fps=p.fps,
            image_width=p.image_width,
            image_height=p.image_height,
            speed_mps=p.speed_mps,
        )

    def building_of(self, course_index: int) -> int:
        """The building course ``course_index`` drives (0: the world itself)."""
        return course_index % self.buildings

    def run_indexes(self) -> range:
        return range(self.first_run, self.first_run + self.runs)

    def perturbed(self, run_index: int) -> Perturbations:
        """The perturbations in force for run ``run_index`` (none before ``from_run``)."""
        if run_index >= self.perturb.from_run:
            return self.perturb
        return Perturbations(from_run=self.perturb.from_run)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types (what every drive log's ``extra["simulator"]`` holds)."""
        data = dataclasses.asdict(self)
        data["sections"] = list(self.sections)
        data["straight_frames"] = list(self.straight_frames)
        variation = data["variation"]
        for name in ("correction_peak", "turn_peak", "turn_ramp_m"):
            variation[name] = list(getattr(self.variation, name))
        data["perturb"]["lighting"] = str(self.perturb.lighting)
        data["steering_style"] = str(self.steering_style)
        data["weak_peak"] = list(self.weak_peak)
        defaults = _later_defaults()
        for name in LATER_FIELDS:  # at their defaults: today's record, byte for byte
            if data[name] == defaults[name]:
                del data[name]
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SimConfig:
        """Strict inverse of `to_dict`; missing keys take their defaults."""
        values = typed_fields(cls, data, "simulator config", error=SimulateError)
        if "variation" in values:
            values["variation"] = Variation(
                **typed_fields(Variation, values["variation"], "variation", error=SimulateError)
            )
        if "perturb" in values:
            values["perturb"] = Perturbations(
                **typed_fields(Perturbations, values["perturb"], "perturb", error=SimulateError)
            )
        return cls(**values)


LATER_FIELDS: Final = (
    "preset",
    "steering_style",
    "weak_peak",
    "laps",
    "lap_speed_spread",
    "gentle_turns",
    "people",
    "lookalike",
)
"""Fields added after the first simulator: `SimConfig.to_dict` writes them only when set."""


def _later_defaults() -> dict[str, Any]:
    """The `LATER_FIELDS` defaults as `SimConfig.to_dict` writes values (lists, strings)."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(SimConfig):
        if f.name in LATER_FIELDS:
            value = f.default
            out[f.name] = list(value) if isinstance(value, tuple) else value
            if isinstance(value, StrEnum):
                out[f.name] = str(value)
    return out
