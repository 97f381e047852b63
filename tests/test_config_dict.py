"""The strict config helpers every stage's ``from_dict`` uses (`drivelog.config_dict`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import pytest

from drivelog.config_dict import check_choice, config_from_dict, enum_choice, typed_fields
from drivelog.errors import LabelError, TrainError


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
    with pytest.raises(TrainError, match=r"inner: unknown field\(s\) colour, wide; written by"):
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
        ({"colour": "red", "wide": 1}, r"cfg: unknown key\(s\) wide; known keys are flag, count"),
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
