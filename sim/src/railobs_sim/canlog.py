"""Recorded CAN logs (candump ``.log``, ``.asc``, ``.blf``, MDF4 ``.mf4``) as measurements and a
reference.

Frames are read with python-can's readers and checked by the same codec as
the gateway's (counter, checksum, ranges): a rejected frame is counted, never
used. Times are the frames' timestamps from the first frame in the log.

A log has no truth. The reference it offers is what the rig measured: each
state its encoder shows (late by half the encoder window, and noisy), the
creep and normal forces its force-torque sensors show. The track friction
and anything no sensor shows are unknown (NaN), so the metrics that need
them are None.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np
from can.io.blf import BLFParseError

import railobs
from railobs.canbus.codec import FrameDecoder, Reading
from railobs.canbus.ingest import ingest
from railobs.canbus.mapping import BusMapping, shipped_mapping
from railobs.logcheck import LogError, checked_frames
from railobs.runfile import Measurement, Run, RunFileError
from railobs_sim.scenario import Scenario

LOG_SUFFIXES = (".log", ".asc", ".blf", ".mf4")
MIN_EVALUATED_S = 0.1
"""A log must span at least this much for its metrics to mean anything."""


@dataclass
class CanLog:
    measurements: dict[str, Measurement]
    received: int = 0
    used: int = 0
    rejected: Counter[str] = field(default_factory=Counter)
    ignored: int = 0
    """Frames the plant has no channel in (other nodes' frames, commands)."""


def is_log(target: str) -> bool:
    return Path(target).suffix.lower() in LOG_SUFFIXES


def read_log(path: Path, plant: str, mapping: BusMapping | None = None) -> CanLog:
    """Every frame of the log at ``path`` decoded for ``plant``'s channels (through
    ``mapping``, the shipped rig's if None)."""
    if not path.is_file():
        raise RunFileError(f"{path}: no such log file")
    mapping = shipped_mapping() if mapping is None else mapping
    decoder = FrameDecoder(mapping.database, mapping.plants[plant])
    samples: dict[str, tuple[list[float], list[float]]] = {}
    log = CanLog({})
    start: float | None = None
    try:
        for message in checked_frames(lambda: can.LogReader(path), path, (BLFParseError,)):
            log.received += 1
            start = message.timestamp if start is None else start
            result = ingest(decoder, message, message.timestamp - start)
            if not isinstance(result, Reading):
                log.rejected[result.reason.value] += 1
                continue
            if not result.channels:
                log.ignored += 1
                continue
            log.used += 1
            for channel, value in zip(result.channels, result.values, strict=True):
                times, values = samples.setdefault(channel, ([], []))
                times.append(result.time_s)
                values.append(value)
    except LogError as error:
        raise RunFileError(str(error)) from None
    if not log.used:
        raise RunFileError(f"{path}: no frame in it carries a {plant} channel")
    log.measurements = {
        name: Measurement(np.asarray(t, dtype=float), np.asarray(v, dtype=float))
        for name, (t, v) in samples.items()
    }
    return log


def reference_run(log: CanLog, scenario: Scenario, source: str) -> Run:
    """A :class:`Run` whose truth is what the log's sensors show (NaN where none shows it)."""
    plant = scenario.plant
    end_s = max(float(m.time_s[-1]) for m in log.measurements.values())
    if end_s < MIN_EVALUATED_S:
        raise RunFileError(
            f"{source}: its frames span {end_s:.3f} s: too short to evaluate "
            f"(at least {MIN_EVALUATED_S:g} s)"
        )
    period = 1.0 / scenario.settings.simulation.output_rate_hz
    time_s = period * np.arange(int(np.floor(end_s / period)) + 1, dtype=np.float64)

    def seen(name: str) -> np.ndarray:
        channel = log.measurements.get(name)
        if channel is None:
            return np.full(time_s.shape, np.nan)
        return np.interp(time_s, channel.time_s, channel.value)

    state = np.column_stack([seen(name) for name in plant.state_names])
    inputs = np.column_stack([seen(name) for name in plant.input_names])
    creep = np.column_stack([seen(f"creep_force_{c}_n") for c in plant.contact_names])
    normal = np.column_stack([seen(f"normal_force_{c}_n") for c in plant.contact_names])
    meta = {
        "scenario": scenario.name,
        "plant": plant.name,
        "reference": "CAN log: encoders and force-torque sensors",
        "log_source": source,
        "log_frames": {
            "received": log.received,
            "used": log.used,
            "ignored": log.ignored,
            "rejected": dict(log.rejected),
        },
        "observer_initial_speed_mps": scenario.observer_initial_speed_mps(),
        "observer_initial_mu0": scenario.observer_initial_mu0(),
        "scenario_source": scenario.source,
        "scenario_text": scenario.text,
        "railobs_version": railobs.__version__,
    }
    return Run(
        meta=meta,
        time_s=time_s,
        state=state,
        state_names=plant.state_names,
        input=inputs,
        input_names=plant.input_names,
        contact_names=plant.contact_names,
        mu0=np.full(creep.shape, np.nan),
        creep_force_n=creep,
        normal_force_n=normal,
        reference_speed_mps=plant.reference_speed_mps(state),
        wheel_speed_mps=plant.wheel_speed_mps(state),
        true_corrections={},
        measurements=log.measurements,
    )
