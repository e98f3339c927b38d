"""The gateway's observers: built once from the config, stepped together on the store's
snapshot, one of them primary (its estimates go on CAN); selected and restarted by command.

Building reads each observer's tuned file (once, at start-up; a file tuned for another
observer is refused) and binds its input and measurement channels to their places in the
latest-value store's snapshot.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from railobs.observers import Estimate, Observer, ObserverSettings, build_observer, load_tuning_for
from railobs.plants import Plant
from railobs_gateway.config import ObserverEntry


@dataclass(frozen=True)
class _Bound:
    """An observer and where its channels sit in the store's snapshot."""

    observer: Observer
    inputs: np.ndarray
    measurements: np.ndarray


def _built(entry: ObserverEntry, plant: Plant, settings: ObserverSettings) -> Observer:
    tuning = None if entry.tuning is None else load_tuning_for(entry.name, Path(entry.tuning))
    return build_observer(
        entry.name,
        plant,
        settings=replace(settings, belief_mu0=entry.belief_mu0),
        tuning=tuning,
        initial_speed_mps=entry.initial_speed_mps,
        initial_mu0=entry.initial_mu0,
    )


class ObserverBank:
    def __init__(
        self,
        entries: Sequence[ObserverEntry],
        plant: Plant,
        settings: ObserverSettings,
        index_of: Callable[[Sequence[str]], np.ndarray],
    ) -> None:
        """``index_of``: channel names to their places in the snapshot (the store's)."""
        self._bound = []
        for entry in entries:
            observer = _built(entry, plant, settings)
            inputs, measurements = observer.input_names, observer.measurement_names
            self._bound.append(_Bound(observer, index_of(inputs), index_of(measurements)))
        self._primary = 0

    @property
    def observers(self) -> list[Observer]:
        """Every observer, in the config's order."""
        return [b.observer for b in self._bound]

    @property
    def names(self) -> list[str]:
        return [b.observer.name for b in self._bound]

    @property
    def primary(self) -> Observer:
        """The observer whose estimates go on CAN (the config's first until one is selected)."""
        return self._bound[self._primary].observer

    def estimate_names(self, observer: str) -> tuple[str, ...]:
        return next(b.observer for b in self._bound if b.observer.name == observer).estimate_names

    def select(self, code: int, modes: Mapping[str, int]) -> bool:
        """Make the observer whose mode is ``code`` primary; False if none has it."""
        for index, bound in enumerate(self._bound):
            if modes.get(bound.observer.name) == code:
                self._primary = index
                return True
        return False

    def restart(self) -> None:
        """Every observer starts anew from the current measurements (no file, no build)."""
        for bound in self._bound:
            bound.observer.restart()

    def step(self, t_s: float, values: np.ndarray, ages_s: np.ndarray) -> dict[str, Estimate]:
        """Each observer's estimate at ``t_s`` from the snapshot's ``values`` and ``ages_s``
        (plant seconds), in the config's order."""
        return {
            bound.observer.name: bound.observer.step(
                t_s,
                values[bound.inputs],
                ages_s[bound.inputs],
                values[bound.measurements],
                ages_s[bound.measurements],
            )
            for bound in self._bound
        }
