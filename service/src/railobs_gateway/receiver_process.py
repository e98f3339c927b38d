"""Receiving in a process of its own (``loop.receiver = "process"``): a flood of frames
costs the loop nothing but a copy.

The child opens its own socket on the configured bus, hearing the gateway's frames only, and
takes every frame through the receiver's checks (:class:`~.receiver.Receiver`, the same
code as in the loop). What it hands the loop lives in one block of shared memory, float64
throughout (counts are exact to 2^53):

- **the latest values** and when each arrived (``CLOCK_MONOTONIC``, which every process
  shares; the kernel's receive stamp where the bus has one), under a **seqlock**: the child
  makes the sequence odd, writes a frame's channels, makes it even; the loop copies the
  values and times and keeps the copy only if the sequence was even and the same before
  and after. It never waits for the child: after :data:`MAX_RETRIES` torn copies it keeps
  the last whole one, whose ages go on growing, so nothing looks fresher than it is. The
  order of the child's stores is the CPU's: x86-64 keeps it (total store order); on a
  weakly ordered CPU a torn copy could pass unseen, which this module does not claim to
  exclude;
- **what became of each frame**, a count per outcome (used, ignored, each rejection);
  written by the child alone, one whole float each, so every copy adds up: the loop adds
  what each count gained since its last look to its own :class:`~.counters.Counters`;
- **the second senders**: when another node last sent on the gateway's outputs, and on each
  input (a repeated counter);
- **what the gateway sent last**, a ring the loop's publisher writes before it sends: the
  child's socket hears the gateway's own frames (SocketCAN loops them back to the host's
  other sockets, UDP multicast to every socket), and must not take them for a second sender;
- the kernel's drop count, where the bus tells it.

Commands (``GwCommand``) go to the loop through a pipe; the loop obeys or refuses them on its
own clock and counts them then, so a command in the pipe is not yet received.

The child exits when the loop says stop (after taking what the kernel still holds), and on
its own when the gateway's process is gone.
"""

from __future__ import annotations

import logging
import math
import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Iterator, MutableMapping, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection
from multiprocessing.shared_memory import SharedMemory
from typing import Any

import numpy as np

from railobs.arrays import FloatArray
from railobs.canbus.codec import Reading, Reject
from railobs.canbus.listening import listen_only_to
from railobs_gateway.config import GatewayConfig
from railobs_gateway.counters import COMMAND, IGNORED, USED, Counters
from railobs_gateway.errors import StartError
from railobs_gateway.receiver import (
    BUS_ERROR,
    FOREIGN_SENDER_REASON,
    Receiver,
    SecondSenders,
)

log = logging.getLogger("railobs_gateway")
OUTCOMES = (USED, IGNORED, BUS_ERROR, FOREIGN_SENDER_REASON, *(r.value for r in Reject))
"""Every outcome the child counts (a command's is the loop's)."""
MAX_RETRIES = 64
"""Torn copies the loop tries again before it keeps its last whole one."""
START_TIMEOUT_S = 30.0
"""How long the child may take to import, open its socket and say it is ready."""
ORPHAN_CHECK_S = 0.5
"""How often the child looks whether the gateway's process is still there, and the loop
whether the child is."""
MAX_FRAME_BYTES = 64
SENT_MEMORY = 4096
"""Frames the ring remembers the gateway sent: two seconds of them at 1 kHz, however far the
child has fallen behind its socket."""
_VIEWS = ("block", "sequence", "values", "times", "counts", "ring_ids", "ring_lengths",
          "ring_data", "ring_head")  # fmt: skip


@dataclass(frozen=True)
class _Layout:
    """Where each part sits in the float block, and the ring's sizes."""

    channels: int
    inputs: tuple[str, ...]
    """The input frames a second sender may follow, in the order of their slots."""

    @property
    def values_at(self) -> int:
        return 1  # after the sequence

    @property
    def times_at(self) -> int:
        return self.values_at + self.channels + 1  # the last value slot: never received

    @property
    def counts_at(self) -> int:
        return self.times_at + self.channels + 1

    @property
    def on_outputs_at(self) -> int:
        return self.counts_at + len(OUTCOMES)

    @property
    def on_inputs_at(self) -> int:
        return self.on_outputs_at + 1

    @property
    def kernel_dropped_at(self) -> int:
        return self.on_inputs_at + len(self.inputs)

    @property
    def floats(self) -> int:
        return self.kernel_dropped_at + 2  # the drop count, whether the kernel counts

    @property
    def bytes(self) -> int:
        ring = SENT_MEMORY * (8 + 8 + MAX_FRAME_BYTES) + 8
        return 8 * self.floats + ring


