"""The frame checksums: CRC-8/SAE-J1850 (railobs' own frames) and CRC-8H2F (AUTOSAR).

railobs' frames carry CRC-8/SAE-J1850 over the frame id and the data before it:

.. math::

    c = \\mathrm{CRC8}_{0x1D}(\\mathrm{id}_{0..7}, \\mathrm{id}_{8..15}, d_0, \\dots, d_6),
    \\quad \\text{init } 0xFF,\\ \\text{xor-out } 0xFF

Covering the id (as AUTOSAR E2E profiles do with their data id) catches a
frame whose payload is intact but whose id was corrupted into another frame's.
The checksum sits in the last data byte. AUTOSAR's E2E Profile 2 uses
CRC-8H2F (polynomial 0x2F, init and xor-out 0xFF) instead
(:mod:`railobs.canbus.protection`).
"""

from __future__ import annotations

SAE_J1850 = 0x1D
H2F = 0x2F
INIT = 0xFF
XOR_OUT = 0xFF


def _table(polynomial: int) -> tuple[int, ...]:
    rows = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ polynomial) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        rows.append(crc)
    return tuple(rows)


_TABLES = {SAE_J1850: _table(SAE_J1850), H2F: _table(H2F)}


def _crc(data: bytes, polynomial: int) -> int:
    table = _TABLES[polynomial]
    crc = INIT
    for byte in data:
        crc = table[crc ^ byte]
    return crc ^ XOR_OUT


def crc8(data: bytes) -> int:
    """CRC-8/SAE-J1850 of ``data`` (check value of ``b"123456789"``: 0x4B)."""
    return _crc(data, SAE_J1850)


def crc8h2f(data: bytes) -> int:
    """CRC-8H2F (AUTOSAR) of ``data`` (check value of ``b"123456789"``: 0xDF)."""
    return _crc(data, H2F)


def frame_checksum(frame_id: int, data: bytes, extended: bool = False) -> int:
    """The checksum of a frame whose last byte is the checksum (``data`` is the whole payload):
    over its id, little-endian (two bytes; four, the whole 29 bits, for an extended id), then
    the bytes before the checksum."""
    return crc8(frame_id.to_bytes(4 if extended else 2, "little") + data[:-1])
