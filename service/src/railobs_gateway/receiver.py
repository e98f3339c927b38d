"""The CAN receive thread: the frames it hears (:mod:`railobs.canbus.listening`), the
codec's checks, the latest-value store; on SocketCAN, the kernel's count of the frames it
dropped (:mod:`.kernel_drops`) and the time it took each in (on python-can's
``udp_multicast`` too, whose frames carry the kernel's receive time): a value's age runs from
then, not from when this thread got to it."""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable, Collection, Container, MutableMapping
from typing import Protocol

import can
from can.interfaces.udp_multicast import UdpMulticastBus

from railobs.canbus.codec import FrameDecoder, Reading, Reject
from railobs.canbus.gateway_bus import COMMAND_FRAME
from railobs.canbus.ingest import ingest
from railobs_gateway.counters import COMMAND, IGNORED, USED
from railobs_gateway.kernel_drops import DropCountingReader

RECEIVE_TIMEOUT_S = 0.05
FOREIGN_SENDER_REASON = "foreign-sender"
BUS_ERROR = "bus-error"
ECHO_MEMORY = 512
"""Frames the gateway remembers having sent: far more than it sends while an echo is in flight."""


class EchoMemory:
    """The last :data:`ECHO_MEMORY` frames the gateway sent, ``(id, data)``, asked in constant
    time (a deque asked ``in`` walks from its oldest entry, and an echo is among the newest:
    ~8 us a frame heard back). One thread appends (the publisher), another asks (the
    receiver); a frame sent twice is remembered until its last sending leaves."""

    def __init__(self, size: int = ECHO_MEMORY) -> None:
        self._order: deque[tuple[int, bytes]] = deque()
        self._count: dict[tuple[int, bytes], int] = {}
        self._size = size

    def append(self, frame: tuple[int, bytes]) -> None:
        self._count[frame] = self._count.get(frame, 0) + 1
        self._order.append(frame)
        if len(self._order) > self._size:
            oldest = self._order.popleft()
            left = self._count[oldest] - 1
            if left:
                self._count[oldest] = left
            else:
                del self._count[oldest]

    def __contains__(self, frame: object) -> bool:
        return frame in self._count


class SecondSenders:
    """When a second sender was last seen (the gateway's clock, s): on one of the gateway's
    own output ids (it never receives its own frames back), and on each input frame, as a
    repeated rolling counter. Written by the receiver, read by the loop."""

    def __init__(self, own_ids: frozenset[tuple[int, bool]] = frozenset()) -> None:
        self.own_ids = own_ids
        """The gateway's output frames, ``(id, extended)``."""
        self.on_outputs_s = -math.inf
        self.on_inputs_s: dict[str, float] = {}
        self.sent = EchoMemory()
        """What the gateway sent last (the publisher adds each frame before it sends it): a
        bus that echoes a node's own frames (UDP multicast loops them back) is not a second
        sender, and an echo is not counted as received."""


class ValueStore(Protocol):
    """Where the receiver puts what it accepted (:class:`~.store.LatestValues`)."""

    def put(self, reading: Reading, arrived_s: float) -> None: ...


class FrameCounts(Protocol):
    """What the receiver counts (:class:`~.counters.Counters`)."""

    kernel_dropped: int
    kernel_counted: bool

    def count_frame(self, outcome: str) -> None: ...


class SenderLog(Protocol):
    """What the receiver reads and writes of the second senders (:class:`SecondSenders`)."""

    own_ids: frozenset[tuple[int, bool]]
    on_outputs_s: float

    @property
    def on_inputs_s(self) -> MutableMapping[str, float]: ...
    @property
    def sent(self) -> Container[tuple[int, bytes]]: ...


