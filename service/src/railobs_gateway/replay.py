"""The replay driver: the core over recorded frames as fast as possible, on the log's clock.

Tick ``k`` is at ``k T`` from the first frame; before it, every frame stamped at or before it
goes through the receiver's checks into the store, arriving at its stamp. That is the
latest-value view ``railobs eval`` gives an observer over the same log, so both give the
same estimates. The output frames are kept, not sent.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import can

from railobs_gateway.core import GatewayCore
from railobs_gateway.counters import Counters
from railobs_gateway.live import EstimateSink
from railobs_gateway.receiver import Receiver

EPS_S = 1e-9
"""Slack on the tick grid for a frame stamped exactly on a tick."""


@dataclass
class Replayed:
    """What a replay counted and the frames it would have sent, ``(tick time, id, data)``."""

    counters: Counters
    frames: list[tuple[float, int, bytes]] = field(default_factory=list)


def replay(
    core: GatewayCore,
    bus: can.BusABC,
    messages: Iterable[can.Message],
    *,
    clock: Callable[[], float],
    until_s: float | None = None,
    on_estimates: EstimateSink | None = None,
) -> Replayed:
    """Run ``core`` over ``messages`` (nothing is sent on ``bus``); with ``until_s`` the
    ticks go on after the last frame, as a live loop's would when its inputs stop."""
    parts = core.parts
    period_s = 1.0 / parts.config.loop.rate_hz
    receiver = Receiver(
        bus, parts.decoder, parts.store, core.counters, core.command, clock, threading.Event(),
    )  # fmt: skip
    out = Replayed(core.counters)
    core.started_s, core.zenoh = 0.0, False

    def step(tick: int) -> None:
        now = tick * period_s
        result = core.step(tick, now)
        if on_estimates is not None:
            for name, estimate in result.estimates.items():
                on_estimates(result.t_s, name, estimate)
        out.frames += [(now, frame_id, data) for frame_id, data in result.frames]
        core.counters.can_published += len(result.frames)

    start, tick = None, 0
    for message in messages:
        start = message.timestamp if start is None else start
        at = message.timestamp - start
        while at > (tick + 1) * period_s + EPS_S:
            tick += 1
            step(tick)
        receiver.handle(message, at)
    while until_s is not None and (tick + 1) * period_s <= until_s + EPS_S:
        tick += 1
        step(tick)
    core.counters.ticks = tick
    return out
