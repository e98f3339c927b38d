"""A frame's end-to-end protection: its rolling counter and checksum, by profile.

- ``railobs`` (railobs' own frames, the default): a 4-bit (or 8-bit) ``Counter``
  signal, +1 modulo 16 (256) per frame, and ``Checksum`` in the last byte,
  CRC-8/SAE-J1850 over the frame id (two bytes, little-endian; four for a 29-bit id)
  and the bytes before it (:func:`railobs.canbus.checksum.frame_checksum`).
- ``profile2``: AUTOSAR E2E Profile 2. The counter in the low nibble of byte 1
  (0-15), the CRC in byte 0: CRC-8H2F over bytes 1 to the last, then the data id
  the counter selects from the frame's 16-entry ``DataIDList``:

  .. math::

      d_0 = \\mathrm{CRC8H2F}(d_1, \\dots, d_{n-1}, \\mathrm{DataIDList}[d_1 \\wedge 0xF])

  A frame sent under another data id list (another frame's, another vehicle's)
  fails its CRC.
- ``none``: neither; the frame's values are checked for range only.
"""

from __future__ import annotations

from dataclasses import dataclass

from railobs.canbus.checksum import crc8h2f, frame_checksum
from railobs.canbus.database import CHECKSUM, COUNTER

PROFILES = ("railobs", "profile2", "none")
DATA_IDS = 16
"""Profile 2's ``DataIDList`` has one data id per counter value."""


@dataclass(frozen=True)
class Protection:
    profile: str = "railobs"
    counter: str | None = COUNTER
    """The counter's signal (None: no sequence to check)."""
    checksum: str | None = CHECKSUM
    data_ids: tuple[int, ...] = ()
    """Profile 2's ``DataIDList``."""
    counter_modulus: int = 16
    """The counter counts modulo this: 16 for 4 bits, 256 for 8."""
    max_delta_counter: int = 1
    """How far the counter may step from one frame received to the next (AUTOSAR E2E's
    ``MaxDeltaCounter``): more than 1 tolerates that many frames lost minus one."""

    @property
    def checksum_byte(self) -> int:
        """Where the checksum sits in the data."""
        return 0 if self.profile == "profile2" else -1

    def expected(self, frame_id: int, data: bytes, extended: bool = False) -> int | None:
        """The checksum ``data`` should carry (None: the profile has none); ``extended``: a
        29-bit id, which railobs' checksum covers whole."""
        if self.profile == "railobs":
            return frame_checksum(frame_id, data, extended)
        if self.profile == "profile2":
            return crc8h2f(bytes(data[1:]) + bytes((self.data_ids[data[1] & 0x0F],)))
        return None

    def signed(self, frame_id: int, data: bytearray, extended: bool = False) -> bytes:
        """``data`` with its checksum in place."""
        checksum = self.expected(frame_id, bytes(data), extended)
        if checksum is not None:
            data[self.checksum_byte] = checksum
        return bytes(data)

    @property
    def signals(self) -> tuple[str, ...]:
        """The signals the protection owns (not payload)."""
        return tuple(s for s in (self.counter, self.checksum) if s is not None)


RAILOBS = Protection()