class SharedInputs:
    """The block, seen from either process: :meth:`create` in the loop's, :meth:`attach` in
    the child's."""

    def __init__(self, memory: SharedMemory, layout: _Layout, owner: bool) -> None:
        self.memory, self.layout, self._owner = memory, layout, owner
        block = np.ndarray((layout.floats,), dtype=np.float64, buffer=memory.buf)
        self.block = block
        self.sequence = block[0:1]
        self.values = block[layout.values_at : layout.times_at]
        self.times = block[layout.times_at : layout.counts_at]
        self.counts = block[layout.counts_at : layout.on_outputs_at]
        ring_at = 8 * layout.floats
        self.ring_ids = np.ndarray((SENT_MEMORY,), np.int64, memory.buf, ring_at)
        self.ring_lengths = np.ndarray(
            (SENT_MEMORY,), np.int64, memory.buf, ring_at + 8 * SENT_MEMORY
        )
        self.ring_data = np.ndarray(
            (SENT_MEMORY, MAX_FRAME_BYTES), np.uint8, memory.buf, ring_at + 16 * SENT_MEMORY
        )
        self.ring_head = np.ndarray(
            (1,), np.int64, memory.buf, ring_at + (16 + MAX_FRAME_BYTES) * SENT_MEMORY
        )
        self._index = {name: k for k, name in enumerate(layout.inputs)}
        self.index: dict[str, int] = {}
        """The store's channel positions (the child's, to write)."""

    @classmethod
    def create(cls, channels: int, inputs: Sequence[str]) -> SharedInputs:
        layout = _Layout(channels, tuple(inputs))
        shared = cls(SharedMemory(create=True, size=layout.bytes), layout, owner=True)
        shared.block[:] = 0.0
        shared.values[:] = math.nan
        shared.times[:] = -math.inf
        shared.block[layout.on_outputs_at : layout.kernel_dropped_at] = -math.inf
        shared.ring_ids[:] = -1
        shared.ring_head[0] = 0
        return shared

    @classmethod
    def attach(cls, name: str, layout: _Layout) -> SharedInputs:
        """The block the loop created; the loop alone frees it (a spawned child shares the
        loop's resource tracker, which forgets the block once the loop has freed it)."""
        return cls(SharedMemory(name=name), layout, owner=False)

    def close(self) -> None:
        """Let go of the block (the loop's end frees it); every view of it goes first."""
        for view in _VIEWS:
            delattr(self, view)
        self.memory.close()
        if self._owner:
            self.memory.unlink()

    # The child's side: what the receiver writes.

    def put(self, reading: Reading, arrived_s: float) -> None:
        """A frame's channels, under the seqlock (the receiver's store)."""
        sequence, values, times, index = self.sequence, self.values, self.times, self.index
        sequence[0] += 1.0
        for channel, value in zip(reading.channels, reading.values, strict=True):
            k = index[channel]
            values[k], times[k] = value, arrived_s
        sequence[0] += 1.0

    def count(self, outcome: str) -> None:
        self.counts[OUTCOMES.index(outcome)] += 1.0

    def input_seen(self, frame: str, at_s: float) -> None:
        slot = self._index.get(frame)
        if slot is not None:
            self.block[self.layout.on_inputs_at + slot] = at_s

    # The loop's side.

    def copy(self) -> FloatArray | None:
        """The whole block as one consistent copy; None if every try was torn."""
        for _ in range(MAX_RETRIES):
            before = self.sequence[0]
            if before % 2.0 == 0.0:
                copied = self.block.copy()
                if self.sequence[0] == before:
                    return copied
        return None

    def remember_sent(self, frame_id: int, data: bytes) -> None:
        """A frame the gateway is about to send (the publisher's thread writes alone)."""
        slot = int(self.ring_head[0]) % SENT_MEMORY
        self.ring_ids[slot] = -1  # not a match while half written
        self.ring_lengths[slot] = len(data)
        self.ring_data[slot, : len(data)] = np.frombuffer(data, dtype=np.uint8)
        self.ring_ids[slot] = frame_id
        self.ring_head[0] += 1

    def was_sent(self, frame_id: int, data: bytes) -> bool:
        for slot in np.flatnonzero(self.ring_ids == frame_id).tolist():
            length = int(self.ring_lengths[slot])
            if length == len(data) and self.ring_data[slot, :length].tobytes() == data:
                return True
        return False


