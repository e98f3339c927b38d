"""The gateway: CAN in, observers at a fixed rate, estimates out on CAN and Zenoh.

A :class:`Gateway` is its :class:`~.parts.Parts` (built once from the config and the bus
mapping), a :class:`~.core.GatewayCore` (the tick, no thread and no I/O), and one of two
drivers: :func:`~.live.run_live` on a bus at the loop's rate, :func:`~.replay.replay` over a
log on the log's clock. The first observer of the configuration is the one whose estimates
go on CAN (or the one a ``GwCommand`` selects); every observer goes on Zenoh.

Output cadence: each output frame at its DBC cycle time (whole loop ticks), ``GwStatus``
also at once when an input goes stale or comes back; Zenoh estimates at
``zenoh.publish_rate_hz``, the status at ``zenoh.status_rate_hz``.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable
from typing import Any

import can

from railobs.canbus.mapping import BusMapping
from railobs_gateway.config import GatewayConfig
from railobs_gateway.core import GatewayCore
from railobs_gateway.counters import Counters
from railobs_gateway.live import EstimateSink, run_live
from railobs_gateway.parts import build_parts
from railobs_gateway.payload import InfoPayload, StatusPayload
from railobs_gateway.replay import replay


class Gateway:
    def __init__(
        self,
        config: GatewayConfig,
        bus: can.BusABC,
        *,
        clock: Callable[[], float] = time.monotonic,
        on_estimates: EstimateSink | None = None,
        mapping: BusMapping | None = None,
    ) -> None:
        """``mapping``: the config's (:func:`~.parts.bus_mapping`), when the caller has
        loaded it; ``on_estimates``: called with every observer's estimates each tick."""
        self.config = config
        self.parts = build_parts(config, mapping)
        self.core = GatewayCore(self.parts, zenoh=config.zenoh.enabled, clock=clock)
        self.core.started_s = clock()
        self._bus, self._clock, self._on_estimates = bus, clock, on_estimates
        self.replayed_frames: list[tuple[float, int, bytes]] = []
        """The frames the last :meth:`replay` would have sent, ``(tick time, id, data)``."""

    @property
    def counters(self) -> Counters:
        return self.core.counters

    @property
    def primary(self) -> str:
        return self.core.primary

    @property
    def started_s(self) -> float:
        return self.core.started_s

    def estimate_names(self, observer: str) -> tuple[str, ...]:
        return self.core.estimate_names(observer)

    def status(self) -> StatusPayload:
        return self.core.status()

    def describe(self) -> InfoPayload:
        return self.core.describe()

    def run(self, stop: threading.Event, zenoh_session: Any = None) -> Counters:
        """Run on the bus until ``stop`` is set; with a Zenoh session, publish on it too."""
        return run_live(
            self.core, self._bus, stop, zenoh_session=zenoh_session,
            on_estimates=self._on_estimates, clock=self._clock,
        )  # fmt: skip

    def replay(self, messages: Iterable[can.Message], *, until_s: float | None = None) -> Counters:
        """Run over recorded frames as fast as possible, on the log's own clock
        (:func:`~.replay.replay`)."""
        replayed = replay(
            self.core, self._bus, messages, clock=self._clock, until_s=until_s,
            on_estimates=self._on_estimates,
        )  # fmt: skip
        self.replayed_frames = replayed.frames
        return replayed.counters
