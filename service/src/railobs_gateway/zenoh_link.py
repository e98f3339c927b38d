"""The gateway's Zenoh session: peer on loopback by default, a liveliness token, a queryable.

Keys (:mod:`railobs_gateway.keys`; ``<base>`` is ``<prefix>/<vehicle>/<unit>``), every
payload encoded ``application/json`` and stamped with the session's hybrid logical clock:

- ``<base>/est/<observer>``: an :class:`~.payload.EstimatePayload` at
  ``zenoh.publish_rate_hz``; an invalid value is ``null``, its ``std`` still given;
- ``<base>/status``: a :class:`~.payload.StatusPayload` (counters, loop timing, inputs);
- ``<base>``: a liveliness token while the gateway runs;
- ``<base>/info``: a queryable answering the configuration and the status, at most
  ``zenoh.query_rate_hz`` queries a second (the rest: an error reply, counted).

A Zenoh configuration file (``zenoh.config_file``: TLS, mutual TLS, user and
password, access control) is the session's base; mode, endpoints and scouting
from ``[zenoh]`` are set over it (``docs/zenoh-security.md``). A session that
cannot be opened (an endpoint in use or not this host's, a certificate that
does not load) is a :class:`~railobs_gateway.errors.StartError`, exit status 2,
as in the self-check.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import zenoh

from railobs_gateway.errors import StartError
from railobs_gateway.keys import info_key
from railobs_gateway.payload import InfoPayload, encode
from railobs_gateway.token_bucket import TokenBucket
from railobs_gateway.zenoh_session import zenoh_reason
from railobs_gateway.zenoh_settings import ZenohSettings


class ZenohLink:
    """The open session with the gateway's token and queryable; close it to leave."""

    def __init__(self, settings: ZenohSettings, describe: Callable[[], InfoPayload]) -> None:
        self.settings = settings
        try:
            self.session = zenoh.open(settings.session_config())
        except zenoh.ZError as error:
            with_file = f" with {settings.config_file}" if settings.config_file else ""
            raise StartError(
                f"zenoh: could not open a {settings.mode} session{with_file} listening on "
                f"{', '.join(settings.listen) or 'nothing'}, connecting to "
                f"{', '.join(settings.connect) or 'nothing'}: {zenoh_reason(error)}"
            ) from None
        base = settings.base_key
        self._token = self.session.liveliness().declare_token(base)
        limit = TokenBucket(settings.query_rate_hz)
        self.queries_refused = 0

        def answer(query: zenoh.Query) -> None:
            if limit.take(time.monotonic()):
                query.reply(
                    info_key(base),
                    encode(describe()),
                    encoding=zenoh.Encoding.APPLICATION_JSON,
                    timestamp=self.session.new_timestamp(),
                )
            else:
                self.queries_refused += 1
                query.reply_err("rate limited")

        self._queryable = self.session.declare_queryable(info_key(base), answer)

    def close(self) -> None:
        self._queryable.undeclare()
        self._token.undeclare()
        self.session.close()

    def __enter__(self) -> ZenohLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
