"""A fixed-rate loop's clock (openpilot's ``Ratekeeper``): monotonic deadlines, never reset.

Tick ``k`` is due at ``t_0 + k T``. :meth:`RateKeeper.wait` sleeps until the
next due tick; a tick that starts more than one period late is an overrun,
and the ticks it missed are skipped (deadlines stay on the grid, so the rate
does not drift). Lateness of every tick is kept for the jitter figures.
"""

from __future__ import annotations

import time
from collections.abc import Callable

SPIN_S = 0.0002
"""The wait stops sleeping this long before a deadline and spins the rest."""


class RateKeeper:
    def __init__(self, rate_hz: float, clock: Callable[[], float] = time.monotonic) -> None:
        self.period_s = 1.0 / rate_hz
        self._clock = clock
        self.start_s = clock()
        self.tick = 0
        self.overruns = 0
        self.max_lateness_s = 0.0
        """Largest lateness since :meth:`take_max_lateness` last read it."""
        self.last_lateness_s = 0.0
        """The last tick's lateness."""

    def deadline_s(self, tick: int) -> float:
        return self.start_s + tick * self.period_s

    def wait(
        self,
        idle: Callable[[float], object] | None = None,
        spin: Callable[[], int] | None = None,
    ) -> float:
        """Wait for the next tick; return its scheduled time (monotonic seconds).

        ``idle(until_s)``, if given, is what the wait does instead of sleeping: it must
        return by ``until_s`` (this clock's), :data:`SPIN_S` before the deadline; the gateway
        receives frames there as they come. ``spin()``, if given, is what the spin does
        before it yields: it must return at once, true if it did something (then the spin
        goes on without yielding); the gateway takes a frame the socket already holds, so
        what comes in the spin is not left to the tick. A yield (``time.sleep(0)``) sleeps
        for the thread's timer slack (50 us by default, more in a VM): a spin that polled
        without yielding would keep a core busy for the last 0.2 ms of every period."""
        self.tick += 1
        deadline = self.deadline_s(self.tick)
        while True:
            remaining = deadline - self._clock()
            if remaining <= 0:
                break
            if remaining <= SPIN_S:
                if spin is None or not spin():
                    time.sleep(0)  # spun, yielding the interpreter to the publish threads
            elif idle is not None:
                idle(deadline - SPIN_S)
            else:
                time.sleep(remaining - SPIN_S)
        lateness = self._clock() - deadline
        if lateness > self.period_s:
            missed = int(lateness / self.period_s)
            self.overruns += 1
            self.tick += missed
            deadline = self.deadline_s(self.tick)
            lateness = self._clock() - deadline
        self.max_lateness_s = max(self.max_lateness_s, lateness)
        self.last_lateness_s = lateness
        return deadline

    def take_max_lateness(self) -> float:
        value, self.max_lateness_s = self.max_lateness_s, 0.0
        return value
