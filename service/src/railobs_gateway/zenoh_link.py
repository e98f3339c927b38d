"""The gateway's Zenoh session: peer on loopback by default, a liveliness token, a queryable.

Keys (``<base>`` is ``<prefix>/<vehicle>/<unit>``):

- ``<base>/est/<observer>``: JSON ``{t_s, seq, observer, health, values, valid, std, units}``
  at ``zenoh.publish_rate_hz``; an invalid value is ``null``, its ``std`` still given;
- ``<base>/status``: JSON of the counters, the loop's timing and the stale inputs;
- ``<base>``: a liveliness token while the gateway runs;
- ``<base>/info``: a queryable answering the configuration and the status, at most
  ``zenoh.query_rate_hz`` queries a second (the rest: an error reply, counted).

A session that cannot be opened (an endpoint in use or not this host's) is a
:class:`~railobs_gateway.config.StartError`, exit status 2, as in the self-check.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from typing import Any

import zenoh

from railobs_gateway.config import StartError, ZenohSettings
from railobs_gateway.ratelimit import RateLimit


def session_config(
    mode: str, listen: Sequence[str], connect: Sequence[str], multicast_scouting: bool
) -> zenoh.Config:
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    if listen:
        config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if connect:
        config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    config.insert_json5("scouting/multicast/enabled", json.dumps(multicast_scouting))
    return config


class ZenohLink:
    """The open session with the gateway's token and queryable; close it to leave."""

    def __init__(self, settings: ZenohSettings, describe: Callable[[], dict[str, Any]]) -> None:
        self.settings = settings
        try:
            self.session = zenoh.open(
                session_config(
                    settings.mode, settings.listen, settings.connect, settings.multicast_scouting
                )
            )
        except zenoh.ZError as error:
            raise StartError(
                f"zenoh: could not open a {settings.mode} session listening on "
                f"{', '.join(settings.listen) or 'nothing'}, connecting to "
                f"{', '.join(settings.connect) or 'nothing'}: {error}"
            ) from None
        base = settings.base_key
        self._token = self.session.liveliness().declare_token(base)
        limit = RateLimit(settings.query_rate_hz)
        self.queries_refused = 0

        def answer(query: zenoh.Query) -> None:
            if limit.take(time.monotonic()):
                query.reply(f"{base}/info", json.dumps(describe(), default=str))
            else:
                self.queries_refused += 1
                query.reply_err("rate limited")

        self._queryable = self.session.declare_queryable(f"{base}/info", answer)

    def close(self) -> None:
        self._queryable.undeclare()
        self._token.undeclare()
        self.session.close()

    def __enter__(self) -> ZenohLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
