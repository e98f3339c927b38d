"""systemd's notify protocol (``Type=notify``, ``WatchdogSec=``), without a dependency.

``READY=1`` once the loop runs, ``WATCHDOG=1`` from the loop itself at half
the watchdog interval (so a stalled loop, not just a live process, is what
systemd sees), ``STOPPING=1`` on the way out. Outside systemd
(``NOTIFY_SOCKET`` unset) every call does nothing.
"""

from __future__ import annotations

import os
import socket
from contextlib import suppress


class Notifier:
    def __init__(self, environment: dict[str, str] | None = None) -> None:
        env = dict(os.environ) if environment is None else environment
        address = env.get("NOTIFY_SOCKET", "")
        self._address = "\0" + address[1:] if address.startswith("@") else address
        watchdog_us = int(env.get("WATCHDOG_USEC", "0") or 0)
        self.watchdog_interval_s = watchdog_us / 2e6 if watchdog_us > 0 else None
        """How often the loop should say it is alive; None without a watchdog."""

    def notify(self, state: str) -> None:
        if not self._address:
            return
        # systemd gone: nothing to tell
        with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as sock, suppress(OSError):
            sock.sendto(state.encode(), self._address)
