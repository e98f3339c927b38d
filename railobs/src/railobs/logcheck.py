"""A recorded CAN log's frames, checked as they are read: readable, in time order, no jumps.

python-can's readers parse the files (candump ``.log``, ``.asc``, ``.blf``, ASAM
MDF4 ``.mf4`` with asammdf installed); what
they leave to the caller is here, once for ``railobs eval`` and the gateway's
replay: a file that is not a log, or ends in a line cut mid-write (a recorder
killed while writing), timestamps that are not numbers, run backwards or jump. A cut last line is
skipped with a warning naming it; every other fault is a :class:`LogError` naming
the file and the frame, before anything sized by the log's time span is allocated.
This module takes the reader from its caller, so ``railobs`` itself never imports
``can``.
"""

from __future__ import annotations

import logging
import math
import struct
import zlib
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Protocol, TypeVar

log = logging.getLogger(__name__)

MAX_LOG_GAP_S = 60.0
"""The longest silence between two frames of one recording (**assumed**): a longer one is two
recordings put together, or a clock that jumped, and would size an evaluation by it."""
TEXT_LOGS = (".log", ".asc")
PARSE_ERRORS: tuple[type[Exception], ...] = (
    ValueError,
    IndexError,
    KeyError,
    struct.error,
    zlib.error,
    EOFError,
    OSError,
)
"""What python-can's readers raise on a file that is not (or no longer) what its name says."""


class Stamped(Protocol):
    timestamp: float


F = TypeVar("F", bound=Stamped)


class LogError(ValueError):
    """A log that cannot be evaluated as it is; the message names the file and the frame."""


def checked_frames(
    open_reader: Callable[[], Iterable[F]],
    path: Path,
    reader_errors: tuple[type[Exception], ...] = (),
) -> Iterator[F]:
    """The frames ``open_reader()`` reads from ``path``, checked (see the module's text);
    ``reader_errors``: what the reader raises of its own beside :data:`PARSE_ERRORS`
    (python-can's ``BLFParseError``). A file with no frame at all is a :class:`LogError`."""
    errors: tuple[type[Exception], ...] = (*PARSE_ERRORS, *reader_errors)
    try:
        frames = iter(open_reader())
    except NotImplementedError as error:  # a reader whose optional dependency is missing
        raise LogError(f"{path}: cannot be read here ({error})") from None
    except errors as error:
        raise LogError(f"{path}: not a readable CAN log ({error})") from None
    previous: float | None = None
    index = 0
    while True:
        try:
            frame = next(frames)
        except StopIteration:
            if index == 0:
                raise LogError(f"{path}: holds no CAN frame") from None
            return
        except errors as error:
            if index == 0:
                raise LogError(f"{path}: not a readable CAN log ({error})") from None
            if _ends_in_a_cut_line(path):
                log.warning("%s: the last line is cut mid-write: skipped (%s)", path, error)
                return
            raise LogError(f"{path}: frame {index + 1} is not readable ({error})") from None
        index += 1
        stamp = frame.timestamp
        if not math.isfinite(stamp):
            raise LogError(f"{path}: frame {index}: its time {stamp} is not a number of seconds")
        if previous is not None and stamp < previous:
            raise LogError(
                f"{path}: frame {index}: its time {stamp:.6f} s is before the previous "
                f"frame's {previous:.6f} s"
            )
        if previous is not None and stamp - previous > MAX_LOG_GAP_S:
            raise LogError(
                f"{path}: frame {index}: {stamp - previous:.6g} s after the previous frame "
                f"(more than {MAX_LOG_GAP_S:g} s: two recordings, or a clock that jumped)"
            )
        previous = stamp
        yield frame


def _ends_in_a_cut_line(path: Path) -> bool:
    if path.suffix.lower() not in TEXT_LOGS:
        return False
    with path.open("rb") as handle:
        handle.seek(0, 2)
        if handle.tell() == 0:
            return False
        handle.seek(-1, 2)
        return handle.read(1) != b"\n"
