"""A Zenoh session's configuration, for the gateway, the monitor and the health check alike.

A Zenoh configuration file (TLS, mutual TLS, user and password, access control) is the
session's base; mode, endpoints and scouting are set over it (``docs/zenoh-security.md``).
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from pathlib import Path

import zenoh

from railobs.config import read_text_file


def session_config(
    mode: str,
    listen: Sequence[str],
    connect: Sequence[str],
    multicast_scouting: bool,
    config_file: str | None = None,
) -> zenoh.Config:
    """Zenoh's configuration: ``config_file``'s (JSON5, or Zenoh's defaults) with these keys
    set over it.

    Raises :class:`~railobs.config.ConfigError` for a file that cannot be read as text and
    ``zenoh.ZError`` for one Zenoh does not take; the gateway's config check calls this
    first, so a broken file is a named error before start-up.
    """
    config = (
        zenoh.Config()
        if config_file is None
        else zenoh.Config.from_json5(read_text_file(Path(config_file)))
    )
    config.insert_json5("mode", json.dumps(mode))
    if listen:
        config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if connect:
        config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    config.insert_json5("scouting/multicast/enabled", json.dumps(multicast_scouting))
    return config


def zenoh_reason(error: zenoh.ZError) -> str:
    """Zenoh's message without the Rust source location it ends with."""
    return re.sub(r" at \S+\.rs:\d+\.?$", "", str(error))
