"""The plants, by name, bound to their parameter files.

``running-gear`` (plant A, paper 1), ``braked-wheelset`` (plant B, paper 2),
``locomotive`` (plant C, paper 3), ``four-axle`` (plant D: plant C's axles apart).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from railobs.parameters import bundled_path, load_parameters
from railobs.plants import braked_wheelset, four_axle, locomotive, running_gear
from railobs.plants.base import Plant
from railobs.plants.braked_wheelset import BrakedWheelsetParams, BrakedWheelsetPlant
from railobs.plants.channels import PlantChannels
from railobs.plants.four_axle import FourAxleParams, FourAxlePlant
from railobs.plants.locomotive import LocomotiveParams, LocomotivePlant
from railobs.plants.running_gear import RunningGearParams, RunningGearPlant


@dataclass(frozen=True)
class PlantKind:
    """One plant: its parameter class, its bundled parameter file, its constructor and its
    channels, and what the tools around it need to know of it (so that none of them names a
    plant): its scale, what its reference speed is, its default observer and the error that
    sums up an observer on it."""

    params_cls: type[Any]
    parameter_file: str
    make: Callable[[Any], Plant]
    channels: PlantChannels
    full_scale: bool
    """A vehicle's size (speeds shown in km/h, forces in kN), not a scaled rig's."""
    reference_speed: str
    """What the reference speed is the speed of: ``roller`` or ``vehicle``."""
    default_observer: str
    """The observer to run on it when none is named (the demo's)."""
    main_metric: str
    """The :mod:`railobs.metrics` figure that sums up an observer on it (the sweep's plots)."""


PLANTS: Mapping[str, PlantKind] = {
    "running-gear": PlantKind(
        RunningGearParams,
        "running_gear",
        RunningGearPlant,
        running_gear.CHANNELS,
        full_scale=False,
        reference_speed="roller",
        default_observer="ekf-mu",
        main_metric="speed_rms_rel_err_pct",
    ),
    "braked-wheelset": PlantKind(
        BrakedWheelsetParams,
        "braked_wheelset",
        BrakedWheelsetPlant,
        braked_wheelset.CHANNELS,
        full_scale=True,
        reference_speed="roller",
        default_observer="disturbance-kf",
        main_metric="brake_distance_err_m",
    ),
    "locomotive": PlantKind(
        LocomotiveParams,
        "locomotive",
        LocomotivePlant,
        locomotive.CHANNELS,
        full_scale=True,
        reference_speed="vehicle",
        default_observer="mass-ekf",
        main_metric="vehicle_speed_max_err_pct",
    ),
    "four-axle": PlantKind(
        FourAxleParams,
        "four_axle",
        FourAxlePlant,
        four_axle.CHANNELS,
        full_scale=True,
        reference_speed="vehicle",
        default_observer="axles-ekf",
        main_metric="vehicle_speed_max_err_pct",
    ),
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
