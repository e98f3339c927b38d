"""A mapping file: which DBC frame and signal carries each plant channel, estimate and command.

The gateway, the rig emulator and the log reader read the bus through one
mapping (TOML, ``docs/mapping.md``), checked against its DBC at start-up::

    dbc = "railobs.dbc"                  # relative to the mapping file
    status_frames = ["RigWheelSpeed12", ...]  # InputStale's bit order (optional)

    [std_frames]                         # value frame = the frame of its "...Std" signals
    GwSpeed12 = "GwSpeedStd"

    [frames.WheelSpeeds]                 # end-to-end protection (default: railobs')
    e2e = "profile2"                     # railobs | profile2 | none
    counter = "WheelCounter"             # the counter's and checksum's signals
    checksum = "WheelCrc"
    data_ids = [0x10, 0x11, ...]         # profile2: DataIDList, 16 bytes
    max_delta_counter = 2                # the counter may skip one frame (default 1)

    [plants.running-gear.inputs]         # channel = where it arrives
    omega_lr_radps = { frame = "RigWheelSpeed12", signal = "Wheel1Speed" }
    [plants.locomotive.inputs]
    omega_wheel_radps = { frame = "WheelSpeed", signal = "AxleRpm", scale = -0.2 }
    motor_torque_nm = { frame = "Drive", signal = "Torque", not_available = 0xFFFF }
    [plants.running-gear.outputs]        # estimate = where it goes
    [plants.running-gear.commands]       # plant input = the command signal that sets it

A channel's unit is its name's suffix (``_radps``, ``_mps``, ``_nm``, ``_n``,
``_bar``; none for a friction); the signal's is the DBC's. Between them

.. math::

    x_{channel} = k_{unit}\\, k_{scale}\\, x_{signal} + x_{offset}

with ``k_unit`` the unit conversion (rpm to rad/s, km/h to m/s, kN to N, ...),
``scale`` the gear ratio and sign (default 1) and ``offset`` in the channel's
unit (default 0); outputs are converted the other way. A speed in km/h or m/s for
a rad/s channel turns through a radius: ``k_unit = k_{m/s} / r``, ``r`` the entry's
``radius_m`` or the plant's (the roller's for ``omega_roller_radps``, a wheel's else).
Every mistake is a :class:`~railobs.config.ConfigError` naming the file and the key: a frame or
signal not in the DBC, a unit that does not convert, a channel the plant does
not have, an input frame that is also an output frame, a protection whose signals the
frame lacks or that sit where its profile does not put them
(:mod:`railobs.canbus.protection`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from importlib.resources import files
from pathlib import Path
from typing import Any

from cantools.database.can import Database

from railobs.canbus.busload import FD_LENGTHS, bus_load
from railobs.canbus.channels import ChannelMap, Conversion, Signal
from railobs.canbus.database import CHECKSUM, COUNTER, load_database
from railobs.canbus.multiplex import MultiplexError, page_count, pages_of
from railobs.canbus.protection import DATA_IDS, PROFILES, Protection
from railobs.config import ConfigError, parse_toml, read_text_file
from railobs.units import DIMENSIONLESS, unit_symbol

MAPPING_NAME = "railobs.mapping.toml"
CLASSIC_BYTES = 8
"""The most a classic CAN frame carries."""
KINDS = ("inputs", "outputs", "commands")
ENTRY_KEYS = {
    "frame", "signal", "scale", "offset", "not_available", "error", "radius_m", "timeout_ms",
}  # fmt: skip
MISSING_KEYS = ("not_available", "error")
"""An input's raw codes that say its sensor has no value now: the frame is used, that
channel is not."""
FRAME_KEYS = {"e2e", "counter", "checksum", "data_ids", "timeout_ms", "max_delta_counter"}

UNIT_FACTORS: Mapping[str, Mapping[str, float]] = {
    "rad/s": {"rad/s": 1.0, "rpm": math.pi / 30.0, "1/min": math.pi / 30.0,
              "deg/s": math.pi / 180.0},
    "m/s": {"m/s": 1.0, "km/h": 1.0 / 3.6, "kph": 1.0 / 3.6},
    "m/s^2": {"m/s^2": 1.0, "m/s2": 1.0, "g": 9.80665},
    "N.m": {"N.m": 1.0, "Nm": 1.0, "N m": 1.0, "kN.m": 1000.0, "kNm": 1000.0},
    "N": {"N": 1.0, "kN": 1000.0},
    "bar": {"bar": 1.0, "kPa": 0.01, "MPa": 10.0, "Pa": 1e-5},
    DIMENSIONLESS: {"": 1.0, "-": 1.0, "1": 1.0},
}  # fmt: skip
"""Signal unit to channel unit: the factor a signal's value is multiplied by."""


