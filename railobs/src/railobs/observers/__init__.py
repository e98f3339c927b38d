"""The observers, by name, loaded lazily (python-can's backend registry, for estimators).

========================  ================  =========================================
name                      plants            what
========================  ================  =========================================
``ekf-pe``                running-gear      paper 1: EKF + friction parameter estimator
``ekf-mu``                running-gear      ours: one EKF on the speeds and the frictions
``robust-lmi``            locomotive        paper 3: robust H-infinity vehicle-speed estimator
``mass-ekf``              locomotive        ours: vehicle speed with the train's mass learnt
``wheel-speed``           locomotive        paper 3's naive baseline, ``v = R omega``
``axles-ekf``             four-axle         ours: vehicle speed from all axles, mass, bias
``pe-pi``                 braked-wheelset   paper 2: parameter estimator, PI feedback
``disturbance-kf``        braked-wheelset   paper 2: Kalman filter with friction disturbances
``open-loop``             all               the model without feedback (the baseline)
========================  ================  =========================================

Each observer module provides a constructor ``build(settings, plant, tuning,
initial_speed_mps, initial_mu0)`` (named in its :class:`ObserverKind`); its
tuning is a frozen dataclass built strictly from a TOML table (a tuned file's
``[tuning]``).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from railobs.config import ConfigError, build, load_toml
from railobs.observers.base import Estimate, Health, Observer, ObserverSettings
from railobs.plants import PLANTS, Plant

ALL_PLANTS = tuple(PLANTS)


@dataclass(frozen=True)
class ObserverKind:
    """Where an observer lives and what it observes."""

    plants: tuple[str, ...]
    module: str
    tuning_class: str | None
    """``Name`` of the tuning dataclass inside ``module``, or None when nothing is tuned."""
    description: str
    builder: str = "build"
    """The constructor inside ``module``."""

    def tuning_type(self) -> type[Any] | None:
        if self.tuning_class is None:
            return None
        return getattr(importlib.import_module(self.module), self.tuning_class)


OBSERVERS: Mapping[str, ObserverKind] = {
    "ekf-pe": ObserverKind(
        ("running-gear",),
        "railobs.observers.ekf_pe",
        "EkfPeTuning",
        "paper 1: EKF on the running gear with the friction parameter estimator",
    ),
    "ekf-mu": ObserverKind(
        ("running-gear",),
        "railobs.observers.ekf_mu",
        "EkfMuTuning",
        "ours: one EKF on the running gear's speeds and friction coefficients (no pinned prior)",
    ),
    "robust-lmi": ObserverKind(
        ("locomotive",),
        "railobs.observers.robust_lmi",
        "RobustLmiTuning",
        "paper 3: LMI H-infinity estimator of vehicle speed from wheel speed and torque",
    ),
    "mass-ekf": ObserverKind(
        ("locomotive",),
        "railobs.observers.mass_ekf",
        "MassEkfTuning",
        "ours: vehicle speed from wheel speed and torque, the mass learnt while the wheels roll",
    ),
    "axles-ekf": ObserverKind(
        ("four-axle",),
        "railobs.observers.axles_ekf",
        "AxlesEkfTuning",
        "ours: vehicle speed from every axle that rolls and the accelerometer, the mass learnt",
    ),
    "pe-pi": ObserverKind(
        ("braked-wheelset",),
        "railobs.observers.wheelset",
        "PePiTuning",
        "paper 2: parameter estimator with PI feedback",
        builder="build_pe_pi",
    ),
    "disturbance-kf": ObserverKind(
        ("braked-wheelset",),
        "railobs.observers.wheelset",
        "DisturbanceKfTuning",
        "paper 2: Kalman filter on the state augmented with friction disturbances",
        builder="build_disturbance_kf",
    ),
    "wheel-speed": ObserverKind(
        ("locomotive",),
        "railobs.observers.wheel_speed",
        None,
        "paper 3's naive baseline: vehicle speed = wheel circumferential speed",
    ),
    "open-loop": ObserverKind(
        ALL_PLANTS, "railobs.observers.open_loop", None, "the plant model without feedback"
    ),
}


def parse_tuning(name: str, table: Mapping[str, Any], *, source: str) -> Any:
    """Observer ``name``'s tuning from a TOML table (empty: the defaults)."""
    tuning_type = OBSERVERS[name].tuning_type()
    if tuning_type is None:
        if table:
            raise ConfigError(source, "tuning", f"observer {name!r} has nothing to tune")
        return None
    return build(tuning_type, table, source=source, prefix="tuning")


def load_tuned_file(path: Path) -> tuple[str, Any]:
    """A tuned file: ``observer = "NAME"`` and a ``[tuning]`` table; returns both, checked."""
    document = load_toml(path)
    name = document.get("observer")
    if not isinstance(name, str) or name not in OBSERVERS:
        raise ConfigError(
            str(path), "observer", f"expected one of {', '.join(OBSERVERS)}, got {name!r}"
        )
    unknown = set(document) - {"observer", "tuning"}
    if unknown:
        raise ConfigError(str(path), sorted(unknown)[0], "unknown key; expected observer, tuning")
    return name, parse_tuning(name, document.get("tuning", {}), source=str(path))


def load_tuning_for(observer: str, path: Path) -> Any:
    """The tuning in the tuned file ``path``, which must be ``observer``'s."""
    tuned_for, tuning = load_tuned_file(path)
    if tuned_for != observer:
        raise ConfigError(str(path), "observer", f"tuned for {tuned_for!r}, not {observer!r}")
    return tuning


def build_observer(
    name: str,
    plant: Plant,
    *,
    settings: ObserverSettings,
    tuning: Any,
    initial_speed_mps: float,
    initial_mu0: float,
) -> Observer:
    """Observer ``name`` on ``plant``; raises ``ValueError`` naming what does not fit."""
    if name not in OBSERVERS:
        raise ValueError(f"unknown observer {name!r}; known: {', '.join(OBSERVERS)}")
    kind = OBSERVERS[name]
    if plant.name not in kind.plants:
        raise ValueError(f"observer {name!r} observes {', '.join(kind.plants)}, not {plant.name!r}")
    tuning_type = kind.tuning_type()
    if tuning is None and tuning_type is not None:
        tuning = tuning_type()
    module = importlib.import_module(kind.module)
    constructor = getattr(module, kind.builder)
    observer: Observer = constructor(settings, plant, tuning, initial_speed_mps, initial_mu0)
    return observer


__all__ = [
    "OBSERVERS",
    "Estimate",
    "Health",
    "Observer",
    "ObserverKind",
    "ObserverSettings",
    "build_observer",
    "load_tuned_file",
    "load_tuning_for",
    "parse_tuning",
]
