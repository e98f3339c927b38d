"""The CAN publisher: what it sends, what it drops, and that nothing goes out stale."""

import contextlib
from collections.abc import Iterator

import can

from railobs_gateway.counters import Counters
from railobs_gateway.publishers import QUEUE_LENGTH, CanPublisher


class _Clock:
    def __init__(self) -> None:
        self.now_s = 0.0

    def __call__(self) -> float:
        return self.now_s


@contextlib.contextmanager
def _publisher(channel: str) -> Iterator[tuple[CanPublisher, can.BusABC, _Clock, Counters]]:
    """A publisher allowing 50 ms on a virtual bus, a listener beside it, its clock and
    counters (the thread not yet started)."""
    clock, counters = _Clock(), Counters()
    with (
        can.Bus(interface="virtual", channel=channel) as bus,
        can.Bus(interface="virtual", channel=channel) as listener,
    ):
        publisher = CanPublisher(bus, counters, max_latency_s=0.05, clock=clock)
        yield publisher, listener, clock, counters


def test_a_batch_that_waited_past_its_latency_is_dropped_and_counted_not_sent() -> None:
    with _publisher("late") as (publisher, listener, clock, counters):
        publisher.publish([(0x200, bytes(8))])  # queued at 0 s, sent while fresh
        publisher.publish([(0x201, bytes(8)), (0x202, bytes(8))])
        clock.now_s = 0.06  # the thread starts late: both batches have waited 60 ms
        publisher.start()
        publisher.close()
        heard = listener.recv(timeout=0.1)
    assert heard is None
    assert counters.can_late == 3 and counters.can_published == 0


def test_a_fresh_batch_is_sent_in_order() -> None:
    with _publisher("fresh") as (publisher, listener, _, counters):
        publisher.start()
        publisher.publish([(0x200, bytes(8)), (0x201, bytes(8))])
        publisher.close()
        ids = [listener.recv(timeout=1.0).arbitration_id for _ in range(2)]  # type: ignore[union-attr]
    assert ids == [0x200, 0x201]
    assert counters.can_published == 2 and counters.can_late == 0


def test_a_full_queue_drops_and_counts_what_did_not_fit_and_sends_the_rest() -> None:
    with _publisher("full") as (publisher, listener, _, counters):
        for k in range(QUEUE_LENGTH + 3):  # the thread not started: nothing taken yet
            publisher.publish([(0x200 + k % 2, bytes(8)), (0x202, bytes(8))])
        assert counters.can_dropped == 3 * 2
        publisher.start()
        publisher.close()
        heard = 0
        while listener.recv(timeout=0.2) is not None:
            heard += 1
    assert counters.can_published == heard == 2 * QUEUE_LENGTH
