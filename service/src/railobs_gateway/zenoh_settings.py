"""The gateway's Zenoh settings (``[zenoh]`` of its configuration) and their checks: key
chunks Zenoh accepts, endpoints it can reach, a configuration file it can read."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import zenoh
import zenoh.ext

from railobs.config import ConfigError, bounds
from railobs_gateway.keys import is_estimate
from railobs_gateway.zenoh_session import session_config, zenoh_reason

ZENOH_MODES = ("peer", "client", "router")
PRIORITIES = {
    "real_time": zenoh.Priority.REAL_TIME,
    "interactive_high": zenoh.Priority.INTERACTIVE_HIGH,
    "interactive_low": zenoh.Priority.INTERACTIVE_LOW,
    "data_high": zenoh.Priority.DATA_HIGH,
    "data": zenoh.Priority.DATA,
    "data_low": zenoh.Priority.DATA_LOW,
    "background": zenoh.Priority.BACKGROUND,
}
"""Zenoh's priorities, highest first: each has a queue of its own on every link."""
HEARTBEAT_S = 0.5
"""With ``history_s``: how often a publisher tells watchers its last sequence number, so a
watcher learns of a loss at a link's return even before the next sample."""
CONGESTION_CONTROLS = {"block": zenoh.CongestionControl.BLOCK, "drop": zenoh.CongestionControl.DROP}


@dataclass(frozen=True)
class ZenohSettings:
    enabled: bool = True
    mode: str = "peer"
    prefix: str = "railobs"
    vehicle: str = "rig"
    unit: str = "gear1"
    listen: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    connect: tuple[str, ...] = ()
    multicast_scouting: bool = False
    publish_rate_hz: float = field(default=50.0, metadata=bounds(gt=0, le=500))
    status_rate_hz: float = field(default=2.0, metadata=bounds(gt=0, le=50))
    query_rate_hz: float = field(default=20.0, metadata=bounds(gt=0, le=1000))
    """The ``<base>/info`` queryable answers at most this many queries a second; the rest
    get an error reply, unanswered (5,000 queries a second cost 10 % of the loop's ticks)."""
    priority: str = "data_high"
    """The estimates' priority (the status goes at ``data``): above bulk data on a shared
    link, below the interactive and real-time traffic of whatever controls the vehicle;
    ``real_time`` where a controller reads the estimates from Zenoh."""
    express: bool = True
    """Each estimate sent at once, not held to be batched with the next (Zenoh's ``express``):
    its delay is the link's, not a batch's."""
    congestion_control: str = "block"
    """When a link's queue is full (a slow or partitioned network): ``block`` holds the
    publisher's thread, whose own queue then drops the newest and counts them
    (``zenoh_dropped``); ``drop`` lets Zenoh drop them, uncounted."""
    history_s: float = field(default=0.0, metadata=bounds(ge=0, le=600))
    """Seconds of each key's samples the gateway keeps for a watcher that missed them
    (Zenoh's advanced publisher: a cache, sequence numbers and a heartbeat; a watcher with
    ``--recover`` asks for what it missed once the link is back): an outage up to this long
    loses nothing. 0: plain publishers, nothing kept (``docs/fleet.md``)."""
    config_file: str | None = None
    """A Zenoh configuration file (JSON5): TLS and mutual TLS, user and password, access
    control. Mode, endpoints and scouting above are set over it (``docs/zenoh-security.md``)."""

    @property
    def base_key(self) -> str:
        return f"{self.prefix}/{self.vehicle}/{self.unit}"

    def declare_publisher(self, session: zenoh.Session, key: str) -> Any:
        """A publisher for ``key`` (an estimate's or the status's) with these settings: an
        advanced one keeping ``history_s`` of samples when that is not 0."""
        estimate = is_estimate(key)
        options: dict[str, Any] = {
            "encoding": zenoh.Encoding.APPLICATION_JSON,
            "congestion_control": CONGESTION_CONTROLS[self.congestion_control],
            "priority": PRIORITIES[self.priority] if estimate else zenoh.Priority.DATA,
            "express": self.express and estimate,
        }
        if self.history_s == 0:
            return session.declare_publisher(key, **options)
        rate_hz = self.publish_rate_hz if estimate else self.status_rate_hz
        cache = zenoh.ext.CacheConfig(max(1, math.ceil(self.history_s * rate_hz)))
        misses = zenoh.ext.MissDetectionConfig(heartbeat=HEARTBEAT_S, sporadic_heartbeat=None)
        return zenoh.ext.declare_advanced_publisher(
            session, key, **options, cache=cache, sample_miss_detection=misses,
            publisher_detection=True,
        )  # fmt: skip

    def session_config(self) -> zenoh.Config:
        """Zenoh's configuration for these settings (:func:`~.zenoh_session.session_config`)."""
        return session_config(
            self.mode, self.listen, self.connect, self.multicast_scouting, self.config_file
        )


