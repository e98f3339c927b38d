"""Reading a SocketCAN socket with the kernel's count of the frames it dropped.

The kernel drops a frame a socket has no buffer room for, and says nothing to
a reader that did not ask. With ``SO_RXQ_OVFL`` set it attaches to every
frame it delivers the socket's drop count so far (32 bits, wrapping). python-can's
SocketCAN bus asks for one piece of ancillary data per frame (the kernel's
receive time, ``SO_TIMESTAMPNS``) and refuses a second, so the gateway reads
the bus's socket itself, for both, and turns the frame into a ``can.Message``
with python-can's own parser. Sending stays python-can's.

A bus that is not SocketCAN (python-can's virtual bus, UDP multicast) is
read with ``bus.recv``; its losses, if any, are not the kernel's to count.
"""

from __future__ import annotations

import select
import socket
import struct

import can
from can.interfaces.socketcan import constants
from can.interfaces.socketcan.socketcan import dissect_can_frame

SO_RXQ_OVFL = getattr(socket, "SO_RXQ_OVFL", 40)
_TIMESPEC = struct.Struct("@ll")
_DROPS = struct.Struct("@I")
_DROPS_MODULUS = 1 << 32


class DropCountingReader:
    """Frames from a SocketCAN bus's socket, with :attr:`dropped`: the frames the kernel
    dropped for this socket since it was opened (it counts whether asked or not)."""

    def __init__(self, bus: can.BusABC) -> None:
        self._socket: socket.socket = bus.socket  # type: ignore[attr-defined]
        self._socket.setsockopt(socket.SOL_SOCKET, SO_RXQ_OVFL, 1)
        self._ancillary_bytes = socket.CMSG_SPACE(_TIMESPEC.size) + socket.CMSG_SPACE(_DROPS.size)
        self._channel: str | None = getattr(bus, "channel", None)
        self._kernel_total = 0
        self.dropped = 0

    @staticmethod
    def suits(bus: can.BusABC) -> bool:
        """Whether ``bus`` is read through a SocketCAN raw socket."""
        sock = getattr(bus, "socket", None)
        can_family = getattr(socket, "AF_CAN", None)  # Linux only
        return (
            isinstance(sock, socket.socket) and can_family is not None and sock.family == can_family
        )

    def recv(self, timeout_s: float) -> can.Message | None:
        """The next frame, waiting up to ``timeout_s``; None if none came."""
        try:
            ready, _, _ = select.select([self._socket], [], [], timeout_s)
            if not ready:
                return None
            frame, ancillary, flags, _ = self._socket.recvmsg(
                constants.CANFD_MTU, self._ancillary_bytes
            )
        except OSError as error:
            raise can.CanOperationError(
                f"Error receiving: {error.strerror}", error.errno
            ) from error
        timestamp_s = 0.0
        for level, kind, data in ancillary:
            if level != socket.SOL_SOCKET:
                continue
            if kind == constants.SO_TIMESTAMPNS:
                seconds, nanoseconds = _TIMESPEC.unpack_from(data)
                timestamp_s = seconds + nanoseconds * 1e-9
            elif kind == SO_RXQ_OVFL:
                self._count_drops(_DROPS.unpack_from(data)[0])
        return _message(frame, flags, timestamp_s, self._channel)

    def _count_drops(self, kernel_total: int) -> None:
        """The kernel's count wraps at 2**32: add what it grew by since the last frame."""
        self.dropped += (kernel_total - self._kernel_total) % _DROPS_MODULUS
        self._kernel_total = kernel_total


def _message(frame: bytes, flags: int, timestamp_s: float, channel: str | None) -> can.Message:
    can_id, dlc, fd_flags, data = dissect_can_frame(frame)
    extended = bool(can_id & constants.CAN_EFF_FLAG)
    return can.Message(
        timestamp=timestamp_s,
        channel=channel,
        arbitration_id=can_id & (0x1FFFFFFF if extended else 0x7FF),
        is_extended_id=extended,
        is_remote_frame=bool(can_id & constants.CAN_RTR_FLAG),
        is_error_frame=bool(can_id & constants.CAN_ERR_FLAG),
        is_fd=len(frame) == constants.CANFD_MTU,
        is_rx=not flags & socket.MSG_DONTROUTE,
        bitrate_switch=bool(fd_flags & constants.CANFD_BRS),
        error_state_indicator=bool(fd_flags & constants.CANFD_ESI),
        dlc=dlc,
        data=data,
    )
