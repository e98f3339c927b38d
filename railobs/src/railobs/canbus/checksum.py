"""The frame checksum: CRC-8/SAE-J1850 over the frame id and the data before it.

.. math::

    c = \\mathrm{CRC8}_{0x1D}(\\mathrm{id}_{0..7}, \\mathrm{id}_{8..15}, d_0, \\dots, d_6),
    \\quad \\text{init } 0xFF,\\ \\text{xor-out } 0xFF

Covering the id (as AUTOSAR E2E profiles do with their data id) catches a
frame whose payload is intact but whose id was corrupted into another frame's.
The checksum sits in the last data byte.
"""

from __future__ import annotations

POLYNOMIAL = 0x1D
INIT = 0xFF
XOR_OUT = 0xFF


def _table() -> tuple[int, ...]:
    rows = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ POLYNOMIAL) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        rows.append(crc)
    return tuple(rows)


_TABLE = _table()


def crc8(data: bytes) -> int:
    """CRC-8/SAE-J1850 of ``data`` (check value of ``b"123456789"``: 0x4B)."""
    crc = INIT
    for byte in data:
        crc = _TABLE[crc ^ byte]
    return crc ^ XOR_OUT


def frame_checksum(frame_id: int, data: bytes) -> int:
    """The checksum of a frame whose last byte is the checksum (``data`` is the whole payload)."""
    return crc8(bytes((frame_id & 0xFF, (frame_id >> 8) & 0xFF)) + data[:-1])
