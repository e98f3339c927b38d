"""A Zenoh session's configuration, for the gateway, the monitor and the health check alike.

A Zenoh configuration file (TLS, mutual TLS, user and password, access control) is the
session's base; mode, endpoints and scouting are set over it (``docs/zenoh-security.md``).
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Sequence
from pathlib import Path

import zenoh

from railobs.config import ConfigError, read_text_file

LOCAL_PEER = "tcp/127.0.0.1:7447"
"""Where a watcher connects unless told: a gateway's default listening endpoint."""
TOKEN_QUERY_S = 2.0
"""How long a watcher waits at start for the liveliness tokens alive now."""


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


class SessionRefusedError(Exception):
    """A watcher's session that would not open; the message is the line to print."""


def open_watcher(
    mode: str, connect: Sequence[str] | None, config_file: Path | None
) -> zenoh.Session:
    """The session of a program that watches gateways (the monitor, the dashboard): ``mode``,
    connecting to ``connect`` (:data:`LOCAL_PEER` when none), over ``config_file``'s settings
    (TLS, access control). Raises :class:`SessionRefusedError`."""
    endpoints = list(connect or [LOCAL_PEER])
    file = None if config_file is None else str(config_file)
    try:
        return zenoh.open(session_config(mode, [], endpoints, False, file))
    except ConfigError as error:
        raise SessionRefusedError(f"--zenoh-config {error}") from None
    except zenoh.ZError as error:
        raise SessionRefusedError(
            f"cannot open a {mode} Zenoh session connecting to {', '.join(endpoints)}: "
            f"{zenoh_reason(error)}"
        ) from None


def follow_gateways(
    session: zenoh.Session, key: str, on_token: Callable[[str, bool], None]
) -> zenoh.Subscriber[None]:
    """Call ``on_token(base, alive)`` for each gateway's liveliness token under ``key`` that
    is alive now (asked first, so that a gateway's first samples cannot beat the subscriber's
    history and look foreign), then as each appears or goes; the subscriber, to undeclare."""
    subscriber = session.liveliness().declare_subscriber(
        key,
        lambda sample: on_token(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT),
        history=True,
    )
    for reply in session.liveliness().get(key, timeout=TOKEN_QUERY_S):
        if reply.ok is not None:
            on_token(str(reply.ok.key_expr), True)
    return subscriber
