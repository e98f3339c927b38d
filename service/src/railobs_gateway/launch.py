"""Start a gateway on its bus (:mod:`.bus`): the Zenoh session (when enabled) around the loop,
and the real-time settings from the loop's start."""

from __future__ import annotations

import logging
import threading

from railobs_gateway import realtime
from railobs_gateway.config import GatewayConfig
from railobs_gateway.counters import Counters
from railobs_gateway.gateway import Gateway
from railobs_gateway.zenoh_link import ZenohLink

log = logging.getLogger("railobs_gateway")


def run_with_zenoh(gateway: Gateway, config: GatewayConfig, stop: threading.Event) -> Counters:
    """Run ``gateway`` with its Zenoh session (when enabled) around it; the real-time
    settings apply from the loop's start (its threads, not Zenoh's)."""
    observers = ", ".join(e.name for e in config.observers)
    log.info(
        "railobs-gateway: %s on %s %s, %s at %g Hz, Zenoh %s",
        config.plant.name,
        config.bus.interface,
        config.bus.channel,
        observers,
        config.loop.rate_hz,
        f"{config.zenoh.mode} {config.zenoh.base_key}" if config.zenoh.enabled else "off",
        extra={"fields": {"event": "start"}},
    )
    if config.bus.interface == "virtual":
        threading.Thread(target=_silence_on_virtual, args=(gateway, config, stop),
                         daemon=True).start()  # fmt: skip
    if not config.zenoh.enabled:
        _apply_realtime(config)
        return gateway.run(stop)
    with ZenohLink(config.zenoh, gateway.describe) as link:
        _apply_realtime(config)
        return gateway.run(stop, link.session)


def _apply_realtime(config: GatewayConfig) -> None:
    applied = realtime.apply(config.realtime)
    if applied:
        log.info("railobs-gateway: real-time: %s", ", ".join(applied))


VIRTUAL_SILENCE_S = 5.0
"""How long a gateway on python-can's virtual bus waits for a first frame before it says why
none may come."""


def _silence_on_virtual(gateway: Gateway, config: GatewayConfig, stop: threading.Event) -> None:
    if not stop.wait(VIRTUAL_SILENCE_S) and gateway.counters.received == 0:
        log.warning(
            "railobs-gateway: no frame in %g s on python-can's virtual bus %s: it is this "
            "process's own, so a rig or a sensor in another process never reaches it (use "
            "socketcan, or udp_multicast across processes)",
            VIRTUAL_SILENCE_S,
            config.bus.channel,
            extra={"fields": {"event": "virtual-silence"}},
        )
