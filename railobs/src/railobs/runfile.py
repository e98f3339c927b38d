"""Run files: a simulated run's truth, inputs and sensor measurements (``.npz``).

The format (documented in ``docs/run-format.md``) is a NumPy ``.npz``
archive, readable without railobs (``numpy.load(path)``), holding:

=================================  ===========================================
key                                content
=================================  ===========================================
``format``                         ``"railobs-run/1"``
``meta``                           JSON: scenario name, plant, seed, source
                                   text of the scenario, observer beliefs
``truth/time_s``                   ``(N,)`` uniform output grid
``truth/state``                    ``(N, n_x)`` plant states
``truth/state_names``              ``(n_x,)`` names with units
``truth/input``                    ``(N, n_u)`` applied inputs
``truth/input_names``              ``(n_u,)``
``truth/contact_names``            ``(n_c,)`` wheels or axles
``truth/mu0``                      ``(N, n_c)`` track friction under each contact
``truth/creep_force_n``            ``(N, n_c)``
``truth/normal_force_n``           ``(N, n_c)``
``truth/reference_speed_mps``      ``(N,)`` roller or vehicle speed
``truth/wheel_speed_mps``          ``(N, n_c)`` each contact's wheel circumference
``truth/correction/<estimate>``    ``(N,)`` a correction's true value (optional)
``meas/<channel>/time_s``          ``(K,)`` the channel's own sample times
``meas/<channel>/value``           ``(K,)`` as its CAN signal carries it
=================================  ===========================================
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from railobs.arrays import FloatArray

FORMAT = "railobs-run/1"
CORRECTION_PREFIX = "truth/correction/"


class RunFileError(ValueError):
    """A run file that is missing, corrupt or of another format."""


@dataclass(frozen=True)
class Measurement:
    """One sensor channel at its own sample times."""

    time_s: FloatArray
    value: FloatArray


@dataclass(frozen=True)
class Run:
    """Everything a simulated run records."""

    meta: dict[str, Any]
    time_s: FloatArray
    state: FloatArray
    state_names: tuple[str, ...]
    input: FloatArray
    input_names: tuple[str, ...]
    contact_names: tuple[str, ...]
    mu0: FloatArray
    creep_force_n: FloatArray
    normal_force_n: FloatArray
    reference_speed_mps: FloatArray
    wheel_speed_mps: FloatArray
    true_corrections: dict[str, FloatArray]
    """The true value of each dimensionless correction the observers estimate, by estimate
    name (:meth:`railobs.plants.base.Plant.true_corrections`); empty without a truth."""
    measurements: dict[str, Measurement]

    def state_of(self, name: str) -> FloatArray:
        """One state's column by name."""
        return np.asarray(self.state[:, self.state_names.index(name)], dtype=float)


def save_run(run: Run, path: Path) -> None:
    """Write ``run`` to ``path`` (an ``.npz`` archive, compressed)."""
    arrays: dict[str, Any] = {
        "format": np.array(FORMAT),
        "meta": np.array(json.dumps(run.meta)),
        "truth/time_s": run.time_s,
        "truth/state": run.state,
        "truth/state_names": np.array(run.state_names),
        "truth/input": run.input,
        "truth/input_names": np.array(run.input_names),
        "truth/contact_names": np.array(run.contact_names),
        "truth/mu0": run.mu0,
        "truth/creep_force_n": run.creep_force_n,
        "truth/normal_force_n": run.normal_force_n,
        "truth/reference_speed_mps": run.reference_speed_mps,
        "truth/wheel_speed_mps": run.wheel_speed_mps,
    }
    for name, series in run.true_corrections.items():
        arrays[f"{CORRECTION_PREFIX}{name}"] = series
    for name, channel in run.measurements.items():
        arrays[f"meas/{name}/time_s"] = channel.time_s
        arrays[f"meas/{name}/value"] = channel.value
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as handle:
        np.savez_compressed(handle, **arrays)


def load_run(path: Path) -> Run:
    """Read a run file, or raise :class:`RunFileError` saying what is wrong with it."""
    try:
        archive = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise RunFileError(f"{path}: no such run file") from None
    except (OSError, ValueError) as error:
        raise RunFileError(f"{path}: not a run file ({error})") from error
    with archive:
        keys = set(archive.files)
        if "format" not in keys or str(archive["format"]) != FORMAT:
            raise RunFileError(f"{path}: not a {FORMAT} file")
        try:
            channels = sorted({key.split("/")[1] for key in keys if key.startswith("meas/")})
            return Run(
                meta=json.loads(str(archive["meta"])),
                time_s=archive["truth/time_s"],
                state=archive["truth/state"],
                state_names=tuple(str(n) for n in archive["truth/state_names"]),
                input=archive["truth/input"],
                input_names=tuple(str(n) for n in archive["truth/input_names"]),
                contact_names=tuple(str(n) for n in archive["truth/contact_names"]),
                mu0=archive["truth/mu0"],
                creep_force_n=archive["truth/creep_force_n"],
                normal_force_n=archive["truth/normal_force_n"],
                reference_speed_mps=archive["truth/reference_speed_mps"],
                wheel_speed_mps=archive["truth/wheel_speed_mps"],
                true_corrections={
                    key.removeprefix(CORRECTION_PREFIX): archive[key]
                    for key in keys
                    if key.startswith(CORRECTION_PREFIX)
                },
                measurements={
                    name: Measurement(archive[f"meas/{name}/time_s"], archive[f"meas/{name}/value"])
                    for name in channels
                },
            )
        except KeyError as error:
            raise RunFileError(f"{path}: incomplete run file, {error.args[0]} is missing") from None