class SentRing:
    """The publisher's memory of what it sent (``(id, data)`` pairs), in the shared ring."""

    def __init__(self, shared: SharedInputs) -> None:
        self._shared = shared

    def append(self, frame: tuple[int, bytes]) -> None:
        self._shared.remember_sent(*frame)

    def __contains__(self, frame: object) -> bool:
        if not isinstance(frame, tuple):
            return False
        frame_id, data = frame
        return self._shared.was_sent(int(frame_id), bytes(data))


class _InputTimes(MutableMapping[str, float]):
    """When a second sender was last seen on each input, in the shared block (the child's)."""

    def __init__(self, shared: SharedInputs) -> None:
        self._shared = shared

    def __setitem__(self, frame: str, at_s: float) -> None:
        self._shared.input_seen(frame, at_s)

    def __getitem__(self, frame: str) -> float:
        raise KeyError(frame)  # the child only writes

    def __delitem__(self, frame: str) -> None:
        raise KeyError(frame)

    def __iter__(self) -> Iterator[str]:
        return iter(())

    def __len__(self) -> int:
        return 0


class _ChildSenders:
    """The child's view of the second senders (what :class:`~.receiver.Receiver` reads and
    writes), in the shared block."""

    def __init__(self, shared: SharedInputs, own_ids: frozenset[tuple[int, bool]]) -> None:
        self.own_ids = own_ids
        self._shared = shared
        self.on_inputs_s = _InputTimes(shared)
        self.sent = SentRing(shared)

    @property
    def on_outputs_s(self) -> float:
        return float(self._shared.block[self._shared.layout.on_outputs_at])

    @on_outputs_s.setter
    def on_outputs_s(self, at_s: float) -> None:
        self._shared.block[self._shared.layout.on_outputs_at] = at_s


class _ChildCounts:
    """The child's counters: what :class:`~.receiver.Receiver` counts, in the shared block."""

    def __init__(self, shared: SharedInputs) -> None:
        self._shared = shared

    def count_frame(self, outcome: str) -> None:
        if outcome != COMMAND:  # the loop counts a command when it has obeyed or refused it
            self._shared.count(outcome)

    @property
    def kernel_dropped(self) -> int:
        return int(self._shared.block[self._shared.layout.kernel_dropped_at])

    @kernel_dropped.setter
    def kernel_dropped(self, dropped: int) -> None:
        self._shared.block[self._shared.layout.kernel_dropped_at] = dropped

    @property
    def kernel_counted(self) -> bool:
        return bool(self._shared.block[self._shared.layout.kernel_dropped_at + 1])

    @kernel_counted.setter
    def kernel_counted(self, counted: bool) -> None:
        self._shared.block[self._shared.layout.kernel_dropped_at + 1] = float(counted)


@dataclass(frozen=True)
class _ChildSpec:
    config: GatewayConfig
    memory: str
    layout: _Layout
    channels: tuple[str, ...]
    own_ids: frozenset[tuple[int, bool]]
    received_ids: tuple[tuple[int, bool], ...]
    fd: bool
    parent_pid: int


class SharedStore:
    """The loop's latest-value store over the shared block (what the core reads)."""

    def __init__(self, shared: SharedInputs, channels: Sequence[str]) -> None:
        self._shared = shared
        self.channels = tuple(channels)
        self._last = shared.block.copy()

    def latest(self) -> FloatArray:
        """A consistent copy of the block (the last whole one if the child is mid-write)."""
        copied = self._shared.copy()
        if copied is not None:
            self._last = copied
        return self._last

    def snapshot(self, now_s: float) -> tuple[FloatArray, FloatArray]:
        """``(values, ages)`` of every channel, the last slot never received."""
        layout, block = self._shared.layout, self.latest()
        values = block[layout.values_at : layout.times_at]
        return values, now_s - block[layout.times_at : layout.counts_at]


