"""The load the cyclic frames put on a classic CAN bus, counted at worst-case bit stuffing.

A classic frame with an 11-bit id and ``n`` data bytes has ``s = 34 + 8 n`` bits
between the start of frame and the CRC that stuffing applies to (``54 + 8 n``
with a 29-bit id: SRR, IDE and 18 more id bits), and 13 fixed-form bits after
them (CRC delimiter, ACK, end of frame, interframe space). At worst one stuff
bit follows every four bits after the first:

.. math::

    b(n) = s + 13 + \\left\\lfloor \\frac{s - 1}{4} \\right\\rfloor,
    \\qquad b(8) = 135 \\text{ (160 extended)},

so a 1 Mbit/s bus carries at most about 7,400 eight-byte frames a second.
"""

from __future__ import annotations

from collections.abc import Iterable

from cantools.database.can import Database

DEFAULT_BITRATE_BPS = 1_000_000
LOAD_BUDGET = 0.60
"""The share of the bus the configured cycle times may take (CAN practice: 50-70 %)."""


def frame_bits_worst_case(data_bytes: int, extended: bool = False) -> int:
    """Bits on the wire of one classic frame, worst-case stuffing (``extended``: 29-bit id)."""
    if not 0 <= data_bytes <= 8:
        raise ValueError(f"a classic CAN frame carries 0-8 data bytes, not {data_bytes}")
    stuffed = (54 if extended else 34) + 8 * data_bytes
    return stuffed + 13 + (stuffed - 1) // 4


def bus_load(database: Database, bitrate_bps: float, frames: Iterable[str] | None = None) -> float:
    """The share of ``bitrate_bps`` taken by the cyclic ``frames`` (every cyclic frame if None)."""
    names = set(frames) if frames is not None else None
    bits_per_s = 0.0
    for message in database.messages:
        if not message.cycle_time or (names is not None and message.name not in names):
            continue
        bits = frame_bits_worst_case(message.length, bool(message.is_extended_frame))
        bits_per_s += bits * 1000.0 / message.cycle_time
    return bits_per_s / bitrate_bps