@dataclass(frozen=True)
class BusMapping:
    """A checked mapping file: its DBC, each plant's channel map, the status bits' frames."""

    source: str
    database: Database
    plants: Mapping[str, ChannelMap]
    status_frames: tuple[str, ...]
    """The input frames in the order of ``GwStatus.InputStale``'s bits."""

    @property
    def carries_fd(self) -> bool:
        """Whether a plant reads or publishes a CAN FD frame: its bus must be opened for it."""
        frames = {f for channel_map in self.plants.values() for f in _frames_of(channel_map)}
        return any(self.database.get_message_by_name(f).is_fd for f in frames)


def shipped_mapping_path() -> Path:
    return Path(str(files("railobs.canbus").joinpath(MAPPING_NAME)))


@functools.cache
def shipped_mapping() -> BusMapping:
    """The shipped rig's mapping (``dbc/railobs.mapping.toml`` over ``dbc/railobs.dbc``)."""
    return load_mapping()


def load_mapping(path: Path | None = None, dbc: Path | None = None) -> BusMapping:
    """The mapping at ``path`` (the shipped rig's if None) over its DBC (``dbc`` overrides
    the file's ``dbc`` key), checked."""
    path = shipped_mapping_path() if path is None else path
    source = str(path)
    document = parse_toml(read_text_file(path), source)
    unknown = set(document) - {"dbc", "status_frames", "std_frames", "frames", "plants"}
    if unknown:
        raise ConfigError(source, sorted(unknown)[0], "unknown key; expected dbc, "
                          "status_frames, std_frames, frames or plants")  # fmt: skip
    dbc_path = dbc if dbc is not None else path.parent / _string(document, "dbc", source)
    database = load_database(dbc_path, protected=False)
    names = {m.name for m in database.messages}
    std_frames = _std_frames(document.get("std_frames", {}), names, source)
    plants_table = document.get("plants", {})
    if not isinstance(plants_table, Mapping) or not plants_table:
        raise ConfigError(source, "plants", "expected a table of plants")
    plants = {
        plant: _channel_map(plant, table, database, std_frames, source)
        for plant, table in plants_table.items()
    }
    used = {f for m in plants.values() for f in _frames_of(m)}
    protections = _protections(document.get("frames", {}), database, used, source)
    timeouts = _timeouts(document.get("frames", {}), database, source)
    for plant, channel_map in plants.items():
        for (frame, _), channel in channel_map.inputs.items():
            if not timeouts[frame]:
                raise ConfigError(
                    source, f"plants.{plant}.inputs.{channel}", f"{frame} has no cycle time "
                    f"(GenMsgCycleTime) and no [frames.{frame}] timeout_ms: the gateway times "
                    "an input's channels out by it, and the rig sends it by it",
                )  # fmt: skip
    plants = {
        name: replace(
            m,
            protections=protections,
            timeouts_s={f: timeouts[f] for f in m.input_frames},
        )
        for name, m in plants.items()
    }
    status_frames = _status_frames(document, plants, names, source)
    return BusMapping(source, database, plants, status_frames)


def _string(document: Mapping[str, Any], key: str, source: str) -> str:
    value = document.get(key)
    if not isinstance(value, str) or not value:
        raise ConfigError(source, key, f"expected a file name, got {value!r}")
    return value


