"""The gateway's own frames: ``GwStatus``, ``GwInputHealth`` and ``GwCounters`` from what the
loop knows, their per-input bits in the mapping's order (``status_frames``); and what a bus's
DBC must carry for the gateway to send them.

Bit ``k`` of ``GwStatus.InputStale`` and of ``GwInputHealth``'s two masks is input frame
``k`` of the mapping's ``status_frames``. ``GwStatus``'s alarms: ``ForeignSender`` (a second
sender on an output id), ``InputConflict`` (one on an input), ``KernelDrops``.
"""

from __future__ import annotations

from collections.abc import Mapping

from railobs.canbus.channels import ChannelMap
from railobs.canbus.codec import FrameEncoder
from railobs.canbus.database import CHECKSUM, COUNTER
from railobs.canbus.mapping import STATUS_FRAMES_SENT, BusMapping
from railobs.config import ConfigError
from railobs_gateway.receiver import COMMAND_FRAME

GATEWAY_FRAMES = (*STATUS_FRAMES_SENT, COMMAND_FRAME)
"""The frames the gateway itself sends or obeys: a mapping's DBC must have them."""
FOREIGN_SENDER_ALARM, INPUT_CONFLICT_ALARM, KERNEL_DROPS_ALARM = 1, 2, 4
"""``GwStatus``'s alarm bits, as :meth:`StatusCodec.status` takes them."""
JITTER_MAX_US = 2550.0
"""``GwStatus.JitterMax`` saturates here."""
WRAP = 65536
"""The 16-bit counters wrap."""


class StatusCodec:
    def __init__(self, encoder: FrameEncoder, modes: Mapping[str, int]) -> None:
        """``modes``: observer name to its ``GwStatus.Mode`` code."""
        self._encoder, self._modes = encoder, modes

    def status(
        self, primary: str, health: int, stale: int, overruns: int, jitter_us: float, alarms: int
    ) -> tuple[int, bytes]:
        return self._encoder.encode(
            "GwStatus",
            {
                "Mode": self._modes.get(primary, 0),
                "Health": health & 0xFF,
                "InputStale": stale,
                "Overruns": overruns % WRAP,
                "JitterMax": min(max(jitter_us, 0.0), JITTER_MAX_US),
                "ForeignSender": int(bool(alarms & FOREIGN_SENDER_ALARM)),
                "InputConflict": int(bool(alarms & INPUT_CONFLICT_ALARM)),
                "KernelDrops": int(bool(alarms & KERNEL_DROPS_ALARM)),
            },
        )

    def input_health(self, conflict: int, implausible: int) -> tuple[int, bytes]:
        return self._encoder.encode(
            "GwInputHealth", {"InputConflict": conflict, "InputImplausible": implausible}
        )

    def counters(self, received: int, rejected: int, published: int) -> tuple[int, bytes]:
        return self._encoder.encode(
            "GwCounters",
            {
                "FramesReceived": received % WRAP,
                "FramesRejected": rejected % WRAP,
                "FramesPublished": published % WRAP,
            },
        )


def checked_plant_map(mapping: BusMapping, plant: str) -> ChannelMap:
    """``plant``'s channel map in ``mapping``, which must also carry the gateway's own frames
    (protected, 11-bit) and as many ``InputStale`` bits as it names status frames."""
    if plant not in mapping.plants:
        raise ConfigError(
            mapping.source, "plants", f"has no {plant!r}; it maps {', '.join(mapping.plants)}"
        )
    names = {m.name for m in mapping.database.messages}
    for frame in GATEWAY_FRAMES:
        if frame not in names:
            raise ConfigError(mapping.source, "dbc", f"lacks the gateway's own frame {frame}")
        signals = {s.name for s in mapping.database.get_message_by_name(frame).signals}
        if not {COUNTER, CHECKSUM} <= signals:
            raise ConfigError(
                mapping.source, "dbc", f"{frame} lacks {COUNTER} or {CHECKSUM}: the gateway "
                "protects its own frames as railobs' DBC does",
            )  # fmt: skip
    channel_map = mapping.plants[plant]
    sent = {*GATEWAY_FRAMES, *(f for f, _ in channel_map.outputs.values())}
    sent |= {f for f, _ in channel_map.std_outputs.values()}
    for frame in sorted(sent):
        if mapping.database.get_message_by_name(frame).is_extended_frame:
            raise ConfigError(
                mapping.source, "plants", f"{frame} has an extended id: the gateway sends 11-bit "
                "ids only (it reads both)",
            )  # fmt: skip
    bits = mapping.database.get_message_by_name("GwStatus").get_signal_by_name("InputStale")
    if len(mapping.status_frames) > bits.length:
        raise ConfigError(
            mapping.source,
            "status_frames",
            f"names {len(mapping.status_frames)} frames; GwStatus.InputStale has "
            f"{bits.length} bits",
        )
    return channel_map
