"""The receiver process's shared block, both ends in one process: the seqlock, the counts,
the echo ring (the processes themselves: ``tests/integration/test_udp_multicast.py`` and
``test_fault_injection.py``)."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest

from railobs.canbus.codec import Reading
from railobs.config import ConfigError
from railobs_gateway.config import load_config
from railobs_gateway.counters import USED, Counters
from railobs_gateway.receiver_process import (
    OUTCOMES,
    SENT_MEMORY,
    SentRing,
    SharedInputs,
    SharedStore,
)

CHANNELS = ("a", "b", "c")


@pytest.fixture
def ends() -> Iterator[tuple[SharedInputs, SharedInputs]]:
    """The loop's end (which created the block) and the child's (attached by name)."""
    loop = SharedInputs.create(len(CHANNELS), ("InputX", "InputY"))
    child = SharedInputs.attach(loop.memory.name, loop.layout)
    child.index = {name: k for k, name in enumerate(CHANNELS)}
    yield loop, child
    child.close()
    loop.close()


def test_the_loop_sees_what_the_child_put_with_its_arrival(ends) -> None:  # type: ignore[no-untyped-def]
    loop, child = ends
    store = SharedStore(loop, CHANNELS)
    values, ages = store.snapshot(10.0)
    assert np.isnan(values).all() and np.isinf(ages).all()  # nothing yet, the spare slot too
    child.put(Reading("F", 9.5, ("b", "c"), (2.0, 3.0)), 9.5)
    values, ages = store.snapshot(10.0)
    assert values[1:3].tolist() == [2.0, 3.0] and ages[1:3].tolist() == [0.5, 0.5]
    assert math.isnan(values[0]) and math.isnan(values[-1]) and math.isinf(ages[-1])


def test_a_copy_torn_by_a_write_is_not_used(ends) -> None:  # type: ignore[no-untyped-def]
    loop, child = ends
    store = SharedStore(loop, CHANNELS)
    child.put(Reading("F", 1.0, ("a",), (1.0,)), 1.0)
    assert store.snapshot(2.0)[0][0] == 1.0
    child.sequence[0] += 1.0  # the child stopped mid-write
    child.values[0] = 99.0
    assert loop.copy() is None  # every try saw a write under way
    values, ages = store.snapshot(3.0)
    assert values[0] == 1.0 and ages[0] == 2.0  # the last whole copy, ageing
    child.sequence[0] += 1.0
    assert store.snapshot(3.0)[0][0] == 99.0


def test_counts_reach_the_loop_once_and_add_up(ends) -> None:  # type: ignore[no-untyped-def]
    loop, child = ends
    for outcome in (USED, USED, "bad-checksum"):
        child.count(outcome)
    copied = loop.copy()
    assert copied is not None
    counts = copied[loop.layout.counts_at : loop.layout.on_outputs_at]
    counters = Counters()
    for k in np.flatnonzero(counts).tolist():
        counters.count_frame(OUTCOMES[k], int(counts[k]))
    assert counters.received == 3 and counters.used == 2
    assert counters.rejected == {"bad-checksum": 1} and counters.received_add_up()


def test_the_echo_ring_knows_what_was_sent_until_it_is_overwritten(ends) -> None:  # type: ignore[no-untyped-def]
    loop, child = ends
    sent, heard = SentRing(loop), SentRing(child)
    sent.append((0x123, b"\x01\x02"))
    assert (0x123, b"\x01\x02") in heard
    assert (0x123, b"\x01\x03") not in heard and (0x124, b"\x01\x02") not in heard
    assert (0x123, b"\x01\x02\x00") not in heard
    for k in range(SENT_MEMORY):
        sent.append((0x200, k.to_bytes(2, "big")))
    assert (0x123, b"\x01\x02") not in heard
    assert (0x200, (SENT_MEMORY - 1).to_bytes(2, "big")) in heard


def test_a_second_sender_seen_by_the_child_reaches_the_loop(ends) -> None:  # type: ignore[no-untyped-def]
    loop, child = ends
    child.input_seen("InputY", 4.0)
    child.input_seen("NotAnInput", 5.0)  # a frame with no slot: nothing to note
    copied = loop.copy()
    assert copied is not None
    seen = copied[loop.layout.on_inputs_at : loop.layout.kernel_dropped_at].tolist()
    assert seen[0] == -math.inf and seen[1] == 4.0


def test_a_receiver_process_on_the_in_process_virtual_bus_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"loop\.receiver"):
        load_config(
            None, overrides={"bus.interface": "virtual", "loop.receiver": "process"}, environment={}
        )