def _std_frames(table: object, frames: set[str], source: str) -> dict[str, str]:
    if not isinstance(table, Mapping):
        raise ConfigError(source, "std_frames", "expected a table of frame = frame")
    for value_frame, std_frame in table.items():
        for name in (value_frame, std_frame):
            if name not in frames:
                raise ConfigError(source, f"std_frames.{value_frame}", _no_frame(str(name)))
    return dict(table)


def _no_frame(name: str) -> str:
    return f"frame {name!r} is not in the DBC"


def _status_frames(
    document: Mapping[str, Any], plants: Mapping[str, ChannelMap], frames: set[str], source: str
) -> tuple[str, ...]:
    inputs = list(dict.fromkeys(f for m in plants.values() for f, _ in m.inputs))
    given = document.get("status_frames")
    if given is None:
        return tuple(inputs)
    if not isinstance(given, list) or not all(isinstance(f, str) for f in given):
        raise ConfigError(source, "status_frames", "expected a list of frame names")
    for name in given:
        if name not in frames:
            raise ConfigError(source, "status_frames", _no_frame(name))
    missing = [f for f in inputs if f not in given]
    if missing:
        raise ConfigError(source, "status_frames", f"lacks input frame {missing[0]!r}")
    return tuple(given)


def _frames_of(channel_map: ChannelMap) -> set[str]:
    signals = [*channel_map.inputs, *channel_map.outputs.values(), *channel_map.commands.values()]
    return {f for f, _ in signals} | {f for f, _ in channel_map.std_outputs.values()}


def _protections(
    table: object, database: Database, used: set[str], source: str
) -> dict[str, Protection]:
    """The protection of each frame a plant uses or ``[frames]`` names: railobs' unless
    ``[frames.NAME]`` says otherwise (a frame not in the mapping has railobs' too)."""
    if not isinstance(table, Mapping):
        raise ConfigError(source, "frames", "expected a table of frame = protection")
    names = {m.name for m in database.messages}
    for name in table:
        if name not in names:
            raise ConfigError(source, f"frames.{name}", _no_frame(name))
    return {
        m.name: _protection(m, table.get(m.name, {}), f"frames.{m.name}", source)
        for m in database.messages
        if m.name in used or m.name in table
    }


def _timeouts(table: Mapping[str, Any], database: Database, source: str) -> dict[str, float]:
    """Each frame's timeout (s): how long each of its signals may go unrefreshed. The
    mapping's ``timeout_ms``, else the DBC's cycle time for each of its pages (0 for an
    event frame)."""
    timeouts = {}
    for message in database.messages:
        given = table.get(message.name, {}).get("timeout_ms")
        if given is None:
            timeouts[message.name] = (message.cycle_time or 0) * page_count(message) / 1000.0
            continue
        timeouts[message.name] = _seconds_of_ms(given, f"frames.{message.name}.timeout_ms", source)
    return timeouts


def _seconds_of_ms(given: object, key: str, source: str) -> float:
    """A ``timeout_ms`` in seconds; it must be milliseconds above 0."""
    if isinstance(given, bool) or not isinstance(given, int | float) or not given > 0:
        raise ConfigError(source, key, f"expected milliseconds above 0, got {given!r}")
    return float(given) / 1000.0


