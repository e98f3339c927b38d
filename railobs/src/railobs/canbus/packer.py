"""A message's signal values packed into its data bytes, the layout compiled once.

cantools' ``Message.encode`` walks its codec tree, checks and converts every call; for an
ordinary frame that is the same work each time. :class:`Packer` keeps what it needs: each
signal's scaled-to-raw conversion and cantools' own compiled bit layouts (one for the
big-endian signals, one for the little-endian), so it gives exactly the bytes
``Message.encode(values, scaling=True, strict=False)`` gives, in a third of the time. A
multiplexed or container frame is left to cantools.

Checking is the caller's (:class:`~railobs.canbus.codec.FrameEncoder` checks every value
against what its signal can carry, or against its value table, before packing).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

from cantools.database.can import Message
from cantools.database.utils import create_encode_decode_formats


class Packer:
    def __init__(self, message: Message) -> None:
        self.message = message
        self._compiled = not (message.is_multiplexed() or message.is_container)
        signals = message.signals
        self._to_raw: tuple[tuple[str, Callable[[float], int | float]], ...] = tuple(
            (s.name, s.conversion.numeric_scaled_to_raw) for s in signals
        )
        formats = create_encode_decode_formats(signals, message.length)
        self._pack_big, self._pack_little = formats.big_endian.pack, formats.little_endian.pack
        self._length = message.length
        self.codes: dict[str, frozenset[int]] = {
            s.name: frozenset(s.conversion.choices) for s in signals if s.conversion.choices
        }
        """Each signal's value-table raw codes (the ones that may lie outside its range)."""

    def raw(self, signal: str, value: float) -> int | float:
        """``value`` of ``signal`` as its raw number."""
        return self.message.get_signal_by_name(signal).conversion.numeric_scaled_to_raw(value)

    def pack(self, values: Mapping[str, float]) -> bytearray:
        """The data bytes carrying ``values`` (physical, every signal of the message)."""
        if not self._compiled:
            return bytearray(self.message.encode(dict(values), scaling=True, strict=False))
        raw = {name: to_raw(values[name]) for name, to_raw in self._to_raw}
        packed = int.from_bytes(self._pack_big(raw), "big") | int.from_bytes(
            self._pack_little(raw), "little"
        )
        return bytearray(packed.to_bytes(self._length, "big"))
