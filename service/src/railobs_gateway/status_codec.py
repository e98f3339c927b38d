"""The gateway's own frames: ``GwStatus``, ``GwInputHealth`` and ``GwCounters`` from what the
loop knows, their per-input bits in the mapping's order (``status_frames``). What a bus's DBC
must carry for the gateway to send them is :mod:`railobs.canbus.gateway_bus`'s to check.

Bit ``k`` of ``GwStatus.InputStale`` and of ``GwInputHealth``'s two masks is input frame
``k`` of the mapping's ``status_frames``. ``GwStatus``'s alarms: ``ForeignSender`` (a second
sender on an output id), ``InputConflict`` (one on an input), ``KernelDrops``.
"""

from __future__ import annotations

from collections.abc import Mapping

from railobs.canbus.codec import FrameEncoder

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
