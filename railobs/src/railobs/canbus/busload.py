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

A CAN FD frame (ISO 11898-1:2015) is stuffed dynamically over ``s = 22 + 8 n``
bits from the start of frame to its data's end (``41 + 8 n`` extended: RRS, FDF,
res, BRS, ESI and the DLC), then carries a stuff count and CRC with fixed stuff
bits (``4 + 17 + 6`` bits up to 16 data bytes, ``4 + 21 + 7`` beyond) and the
same 13 bits after them:

.. math::

    b_{FD}(n) = s + \\left\\lfloor \\frac{s - 1}{4} \\right\\rfloor + c(n) + 13,
    \\qquad b_{FD}(8) = 147,\\ b_{FD}(64) = 712,

counted as if all of it went at the nominal bit rate (no bit-rate switching): a
bound on the time it takes the bus, whatever the data phase's rate.
"""

from __future__ import annotations

from collections.abc import Iterable

from cantools.database.can import Database

DEFAULT_BITRATE_BPS = 1_000_000
SATURATED_FPS = DEFAULT_BITRATE_BPS / 135
"""Eight-byte frames a second a saturated 1 Mbit/s classic bus carries, at worst-case stuffing
(:func:`frame_bits_worst_case`: 135 bits)."""
LOAD_BUDGET = 0.60
"""The share of the bus the configured cycle times may take (CAN practice: 50-70 %)."""


FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
"""The data lengths a CAN FD frame's DLC can say."""


def frame_bits_worst_case(data_bytes: int, extended: bool = False, fd: bool = False) -> int:
    """Bits on the wire of one frame, worst-case stuffing (``extended``: 29-bit id; ``fd``:
    CAN FD, at the nominal rate throughout)."""
    if fd:
        if data_bytes not in FD_LENGTHS:
            raise ValueError(f"a CAN FD frame carries one of {FD_LENGTHS} bytes, not {data_bytes}")
        stuffed = (41 if extended else 22) + 8 * data_bytes
        crc_field = 4 + 17 + 6 if data_bytes <= 16 else 4 + 21 + 7
        return stuffed + (stuffed - 1) // 4 + crc_field + 13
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
        bits = frame_bits_worst_case(
            message.length, bool(message.is_extended_frame), bool(message.is_fd)
        )
        bits_per_s += bits * 1000.0 / message.cycle_time
    return bits_per_s / bitrate_bps