def _protection(message: Any, entry: object, key: str, source: str) -> Protection:
    if not isinstance(entry, Mapping):
        raise ConfigError(source, key, "expected { e2e = ..., counter = ..., checksum = ... }")
    unknown = set(entry) - FRAME_KEYS
    if unknown:
        raise ConfigError(source, f"{key}.{sorted(unknown)[0]}",
                          f"unknown key; expected {', '.join(sorted(FRAME_KEYS))}")  # fmt: skip
    profile = entry.get("e2e", "railobs")
    if profile not in PROFILES:
        raise ConfigError(source, f"{key}.e2e", f"expected one of {', '.join(PROFILES)}")
    if profile == "none":
        return Protection("none", None, None)
    signals = {s.name: s for s in message.signals}
    chosen = {}
    for role, default in (("counter", COUNTER), ("checksum", CHECKSUM)):
        name = entry.get(role, default)
        if name not in signals:
            raise ConfigError(source, f"{key}.{role}", f"frame {message.name} has no signal "
                              f"{name!r} (its {profile} {role})")  # fmt: skip
        chosen[role] = signals[name]
    counter, checksum = chosen["counter"], chosen["checksum"]
    if counter.name == checksum.name:
        raise ConfigError(source, f"{key}.counter", f"{counter.name} is the checksum too")
    lengths = (4,) if profile == "profile2" else (4, 8)
    if counter.length not in lengths:
        raise ConfigError(source, f"{key}.counter", f"{counter.name} has {counter.length} bits; "
                          f"a {profile} counter has {' or '.join(map(str, lengths))}")  # fmt: skip
    modulus = 2**counter.length
    delta = entry.get("max_delta_counter", 1)
    if isinstance(delta, bool) or not isinstance(delta, int) or not 1 <= delta < modulus:
        raise ConfigError(source, f"{key}.max_delta_counter", f"expected a step of 1 to "
                          f"{modulus - 1}, got {delta!r}")  # fmt: skip
    if profile == "railobs":
        if occupied_bits(checksum) != byte_bits(message.length - 1):
            raise ConfigError(source, f"{key}.checksum", f"{checksum.name} must be the last byte")
        return Protection("railobs", counter.name, checksum.name, (), modulus, delta)
    if occupied_bits(checksum) != byte_bits(0) or occupied_bits(counter) != set(range(8, 12)):
        raise ConfigError(source, key, "profile2 puts its CRC in byte 0 and its counter in the "
                          "low nibble of byte 1 (bits 0-7 and 8-11)")  # fmt: skip
    data_ids = entry.get("data_ids")
    if (
        not isinstance(data_ids, list)
        or len(data_ids) != DATA_IDS
        or not all(isinstance(i, int) and not isinstance(i, bool) and 0 <= i <= 255
                   for i in data_ids)
    ):  # fmt: skip
        raise ConfigError(source, f"{key}.data_ids", f"profile2 needs {DATA_IDS} data ids, 0-255")
    return Protection("profile2", counter.name, checksum.name, tuple(data_ids), modulus, delta)


def occupied_bits(signal: Any) -> set[int]:
    """The bits a signal occupies, numbered ``8 * byte + bit`` (bit 0 the byte's least
    significant), whichever its byte order. A big-endian (Motorola, ``@0``) signal's start is
    its most significant bit; it runs down its byte, then on from bit 7 of the next."""
    if signal.byte_order == "little_endian":
        return set(range(signal.start, signal.start + signal.length))
    bits, bit = set(), signal.start
    for _ in range(signal.length):
        bits.add(bit)
        bit = bit + 15 if bit % 8 == 0 else bit - 1
    return bits


def byte_bits(index: int) -> set[int]:
    return set(range(8 * index, 8 * index + 8))


