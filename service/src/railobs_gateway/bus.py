"""The configured bus, opened with room for bursts."""

from __future__ import annotations

import logging
import os
import socket
from typing import Any

import can

from railobs_gateway.config import GatewayConfig

log = logging.getLogger("railobs_gateway")
SO_RCVBUFFORCE = getattr(socket, "SO_RCVBUFFORCE", 33)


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


OPEN_ERRORS = (can.CanError, OSError, ValueError)
"""What python-can raises for a bus it cannot open."""


def cannot_open(config: GatewayConfig, error: Exception) -> str:
    """The one line that says why the configured bus did not open."""
    return f"cannot open {config.bus.interface} channel {config.bus.channel}: {error}"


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
