"""The model's config (`MCNConfig`) and the presets of the paper's studies.

A frozen dataclass with documented defaults, ``to_dict()`` / ``from_dict()``, stored in every
checkpoint, so evaluating or resuming rebuilds exactly the model that was trained (nanoGPT
style). This module imports no torch: the CLI builds configs before torch is loaded.

`MCNConfig`'s defaults are the paper's best model (docs/spec.md §6): a Siamese Conv-4 extractor
(3x3, 64 filters, "same" padding, ceil-mode pooling) to a 50-d embedding, the "l1cross+l2cross"
memory layer and an LSTM(10) differentiator. `model_preset` names the variants of the paper's
studies.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Final, Literal, TypeVar, get_args

from drivelog.config_dict import check_choice, check_keys, config_from_dict, field_names
from drivelog.errors import TrainError

Extractor = Literal["conv2d", "conv3d", "none"]
Differentiator = Literal["lstm", "rnn", "dense", "transformer", "threshold"]
Head = Literal["siamese", "classifier"]
InputNorm = Literal["none", "frame", "local"]
Precision = Literal["auto", "fp32", "bf16"]
DeviceName = Literal["auto", "cpu", "cuda"]

EXTRACTORS: Final = get_args(Extractor)
DIFFERENTIATORS: Final = get_args(Differentiator)

# Distances of the memory layer (docs/spec.md §6). Vector distances give E features per compared
# pair of embeddings, scalar ones give 1. A "cross" form compares every test step with every
# reference step.
VECTOR_DISTANCES: Final = ("diff", "absdiff", "sqdiff")
SCALAR_DISTANCES: Final = ("l1", "l2", "cossim")
DISTANCES: Final = VECTOR_DISTANCES + SCALAR_DISTANCES
CROSS_SUFFIX: Final = "cross"
NO_MEMORY: Final = "none"  # remMEM: the two embeddings go straight into the differentiator

_T = TypeVar("_T")


def parse_memory(memory: str) -> tuple[tuple[str, bool], ...]:
    """``"l1cross+l2cross"`` -> ``(("l1", True), ("l2", True))``: (distance, cross) in order.

    Names are case-insensitive (``"absDiff"``, ``"cosSim cross"`` and ``"cossimcross"`` all work).
    ``"none"`` (remMEM) parses to ``()``.
    """
    text = memory.strip().lower()
    if text == NO_MEMORY:
        return ()
    terms: list[tuple[str, bool]] = []
    for raw in text.split("+"):
        term = raw.replace(" ", "").replace("_", "").replace("-", "")
        cross = term.endswith(CROSS_SUFFIX)
        name = term.removesuffix(CROSS_SUFFIX) if cross else term
        if name not in DISTANCES:
            raise TrainError(
                f"memory {memory!r}: unknown distance {raw.strip()!r}; use one of "
                f"{', '.join(DISTANCES)}, each optionally with 'cross' (e.g. 'l1cross'), joined "
                f"by '+' (e.g. 'l1cross+l2cross'), or 'none'"
            )
        if (name, cross) in terms:
            raise TrainError(f"memory {memory!r}: distance {raw.strip()!r} is listed twice")
        terms.append((name, cross))
    return tuple(terms)


def pooled_size(size: int, layers: int) -> int:
    """A side after ``layers`` ceil-mode 2x2 poolings: 47 -> 24 -> 12 -> 6 -> 3."""
    for _ in range(layers):
        size = math.ceil(size / 2)
    return size


def conv3d_time_steps(window: int, layers: int) -> int:
    """Time steps after the 3-D extractor: its first pooling keeps time (C3D), the rest halve it."""
    steps = window
    for layer in range(layers):
        if layer > 0:
            steps = math.ceil(steps / 2)
    return steps


@dataclass(frozen=True, slots=True)
class MCNConfig:
    """The Manager Classifier Network and every variant of the paper's studies (docs/spec.md §6)."""

    extractor: Extractor = "conv2d"
    """"conv2d" (Siamese Conv-k, per frame), "conv3d" (C3D-style over the window, per window),
    or "none" (remFE: the scaled pixels are the embedding)."""
    layers: int = 4
    """Conv blocks [conv, ReLU, 2x2 max-pool (ceil mode), batch norm]; the paper studies 4/5/6."""
    kernel: int = 3
    """Conv kernel side; the paper studies 3/4/5 ("same" padding, even kernels pad right/bottom)."""
    filters: int = 64
    """Filters of every conv block; the paper studies 32/64/128."""
    embedding: int = 50
    """Embedding size after the dense layer; the paper studies 25/50/100."""
    channels: int = 6
    """Input channels: 6 (stereo, two RGB eyes stacked) or 3 (mono)."""
    height: int = 47
    """Input height in pixels (47, or 94 for the paper's large-image study)."""
    width: int = 84
    """Input width in pixels (84, or 168)."""
    window: int = 10
    """Frames per reference / test window (docs/spec.md §4)."""
    memory: str = "l1cross+l2cross"
    """Memory-layer distances joined by '+': diff, absdiff, sqdiff, l1, l2, cossim, each paired
    step by step or with a 'cross' suffix (every test step against every reference step);
    "none" = remMEM (the two embeddings of a step, concatenated, go to the differentiator)."""
    differentiator: Differentiator = "lstm"
    """"lstm", "rnn", "dense", "transformer" (a time convolution instead of a positional
    encoding), or "threshold" = remDIF (the memory layer's mean cosine similarity, thresholded)."""
    hidden: int = 10
    """Hidden units of the LSTM / RNN differentiator."""
    dense_units: tuple[int, ...] = (64, 16)
    """Hidden layers of the dense differentiator (and of nothing else)."""
    transformer_dim: int = 32
    """Model width of the transformer differentiator (after the time convolution)."""
    transformer_heads: int = 4
    """Attention heads of the transformer differentiator (must divide transformer_dim)."""
    transformer_layers: int = 1
    """Encoder layers of the transformer differentiator."""
    time_kernel: int = 3
    """Kernel length in frames of the transformer's time convolution and of the 3-D extractor."""
    cosine_threshold: float = 0.5
    """remDIF / naive classifier: the cosine similarity that means "section end" (maps to p=0.5);
    remDIF learns it from this start, the naive classifier calibrates it on validation pairs."""
    cosine_temperature: float = 10.0
    """remDIF / naive classifier: training logit = temperature * (cosine - threshold)."""
    input_norm: InputNorm = "none"
    """Pixel preprocessing of the Conv extractor: "none" (pixels scaled to [0, 1], the paper) or
    "frame" (each frame's channels standardised: minus their mean, over their standard
    deviation, so a run's exposure and lighting cancel out) or "local" (each pixel minus the
    mean of the 9x9 neighbourhood around it, over its spread: SeqSLAM's patch normalisation as
    a sliding window, which also cancels light that falls off across the image)."""
    unit_embedding: bool = False
    """Scale every Conv embedding to unit length, so the memory layer's distances stay on one
    scale in places the model never saw."""
    head: Head = "siamese"
    """"siamese" (the MCN and its ablations) or "classifier" (the naive baseline: a Conv-k
    classifier with one class per section end, scored by cosine similarity at test time)."""
    classes: int = 0
    """Naive classifier: number of section-end classes (filled in by training)."""
    label: str = ""
    """A display name (`name` derives one from the fields when empty)."""

    def __post_init__(self) -> None:
        self.validate()

    # --- derived sizes -------------------------------------------------------------------------
    @property
    def pixels(self) -> int:
        return self.channels * self.height * self.width

    @property
    def conv_features(self) -> int:
        """Features after the conv blocks (1152 for the paper's model)."""
        side = pooled_size(self.height, self.layers) * pooled_size(self.width, self.layers)
        return side * self.filters

    @property
    def frame_features(self) -> int:
        """Width of `embed()`'s output: one vector per frame."""
        return self.embedding if self.extractor == "conv2d" else self.pixels

    @property
    def steps(self) -> int:
        """Time steps the memory layer compares (10, or fewer after 3-D pooling)."""
        if self.extractor == "conv3d":
            return conv3d_time_steps(self.window, self.layers)
        return self.window

    @property
    def step_features(self) -> int:
        """Width of one compared embedding (after the 3-D extractor when there is one)."""
        return self.embedding if self.extractor in ("conv2d", "conv3d") else self.pixels

    @property
    def memory_terms(self) -> tuple[tuple[str, bool], ...]:
        return parse_memory(self.memory)

    @property
    def memory_features(self) -> int:
        """Features per time step that the differentiator reads (20 for l1cross+l2cross)."""
        terms = self.memory_terms
        if not terms:
            return 2 * self.step_features
        width = 0
        for name, cross in terms:
            per_pair = self.step_features if name in VECTOR_DISTANCES else 1
            width += per_pair * (self.steps if cross else 1)
        return width

    @property
    def name(self) -> str:
        """The detector's display name: `label`, or one derived from the non-default fields."""
        if self.label:
            return self.label
        if self.head == "classifier":
            return "naive-classifier"
        defaults = MCNConfig()
        changed = [
            f"{f.name}={getattr(self, f.name)}"
            for f in dataclasses.fields(self)
            if f.name not in ("differentiator", "classes", "label")
            and getattr(self, f.name) != getattr(defaults, f.name)
        ]
        base = f"mcn-{self.differentiator}"
        return f"{base}({','.join(changed)})" if changed else base

    # --- checks --------------------------------------------------------------------------------
    def validate(self) -> None:
        """Raise `TrainError` naming the field when the combination cannot be built."""
        _check_choice("extractor", self.extractor, EXTRACTORS)
        _check_choice("differentiator", self.differentiator, DIFFERENTIATORS)
        _check_choice("head", self.head, get_args(Head))
        _check_choice("input_norm", self.input_norm, get_args(InputNorm))
        if self.extractor != "conv2d" and (self.input_norm != "none" or self.unit_embedding):
            raise TrainError(
                "model config: input_norm and unit_embedding belong to the Conv extractor "
                f"(extractor='conv2d'), not {self.extractor!r}"
            )
        for name in ("layers", "kernel", "filters", "embedding", "channels", "height", "width"):
            if getattr(self, name) < 1:
                raise TrainError(f"model config: {name} must be >= 1, got {getattr(self, name)}")
        if self.window < 2:
            raise TrainError(f"model config: window must be >= 2 frames, got {self.window}")
        if self.hidden < 1 or self.transformer_dim < 1 or self.time_kernel < 1:
            raise TrainError("model config: hidden, transformer_dim and time_kernel must be >= 1")
        if self.transformer_dim % self.transformer_heads:
            raise TrainError(
                f"model config: transformer_heads={self.transformer_heads} must divide "
                f"transformer_dim={self.transformer_dim}"
            )
        terms = parse_memory(self.memory)
        if self.differentiator == "threshold" and terms != (("cossim", False),):
            raise TrainError(
                f"model config: differentiator 'threshold' (remDIF) reads a cosine similarity; "
                f"set memory='cossim', not {self.memory!r}"
            )
        if self.head == "classifier":
            if self.extractor != "conv2d" or self.differentiator != "threshold":
                raise TrainError(
                    "model config: the naive classifier (head='classifier') needs "
                    "extractor='conv2d', memory='cossim' and differentiator='threshold'; "
                    "use model_preset('naive')"
                )
            if self.classes < 0:
                raise TrainError(f"model config: classes must be >= 0, got {self.classes}")
        if self.extractor == "conv3d" and conv3d_time_steps(self.window, self.layers) < 1:
            raise TrainError("model config: the 3-D extractor pools the window away")

    # --- serialisation -------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        data["dense_units"] = list(self.dense_units)
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> MCNConfig:
        data = dict(data)
        if "dense_units" in data:
            data["dense_units"] = tuple(int(u) for u in data["dense_units"])
        return _from_dict(cls, data, "model config")


