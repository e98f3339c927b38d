"""What the gateway counts. Received frames add up: ``received = used + commands + ignored +
sum(rejected)``; estimates are counted as published once they left on CAN or Zenoh. Frames
the kernel dropped before the gateway could read them (SocketCAN's ``SO_RXQ_OVFL``) were
never received: they are ``kernel_dropped``, beside the sum.

A received frame and its outcome are counted together, under a lock that every snapshot
takes too: a snapshot read while the receiver is between the two (the loop's ``GwCounters``,
the Zenoh status, the summary at a stop that had to give up waiting for the receiver)
still adds up. Once, under two busy loops in the emulated VM, one did not: 11561 received,
11560 used.
"""

from __future__ import annotations

import threading
from collections import Counter
from dataclasses import dataclass, field

import msgspec

from railobs_gateway.payload import CountersPayload

USED, COMMAND, IGNORED = "used", "command", "ignored"
"""The outcomes of a received frame that are not a rejection."""


@dataclass
class Counters:
    received: int = 0
    used: int = 0
    commands: int = 0
    ignored: int = 0
    """Good frames that carry none of this plant's channels (other nodes' frames)."""
    rejected: Counter[str] = field(default_factory=Counter)
    ticks: int = 0
    overruns: int = 0
    can_published: int = 0
    can_send_failures: int = 0
    can_dropped: int = 0
    """Frames the publisher's queue had no room for (the loop never waits on it)."""
    can_late: int = 0
    """Frames not sent because they could not leave within ``LATE_PERIODS`` loop periods."""
    zenoh_published: int = 0
    zenoh_dropped: int = 0
    kernel_dropped: int = 0
    """Frames the kernel dropped for want of receive buffer, where it says (SocketCAN)."""
    kernel_counted: bool = False
    """Whether the bus tells the kernel's drops: if not, ``kernel_dropped`` is unknown."""
    implausible_samples: int = 0
    """Speeds in frames that were used, left out because they moved faster than the plant
    can (:mod:`.plausibility`): values, not frames, so beside the sum."""
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False, compare=False)

    def count_frame(self, outcome: str, frames: int = 1) -> None:
        """``frames`` received frames and what became of them: :data:`USED`,
        :data:`COMMAND`, :data:`IGNORED` or the reason they were rejected."""
        with self._lock:
            self.received += frames
            if outcome == USED:
                self.used += frames
            elif outcome == COMMAND:
                self.commands += frames
            elif outcome == IGNORED:
                self.ignored += frames
            else:
                self.rejected[outcome] += frames

    def received_add_up(self) -> bool:
        with self._lock:
            return self.received == self.used + self.commands + self.ignored + sum(
                self.rejected.values()
            )

    def frames(self) -> tuple[int, int, int]:
        """``received, rejected, published on CAN``, read together."""
        with self._lock:
            return self.received, sum(self.rejected.values()), self.can_published

    def payload(self) -> CountersPayload:
        """A snapshot, as the Zenoh status carries it."""
        with self._lock:
            return CountersPayload(
                received=self.received,
                used=self.used,
                commands=self.commands,
                ignored=self.ignored,
                rejected=dict(sorted(self.rejected.items())),
                ticks=self.ticks,
                overruns=self.overruns,
                can_published=self.can_published,
                can_send_failures=self.can_send_failures,
                can_dropped=self.can_dropped,
                can_late=self.can_late,
                zenoh_published=self.zenoh_published,
                zenoh_dropped=self.zenoh_dropped,
                kernel_dropped=self.kernel_dropped if self.kernel_counted else None,
                implausible_samples=self.implausible_samples,
            )

    def as_dict(self) -> dict[str, object]:
        return dict(msgspec.structs.asdict(self.payload()))

    def summary(self) -> str:
        with self._lock:
            return self._summary()

    def _summary(self) -> str:
        rejected = ", ".join(f"{r} {n}" for r, n in sorted(self.rejected.items())) or "none"
        kernel = f"frames dropped by the kernel {self.kernel_dropped}; "
        return (
            f"{kernel if self.kernel_counted else ''}"
            f"frames received {self.received} = used {self.used} + commands {self.commands} "
            f"+ other nodes' {self.ignored} + rejected {sum(self.rejected.values())} "
            f"({rejected}); loop ticks {self.ticks}, overruns {self.overruns}; published on CAN "
            f"{self.can_published} (send failures {self.can_send_failures}, dropped "
            f"{self.can_dropped}, too late {self.can_late}), on Zenoh {self.zenoh_published} "
            f"(dropped {self.zenoh_dropped}); speeds left out as implausible "
            f"{self.implausible_samples}"
        )
