"""Start a gateway on its bus: the bus opened with room for bursts, the Zenoh session (when
enabled) around the loop, and the real-time settings from the loop's start."""

from __future__ import annotations

import logging
import os
import socket
import threading
from typing import Any

import can

from railobs_gateway import realtime
from railobs_gateway.config import GatewayConfig
from railobs_gateway.counters import Counters
from railobs_gateway.gateway import Gateway
from railobs_gateway.zenoh_link import ZenohLink

SO_RCVBUFFORCE = getattr(socket, "SO_RCVBUFFORCE", 33)
log = logging.getLogger("railobs_gateway")


def open_bus(config: GatewayConfig, fd: bool = False) -> can.BusABC:
    """The configured bus; ``fd``: opened for CAN FD frames (the mapping reads some)."""
    options: dict[str, Any] = {"interface": config.bus.interface, "channel": config.bus.channel}
    if config.bus.bitrate is not None:
        options["bitrate"] = config.bus.bitrate
    if fd:
        options["fd"] = True
    bus = can.Bus(**options)
    _size_receive_buffer(bus, config.bus.receive_buffer_bytes)
    return bus


def _size_receive_buffer(bus: can.BusABC, size: int) -> None:
    """Room for bursts (python-can #657) on a bus read through a socket (SocketCAN, UDP
    multicast): ``SO_RCVBUF`` on a duplicate of its descriptor, which is the same socket."""
    try:
        raw = socket.socket(fileno=os.dup(bus.fileno()))
    except (NotImplementedError, OSError):
        return  # not a socket (the virtual bus): nothing the kernel could drop
    with raw:
        try:  # root may go past net.core.rmem_max, which caps SO_RCVBUF silently
            raw.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, size)
        except PermissionError:
            raw.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, size)
        log.info(
            "railobs-gateway: receive buffer %d bytes",
            raw.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF),
        )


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