def _channel_map(
    plant: str,
    table: object,
    database: Database,
    std_frames: dict[str, str],
    source: str,
) -> ChannelMap:
    from railobs.plants import PLANTS, load_plant  # the plants' channels, checked here only
    from railobs.plants.channels import sensors_of

    prefix = f"plants.{plant}"
    if plant not in PLANTS:
        raise ConfigError(source, prefix, f"no such plant; known: {', '.join(PLANTS)}")
    if not isinstance(table, Mapping):
        raise ConfigError(source, prefix, "expected a table of inputs, outputs and commands")
    for key in table:
        if key not in KINDS:
            raise ConfigError(source, f"{prefix}.{key}", f"expected one of {', '.join(KINDS)}")
    model = load_plant(plant)
    known = {
        "inputs": {*model.state_names, *model.input_names, *(s.channel for s in sensors_of(model))},
        "commands": set(model.input_names),
    }
    parsed: dict[str, dict[str, tuple[Signal, Conversion]]] = {}
    missing_codes: dict[Signal, tuple[int, ...]] = {}
    channel_timeouts: dict[str, float] = {}
    for kind in KINDS:
        entries = table.get(kind, {})
        if not isinstance(entries, Mapping):
            raise ConfigError(source, f"{prefix}.{kind}", "expected a table of channel = entry")
        parsed[kind] = {}
        for channel, entry in entries.items():
            key = f"{prefix}.{kind}.{channel}"
            if kind in known and channel not in known[kind]:
                raise ConfigError(
                    source, key, f"plant {plant!r} has no such channel; it has "
                    f"{', '.join(sorted(known[kind]))}",
                )  # fmt: skip
            parsed[kind][channel] = _entry(
                channel, entry, database, kind, key, source, _radius_of(model, channel)
            )
            if "timeout_ms" in entry:
                channel_timeouts[channel] = _channel_timeout(entry["timeout_ms"], kind, key, source)
            codes = _missing_codes(entry, database, parsed[kind][channel][0], kind, key, source)
            if codes:
                missing_codes[parsed[kind][channel][0]] = codes
    inputs = {signal: channel for channel, (signal, _) in parsed["inputs"].items()}
    output_frames = {signal[0] for signal, _ in parsed["outputs"].values()}
    for channel, (signal, _) in parsed["inputs"].items():
        if signal[0] in output_frames:
            raise ConfigError(
                source, f"{prefix}.inputs.{channel}",
                f"frame {signal[0]!r} is also an output frame: the gateway would hear itself",
            )  # fmt: skip
    conversions = {
        signal: conversion
        for kind in KINDS
        for signal, conversion in parsed[kind].values()
        if conversion != Conversion()
    }
    return ChannelMap(
        plant=plant,
        inputs=inputs,
        outputs={channel: signal for channel, (signal, _) in parsed["outputs"].items()},
        commands={channel: signal for channel, (signal, _) in parsed["commands"].items()},
        conversions=conversions,
        std_frames=std_frames,
        frame_order=tuple(m.name for m in sorted(database.messages, key=lambda m: m.frame_id)),
        channel_timeouts_s=channel_timeouts,
        missing_codes=missing_codes,
    )


def _channel_timeout(given: object, kind: str, key: str, source: str) -> float:
    """An input's own timeout, in seconds."""
    if kind != "inputs":
        raise ConfigError(source, f"{key}.timeout_ms", "only inputs have timeouts")
    return _seconds_of_ms(given, f"{key}.timeout_ms", source)


def _missing_codes(
    entry: Mapping[str, Any], database: Database, signal: Signal, kind: str, key: str, source: str
) -> tuple[int, ...]:
    """An input's ``not_available`` and ``error`` raw codes (an integer or a list of them),
    each one its signal's raw bits can carry."""
    codes: list[int] = []
    found = database.get_message_by_name(signal[0]).get_signal_by_name(signal[1])
    bits = found.length
    low, high = (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1) if found.is_signed else (0, 2**bits - 1)
    for name in MISSING_KEYS:
        if name not in entry:
            continue
        if kind != "inputs":
            raise ConfigError(source, f"{key}.{name}", f"only inputs have {name} codes")
        given = entry[name]
        values = given if isinstance(given, list) else [given]
        for value in values:
            if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
                raise ConfigError(
                    source, f"{key}.{name}", f"expected raw codes of {signal[0]}.{signal[1]} "
                    f"({bits} bits{', signed' if found.is_signed else ''}: {low} to {high}), "
                    f"got {value!r}",
                )  # fmt: skip
            codes.append(value)
    return tuple(codes)


