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

    def __post_init__(self) -> None:
        from drivelog.simulate.worlds import WORLDS

        problems = []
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
