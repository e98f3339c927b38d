"""A token bucket: at most ``rate_per_s`` events a second, a second's worth in a burst."""

from __future__ import annotations


class TokenBucket:
    def __init__(self, rate_per_s: float) -> None:
        self._rate_per_s = rate_per_s
        self._burst = max(1.0, rate_per_s)
        self._tokens = self._burst
        self._last_s: float | None = None

    def take(self, now_s: float) -> bool:
        """Whether one more event at ``now_s`` (any monotonic clock, s) is within the rate."""
        if self._last_s is not None:
            refill = (now_s - self._last_s) * self._rate_per_s
            self._tokens = min(self._burst, self._tokens + refill)
        self._last_s = now_s
        if self._tokens < 1.0:
            return False
        self._tokens -= 1.0
        return True