PRESETS: Final[dict[str, dict[str, Any]]] = {
    "lstm": {},
    "rnn": {"differentiator": "rnn"},
    "dense": {"differentiator": "dense"},
    "transformer": {"differentiator": "transformer"},
    "conv3d": {"extractor": "conv3d", "differentiator": "dense", "label": "conv3d"},
    "remFE": {"extractor": "none", "label": "remFE"},
    "remMEM": {"memory": NO_MEMORY, "label": "remMEM"},
    "remDIF": {"memory": "cossim", "differentiator": "threshold", "label": "remDIF"},
    "naive": {
        "head": "classifier",
        "memory": "cossim",
        "differentiator": "threshold",
        "label": "naive-classifier",
    },
}
"""`--model` names: the paper's variants (docs/spec.md §6). Any field can still be overridden."""


def model_preset(name: str, **overrides: Any) -> MCNConfig:
    """The `MCNConfig` of a named variant (see `PRESETS`), with field overrides."""
    key = {k.lower(): k for k in PRESETS}.get(name.lower())
    if key is None:
        raise TrainError(f"unknown model {name!r}; choose one of {', '.join(PRESETS)}")
    check_keys(overrides, field_names(MCNConfig), f"model {key}", error=TrainError)
    return MCNConfig(**{**PRESETS[key], **overrides})


def _check_choice(name: str, value: object, choices: tuple[object, ...]) -> None:
    check_choice(name, value, choices, error=TrainError)


def _from_dict(cls: type[_T], data: dict[str, Any], what: str) -> _T:
    return config_from_dict(cls, data, what, error=TrainError)
