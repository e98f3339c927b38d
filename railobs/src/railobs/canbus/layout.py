"""A message's signal values to its data bytes and back, the bit layout compiled once.

cantools' ``Message.encode`` and ``decode_simple`` walk the message's codec tree, check and
convert on every call; for an ordinary frame that is the same work each time.
:class:`FrameLayout` keeps what it needs: each signal's conversion and cantools' own
compiled bit layouts (one for the big-endian signals, one for the little-endian). It gives
exactly the bytes ``Message.encode(values, scaling=True, strict=False)`` gives, and the
values ``Message.decode_simple(data, decode_choices=False)`` gives, in a third of the time.
A multiplexed or container frame is left to cantools.

Checking is the caller's: :class:`~railobs.canbus.codec.FrameEncoder` checks every value
against what its signal can carry (or its value table) before packing, and
:class:`~railobs.canbus.codec.FrameDecoder` the data's length before unpacking.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import cast

from cantools.database.can import Message
from cantools.database.utils import create_encode_decode_formats


class FrameLayout:
    def __init__(self, message: Message) -> None:
        self.message = message
        self._compiled = not (message.is_multiplexed() or message.is_container)
        signals = message.signals
        self._to_raw: tuple[tuple[str, Callable[[float], int | float]], ...] = tuple(
            (s.name, s.conversion.numeric_scaled_to_raw) for s in signals
        )
        self._to_scaled = tuple((s.name, s.conversion.raw_to_scaled) for s in signals)
        formats = create_encode_decode_formats(signals, message.length)
        self._big, self._little = formats.big_endian, formats.little_endian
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
        packed = int.from_bytes(self._big.pack(raw), "big") | int.from_bytes(
            self._little.pack(raw), "little"
        )
        return bytearray(packed.to_bytes(self._length, "big"))

    def unpack(self, data: bytes) -> Mapping[str, float]:
        """Every signal's physical value in ``data`` (of the message's length); value-table
        codes as numbers. Raises cantools' ``DecodeError`` on a multiplexer value the DBC
        does not define."""
        if not self._compiled:
            decoded = self.message.decode_simple(data, decode_choices=False)
        else:
            raw = {**self._big.unpack(data), **self._little.unpack(data[::-1])}
            decoded = {name: to_scaled(raw[name], False) for name, to_scaled in self._to_scaled}
        return cast("Mapping[str, float]", decoded)  # numbers: no choices decoded
