"""The Zenoh key schema: where a gateway publishes, for the gateway, the monitor and the health
check alike (``docs/gateway.md``).

Under a gateway's base ``<prefix>/<vehicle>/<unit>`` (``railobs/rig/gear1``):

- ``<base>/est/<observer>``: each observer's estimates;
- ``<base>/status``: the gateway's status;
- ``<base>/info``: a queryable answering its configuration and status;
- ``<base>``: its liveliness token, while it runs.
"""

from __future__ import annotations

ESTIMATES = "/est/"
STATUS = "/status"
INFO = "/info"


def estimate_key(base: str, observer: str) -> str:
    return f"{base}{ESTIMATES}{observer}"


def status_key(base: str) -> str:
    return f"{base}{STATUS}"


def info_key(base: str) -> str:
    return f"{base}{INFO}"


def is_estimate(key: str) -> bool:
    return ESTIMATES in key


def is_status(key: str) -> bool:
    return key.endswith(STATUS)


def is_info(key: str) -> bool:
    return key.endswith(INFO)


def observer_of(key: str) -> str:
    """The observer an estimate key names."""
    return key.split(ESTIMATES, 1)[1]


def base_of(key: str) -> str:
    """The base a gateway's key is under (where its liveliness token is)."""
    if is_estimate(key):
        return key.split(ESTIMATES, 1)[0]
    return key.rsplit("/", 1)[0]
