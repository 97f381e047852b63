"""The strict config helpers every stage's ``from_dict`` uses (`drivelog.config_dict`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any

import pytest

from drivelog.config_dict import (
    check_choice,
    check_keys,
    config_from_dict,
    enum_choice,
    field_names,
    typed_fields,
)
from drivelog.errors import (
    DrivelogError,
    IngestError,
    LabelError,
    PairsError,
    PipelineError,
    SimulateError,
    TrainError,
)


class Colour(StrEnum):
    RED = "red"
    BLUE = "blue"


@dataclass(frozen=True)
class Inner:
    size: int = 1


@dataclass(frozen=True)
class Config:
    flag: bool = False
    count: int = 2
    scale: float = 1.0
    name: str = "x"
    colour: Colour = Colour.RED
    pair: tuple[float, float] = (0.0, 1.0)
    inner: Inner = field(default_factory=Inner)


def test_check_choice_and_enum_choice_name_the_choices() -> None:
    check_choice("loss", "l1", ("mse", "l1"), error=TrainError)
    with pytest.raises(TrainError, match=r"config: loss must be one of mse, l1, got 'l2'"):
        check_choice("loss", "l2", ("mse", "l1"), error=TrainError)
    assert enum_choice(Colour, "colour", "blue", error=LabelError) is Colour.BLUE
    with pytest.raises(LabelError, match=r"colour must be one of red, blue, got 'green'"):
        enum_choice(Colour, "colour", "green", error=LabelError)


def test_config_from_dict_refuses_unknown_fields() -> None:
    assert config_from_dict(Inner, {"size": 3}, "inner", error=TrainError) == Inner(3)
    with pytest.raises(
        TrainError, match=r"inner: unknown key\(s\) colour, wide; valid keys are size; written by"
    ):
        config_from_dict(Inner, {"wide": 1, "colour": 2}, "inner", error=TrainError)


def test_typed_fields_checks_each_value_against_its_default() -> None:
    values = typed_fields(
        Config,
        {"flag": True, "scale": 2, "colour": "blue", "pair": [1, 2], "inner": {"size": 4}},
        "cfg",
        error=LabelError,
    )
    assert values == {
        "flag": True,
        "scale": 2.0,
        "colour": Colour.BLUE,
        "pair": (1.0, 2.0),
        "inner": {"size": 4},  # a nested config is the caller's to build
    }
    assert isinstance(values["scale"], float)


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ([1], r"cfg must be a mapping, got list"),
        ({"colour": "red", "wide": 1}, r"cfg: unknown key\(s\) wide; valid keys are flag, count"),
        ({"flag": 1}, r"item flag = 1 should be bool \(default False\)"),
        ({"count": True}, r"item count = True should be int"),
        ({"count": 2.0}, r"item count = 2.0 should be int"),
        ({"scale": float("inf")}, r"item scale = inf should be float"),
        ({"name": 3}, r"item name = 3 should be str"),
        ({"colour": 1}, r"item colour = 1 should be Colour"),
        ({"colour": "green"}, r"colour must be one of red, blue"),
        ({"pair": [1.0]}, r"item pair = \[1.0\] should be tuple"),
    ],
)
def test_typed_fields_errors_name_the_key(data: object, message: str) -> None:
    with pytest.raises(LabelError, match=message):
        typed_fields(Config, data, "cfg", error=LabelError, item="item")


# --- every stage's config: one rule --------------------------------------------------------------


def _config_classes() -> list[tuple[type[Any], type[DrivelogError]]]:
    from drivelog.ingest.config import IngestConfig, TopicMapping
    from drivelog.label.config import LabelConfig
    from drivelog.model.config import MCNConfig
    from drivelog.navigate.config import SteerModelConfig, SteerTrainConfig
    from drivelog.pairs.config import PairsConfig
    from drivelog.simulate.config import SimConfig
    from drivelog.train.config import TrainConfig

    return [
        (IngestConfig, IngestError),
        (TopicMapping, IngestError),
        (LabelConfig, LabelError),
        (PairsConfig, PairsError),
        (SimConfig, SimulateError),
        (MCNConfig, TrainError),
        (TrainConfig, TrainError),
        (SteerModelConfig, TrainError),
        (SteerTrainConfig, TrainError),
    ]


@pytest.mark.parametrize(("cls", "error"), _config_classes(), ids=lambda c: c.__name__)
def test_every_config_refuses_an_unknown_key_listing_the_valid_ones(
    cls: type[Any], error: type[DrivelogError]
) -> None:
    default = cls()
    assert cls.from_dict(default.to_dict()) == default  # what it writes, it reads
    assert cls.from_dict({}) == default  # missing keys: the defaults (older outputs)
    with pytest.raises(error) as caught:
        cls.from_dict({**default.to_dict(), "smoth_frames": 3})
    message = str(caught.value)
    assert "\n" not in message
    assert "unknown key(s) smoth_frames; valid keys are " + ", ".join(field_names(cls)) in message


def test_check_keys_lists_every_unknown_key_then_the_valid_ones_and_the_hint() -> None:
    check_keys({"a": 1}, ("a", "b"), "t", error=LabelError)
    with pytest.raises(
        LabelError,
        match=r"^run.toml \[x\]: unknown key\(s\) c, d; valid keys "
        r"are b, a; fix it$",
    ):
        check_keys(
            {"d": 1, "a": 2, "c": 3}, ("b", "a"), "run.toml [x]", error=LabelError, hint="fix it"
        )


def test_pairs_config_was_silent_about_unknown_keys_and_now_names_them() -> None:
    from drivelog.pairs.config import PairsConfig

    stored = PairsConfig(seed=3).to_dict()
    del stored["positive_lead"]  # a manifest written before --positive-lead existed
    assert PairsConfig.from_dict(stored) == PairsConfig(seed=3)
    with pytest.raises(PairsError, match=r"pairs config: unknown key\(s\) sed; valid keys are"):
        PairsConfig.from_dict({"sed": 3})
    with pytest.raises(PairsError, match=r"pairs config seed = '3' should be int \(default 0\)"):
        PairsConfig.from_dict({"seed": "3"})
    with pytest.raises(PairsError, match=r"augment = 3 should be a list of augmenters"):
        PairsConfig.from_dict({"augment": 3})
    assert PairsConfig.from_dict({"augment": "crop,mirror"}).augment == ("mirror", "crop")
    assert PairsConfig.from_dict({"augment": ["crop"]}).augment == ("crop",)


def test_a_pipeline_file_names_itself_the_table_and_the_valid_keys(tmp_path: Path) -> None:
    from drivelog.pipeline import load_config

    config = tmp_path / "run.toml"
    config.write_text("[simulate.train]\ncourses = 1\n[pairs]\nsed = 3\n")
    with pytest.raises(PipelineError) as caught:
        load_config(config)
    assert str(caught.value).startswith(
        f"{config}: [pairs]: unknown key(s) sed; valid keys are height, width, augment"
    )
    config.write_text("[simulate.train]\ncourses = 1\n[train]\nepoch = 3\n")
    with pytest.raises(
        PipelineError, match=r"\[train\]: unknown key\(s\) epoch; .*, model_options, members$"
    ):
        load_config(config)


def test_a_model_presets_options_are_checked_like_a_config() -> None:
    from drivelog.model.config import model_preset

    assert model_preset("lstm", layers=5).layers == 5
    with pytest.raises(TrainError, match=r"^model lstm: unknown key\(s\) layerz; valid keys are"):
        model_preset("lstm", layerz=5)
