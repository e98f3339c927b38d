"""Units: the one table that reads a unit off a name's suffix, and the constants between units.

A quantity's name ends in its unit (``omega_lr_radps``, ``creep_force_n``); a name with no
unit suffix is dimensionless. :data:`SUFFIX_WORDS` spells each suffix out for parameter
tables and error messages, :func:`unit_symbol` gives its symbol for payloads and signals.
"""

from __future__ import annotations

KMH_PER_MPS = 3.6
"""km/h in one m/s."""

SUFFIX_SYMBOLS = (
    ("_radps", "rad/s"), ("_mps", "m/s"), ("_mps2", "m/s^2"), ("_nm", "N.m"), ("_n", "N"),
    ("_bar", "bar"), ("_kg", "kg"),
)  # fmt: skip
"""A channel's or estimate's unit symbol by its name's suffix, checked in this order."""
DIMENSIONLESS = "1"
"""The unit of a pure number (SI writes 1)."""

SUFFIX_WORDS = {
    "_s": "seconds",
    "_hz": "hertz",
    "_mps": "metres per second",
    "_kmh": "kilometres per hour",
    "_radps": "radians per second",
    "_radps2": "radians per second squared",
    "_mps2": "metres per second squared",
    "_m": "metres",
    "_m2": "square metres",
    "_n": "newtons",
    "_nm": "newton metres",
    "_kg": "kilograms",
    "_kgm2": "kilogram square metres",
    "_bar": "bar",
    "_pa": "pascals",
    "_w": "watts",
    "_per_m": "per metre",
    "_s_per_m": "seconds per metre",
}
"""Every unit suffix a parameter, channel or estimate name may end in, spelt out."""


def unit_symbol(name: str) -> str:
    """The unit symbol of a channel or estimate ``name`` (:data:`DIMENSIONLESS` if none)."""
    for suffix, symbol in SUFFIX_SYMBOLS:
        if name.endswith(suffix):
            return symbol
    return DIMENSIONLESS


def unit_words(name: str) -> str | None:
    """The unit a name's suffix names, in words, longest suffix first (``_s_per_m`` before
    ``_m``); None if it names none."""
    for suffix in sorted(SUFFIX_WORDS, key=len, reverse=True):
        if name.endswith(suffix):
            return SUFFIX_WORDS[suffix]
    return None