def _check_frame_kind(message: Any, kind: str, key: str, source: str) -> None:
    """Inputs may arrive in any frame railobs reads (classic or CAN FD, one multiplexer);
    the gateway sends its estimates in any of them too (11- or 29-bit; a multiplexed frame a
    page at a time), and a controller its commands in classic frames of one page."""
    try:
        pages = pages_of(message)
    except MultiplexError as error:
        raise ConfigError(source, key, f"{error}: railobs reads one multiplexer of plain "
                          "signals") from None  # fmt: skip
    if not message.is_fd and message.length > CLASSIC_BYTES:
        raise ConfigError(source, key, f"{message.name} is {message.length} bytes: a classic "
                          f"CAN frame carries at most {CLASSIC_BYTES} (a CAN FD frame says so "
                          "in the DBC's VFrameFormat)")  # fmt: skip
    if message.is_fd and message.length not in FD_LENGTHS:
        raise ConfigError(source, key, f"{message.name} is {message.length} bytes: a CAN FD "
                          f"frame carries one of {', '.join(map(str, FD_LENGTHS))}")  # fmt: skip
    if kind == "inputs":
        return
    if kind == "commands" and (message.length > CLASSIC_BYTES or message.is_fd):
        raise ConfigError(
            source, key, f"{message.name} is {message.length} bytes"
            f"{' (CAN FD)' if message.is_fd else ''}: {kind} go in classic CAN frames of at "
            f"most {CLASSIC_BYTES}",
        )  # fmt: skip
    if kind == "commands" and len(pages) > 1:
        raise ConfigError(source, key, f"{message.name} is multiplexed: {kind} go in plain "
                          "frames")  # fmt: skip


def _radius_of(model: Any, channel: str) -> float | None:
    """The plant's radius of what an angular-speed channel turns (the roller's for
    ``omega_roller_radps``, a wheel's else), for a speed the bus gives in km/h or m/s."""
    name = "roller_radius_m" if channel == "omega_roller_radps" else "wheel_radius_m"
    radius = getattr(model.params, name, None)
    return None if radius is None else float(radius)


def _entry(
    channel: str,
    entry: object,
    database: Database,
    kind: str,
    key: str,
    source: str,
    plant_radius_m: float | None = None,
) -> tuple[Signal, Conversion]:
    if not isinstance(entry, Mapping):
        raise ConfigError(source, key, "expected { frame = ..., signal = ... }")
    unknown = set(entry) - ENTRY_KEYS
    if unknown:
        raise ConfigError(
            source,
            f"{key}.{sorted(unknown)[0]}",
            f"unknown key; expected {', '.join(sorted(ENTRY_KEYS))}",
        )
    frame, signal = entry.get("frame"), entry.get("signal")
    if not isinstance(frame, str) or not isinstance(signal, str):
        raise ConfigError(source, key, "needs frame and signal, both names")
    try:
        message = database.get_message_by_name(frame)
    except KeyError:
        raise ConfigError(source, f"{key}.frame", _no_frame(frame)) from None
    _check_frame_kind(message, kind, f"{key}.frame", source)
    found = next((s for s in message.signals if s.name == signal), None)
    if found is None:
        raise ConfigError(source, f"{key}.signal", f"frame {frame!r} has no signal {signal!r}")
    numbers = {}
    for name, default in (("scale", 1.0), ("offset", 0.0)):
        value = entry.get(name, default)
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            raise ConfigError(source, f"{key}.{name}", f"expected a finite number, got {value!r}")
        numbers[name] = float(value)
    if numbers["scale"] == 0.0:
        raise ConfigError(source, f"{key}.scale", "must not be 0")
    wanted = unit_symbol(channel)
    unit = (found.unit or "").strip()
    factor = UNIT_FACTORS[wanted].get(unit)
    if factor is None and wanted == "rad/s" and unit in UNIT_FACTORS["m/s"]:
        factor = UNIT_FACTORS["m/s"][unit] / _radius(entry, plant_radius_m, key, source)
    elif "radius_m" in entry:
        raise ConfigError(source, f"{key}.radius_m", "only a speed in km/h or m/s for a rad/s "
                          "channel goes through a radius")  # fmt: skip
    if factor is None:
        raise ConfigError(
            source, f"{key}.signal",
            f"{frame}.{signal} is in {unit or 'no unit'!r}, which does not convert to "
            f"{channel}'s {'no unit' if wanted == DIMENSIONLESS else repr(wanted)}; it "
            "converts from "
            f"{', '.join(repr(u) for u in UNIT_FACTORS[wanted])}",
        )  # fmt: skip
    return (frame, signal), Conversion(factor * numbers["scale"], numbers["offset"])


