"""Everything a gateway is built from, built once from its config and bus mapping:
:func:`build_parts`. No thread, no socket, no Zenoh session: the drivers add those.

Building checks what a start must: the plant's channels in the mapping, the gateway's own
frames in its DBC, the bus load within budget, each observer's tuned file, the command key;
and gives the observers the wheel radii kept in ``calibration.file``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from cantools.database.can import Database

from railobs.arrays import FloatArray, IndexArray
from railobs.canbus.busload import DEFAULT_BITRATE_BPS, LOAD_BUDGET
from railobs.canbus.channels import ChannelMap
from railobs.canbus.codec import EstimateEncoder, FrameDecoder, FrameEncoder
from railobs.canbus.gateway_bus import COMMAND_FRAME, check_gateway_bus, sent_frames
from railobs.canbus.mapping import (
    BusMapping,
    load_mapping,
    plant_bus_load,
    shipped_mapping,
)
from railobs.config import ConfigError
from railobs.observers import ObserverSettings
from railobs.observers.uncertainty import UncertaintySettings
from railobs.plants import Plant, load_plant
from railobs_gateway.config import GatewayConfig
from railobs_gateway.input_health import InputHealth
from railobs_gateway.observer_bank import ObserverBank
from railobs_gateway.plausibility import SpeedPlausibility
from railobs_gateway.radius_file import load_radii
from railobs_gateway.receiver import SecondSenders
from railobs_gateway.schedule import OutputSchedule
from railobs_gateway.secoc import SecOcGuard, read_key_file
from railobs_gateway.status_codec import StatusCodec
from railobs_gateway.store import LatestValues

log = logging.getLogger(__name__)

COMMAND_SIGNALS = {
    (COMMAND_FRAME, "Reset"): "command.reset",
    (COMMAND_FRAME, "SelectObserver"): "command.select",
    (COMMAND_FRAME, "Freshness"): "command.freshness",
    (COMMAND_FRAME, "Mac"): "command.mac",
}
"""``GwCommand``'s signals, decoded as channels of their own beside the plant's."""


def receive_decoder(database: Database, channel_map: ChannelMap) -> FrameDecoder:
    """The decoder of the plant's input frames and of ``GwCommand``."""
    return FrameDecoder(
        database, replace(channel_map, inputs={**channel_map.inputs, **COMMAND_SIGNALS})
    )


def bus_mapping(config: GatewayConfig) -> BusMapping:
    """The mapping the config names (``bus.mapping``), or the shipped rig's."""
    return load_mapping(Path(config.bus.mapping)) if config.bus.mapping else shipped_mapping()


@dataclass(frozen=True)
class FrameIndex:
    """Where each input frame's channels sit in the store's snapshot."""

    channels_of_frame: dict[str, IndexArray]
    frame_of_channel: dict[int, str]
    age_channels: IndexArray
    """The watched frames' channels, one run a frame, for each frame's age in one reduction."""
    age_starts: IndexArray
    age_offsets_s: FloatArray
    """Per channel of :attr:`age_channels`, its frame's timeout less its own (0 for one with
    none of its own): a frame is stale once a channel outlives its timeout."""

    @classmethod
    def build(
        cls, store: LatestValues, channel_map: ChannelMap, watched: list[str], time_scale: float
    ) -> FrameIndex:
        """``time_scale``: plant seconds per wall second (the ages are wall seconds)."""
        frame_channels = {
            frame: [channel for (of, _), channel in channel_map.inputs.items() if of == frame]
            for frame in channel_map.input_frames
        }
        offsets = [
            (
                channel_map.timeouts_s[frame]
                - channel_map.channel_timeouts_s.get(channel, channel_map.timeouts_s[frame])
            )
            / time_scale
            for frame in watched
            for channel in frame_channels[frame]
        ]
        channels_of_frame = {
            frame: store.index_of(channels) for frame, channels in frame_channels.items()
        }
        runs = [channels_of_frame[f] for f in watched]
        return cls(
            channels_of_frame,
            {int(i): frame for frame, indices in channels_of_frame.items() for i in indices},
            np.concatenate(runs) if runs else np.zeros(0, dtype=np.intp),
            np.cumsum([0, *map(len, runs)])[:-1],
            np.array(offsets, dtype=float),
        )


@dataclass(frozen=True)
class Parts:
    """A gateway's parts; the core and the drivers share them."""

    config: GatewayConfig
    database: Database
    plant: Plant
    channel_map: ChannelMap
    decoder: FrameDecoder
    store: LatestValues
    speed_plausibility: SpeedPlausibility
    bank: ObserverBank
    encoder: FrameEncoder
    status_codec: StatusCodec
    modes: dict[str, int]
    """Each observer's ``GwStatus.Mode`` code."""
    schedule: OutputSchedule
    second: SecondSenders
    health: InputHealth
    frames: FrameIndex
    guard: SecOcGuard

    def estimate_encoder(self) -> EstimateEncoder:
        """The encoder of the primary observer's estimates into the mapping's frames."""
        names = self.bank.primary.estimate_names
        return EstimateEncoder(self.encoder, self.channel_map, names)

    def received_ids(self) -> list[tuple[int, bool]]:
        """``(id, extended)`` of the inputs, the commands, and the gateway's own outputs (to
        hear a second sender)."""
        names = [*self.channel_map.input_frames, COMMAND_FRAME]
        messages = [self.database.get_message_by_name(n) for n in names]
        return [(m.frame_id, bool(m.is_extended_frame)) for m in messages] + sorted(
            self.second.own_ids
        )

    def output_kinds(self) -> dict[int, tuple[bool, bool]]:
        """Each output frame's id to ``(extended, CAN FD)``, as the publisher sends it (an id
        is one frame's: :func:`~railobs.canbus.gateway_bus.check_gateway_bus`)."""
        return {
            m.frame_id: (bool(m.is_extended_frame), bool(m.is_fd))
            for m in self.database.messages
            if (m.frame_id, bool(m.is_extended_frame)) in self.second.own_ids
        }