class Receiver(threading.Thread):
    def __init__(
        self,
        bus: can.BusABC,
        decoder: FrameDecoder,
        store: ValueStore,
        counters: FrameCounts,
        on_command: Callable[[Reading], str | None],
        clock: Callable[[], float],
        stop: threading.Event,
        time_scale: float = 1.0,
        second_senders: SenderLog | None = None,
        hears: Collection[tuple[int, bool]] | None = None,
    ) -> None:
        """``hears``: the ``(id, extended)`` of the frames it takes (None: every frame); the
        rest it drops uncounted, as a kernel filter would
        (:func:`railobs.canbus.listening.listen_only_to`)."""
        super().__init__(name="can-receive", daemon=True)
        self._hears = hears
        self._time_scale = time_scale
        self._second: SenderLog = SecondSenders() if second_senders is None else second_senders
        self._bus, self._decoder, self._store = bus, decoder, store
        self._reader = DropCountingReader(bus) if DropCountingReader.suits(bus) else None
        counters.kernel_counted = self._reader is not None
        self._kernel_stamped = self._reader is not None or isinstance(bus, UdpMulticastBus)
        """Whether each frame's timestamp is when the kernel took it in, on ``time.time()``'s
        clock (SO_TIMESTAMPNS): under load, read ~0.25 s late through UDP, frames made a
        rising wheel speed's estimate 0.5 rad/s low, said to 0.13."""
        self._counters, self._on_command, self._clock, self._stop_event = (
            counters,
            on_command,
            clock,
            stop,
        )

    def run(self) -> None:
        while not self._stop_event.is_set():
            self._receive(RECEIVE_TIMEOUT_S)
        # What the kernel still holds arrived before the stop: count it too.
        while self._receive(0.0):
            pass

    def drain(self, most: int) -> int:
        """Take what the socket holds now, up to ``most`` frames (the rest waits in the kernel
        for the next call): how the loop receives when it has no receive thread."""
        taken = 0
        while taken < most and self._receive(0.0):
            taken += 1
        return taken

    def receive_until(self, until_s: float, most: int) -> int:
        """Take frames as they come until ``until_s`` (this receiver's clock), up to ``most``
        (the rest waits in the kernel): how the loop receives while it waits for a tick."""
        taken = 0
        while taken < most:
            remaining_s = until_s - self._clock()
            if remaining_s <= 0 or not self._receive(remaining_s):
                break
            taken += 1
        return taken

    def _receive(self, timeout_s: float) -> bool:
        """Take one frame, waiting up to ``timeout_s``; False if none came."""
        try:
            if self._reader is None:
                message = self._bus.recv(timeout=timeout_s)
            else:
                message = self._reader.recv(timeout_s)
                self._counters.kernel_dropped = self._reader.dropped
        except can.CanError:
            self._counters.count_frame(BUS_ERROR)
            return True
        if message is None:
            return False
        if self._hears is not None and (
            (message.arbitration_id, message.is_extended_id) not in self._hears
        ):
            return True  # not one it takes: dropped, and the drain goes on
        arrival_s = self._clock()
        if self._kernel_stamped and message.timestamp > 0:
            # How long it waited in the socket since the kernel took it (SO_TIMESTAMPNS):
            # a receiver that falls behind must not make an old value look fresh.
            arrival_s -= max(time.time() - message.timestamp, 0.0)
        self.handle(message, arrival_s)
        return True

    def handle(self, message: can.Message, arrival_s: float) -> None:
        """Check one frame and put it where it belongs: the store, a command, the counters."""
        outcome = self._outcome(message, arrival_s)
        if outcome is not None:
            self._counters.count_frame(outcome)

    def _outcome(self, message: can.Message, arrival_s: float) -> str | None:
        """What became of ``message`` (None: our own frame heard back, not received)."""
        own = (message.arbitration_id, message.is_extended_id) in self._second.own_ids
        if own and (message.arbitration_id, bytes(message.data)) in self._second.sent:
            return None
        if own and not (message.is_error_frame or message.is_remote_frame):
            self._second.on_outputs_s = arrival_s
            return FOREIGN_SENDER_REASON
        # The counter's resynchronisation waits for a silence of cycle times, in plant time.
        result = ingest(self._decoder, message, arrival_s * self._time_scale)
        if not isinstance(result, Reading):
            if result.reason is Reject.COUNTER_REPEAT and result.frame is not None:
                self._second.on_inputs_s[result.frame] = arrival_s
            return result.reason.value
        if result.frame == COMMAND_FRAME:
            refused = self._on_command(result)  # the reason a command is not obeyed, if any
            return COMMAND if refused is None else refused
        if result.channels:
            self._store.put(result, arrival_s)
            return USED
        return IGNORED