KEY_CHUNK_FORBIDDEN = frozenset("/*$#?")
"""Characters a Zenoh key chunk may not hold (``/`` separates chunks, the rest are wildcards
and reserved)."""
PLAIN_ENDPOINTS = ("tcp", "udp")
"""Endpoint protocols that need nothing but an address."""
SECURE_ENDPOINTS = ("tls", "quic")
"""Endpoint protocols that need certificates, which ``zenoh.config_file`` carries."""


def _check_zenoh_names(settings: ZenohSettings, source: str) -> None:
    """Prefix, vehicle and unit are one key chunk each; endpoints are ``tcp|udp/host:port``."""
    for name in ("prefix", "vehicle", "unit"):
        chunk = getattr(settings, name)
        bad = sorted(set(chunk) & KEY_CHUNK_FORBIDDEN) + (["a space"] if " " in chunk else [])
        if not chunk or bad:
            raise ConfigError(
                source,
                f"zenoh.{name}",
                f"must be one non-empty Zenoh key chunk, without {' '.join('/*$#?')} or spaces; "
                f"got {chunk!r}",
            )
    protocols = PLAIN_ENDPOINTS + (SECURE_ENDPOINTS if settings.config_file else ())
    for key in ("listen", "connect"):
        for endpoint in getattr(settings, key):
            protocol, _, address = endpoint.partition("/")
            host, _, port = address.rpartition(":")
            if protocol not in protocols or not host or not port.isdigit():
                raise ConfigError(
                    source,
                    f"zenoh.{key}",
                    f"expected {' or '.join(protocols)}/HOST:PORT, got {endpoint!r}"
                    + (
                        " (tls and quic need certificates: give them in zenoh.config_file)"
                        if protocol in SECURE_ENDPOINTS and not settings.config_file
                        else ""
                    ),
                )


def _check_zenoh_file(settings: ZenohSettings, source: str) -> None:
    """A Zenoh configuration file Zenoh itself can read, and our keys set over it."""
    if settings.config_file is None:
        return
    try:
        settings.session_config()
    except ConfigError as error:
        raise ConfigError(source, "zenoh.config_file", f"{error.source}: {error.message}") from None
    except zenoh.ZError as error:
        reason = zenoh_reason(error)
        raise ConfigError(
            source, "zenoh.config_file", f"{settings.config_file}: {reason}"
        ) from None


def check_zenoh(settings: ZenohSettings, source: str) -> None:
    """Raise :class:`ConfigError` naming the first ``zenoh.*`` key that Zenoh could not use."""
    _check_zenoh_names(settings, source)
    if settings.mode not in ZENOH_MODES:
        raise ConfigError(
            source,
            "zenoh.mode",
            f"expected one of {', '.join(ZENOH_MODES)}, got {settings.mode!r}",
        )
    for key, allowed in (("priority", PRIORITIES), ("congestion_control", CONGESTION_CONTROLS)):
        if getattr(settings, key) not in allowed:
            raise ConfigError(
                source,
                f"zenoh.{key}",
                f"expected one of {', '.join(allowed)}, got {getattr(settings, key)!r}",
            )
    _check_zenoh_file(settings, source)
