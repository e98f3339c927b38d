"""What a node hears of the bus: on SocketCAN, only the frames it takes, filtered in the
kernel, so that a busy bus cannot fill its socket with frames it would only drop and push out
the ones it waits for.

Elsewhere (python-can's ``udp_multicast`` and ``virtual``) it hears everything and drops what
it does not take itself: python-can filters those buses after reading, and its
``recv(timeout=0)`` then returns None at the first frame it filtered out, with the frames
behind it still waiting (a drain would stop there)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Protocol, TypedDict

from cantools.database.can import Database

Frame = tuple[int, bool]
"""A frame's ``(id, extended)``."""


class _IdMask(TypedDict):
    can_id: int
    can_mask: int


class IdFilter(_IdMask, total=False):
    """One frame's filter, in python-can's form (``can.typechecking.CanFilter``)."""

    extended: bool


class FilteredBus(Protocol):
    """A python-can bus, as far as its filters go."""

    def set_filters(self, filters: Sequence[IdFilter] | None = None) -> None: ...


def listen_only_to(
    bus: FilteredBus, frames: Iterable[Frame], *, in_kernel: bool
) -> frozenset[Frame]:
    """Let ``bus`` deliver only ``frames`` where it filters ``in_kernel`` (SocketCAN); the set
    a node on any other bus checks each frame against itself."""
    taken = frozenset(frames)
    if in_kernel:
        bus.set_filters(
            [
                {"can_id": i, "can_mask": 0x1FFFFFFF if extended else 0x7FF, "extended": extended}
                for i, extended in sorted(taken)
            ]
        )
    return taken


def frames_named(database: Database, names: Iterable[str]) -> list[Frame]:
    """The ``(id, extended)`` of the frames ``names`` in ``database``."""
    messages = [database.get_message_by_name(name) for name in names]
    return [(m.frame_id, bool(m.is_extended_frame)) for m in messages]