def build_parts(config: GatewayConfig, mapping: BusMapping | None = None) -> Parts:
    """The parts of a gateway on ``mapping`` (the config's, :func:`bus_mapping`, if None).

    Raises :class:`~railobs.config.ConfigError` (or ``ValueError``) naming what is wrong."""
    mapping = bus_mapping(config) if mapping is None else mapping
    database = mapping.database
    plant = load_plant(
        config.plant.name,
        config.plant_params,
        parameter_file=Path(config.plant.parameter_file) if config.plant.parameter_file else None,
        overrides_source="gateway config",
        overrides_prefix="plant.params",
    )
    channel_map, warnings = check_gateway_bus(
        mapping, plant.name, [entry.name for entry in config.observers]
    )
    for warning in warnings:
        log.warning("railobs-gateway: %s: %s", mapping.source, warning)
    _check_bus_load(mapping, plant.name, config.bus.bitrate or DEFAULT_BITRATE_BPS)
    channels = sorted(set(channel_map.inputs.values()))
    store = LatestValues(channels)
    loop = config.loop
    bank = ObserverBank(config.observers, plant, observer_settings(config), store.index_of)
    if config.calibration.file is not None:
        load_radii(Path(config.calibration.file), plant.name, bank.observers)
    encoder = FrameEncoder(database, channel_map.protections)
    mode_choices = database.get_message_by_name("GwStatus").get_signal_by_name("Mode").choices
    modes = {str(name): int(code) for code, name in (mode_choices or {}).items()}
    own_outputs = sent_frames(channel_map)
    sent_messages = [database.get_message_by_name(n) for n in own_outputs]
    second = SecondSenders(
        frozenset((m.frame_id, bool(m.is_extended_frame)) for m in sent_messages)
    )
    # Overdue after its timeout in wall seconds: an emulated rig slowed down sends slower.
    watched = {
        name: channel_map.timeouts_s[name] / loop.time_scale
        for name in mapping.status_frames
        if name in channel_map.input_frames
    }
    schedule = OutputSchedule.build(
        database, own_outputs, loop.rate_hz, config.zenoh.publish_rate_hz,
        config.zenoh.status_rate_hz,
    )  # fmt: skip
    health = InputHealth(mapping.status_frames, watched, 1.0 / loop.rate_hz, second)
    return Parts(
        config=config,
        database=database,
        plant=plant,
        channel_map=channel_map,
        decoder=receive_decoder(database, channel_map),
        store=store,
        speed_plausibility=SpeedPlausibility(plant, channels),
        bank=bank,
        encoder=encoder,
        status_codec=StatusCodec(encoder, modes),
        modes=modes,
        schedule=schedule,
        second=second,
        health=health,
        frames=FrameIndex.build(store, channel_map, health.watched, loop.time_scale),
        guard=_secoc_guard(config, database.get_message_by_name(COMMAND_FRAME).frame_id),
    )


def observer_settings(config: GatewayConfig) -> ObserverSettings:
    """The observers' settings at the loop's rate, in plant time."""
    loop = config.loop
    return ObserverSettings(
        rate_hz=loop.rate_hz / loop.time_scale,
        max_measurement_age_s=loop.max_measurement_age_s,
        max_input_age_s=loop.max_input_age_s,
        max_prediction_s=loop.max_prediction_s,
        max_unmeasured_s=loop.max_unmeasured_s,
        measurement_lag_s=loop.measurement_lag_s,
        uncertainty=UncertaintySettings(wheel_radius_std_rel=config.calibration.radius_std_rel),
    )


def _secoc_guard(config: GatewayConfig, frame_id: int) -> SecOcGuard:
    """The guard of ``config.commands``; its key is read once, here, at start-up."""
    settings = config.commands
    key = None
    if settings.enabled and settings.key_file is not None:
        key = read_key_file(Path(settings.key_file), "gateway config")
    return SecOcGuard(
        frame_id,
        key,
        settings.max_per_s,
        settings.freshness_window,
        None if settings.freshness_file is None else Path(settings.freshness_file),
    )


def _check_bus_load(mapping: BusMapping, plant: str, bitrate_bps: float) -> None:
    """The plant's cyclic frames must fit the bus-load budget at the bus's bit rate."""
    load = plant_bus_load(mapping, plant, bitrate_bps)
    if load > LOAD_BUDGET:
        raise ConfigError(
            mapping.source, "plants", f"{plant}'s cyclic frames take {100 * load:.1f} % of "
            f"{bitrate_bps / 1e6:g} Mbit/s; the budget is {100 * LOAD_BUDGET:.0f} %",
        )  # fmt: skip
