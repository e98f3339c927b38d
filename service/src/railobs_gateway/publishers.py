"""Publishing off the loop's thread: the loop hands frames and samples over and never waits.

Each publisher owns a bounded queue and a thread. A full queue drops what
did not fit and counts it; the loop goes on. On CAN a batch that could not
leave within ``max_latency_s`` of its tick (a starved publisher thread) is
dropped and counted too: a controller takes a frame for now, and an estimate
seconds old would be wrong while flagged valid.
"""

from __future__ import annotations

import functools
import queue
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from typing import Any, Protocol

import can
import zenoh

from railobs_gateway.counters import Counters
from railobs_gateway.payload import EstimateSample, Payload, encode

QUEUE_LENGTH = 512


class _DropQueue:
    """A queue of at most :data:`QUEUE_LENGTH` items that one thread offers to and one takes
    from: C's ``SimpleQueue`` (half the handover of ``queue.Queue``'s locks and condition in
    Python, the loop's cost of a tick's frames), bounded by its size, which only the offering
    thread grows."""

    def __init__(self) -> None:
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()

    def offer(self, item: Any) -> bool:
        """Queue ``item``; False (not queued) if the queue is full."""
        if self._queue.qsize() >= QUEUE_LENGTH:
            return False
        self._queue.put_nowait(item)
        return True

    def end(self) -> None:
        """Queue the end: the taker stops after what is queued before it."""
        self._queue.put_nowait(None)

    def take(self) -> Any:
        return self._queue.get()


class SentFrames(Protocol):
    """Where the publisher notes each frame before it sends it (``(id, data)``)."""

    def append(self, frame: tuple[int, bytes], /) -> None: ...


class CanPublisher(threading.Thread):
    def __init__(
        self,
        bus: can.BusABC,
        counters: Counters,
        sent: SentFrames | None = None,
        max_latency_s: float = float("inf"),
        clock: Callable[[], float] = time.monotonic,
        kinds: Mapping[int, tuple[bool, bool]] | None = None,
    ) -> None:
        """``kinds``: a frame id to ``(extended, CAN FD)`` (absent: an 11-bit classic frame)."""
        super().__init__(name="can-publish", daemon=True)
        self._bus, self._counters = bus, counters
        self._kinds = kinds or {}
        self._sent: SentFrames = deque(maxlen=1) if sent is None else sent
        self._max_latency_s, self._clock = max_latency_s, clock
        self._queue = _DropQueue()
        """``(queued at, frames)`` batches."""

    def publish(self, frames: list[tuple[int, bytes]]) -> None:
        if not self._queue.offer((self._clock(), frames)):
            self._counters.can_dropped += len(frames)

    def close(self) -> None:
        """Send what is queued, then end the thread."""
        self._queue.end()
        self.join(timeout=2.0)

    def run(self) -> None:
        while (batch := self._queue.take()) is not None:
            queued_s, frames = batch
            if self._clock() - queued_s > self._max_latency_s:
                self._counters.can_late += len(frames)
                continue
            for frame_id, data in frames:
                self._sent.append((frame_id, data))  # before it can echo back
                extended, fd = self._kinds.get(frame_id, (False, False))
                message = can.Message(
                    arbitration_id=frame_id, data=data, is_extended_id=extended, is_fd=fd
                )
                try:
                    self._bus.send(message, timeout=0.01)
                except can.CanError:
                    self._counters.can_send_failures += 1
                else:
                    self._counters.can_published += 1


class ZenohPublisher(threading.Thread):
    """Puts payloads (:mod:`.payload`) on Zenoh keys from its own thread, encoded
    ``application/json``
    and stamped with the session's hybrid logical clock (a wall-clock time and the
    session's id: ``sample.timestamp`` on the subscriber's side)."""

    def __init__(
        self, session: Any, counters: Counters, declare: Callable[[str], Any] | None = None
    ) -> None:
        """``declare(key)``: the publisher of a key (default: the session's, ``application/
        json``; the gateway's: :meth:`~.zenoh_settings.ZenohSettings.declare_publisher`)."""
        super().__init__(name="zenoh-publish", daemon=True)
        self._session, self._counters = session, counters
        self._declare = declare or functools.partial(
            session.declare_publisher, encoding=zenoh.Encoding.APPLICATION_JSON
        )
        self._publishers: dict[str, Any] = {}
        self._queue = _DropQueue()
        """``(key, payload)`` items."""

    def publish(self, key: str, payload: Payload | EstimateSample) -> None:
        """Queue ``payload`` for ``key`` (an estimate sample is made a payload here, in the
        publisher's thread)."""
        if not self._queue.offer((key, payload)):
            self._counters.zenoh_dropped += 1

    def close(self) -> None:
        self._queue.end()
        self.join(timeout=2.0)
        for publisher in self._publishers.values():
            publisher.undeclare()

    def run(self) -> None:
        while (item := self._queue.take()) is not None:
            key, taken = item
            payload = taken.payload() if isinstance(taken, EstimateSample) else taken
            publisher = self._publishers.get(key)
            if publisher is None:
                publisher = self._publishers[key] = self._declare(key)
            publisher.put(encode(payload), timestamp=self._session.new_timestamp())
            self._counters.zenoh_published += 1
