"""What a simulator node hears of the bus: on SocketCAN, only the frames it takes, filtered
in the kernel, so that a busy bus cannot fill its socket with frames it would only drop and
push out the ones it waits for.

Elsewhere it hears everything and drops what it does not take itself: python-can filters
those buses after reading, and its ``recv(timeout=0)`` then returns None at the first frame
it filtered out, with the frames behind it still waiting (a drain would stop there)."""

from __future__ import annotations

from collections.abc import Iterable

import can
from can.interfaces.socketcan import SocketcanBus
from cantools.database.can import Database


def listen_only_to(bus: can.BusABC, database: Database, frames: Iterable[str]) -> None:
    """Let a SocketCAN ``bus`` deliver only ``frames`` (names in ``database``)."""
    if not isinstance(bus, SocketcanBus):
        return
    messages = [database.get_message_by_name(name) for name in frames]
    bus.set_filters(
        [
            {
                "can_id": message.frame_id,
                "can_mask": 0x1FFFFFFF if message.is_extended_frame else 0x7FF,
                "extended": message.is_extended_frame,
            }
            for message in messages
        ]
    )
