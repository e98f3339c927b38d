"""Waiting on a condition in a test: the timeout guards against a hang, it bounds nothing."""

from __future__ import annotations

import time
from collections.abc import Callable


def until(condition: Callable[[], object], timeout_s: float = 60.0, poll_s: float = 0.01) -> bool:
    """Poll ``condition`` until it holds; whether it did."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(poll_s)
    return False
