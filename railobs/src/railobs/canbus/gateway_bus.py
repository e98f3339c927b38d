"""What a bus must carry for the gateway to run on it, checked once for every tool:
``check-mapping`` refuses what the gateway would, first, and says what will not be published.

:func:`check_gateway_bus` raises :class:`~railobs.config.ConfigError` (the mapping file, the
frame, the signal and what was expected) for what the gateway cannot run on:

- a DBC without the gateway's own frames (``GwStatus``, ``GwInputHealth``, ``GwCounters``,
  ``GwCommand``), or one of them without its ``Counter`` and ``Checksum``;
- two frames the gateway sends under one id number (an 11-bit one and a 29-bit one);
- a multiplexed sigma frame;
- an estimate signal without its ``<signal>Valid`` sibling in the same frame;
- more status frames than ``GwStatus.InputStale`` has bits.

and returns, as warnings, what it runs on but does not publish fully:

- an estimate with no ``...Std`` signal (its sigma is not published on CAN);
- a signal of an output frame that is no estimate slot (sent as its DBC initial value);
- a ``GwStatus.Mode`` without a value table, or without a code for a configured observer
  (``Mode`` reads 0, "none").
"""

from __future__ import annotations

from collections.abc import Sequence

from railobs.canbus.channels import ChannelMap
from railobs.canbus.codec import default_value, spare_signals
from railobs.canbus.database import CHECKSUM, COUNTER, VALID_SUFFIX
from railobs.canbus.mapping import STATUS_FRAMES_SENT, BusMapping
from railobs.canbus.multiplex import pages_of
from railobs.config import ConfigError

COMMAND_FRAME = "GwCommand"
"""The frame the gateway obeys (``docs/commands.md``)."""
GATEWAY_FRAMES = (*STATUS_FRAMES_SENT, COMMAND_FRAME)
"""The frames the gateway itself sends or obeys: a mapping's DBC must have them."""


def sent_frames(channel_map: ChannelMap) -> list[str]:
    """The frames the gateway sends on this plant's bus: its estimate and sigma frames (by
    name), then its own status frames."""
    outputs = [*channel_map.outputs.values(), *channel_map.std_outputs.values()]
    return [*sorted({frame for frame, _ in outputs}), *STATUS_FRAMES_SENT]


def check_gateway_bus(
    mapping: BusMapping, plant: str, observers: Sequence[str] = ()
) -> tuple[ChannelMap, list[str]]:
    """``plant``'s channel map in ``mapping``, checked for the gateway, and the warnings;
    ``observers``: the configured ones, whose ``Mode`` codes the DBC should name."""
    if plant not in mapping.plants:
        raise ConfigError(
            mapping.source, "plants", f"has no {plant!r}; it maps {', '.join(mapping.plants)}"
        )
    database, source = mapping.database, mapping.source
    names = {m.name for m in database.messages}
    for frame in GATEWAY_FRAMES:
        if frame not in names:
            raise ConfigError(source, "dbc", f"lacks the gateway's own frame {frame}")
        signals = {s.name for s in database.get_message_by_name(frame).signals}
        if not {COUNTER, CHECKSUM} <= signals:
            raise ConfigError(
                source, "dbc", f"{frame} lacks {COUNTER} or {CHECKSUM}: the gateway "
                "protects its own frames as railobs' DBC does",
            )  # fmt: skip
    channel_map = mapping.plants[plant]
    numbers: dict[int, str] = {}
    for frame in sorted(sent_frames(channel_map)):
        frame_id = database.get_message_by_name(frame).frame_id
        if frame_id in numbers:
            raise ConfigError(
                source, f"plants.{plant}.outputs", f"{frame} and {numbers[frame_id]} have one "
                f"id, {frame_id:#x} (one 11-bit, one 29-bit): the gateway sends each of its "
                "frames under an id of its own",
            )  # fmt: skip
        numbers[frame_id] = frame
    for name, (frame, signal) in channel_map.outputs.items():
        page = next(p for p in pages_of(database.get_message_by_name(frame)) if signal in p.signals)
        if f"{signal}{VALID_SUFFIX}" not in page.signals:
            raise ConfigError(
                source, f"plants.{plant}.outputs.{name}", f"{frame}.{signal} has no "
                f"{signal}{VALID_SUFFIX} signal beside it (on its page): each estimate goes "
                "out with its valid flag",
            )  # fmt: skip
    for frame in sorted({f for f, _ in channel_map.std_outputs.values()}):
        if len(pages_of(database.get_message_by_name(frame))) > 1:
            raise ConfigError(
                source, "std_frames", f"{frame} is multiplexed: sigmas go in plain frames"
            )
    bits = database.get_message_by_name("GwStatus").get_signal_by_name("InputStale")
    if len(mapping.status_frames) > bits.length:
        raise ConfigError(
            source,
            "status_frames",
            f"names {len(mapping.status_frames)} frames; GwStatus.InputStale has "
            f"{bits.length} bits",
        )
    return channel_map, _warnings(mapping, channel_map, observers)


def _warnings(mapping: BusMapping, channel_map: ChannelMap, observers: Sequence[str]) -> list[str]:
    database, plant = mapping.database, channel_map.plant
    said = []
    std = channel_map.std_outputs
    for name, (frame, _) in channel_map.outputs.items():
        where = std.get(name)
        has_std = where is not None and any(
            s.name == where[1] for s in database.get_message_by_name(where[0]).signals
        )
        if not has_std:
            place = (
                f"{where[0]} has no {where[1]}"
                if where
                else f"{frame} has no std frame ([std_frames])"
            )
            said.append(f"{plant}: {name}'s sigma is not published on CAN: {place}")
    for frame in sorted({f for f, _ in channel_map.outputs.values()}):
        for signal in spare_signals(database.get_message_by_name(frame), channel_map):
            said.append(
                f"{plant}: {frame}.{signal.name} is no estimate slot (no {signal.name}"
                f"{VALID_SUFFIX}): sent as its initial value {default_value(signal)}"
            )
    mode = database.get_message_by_name("GwStatus").get_signal_by_name("Mode")
    codes = {str(n) for n in (mode.choices or {}).values()}
    if not codes:
        said.append("GwStatus.Mode has no value table: Mode goes out 0 whatever the observer")
    for observer in observers:
        if codes and observer not in codes:
            said.append(f"GwStatus.Mode has no code for {observer}: Mode goes out 0 for it")
    return said
