"""Stop on SIGINT or SIGTERM: the first asks the loop to finish cleanly, a second forces exit."""

from __future__ import annotations

import os
import signal
import sys
import threading
from types import FrameType

FORCED_EXIT = 130


def stop_on_signals(stop: threading.Event, program: str) -> None:
    def handle(signum: int, frame: FrameType | None) -> None:
        if stop.is_set():
            print(f"{program}: second {signal.Signals(signum).name}: exiting now", file=sys.stderr)
            os._exit(FORCED_EXIT)
        stop.set()

    signal.signal(signal.SIGINT, handle)
    signal.signal(signal.SIGTERM, handle)
