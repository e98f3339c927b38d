"""Strict conversion of TOML tables into frozen dataclasses, with errors a user can act on.

Every configuration a user writes (scenarios, parameter files, later the
gateway's config) goes through :func:`build`. A key that is unknown, missing,
of the wrong type or out of its range raises :class:`ConfigError` naming the
file, the dotted key and what was expected; an unknown key that looks like a
known one (``duration_ms`` for ``duration_s``) gets a suggestion, which is how a
wrong unit shows up, since every key carries its unit.

Ranges live on the dataclass fields: ``field(metadata=bounds(gt=0))``.
"""

from __future__ import annotations

import dataclasses
import difflib
import enum
import math
import operator
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from railobs.units import unit_words

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration value a user must fix: names the file, the key and the expectation."""

    def __init__(self, source: str, key: str, message: str) -> None:
        self.source = source
        self.key = key
        self.message = message
        where = f"{source}: {key}" if key else source
        super().__init__(f"{where}: {message}")

    def __reduce__(self) -> tuple[type[ConfigError], tuple[str, str, str]]:
        """Rebuilt from its three parts: a sweep's worker process hands it back whole."""
        return ConfigError, (self.source, self.key, self.message)


def bounds(
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    infinite: bool = False,
) -> dict[str, float]:
    """Field metadata for a numeric range: ``field(metadata=bounds(gt=0))``;
    ``infinite=True`` also takes ``inf`` (where it means "never", as a time constant)."""
    limits = {"gt": gt, "ge": ge, "lt": lt, "le": le}
    metadata = {name: value for name, value in limits.items() if value is not None}
    return {**metadata, INFINITE: 1.0} if infinite else metadata


INFINITE = "infinite"
"""The metadata key of a number that may be ``inf``."""


def positive_seconds(text: str) -> float:
    """A command line's duration: finite and above zero (argparse names the option)."""
    value = float(text)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"not a positive number of seconds: {text}")
    return value


MAX_TOML_BYTES = 1024 * 1024
"""No configuration, scenario or parameter file of ours comes near this; a larger input (a
device such as ``/dev/zero``, a log passed by mistake) is refused before it is read whole."""


def read_text_file(path: Path) -> str:
    """A configuration file's text, or a :class:`ConfigError` saying why it has none.

    UTF-8, with or without a byte-order mark (editors on Windows write one); at most
    :data:`MAX_TOML_BYTES`.
    """
    try:
        with path.open("rb") as handle:
            raw = handle.read(MAX_TOML_BYTES + 1)
    except OSError as error:
        raise ConfigError(str(path), "", f"cannot be read: {error.strerror}") from error
    except ValueError:  # a NUL in the name
        raise ConfigError(repr(str(path)), "", "not a file name") from None
    if len(raw) > MAX_TOML_BYTES:
        raise ConfigError(str(path), "", f"larger than {MAX_TOML_BYTES} bytes: not a TOML file")
    try:
        return raw.decode("utf-8").removeprefix("\ufeff")
    except UnicodeDecodeError as error:
        raise ConfigError(
            str(path), "", f"not UTF-8 text (byte 0x{raw[error.start]:02x} at offset {error.start})"
        ) from None


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """TOML text as tables, a syntax error as a :class:`ConfigError` naming ``source``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(source, "", f"not valid TOML: {error}") from error


def load_toml(path: Path) -> dict[str, Any]:
    """Read and parse a TOML file; every way it can be wrong is a :class:`ConfigError`."""
    return parse_toml(read_text_file(path), str(path))


def build(cls: type[T], data: Mapping[str, Any], *, source: str, prefix: str = "") -> T:
    """Build dataclass ``cls`` from ``data``, strictly.

    Fields with defaults may be left out; every other key must be a field.
    Nested dataclasses are built from nested tables.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(source, prefix, f"expected a table, got {_describe(data)}")
    hints = typing.get_type_hints(cls)
    # ``cls`` is a dataclass type; typeshed's fields() takes only a DataclassInstance's type.
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    for key in data:
        if key not in fields:
            raise ConfigError(source, _join(prefix, key), _unknown_key_message(key, fields))
    values: dict[str, Any] = {}
    for name, spec in fields.items():
        key = _join(prefix, name)
        if name not in data:
            if spec.default is dataclasses.MISSING and spec.default_factory is dataclasses.MISSING:
                raise ConfigError(
                    source, key, f"missing; expected {_expectation(hints[name], name)}"
                )
            continue
        value = data[name]
        if spec.metadata.get(INFINITE) and value == math.inf:
            values[name] = math.inf
        else:
            values[name] = _convert(hints[name], value, source=source, key=key, name=name)
        _check_bounds(spec.metadata, values[name], source=source, key=key)
    return cls(**values)


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


