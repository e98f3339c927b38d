"""How every view draws an observer's estimates: the families they fall into by name (one panel
a family), and each estimate's drawable line, ±2 sigma band and not-valid stretches.

The browser dashboard, the terminal monitor's ``--plot`` and the offline figures
(``railobs eval --plot``, the demo's) all draw through these, so they show the same truth: a
value only where it was valid, with its band, and the stretches where it was not marked.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from railobs.arrays import FloatArray

BAND_SIGMAS = 2.0


@dataclass(frozen=True)
class Family:
    """Estimates drawn in one panel: those whose names start or end as given."""

    title: str
    prefixes: tuple[str, ...] = ()
    suffixes: tuple[str, ...] = ()

    def holds(self, name: str) -> bool:
        return name.startswith(self.prefixes) or name.endswith(self.suffixes)


FAMILIES = (
    Family("wheel and roller speeds, rad/s", suffixes=("_radps",)),
    Family("speeds, m/s", suffixes=("_mps",)),
    Family("friction coefficient (dashed: utilised adhesion)", prefixes=("mu_", "adhesion_")),
    Family("creep forces, N", prefixes=("creep_force_",)),
    Family("wheel radius off the model's, 1", prefixes=("radius_correction_",)),
    Family("train mass, kg", suffixes=("_kg",)),
    Family("accelerometer bias, m/s²", suffixes=("_mps2",)),
)
LOWER_BOUNDS = ("adhesion_",)
"""Estimates that bound another from below (the utilised adhesion bounds the friction): drawn
dashed."""


def families_of(names: tuple[str, ...] | list[str]) -> list[tuple[Family, list[str]]]:
    """Each family that holds some of ``names``, with them; a name no family holds gets a
    family of its own, so every estimate is drawn."""
    drawn: list[tuple[Family, list[str]]] = []
    placed: set[str] = set()
    for family in FAMILIES:
        members = [n for n in names if family.holds(n) and n not in placed]
        if members:
            drawn.append((family, members))
            placed.update(members)
    drawn += [(Family(n), [n]) for n in names if n not in placed]
    return drawn


@dataclass(frozen=True)
class Drawable:
    """One estimate as drawn: NaN where it was not valid."""

    line: FloatArray
    low: FloatArray
    high: FloatArray
    not_valid: list[tuple[float, float]]
    """The ``(start, end)`` times of each stretch it was not valid."""


def drawable(time_s: FloatArray, value: FloatArray, std: FloatArray, valid: np.ndarray) -> Drawable:
    shown = np.asarray(valid, dtype=bool) & np.isfinite(value)
    line = np.where(shown, value, np.nan)
    half = BAND_SIGMAS * np.where(np.isfinite(std), std, np.nan)
    return Drawable(line, line - half, line + half, stretches(time_s, ~shown))


def stretches(time_s: FloatArray, flags: np.ndarray) -> list[tuple[float, float]]:
    """The runs where ``flags`` holds, each from its first sample's time to the next sample's
    (the last one's to its own)."""
    if flags.size == 0:
        return []
    edges = np.flatnonzero(np.diff(np.concatenate(([0], flags.astype(np.int8), [0]))))
    ends = np.minimum(edges[1::2], flags.size - 1)
    return [(float(time_s[a]), float(time_s[b])) for a, b in zip(edges[::2], ends, strict=True)]
