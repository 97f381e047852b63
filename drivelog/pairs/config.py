"""`PairsConfig`: every option of `drivelog pairs build`, with its default and unit.

The config is written into both manifests and into the Parquet key-value metadata of every shard
(`to_dict`). Frame shards carry only `frame_config`, the part that decides their pixels, so that a
change of split or seed does not re-decode every frame.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from enum import StrEnum
from typing import Any, Final

from drivelog.config_dict import check_keys, field_names, typed_fields
from drivelog.contracts.shards import (
    DEFAULT_HEIGHT,
    DEFAULT_WIDTH,
    FRAME_SHARD_TARGET_BYTES,
    SHARDS_FORMAT_VERSION,
    WINDOW_FRAMES,
)
from drivelog.errors import PairsError


class Augmenter(StrEnum):
    """What ``--augment`` can switch on (docs/spec.md §3)."""

    MIRROR = "mirror"  # a mirrored copy of each course: flip, swap eyes, negate steering
    CROP = "crop"  # a cropped copy of each course: one crop box per course, resized back
    NEAR_NEG = "near-neg"  # negatives just before the buffer drawn twice as often
    JITTER = "jitter"  # brightness/contrast jitter of the augmented courses' frames, per run
    ROTATE = "rotate"  # a small rotation of the augmented courses' frames, per course


class SplitMode(StrEnum):
    """How pairs are held out for validation (docs/spec.md §5)."""

    RANDOM = "random"  # val_fraction of the pairs at random: the paper's split
    RUN = "run"  # whole runs of each course held out; pairs built within train / val runs
    COURSE = "course"  # whole courses (with their augmented copies) held out


DEFAULT_AUGMENT: Final = (Augmenter.MIRROR.value, Augmenter.NEAR_NEG.value)
PIXEL_AUGMENTERS: Final = (Augmenter.MIRROR, Augmenter.CROP, Augmenter.JITTER, Augmenter.ROTATE)


@dataclass(frozen=True)
class PairsConfig:
    """Options of `drivelog pairs build`; each field is one command-line flag.

    Frame sizes are pixels per eye; fractions are of the model-size frame's side.
    """

    height: int = DEFAULT_HEIGHT  # --size HxW: model-size frame height, pixels
    width: int = DEFAULT_WIDTH  # --size HxW: model-size frame width, pixels
    augment: tuple[str, ...] = DEFAULT_AUGMENT  # --augment: Augmenter values
    split: str = SplitMode.RANDOM.value  # --split: SplitMode value
    val_fraction: float = 0.15  # --val-fraction: of pairs (random), runs (run), courses (course)
    seed: int = 0  # --seed: negative sampling, split, batch order, crop boxes
    negatives_per_positive: int = (
        2  # --negatives-per-positive (docs/spec.md §5: twice the positives)
    )
    near_negative_frames: int = 15  # --near-negative-frames: "close before the buffer"
    near_negative_weight: float = 2.0  # --near-negative-weight: sampling weight with near-neg
    negatives_reach_back: bool = False  # --negatives-reach-back: window may start before section
    positive_lead: int = 0  # --positive-lead: positive test windows may end this many frames early
    batch_size: int = 8  # --batch-size: pairs per batch, all from one section of one course
    crop_min_scale: float = 0.8  # --crop-min-scale: smallest crop box side / frame side
    crop_max_scale: float = 0.95  # --crop-max-scale: largest crop box side / frame side
    jitter_brightness: float = 0.15  # --jitter-brightness: max offset, fraction of 255
    jitter_contrast: float = 0.15  # --jitter-contrast: max relative change of contrast
    rotation_max_deg: float = 5.0  # --rotation-max-deg: max rotation of a course's frames
    frame_zstd_level: int = 1  # --frame-zstd-level: low on purpose (docs/performance.md); 0 = none,
    # -1..-7 = zstd's fast levels
    frame_shard_bytes: int = FRAME_SHARD_TARGET_BYTES  # --frame-shard-bytes: target file size

    def __post_init__(self) -> None:
        problems: list[str] = []
        if not (8 <= self.height <= 1024 and 8 <= self.width <= 1024):
            problems.append(f"size {self.height}x{self.width} must be 8..1024 pixels a side")
        known = {a.value for a in Augmenter}
        unknown = [a for a in self.augment if a not in known]
        if unknown:
            problems.append(
                f"unknown augmenter(s) {', '.join(unknown)}; choose from {', '.join(sorted(known))}"
            )
        if self.split not in {s.value for s in SplitMode}:
            problems.append(f"unknown split {self.split!r}; use random, run or course")
        if not 0.0 <= self.val_fraction < 1.0:
            problems.append(f"val fraction {self.val_fraction} must be in [0, 1)")
        if self.negatives_per_positive < 0:
            problems.append("negatives per positive must be >= 0")
        if self.near_negative_frames < 0 or self.near_negative_weight <= 0:
            problems.append("near-negative frames must be >= 0 and their weight > 0")
        if not 0 <= self.positive_lead < WINDOW_FRAMES:
            problems.append(
                f"positive lead must be 0..{WINDOW_FRAMES - 1} frames (a positive test window "
                f"keeps at least one frame in the section end), got {self.positive_lead}"
            )
        if self.batch_size < 1:
            problems.append("batch size must be >= 1")
        if not 0.1 <= self.crop_min_scale <= self.crop_max_scale <= 1.0:
            problems.append(
                f"crop scales must satisfy 0.1 <= min ({self.crop_min_scale}) <= "
                f"max ({self.crop_max_scale}) <= 1"
            )
        if not (0 <= self.jitter_brightness <= 1 and 0 <= self.jitter_contrast < 1):
            problems.append("jitter brightness must be in [0, 1] and contrast in [0, 1)")
        if not 0 <= self.rotation_max_deg <= 45:
            problems.append("rotation max must be 0..45 degrees")
        if not -7 <= self.frame_zstd_level <= 22:
            problems.append("frame zstd level must be -7..22 (0 = uncompressed, < 0 = fast)")
        if self.frame_shard_bytes < 1:
            problems.append("frame shard bytes must be >= 1")
        augment = set(self.augment)
        transforms = {Augmenter.JITTER.value, Augmenter.ROTATE.value} & augment
        if transforms and not {Augmenter.MIRROR.value, Augmenter.CROP.value} & augment:
            problems.append(
                f"{' and '.join(sorted(transforms))} act on the augmented courses' frames; "
                "add mirror or crop to --augment"
            )
        if problems:
            raise PairsError("bad pairs options: " + "; ".join(problems))

    def uses(self, augmenter: Augmenter) -> bool:
        return augmenter.value in self.augment

    @property
    def split_mode(self) -> SplitMode:
        return SplitMode(self.split)

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["augment"] = list(self.augment)
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, where: str = "pairs config") -> PairsConfig:
        """Strict inverse of `to_dict`: an unknown key or a wrongly typed value is an error
        naming it (`drivelog.config_dict`); a missing key takes its default (a manifest written
        before the option existed). ``augment`` is a list of augmenters or a comma-separated
        string (``"mirror,crop"``); ``where`` names the source in messages."""
        if not isinstance(data, Mapping):
            raise PairsError(f"{where} must be a mapping, got {type(data).__name__}")
        augment = data.get("augment")
        rest = {k: v for k, v in data.items() if k != "augment"}
        check_keys(data, field_names(cls), where, error=PairsError)
        values = typed_fields(cls, rest, where, error=PairsError)
        if isinstance(augment, str):
            values["augment"] = parse_augment(augment)
        elif isinstance(augment, list | tuple) and all(isinstance(a, str) for a in augment):
            values["augment"] = tuple(augment)
        elif "augment" in data:
            raise PairsError(
                f"{where} augment = {augment!r} should be a list of augmenters, e.g. "
                '["mirror", "near-neg"]'
            )
        return cls(**values)

    def frame_config(self) -> dict[str, Any]:
        """The options that decide the frame shards' pixels (and nothing else)."""
        pixel = [a.value for a in PIXEL_AUGMENTERS if self.uses(a)]
        config: dict[str, Any] = {
            "format_version": SHARDS_FORMAT_VERSION,
            "height": self.height,
            "width": self.width,
            "augment": pixel,
            "frame_zstd_level": self.frame_zstd_level,
            "frame_shard_bytes": self.frame_shard_bytes,
        }
        if self.uses(Augmenter.CROP):
            config["crop_min_scale"] = self.crop_min_scale
            config["crop_max_scale"] = self.crop_max_scale
        if self.uses(Augmenter.JITTER):
            config["jitter_brightness"] = self.jitter_brightness
            config["jitter_contrast"] = self.jitter_contrast
        if self.uses(Augmenter.ROTATE):
            config["rotation_max_deg"] = self.rotation_max_deg
        if {Augmenter.CROP.value, Augmenter.JITTER.value, Augmenter.ROTATE.value} & set(pixel):
            config["seed"] = self.seed
        return config


def parse_size(text: str) -> tuple[int, int]:
    """``"47x84"`` -> (height, width)."""
    parts = text.lower().replace(" ", "").split("x")
    if len(parts) != 2 or not all(p.isdigit() for p in parts):
        raise PairsError(f"size {text!r} is not HEIGHTxWIDTH (e.g. 47x84 or 94x168)")
    return int(parts[0]), int(parts[1])


def parse_augment(text: str) -> tuple[str, ...]:
    """``"mirror,crop,near-neg"`` -> the augmenters in a canonical order; ``"none"`` -> ()."""
    names = [p.strip() for p in text.split(",") if p.strip()]
    if names in ([], ["none"]):
        return ()
    known = [a.value for a in Augmenter]
    unknown = [n for n in names if n not in known]
    if unknown:
        raise PairsError(
            f"unknown augmenter(s) {', '.join(unknown)} in --augment; "
            f"choose from {', '.join(known)} (comma-separated) or none"
        )
    return tuple(a for a in known if a in names)
