"""The CAN database: ``dbc/railobs.dbc``, as the installed package carries it."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

import cantools
from cantools.database.can import Database
from cantools.database.errors import UnsupportedDatabaseFormatError

DBC_NAME = "railobs.dbc"
COUNTER = "Counter"
CHECKSUM = "Checksum"
VALID_SUFFIX = "Valid"
"""``EstWheel1Speed`` is flagged by ``EstWheel1SpeedValid`` in the same frame."""


class DatabaseError(ValueError):
    """A DBC that cannot serve as railobs' database (unreadable, or a frame without the tail)."""


def load_database(path: Path | None = None, *, protected: bool = True) -> Database:
    """The packaged DBC, or the one at ``path``; every frame must carry a counter and checksum
    unless not ``protected`` (a mapping then says which frames do:
    :mod:`railobs.canbus.mapping`)."""
    source = path if path is not None else files("railobs.canbus").joinpath(DBC_NAME)
    try:
        database = cantools.database.load_string(
            source.read_text(encoding="utf-8"), database_format="dbc", strict=True
        )
    except (OSError, UnsupportedDatabaseFormatError) as error:
        raise DatabaseError(f"{source}: not a readable DBC ({error})") from error
    if not isinstance(database, Database):
        raise DatabaseError(f"{source}: not a CAN database")
    for message in database.messages if protected else ():
        names = {signal.name for signal in message.signals}
        if COUNTER not in names or CHECKSUM not in names:
            raise DatabaseError(f"{source}: frame {message.name} lacks {COUNTER} or {CHECKSUM}")
    return database


def cycle_time_s(database: Database, message: str) -> float | None:
    """A frame's ``GenMsgCycleTime`` in seconds; None for an event frame."""
    cycle_ms = database.get_message_by_name(message).cycle_time
    return None if not cycle_ms else cycle_ms / 1000.0
