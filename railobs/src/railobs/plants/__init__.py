"""The three plants, by name, bound to their parameter files.

``running-gear`` (plant A, paper 1), ``braked-wheelset`` (plant B, paper 2),
``locomotive`` (plant C, paper 3).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from railobs.parameters import bundled_path, load_parameters
from railobs.plants import braked_wheelset, locomotive, running_gear
from railobs.plants.base import Plant
from railobs.plants.braked_wheelset import BrakedWheelsetParams, BrakedWheelsetPlant
from railobs.plants.channels import PlantChannels
from railobs.plants.locomotive import LocomotiveParams, LocomotivePlant
from railobs.plants.running_gear import RunningGearParams, RunningGearPlant


@dataclass(frozen=True)
class PlantKind:
    """One plant: its parameter class, its bundled parameter file, its constructor and its
    channels."""

    params_cls: type[Any]
    parameter_file: str
    make: Callable[[Any], Plant]
    channels: PlantChannels


PLANTS: Mapping[str, PlantKind] = {
    "running-gear": PlantKind(
        RunningGearParams, "running_gear", RunningGearPlant, running_gear.CHANNELS
    ),
    "braked-wheelset": PlantKind(
        BrakedWheelsetParams, "braked_wheelset", BrakedWheelsetPlant, braked_wheelset.CHANNELS
    ),
    "locomotive": PlantKind(LocomotiveParams, "locomotive", LocomotivePlant, locomotive.CHANNELS),
}


def load_plant(
    name: str,
    overrides: Mapping[str, Any] | None = None,
    *,
    parameter_file: Path | None = None,
    overrides_source: str = "",
    overrides_prefix: str = "",
) -> Plant:
    """The plant ``name`` with its parameter file (bundled unless given) and overrides."""
    kind = PLANTS[name]
    path = parameter_file or bundled_path(kind.parameter_file)
    params = load_parameters(
        kind.params_cls,
        path,
        overrides,
        overrides_source=overrides_source,
        overrides_prefix=overrides_prefix,
    )
    return kind.make(params)


__all__ = ["PLANTS", "Plant", "PlantKind", "load_plant"]
