"""One frame off the bus or out of a log, checked: the step every reader of the bus shares.

The gateway's receiver, the log reader of ``railobs eval`` and the rig's command
input take each frame through :func:`ingest`: an error or remote frame is
rejected as not a data frame, any other is decoded and checked by the mapping's
:class:`~railobs.canbus.codec.FrameDecoder` (id, length, checksum, ranges,
counter). What each then does with a reading (store it, obey it, sample it)
and how it counts the outcome is its own. The frame is anything shaped like
python-can's ``Message``, so ``railobs`` itself never imports ``can``.
"""

from __future__ import annotations

from typing import Protocol

from railobs.canbus.codec import FrameDecoder, Reading, Reject, Rejection


class BusFrame(Protocol):
    """What :func:`ingest` reads of a frame (python-can's ``Message`` has it)."""

    @property
    def arbitration_id(self) -> int: ...
    @property
    def data(self) -> bytes | bytearray: ...
    @property
    def is_extended_id(self) -> bool: ...
    @property
    def is_error_frame(self) -> bool: ...
    @property
    def is_remote_frame(self) -> bool: ...


def ingest(decoder: FrameDecoder, frame: BusFrame, time_s: float) -> Reading | Rejection:
    """``frame``, received at ``time_s``, as a reading of its channels or why it is not one."""
    if frame.is_error_frame or frame.is_remote_frame:
        kind = "an error frame" if frame.is_error_frame else "a remote frame"
        return Rejection(Reject.NOT_A_DATA_FRAME, None, kind)
    return decoder.decode(frame.arbitration_id, bytes(frame.data), time_s, frame.is_extended_id)