def _unknown_key_message(key: str, fields: Mapping[str, dataclasses.Field[Any]]) -> str:
    known = sorted(fields)
    close = difflib.get_close_matches(key, known, n=1, cutoff=0.6)
    hint = f"; did you mean '{close[0]}'?" if close else ""
    unit = unit_words(close[0]) if close else None
    unit_hint = f" (in {unit})" if unit and close and close[0] != key else ""
    return f"unknown key{hint}{unit_hint} known keys: {', '.join(known)}"


def _describe(value: Any) -> str:
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, list):
        return "a list"
    return f"{type(value).__name__} {value!r}"


def _expectation(hint: Any, name: str) -> str:
    origin = typing.get_origin(hint)
    unit = unit_words(name)
    unit_text = f" in {unit}" if unit else ""
    if hint is float:
        return f"a number{unit_text}"
    if hint is int:
        return "a whole number"
    if hint is bool:
        return "true or false"
    if hint is str:
        return "a string"
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        return "one of " + ", ".join(repr(m.value) for m in hint)
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        return "a table"
    if origin is tuple:
        return f"a list of {_expectation(typing.get_args(hint)[0], name)}s"
    if origin in (typing.Union, types.UnionType):
        options = [a for a in typing.get_args(hint) if a is not type(None)]
        return _expectation(options[0], name) + " (optional)"
    return str(hint)


def _convert(hint: Any, value: Any, *, source: str, key: str, name: str) -> Any:
    origin = typing.get_origin(hint)
    wrong = ConfigError(source, key, f"expected {_expectation(hint, name)}, got {_describe(value)}")
    if origin in (typing.Union, types.UnionType):
        options = [a for a in typing.get_args(hint) if a is not type(None)]
        return _convert(options[0], value, source=source, key=key, name=name)
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise wrong
        if not math.isfinite(value):
            raise ConfigError(source, key, f"expected a finite number, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise wrong
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise wrong
        return value
    if hint is str:
        if not isinstance(value, str):
            raise wrong
        return value
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        try:
            return hint(value)
        except ValueError:
            raise wrong from None
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        return build(hint, value, source=source, prefix=key)
    if origin is tuple:
        if not isinstance(value, list):
            raise wrong
        (item,) = [a for a in typing.get_args(hint) if a is not Ellipsis]
        return tuple(
            _convert(item, element, source=source, key=f"{key}[{i}]", name=name)
            for i, element in enumerate(value)
        )
    raise TypeError(f"config field {key} has an unsupported type {hint!r}")


def _check_bounds(metadata: Mapping[str, Any], value: Any, *, source: str, key: str) -> None:
    items = value if isinstance(value, tuple) else (value,)
    for item in items:
        if not isinstance(item, int | float):
            return
        checks = (
            ("gt", operator.gt, "greater than"),
            ("ge", operator.ge, "at least"),
            ("lt", operator.lt, "less than"),
            ("le", operator.le, "at most"),
        )
        for name, passes, words in checks:
            if name in metadata and not passes(item, metadata[name]):
                raise ConfigError(source, key, f"must be {words} {metadata[name]}, got {item!r}")
