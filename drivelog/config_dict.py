"""Strict ``from_dict`` for the stages' frozen config dataclasses: one rule for every config.

Configs are written into every output (checkpoints, manifests, MCAP metadata, ``meta/info.json``)
and read back with ``from_dict``; a key the config does not know (written by a newer drivelog, or
a typo in a TOML file) is an error that names it, where it was read and the valid keys, never
dropped in silence. Missing keys take their defaults, so an output written before an option
existed still reads. Each helper raises the caller's stage error (``error=``), so a stage's
messages stay its own:

- `check_keys`: every key of a mapping is a valid one, else one message for all configs
  (``WHAT: unknown key(s) A, B; valid keys are ...``); every ``from_dict`` and every TOML table
  goes through it;
- `check_choice`: a field's value is one of its choices;
- `enum_choice`: a string as a member of an enum, or an error listing the members;
- `config_from_dict`: ``cls(**data)`` once every key is a field (the train and navigate configs,
  whose ``__post_init__`` checks the values);
- `typed_fields`: a mapping's entries checked against the types of the fields' defaults (bool,
  int, finite float, str, enum, tuple), for configs read from hand-written files (label,
  simulate); a field whose default is a dataclass is passed through for the caller to build.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from enum import Enum
from typing import Any, Final, TypeVar

from drivelog.errors import DrivelogError

_T = TypeVar("_T")
_E = TypeVar("_E", bound=Enum)


def field_names(cls: type[Any]) -> tuple[str, ...]:
    """The field names of dataclass ``cls``, in declaration order."""
    return tuple(f.name for f in dataclasses.fields(cls))


def check_keys(
    data: Mapping[Any, Any],
    valid: Iterable[str],
    what: str,
    *,
    error: type[DrivelogError],
    hint: str = "",
) -> None:
    """Raise ``error`` unless every key of ``data`` is in ``valid``.

    ``what`` says what was read and from where (``"[pairs] in run.toml"``, ``"PATH: train
    config"``); the message lists the unknown keys and then every valid one, in ``valid``'s order,
    and ends with ``hint`` when given."""
    names = tuple(valid)
    unknown = sorted((k for k in data if k not in names), key=str)
    if unknown:
        tail = f"; {hint}" if hint else ""
        raise error(
            f"{what}: unknown key(s) {', '.join(map(str, unknown))}; "
            f"valid keys are {', '.join(names)}{tail}"
        )


def check_choice(
    name: str, value: object, choices: tuple[object, ...], *, error: type[DrivelogError]
) -> None:
    """Raise ``error`` unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise error(f"config: {name} must be one of {', '.join(map(str, choices))}, got {value!r}")


def enum_choice(cls: type[_E], name: str, value: object, *, error: type[DrivelogError]) -> _E:
    """``cls(str(value))``, or ``error`` naming the field and the members."""
    try:
        return cls(str(value))
    except ValueError as err:
        choices = ", ".join(str(member.value) for member in cls)
        raise error(f"{name} must be one of {choices}, got {value!r}") from err


NEWER_DRIVELOG: Final = "written by a newer drivelog? upgrade drivelog or retrain"
"""`config_from_dict`'s hint: its configs are read back from checkpoints."""


def config_from_dict(
    cls: type[_T],
    data: Mapping[str, Any],
    what: str,
    *,
    error: type[DrivelogError],
    hint: str = NEWER_DRIVELOG,
) -> _T:
    """``cls(**data)``; a key that is no field of ``cls`` (`check_keys`), or a constructor's
    `TypeError`, is ``error`` (``what: ...``)."""
    check_keys(data, field_names(cls), what, error=error, hint=hint)
    try:
        return cls(**data)
    except TypeError as err:
        raise error(f"{what}: {err}") from err


def typed_fields(
    cls: type[Any],
    data: object,
    what: str,
    *,
    error: type[DrivelogError],
    item: str | None = None,
) -> dict[str, Any]:
    """The entries of mapping ``data``, each checked against the default of its field of
    dataclass ``cls`` (missing keys are left to the defaults). Errors: ``what must be a
    mapping``, ``what: unknown key(s) ...``, ``item NAME = VALUE should be TYPE (default ...)``
    (``item`` defaults to ``what``)."""
    if not isinstance(data, Mapping):
        raise error(f"{what} must be a mapping, got {type(data).__name__}")
    defaults = cls()
    check_keys(data, field_names(cls), what, error=error)
    return {
        name: _typed(item or what, name, value, getattr(defaults, name), error)
        for name, value in data.items()
    }


def _typed(  # noqa: PLR0911 - a return a type
    what: str, name: str, value: Any, default: Any, error: type[DrivelogError]
) -> Any:
    wrong = error(
        f"{what} {name} = {value!r} should be {type(default).__name__} (default {default!r})"
    )
    if dataclasses.is_dataclass(default):
        return value  # a nested config: the caller builds it from its own fields
    if isinstance(default, Enum):
        if not isinstance(value, str):
            raise wrong
        return enum_choice(type(default), name, value, error=error)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise wrong
        return value
    if isinstance(default, tuple):
        if not isinstance(value, list | tuple) or len(value) != len(default):
            raise wrong
        return tuple(_typed(what, name, v, d, error) for v, d in zip(value, default, strict=True))
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise wrong
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise wrong
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise wrong
        if not math.isfinite(value):
            raise wrong
        return float(value)
    raise wrong
