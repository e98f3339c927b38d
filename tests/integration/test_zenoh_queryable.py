"""The gateway's queryable under a query flood: answered at its rate, the rest refused."""

import time

import zenoh

from railobs_gateway.zenoh_link import ZenohLink
from railobs_gateway.zenoh_session import session_config
from railobs_gateway.zenoh_settings import ZenohSettings

PORT = 17483
QUERIES = 60


def test_a_query_flood_is_answered_at_the_queryables_rate_and_the_rest_refused() -> None:
    settings = ZenohSettings(vehicle="flood", listen=(f"tcp/127.0.0.1:{PORT}",), query_rate_hz=5.0)
    peer_config = session_config("peer", [], [f"tcp/127.0.0.1:{PORT}"], False)
    with ZenohLink(settings, lambda: {"status": "ok"}) as link, zenoh.open(peer_config) as peer:
        started = time.monotonic()
        replies = [r for _ in range(QUERIES) for r in peer.get("railobs/flood/*/info")]
        elapsed_s = time.monotonic() - started
    answered = sum(1 for r in replies if r.ok is not None)
    refused = sum(1 for r in replies if r.err is not None)
    assert answered + refused == QUERIES
    assert 1 <= answered <= 5 + 5.0 * elapsed_s + 1  # a second's burst, then the rate
    assert refused == link.queries_refused
