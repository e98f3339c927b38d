"""Plant parameter files: every value with where it comes from.

A parameter file is TOML whose every leaf is a table with a ``value`` and
exactly one of ``source`` (where a paper or standard gives it) or ``assumed``
(why we chose it, since no paper does)::

    wheel_radius_m = { value = 0.1, source = "paper 1, Table 1" }
    normal_force_n = { value = 85.0, assumed = "gives the ~23 N of paper 1 Fig. 3" }

Scenarios override values with plain numbers under ``[plant]``; the merged
result is built strictly into the plant's frozen dataclass.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, TypeVar

from railobs.config import ConfigError, build, load_toml

T = TypeVar("T")

PROVENANCE_KEYS = ("source", "assumed")


@dataclass(frozen=True)
class Provenance:
    """Where one parameter value comes from."""

    key: str
    value: Any
    assumed: bool
    reason: str


def bundled_path(name: str) -> Path:
    """The path of a parameter file shipped with railobs (``running_gear`` etc.)."""
    return Path(str(resources.files("railobs") / "params" / f"{name}.toml"))


def read_parameter_file(path: Path) -> tuple[dict[str, Any], list[Provenance]]:
    """Values and provenance of a parameter file; a leaf without its reason is an error."""
    document = load_toml(path)
    provenance: list[Provenance] = []
    values = _unwrap(document, source=str(path), prefix="", provenance=provenance)
    return values, provenance


def load_parameters(
    cls: type[T],
    path: Path,
    overrides: Mapping[str, Any] | None = None,
    *,
    overrides_source: str = "",
    overrides_prefix: str = "",
) -> T:
    """Build ``cls`` from a parameter file with plain-valued ``overrides`` merged over it.

    Errors name ``overrides_source`` and keys under ``overrides_prefix`` (a
    scenario's ``plant.`` table) when overrides are given, else the file.
    """
    values, _ = read_parameter_file(path)
    source, prefix = str(path), ""
    if overrides:
        source, prefix = overrides_source or str(path), overrides_prefix
        _check_override_keys(values, overrides, source=source, prefix=prefix)
        values = merge_tables(values, overrides)
    return build(cls, values, source=source, prefix=prefix)


def _unwrap(
    table: Mapping[str, Any], *, source: str, prefix: str, provenance: list[Provenance]
) -> dict[str, Any]:
    values: dict[str, Any] = {}
    for key, entry in table.items():
        dotted = f"{prefix}.{key}" if prefix else key
        if not isinstance(entry, Mapping):
            raise ConfigError(source, dotted, "expected { value = ..., source|assumed = ... }")
        if "value" not in entry:
            values[key] = _unwrap(entry, source=source, prefix=dotted, provenance=provenance)
            continue
        reasons = [name for name in PROVENANCE_KEYS if name in entry]
        extra = set(entry) - {"value", *PROVENANCE_KEYS}
        if len(reasons) != 1 or extra:
            raise ConfigError(
                source, dotted, "expected exactly 'value' and one of 'source' or 'assumed'"
            )
        reason = str(entry[reasons[0]])
        provenance.append(Provenance(dotted, entry["value"], reasons[0] == "assumed", reason))
        values[key] = entry["value"]
    return values


MAX_OVERRIDE_FACTOR = 1000.0
"""An override (a scenario's ``[plant]`` table) more than three decades from the bundled value
is refused: a mass in grams, a torque in kN m, or 1e300, which would run "successfully"."""


def _check_override_keys(
    base: Mapping[str, Any], overrides: Mapping[str, Any], *, source: str, prefix: str
) -> None:
    """Overrides may only name keys the parameter file has (``build`` checks the types)."""
    for key, value in overrides.items():
        dotted = f"{prefix}.{key}" if prefix else key
        if key not in base:
            # Let build() produce the message with its suggestion.
            continue
        if isinstance(value, Mapping) != isinstance(base[key], Mapping):
            kind = "a table" if isinstance(base[key], Mapping) else "a plain value"
            raise ConfigError(source, dotted, f"expected {kind}")
        if isinstance(value, Mapping):
            _check_override_keys(base[key], value, source=source, prefix=dotted)
        elif _is_real(value) and _is_real(base[key]) and base[key] != 0 and value != 0:
            ratio = abs(value / base[key])
            if not 1.0 / MAX_OVERRIDE_FACTOR <= ratio <= MAX_OVERRIDE_FACTOR:
                raise ConfigError(
                    source,
                    dotted,
                    f"{value:g} is more than {MAX_OVERRIDE_FACTOR:g} times off the bundled "
                    f"{base[key]:g} (a unit mistake?); a parameter file of your own may go further",
                )


def _is_real(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def merge_tables(base: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``overrides`` laid over it, nested tables merged key by key."""
    merged = dict(base)
    for key, value in overrides.items():
        if isinstance(value, Mapping) and isinstance(merged.get(key), Mapping):
            merged[key] = merge_tables(merged[key], value)
        else:
            merged[key] = value
    return merged
