"""What every config dataclass of the package shares: its error, the checks of its numbers, and its
round trip through JSON.

Each config is a frozen dataclass whose fields carry a docstring each and whose ``__post_init__``
validates it, so a config that exists is a valid one.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import typing
from typing import Any, Mapping


class ConfigError(ValueError):
    """A configuration value is out of range; the message names the field."""


def check_numbers(config: Any) -> None:
    """Every ``float``, ``int`` and tuple-of-float field of a config dataclass holds finite numbers.

    Run first in ``__post_init__``: a range test such as ``not x > 0`` lets NaN through (or, for
    ``inf``, passes it), and a string from ``--env field=abc`` would fail inside a comparison with
    a message that does not say what the field needs.
    """
    for field in dataclasses.fields(config):
        kind = str(field.type).replace(" ", "")
        value = getattr(config, field.name)
        if kind == "float|None" and value is None:
            continue
        if kind in ("float", "float|None", "int"):
            values = (value,)
        elif kind.startswith("tuple[float"):
            if not isinstance(value, tuple):
                raise ConfigError(f"{field.name} needs a list of numbers, got {value!r}")
            values = value
        else:
            continue
        for v in values:
            if kind == "int":
                if not isinstance(v, int) or isinstance(v, bool):
                    raise ConfigError(f"{field.name} needs an integer, got {value!r}")
            elif not isinstance(v, (int, float)) or isinstance(v, bool):
                what = "numbers" if isinstance(value, tuple) else "a number"
                raise ConfigError(f"{field.name} needs {what}, got {value!r}")
            elif not math.isfinite(v):
                what = "hold finite numbers" if isinstance(value, tuple) else "be a finite number"
                raise ConfigError(f"{field.name} must {what}, got {value!r}")


def check_bools(config: Any) -> None:
    """Every ``bool`` field holds True or False (not 1, "yes" or "False")."""
    for field in dataclasses.fields(config):
        if field.type == "bool" and not isinstance(getattr(config, field.name), bool):
            raise ConfigError(f"{field.name} must be True or False, got {getattr(config, field.name)!r}")


@functools.lru_cache(maxsize=None)
def literal_choices(cls: type) -> dict[str, tuple]:
    """``{field: its values}`` for every ``Literal[...]`` field of a dataclass."""
    return {name: typing.get_args(hint) for name, hint in typing.get_type_hints(cls).items()
            if typing.get_origin(hint) is typing.Literal}


def check_choices(config: Any) -> None:
    """Every ``Literal[...]`` field holds one of its values."""
    for name, choices in literal_choices(type(config)).items():
        if getattr(config, name) not in choices:
            allowed = " or ".join(map(repr, choices)) if len(choices) == 2 else f"one of {choices}"
            raise ConfigError(f"{name} must be {allowed}, got {getattr(config, name)!r}")


def check_positive(config: Any, *names: str) -> None:
    """Each named field is > 0."""
    for name in names:
        value = getattr(config, name)
        if not value > 0:
            raise ConfigError(f"{name} must be > 0, got {value}")


def check_non_negative(config: Any, *names: str) -> None:
    """Each named field (or every entry of a tuple field) is >= 0."""
    for name in names:
        value = getattr(config, name)
        if any(v < 0 for v in (value if isinstance(value, tuple) else (value,))):
            raise ConfigError(f"{name} must be >= 0, got {value}")


def field_names(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))


def to_json(config: Any) -> dict:
    """A config dataclass as a JSON-ready dict (nested configs as nested dicts, tuples as lists
    once written)."""
    return dataclasses.asdict(config)


def from_json(cls: type, data: Mapping[str, Any]) -> Any:
    """The config ``cls`` of a dict written by :func:`to_json`: lists back to tuples, nested config
    fields from their own dicts. ``ConfigError`` names an unknown field, since a field this
    version does not know would be silently lost."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{cls.__name__} needs an object of fields, got {data!r}")
    unknown = sorted(set(data) - set(field_names(cls)))
    if unknown:
        raise ConfigError(f"unknown {cls.__name__} field(s): {', '.join(unknown)}")
    hints = typing.get_type_hints(cls)
    values = {}
    for name, value in data.items():
        if dataclasses.is_dataclass(hints[name]):
            value = from_json(hints[name], value)
        elif isinstance(value, list):
            value = tuple(value)
        values[name] = value
    return cls(**values)