class ReceiverProcess:
    """The loop's end: start the child, take what it counted and saw each tick, stop it."""

    def __init__(
        self,
        config: GatewayConfig,
        channels: Sequence[str],
        inputs: Sequence[str],
        own_ids: frozenset[tuple[int, bool]],
        received_ids: Sequence[tuple[int, bool]],
        fd: bool,
    ) -> None:
        self.shared = SharedInputs.create(len(channels), inputs)
        self.store = SharedStore(self.shared, channels)
        self.sent = SentRing(self.shared)
        context = multiprocessing.get_context("spawn")  # no fork of a threaded process
        self._stop = context.Event()
        ready = context.Event()
        self._commands, child_end = context.Pipe(duplex=False)
        spec = _ChildSpec(
            config, self.shared.memory.name, self.shared.layout, tuple(channels), own_ids,
            tuple(received_ids), fd, os.getpid(),
        )  # fmt: skip
        self._child = context.Process(
            target=_child_main, args=(spec, self._stop, ready, child_end),
            name="railobs-receiver", daemon=True,
        )  # fmt: skip
        self._child.start()
        child_end.close()
        self._counted = np.zeros(len(OUTCOMES))
        self._looked_s = time.monotonic()
        self._gone_told = False
        if not ready.wait(START_TIMEOUT_S) or not self._child.is_alive():
            self.close()
            raise StartError(
                f"the receiver process did not start within {START_TIMEOUT_S:.0f} s (exit code "
                f"{self._child.exitcode}; its reason, if it gave one, is above)"
            )

    def update(
        self,
        counters: Counters,
        second: SecondSenders,
        on_command: Callable[[Reading], str | None],
    ) -> None:
        """Take into the loop's ``counters`` and second-sender table (``second``) what the
        child counted and saw since the last call, and obey or refuse the commands it passed."""
        layout, block = self.shared.layout, self.store.latest()
        counts = block[layout.counts_at : layout.on_outputs_at]
        for k in np.flatnonzero(counts != self._counted).tolist():
            counters.count_frame(OUTCOMES[k], int(counts[k] - self._counted[k]))
        self._counted = counts.copy()
        counters.kernel_dropped = int(block[layout.kernel_dropped_at])
        counters.kernel_counted = bool(block[layout.kernel_dropped_at + 1])
        second.on_outputs_s = float(block[layout.on_outputs_at])
        seen = block[layout.on_inputs_at : layout.kernel_dropped_at]
        for frame, at_s in zip(layout.inputs, seen.tolist(), strict=True):
            if math.isfinite(at_s):
                second.on_inputs_s[frame] = at_s
        self._tell_if_gone()
        while self._commands.poll():
            try:
                reading = self._commands.recv()
            except EOFError:  # the child has gone
                break
            refused = on_command(reading)
            counters.count_frame(COMMAND if refused is None else refused)

    def _tell_if_gone(self) -> None:
        """Every :data:`ORPHAN_CHECK_S`: a child that has died is logged, once (its inputs then
        go stale and are flagged so, tick by tick)."""
        now = time.monotonic()
        if now - self._looked_s < ORPHAN_CHECK_S or self._gone_told:
            return
        self._looked_s = now
        if not self._child.is_alive():
            self._gone_told = True
            log.error(
                "railobs-gateway: the receiver process exited (code %s); no frame is received",
                self._child.exitcode,
            )

    def close(self, counters: Counters | None = None, **update: Any) -> None:
        """Stop the child (it takes what the kernel still holds first), take its last counts
        into ``counters`` (with :meth:`update`'s other arguments), free the block."""
        self._stop.set()
        self._child.join(timeout=5.0)
        if self._child.is_alive():
            self._child.kill()
            self._child.join()
        if counters is not None:
            self.update(counters, **update)
        self._commands.close()
        self.shared.close()


def _child_main(spec: _ChildSpec, stop: Any, ready: Any, commands: Connection) -> None:
    """The receiver process: open the bus, receive until ``stop`` (or the gateway is gone)."""
    import threading

    from can.interfaces.socketcan import SocketcanBus

    from railobs.canbus.gateway_bus import check_gateway_bus
    from railobs.exit_status import EXIT_BAD_INPUT
    from railobs_gateway.bus import OPEN_ERRORS, cannot_open, open_bus
    from railobs_gateway.parts import bus_mapping, receive_decoder

    config = spec.config
    mapping = bus_mapping(config)
    decoder = receive_decoder(mapping.database, check_gateway_bus(mapping, config.plant.name)[0])
    shared = SharedInputs.attach(spec.memory, spec.layout)
    shared.index = {name: k for k, name in enumerate(spec.channels)}
    done = threading.Event()

    def send_command(reading: Reading) -> None:
        commands.send(reading)

    def watch() -> None:  # the loop said stop, or its process is gone
        while not done.is_set():
            if stop.wait(ORPHAN_CHECK_S) or os.getppid() != spec.parent_pid:
                done.set()

    try:
        bus = open_bus(config, spec.fd)
    except OPEN_ERRORS as error:
        print(f"railobs-gateway: receiver process: {cannot_open(config, error)}", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)
    with bus:
        hears = listen_only_to(bus, spec.received_ids, in_kernel=isinstance(bus, SocketcanBus))
        receiver = Receiver(
            bus, decoder, shared, _ChildCounts(shared), send_command,
            time.monotonic, done, config.loop.time_scale,
            _ChildSenders(shared, spec.own_ids), hears,
        )  # fmt: skip
        threading.Thread(target=watch, name="stop-watch", daemon=True).start()
        ready.set()
        receiver.run()
    commands.close()
    shared.close()