STATUS_FRAMES_SENT = ("GwStatus", "GwInputHealth", "GwCounters")
"""The gateway's own cyclic frames, on every bus it runs on."""


def _radius(entry: Mapping[str, Any], plant_radius_m: float | None, key: str, source: str) -> float:
    """The radius a linear speed turns into an angular one through: the entry's ``radius_m``,
    else the plant's."""
    radius = entry.get("radius_m", plant_radius_m)
    if radius is None:
        raise ConfigError(source, f"{key}.radius_m", "a speed in km/h or m/s for a rad/s channel "
                          "needs the radius it turns through (the plant gives none)")  # fmt: skip
    if isinstance(radius, bool) or not isinstance(radius, int | float) or not radius > 0:
        raise ConfigError(source, f"{key}.radius_m", f"expected metres above 0, got {radius!r}")
    return float(radius)


def plant_bus_load(mapping: BusMapping, plant: str, bitrate_bps: float) -> float:
    """The share of the bus one plant's cyclic frames take: its inputs, its estimates and
    their standard deviations, and the gateway's status frames (worst-case stuffing)."""
    channel_map = mapping.plants[plant]
    frames = {f for f, _ in (*channel_map.inputs, *channel_map.outputs.values())}
    frames |= {f for f, _ in channel_map.std_outputs.values()} | set(STATUS_FRAMES_SENT)
    return bus_load(mapping.database, bitrate_bps, frames)


def resolved_table(mapping: BusMapping) -> list[str]:
    """The mapping as ``check-mapping`` prints it: per plant, each channel's frame (id and its
    width, cycle, CAN FD, pages of a multiplexed frame, protection; an input's timeout),
    signal, the signal's unit and the conversion to the channel's; an estimate's sigma
    signal, where it has one."""
    lines = [f"mapping {mapping.source}", "status frames (InputStale bits): " + ", ".join(
        f"{bit} {name}" for bit, name in enumerate(mapping.status_frames))]  # fmt: skip
    for plant, channel_map in mapping.plants.items():
        lines.append(f"\n{plant}")
        lines.append(f"  {'kind':8} {'channel':24} {'frame':22} {'id':>14} {'cycle':>13} "
                     f"{'e2e':8} {'timeout':>8}  {'signal':24} {'unit':6} conversion")  # fmt: skip
        rows = [
            *(("input", channel, signal) for signal, channel in channel_map.inputs.items()),
            *(("output", name, signal) for name, signal in channel_map.outputs.items()),
            *(("command", name, signal) for name, signal in channel_map.commands.items()),
        ]
        std = channel_map.std_outputs
        for kind, channel, (frame, signal) in rows:
            message = mapping.database.get_message_by_name(frame)
            unit = message.get_signal_by_name(signal).unit or ""
            width = 29 if message.is_extended_frame else 11
            cycle = f"{message.cycle_time} ms" if message.cycle_time else "event"
            cycle += " FD" if message.is_fd else ""
            pages = page_count(message)
            cycle += f" x{pages}" if pages > 1 else ""
            timeout_s = channel_map.timeouts_s.get(frame) if kind == "input" else None
            timeout = "-" if timeout_s is None else f"{1000 * timeout_s:g} ms"
            conversion = channel_map.conversion((frame, signal))
            converted = (
                "-"
                if conversion == Conversion()
                else f"x {conversion.factor:.6g} + {conversion.offset:g} {unit_symbol(channel)}"
            )
            if kind == "output":
                where = std.get(channel)
                converted += f"; sigma {where[0]}.{where[1]}" if where else "; no sigma"
            lines.append(
                f"  {kind:8} {channel:24} {frame:22} {message.frame_id:#10x} ({width}) "
                f"{cycle:>13} {channel_map.protection(frame).profile:8} {timeout:>8}  "
                f"{signal:24} {unit:6} {converted}"
            )
    return lines
