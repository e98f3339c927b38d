"""Who may command the gateway: nobody by default, else the holders of a key (SecOC-style).

A ``GwCommand`` frame's CRC and rolling counter stop careless frames, not deliberate
ones: any node can compute them. So commands are off unless ``[commands] enabled``,
and then each must carry, as AUTOSAR SecOC does on classic CAN, a freshness value
and a truncated MAC:

.. math::

    \\mathrm{MAC} = \\mathrm{trunc}_{24}\\big(\\mathrm{CMAC}_{AES\\text{-}128}(K,\\;
        id_{LE16} \\,\\|\\, d_0 \\,\\|\\, FV_{BE64})\\big)

with ``id`` the frame id, ``d_0`` the command byte (``Reset`` bit 0,
``SelectObserver`` bits 1-4) and ``FV`` the sender's 64-bit command counter, of
which the frame carries the low 16 bits. The receiver rebuilds the full value as
the smallest one above the last it accepted with those low bits, and takes it only
if the MAC verifies and it lies within ``freshness_window`` of the last: a
replayed frame is stale or fails the MAC (the MAC covers the full value, which a
replay cannot bring back), a forged one fails the MAC (one chance in 2^24 per frame,
and at most ``max_per_s`` frames a second are even looked at). The last accepted
value is kept in ``freshness_file`` across restarts; without one it lives in memory,
and after a restart a command recorded among the sender's first 65,536 could be
replayed once (``docs/commands.md``).

Every refused command is counted by reason; nothing a refused frame says is obeyed.
"""

from __future__ import annotations

import hmac
import os
import stat
from dataclasses import dataclass
from pathlib import Path

from cryptography.hazmat.primitives import cmac
from cryptography.hazmat.primitives.ciphers import algorithms

from railobs.config import ConfigError
from railobs_gateway.token_bucket import TokenBucket

FRESHNESS_BITS = 16
MAC_BITS = 24
KEY_BYTES = 16


class Refusal:
    """Why a command was not obeyed: the counter names under ``rejected``."""

    OFF = "command-off"
    RATE = "command-rate"
    MAC = "command-bad-mac"
    REPLAYED = "command-replayed"
    STALE = "command-stale"


@dataclass(frozen=True)
class Command:
    """What an obeyed ``GwCommand`` asks for."""

    reset: bool
    select: int


def command_byte(reset: bool, select: int) -> int:
    return int(reset) | (select & 0x0F) << 1


def command_mac(key: bytes, frame_id: int, reset: bool, select: int, freshness: int) -> int:
    """The 24-bit MAC of a command with the full 64-bit ``freshness`` (module docstring)."""
    signer = cmac.CMAC(algorithms.AES(key))
    signer.update(frame_id.to_bytes(2, "little"))
    signer.update(bytes([command_byte(reset, select)]))
    signer.update(freshness.to_bytes(8, "big"))
    return int.from_bytes(signer.finalize()[: MAC_BITS // 8], "big")


def read_key_file(path: Path, source: str, key: str = "commands.key_file") -> bytes:
    """The AES-128 key: 32 hex digits in a file that only its owner may read or write."""
    try:
        mode = path.stat().st_mode
        text = path.read_text(encoding="ascii").strip()
    except (OSError, UnicodeDecodeError) as error:
        reason = error.strerror if isinstance(error, OSError) else "not hex text"
        raise ConfigError(source, key, f"{path}: cannot be read: {reason}") from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ConfigError(
            source, key, f"{path}: others may read or write it (mode {stat.S_IMODE(mode):o}); "
            "chmod 600 it, owned by the service's user"
        )  # fmt: skip
    try:
        secret = bytes.fromhex(text)
    except ValueError:
        secret = b""
    if len(secret) != KEY_BYTES:
        raise ConfigError(source, key, f"{path}: expected {2 * KEY_BYTES} hex digits")
    return secret


def write_key_file(path: Path) -> None:
    """A new random key at ``path``, readable by its owner only."""
    descriptor = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(descriptor, "w", encoding="ascii") as out:
        out.write(os.urandom(KEY_BYTES).hex() + "\n")


def command_signals(
    key: bytes, frame_id: int, reset: bool, select: int, freshness: int
) -> dict[str, int]:
    """A sender's ``GwCommand`` signals for its command number ``freshness`` (+1 each)."""
    return {
        "Reset": int(reset),
        "SelectObserver": select,
        "Freshness": freshness & ((1 << FRESHNESS_BITS) - 1),
        "Mac": command_mac(key, frame_id, reset, select, freshness),
    }


class SecOcGuard:
    """Decides on each ``GwCommand``: obey (a :class:`Command`) or refuse (a reason)."""

    def __init__(
        self,
        frame_id: int,
        key: bytes | None,
        max_per_s: float,
        freshness_window: int,
        freshness_file: Path | None = None,
    ) -> None:
        self._frame_id = frame_id
        self._key = key
        self._rate = TokenBucket(max_per_s)
        """At most ``max_per_s`` commands a second are looked at, refused ones included (so a
        flood of forgeries delays genuine ones)."""
        self._window = freshness_window
        self._freshness_file = freshness_file
        self._last_freshness = -1
        if freshness_file is not None and freshness_file.exists():
            try:
                self._last_freshness = int(freshness_file.read_text(encoding="ascii"))
            except (OSError, ValueError) as error:
                raise ConfigError(
                    str(freshness_file), "commands.freshness_file", f"unreadable: {error}"
                ) from None

    def check(
        self, reset: bool, select: int, freshness: int, mac: int, now_s: float
    ) -> Command | str:
        if self._key is None:
            return Refusal.OFF
        if not self._rate.take(now_s):
            return Refusal.RATE
        full = self._full_freshness(freshness)
        if not self._verifies(reset, select, full, mac):
            past = full - (1 << FRESHNESS_BITS)  # the last value with these bits, accepted or not
            return (
                Refusal.REPLAYED
                if past >= 0 and self._verifies(reset, select, past, mac)
                else (Refusal.MAC)
            )
        if self._last_freshness >= 0 and full - self._last_freshness > self._window:
            return Refusal.STALE
        self._last_freshness = full
        if self._freshness_file is not None:  # rare (max_per_s), and off the loop's thread
            staged = self._freshness_file.with_suffix(".partial")
            staged.write_text(f"{full}\n", encoding="ascii")
            staged.replace(self._freshness_file)
        return Command(reset, select)

    def _verifies(self, reset: bool, select: int, freshness: int, mac: int) -> bool:
        assert self._key is not None
        expected = command_mac(self._key, self._frame_id, reset, select, freshness)
        return hmac.compare_digest(expected.to_bytes(3, "big"), mac.to_bytes(3, "big"))

    def _full_freshness(self, low_bits: int) -> int:
        """The smallest value above the last accepted one whose low bits are ``low_bits``."""
        span = 1 << FRESHNESS_BITS
        base = self._last_freshness + 1 if self._last_freshness >= 0 else 0
        candidate = (base & ~(span - 1)) | low_bits
        return candidate if candidate >= base else candidate + span
