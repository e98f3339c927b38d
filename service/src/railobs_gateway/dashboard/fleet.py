"""What the dashboard knows of the gateways it hears: each one's liveliness, latest status and,
per observer and estimate, a window of decimated points.

Zenoh's callback threads call :meth:`Fleet.token` and :meth:`Fleet.take`; the server's loop
calls :meth:`Fleet.flush` once per decimation interval (a *slot*) and :meth:`Fleet.history`
for a browser that connects. One lock guards it all, held for a decode's worth of work and
never across I/O, so a browser, however slow, cannot stall the subscriber.

Decimation. A plot of ``window_s`` seconds is ``WINDOW_POINTS`` pixels wide, so a point every
``interval_s = window_s / WINDOW_POINTS`` is all it can draw (one per pixel column, Grafana's
rule). Each flush emits, per observer that published since the last one, one point per
estimate: the latest sample's time, value and sigma, its valid flag, and ``steady``, whether
the estimate was valid in *every* sample since the last point. The plot draws a point only
where it was steady, so a stretch that was not valid even for one sample is never drawn as if
it were.

Memory is bounded by construction: at most ``MAX_GATEWAYS`` gateways (a base
``<prefix>/<vehicle>/<unit>``), ``MAX_OBSERVERS`` observers each, ``MAX_ESTIMATES``
estimates each, and ``WINDOW_POINTS`` points per estimate. A sample beyond those limits is
counted as ``over_limits`` and dropped. A point is a 5-tuple (~0.2 KB with its floats), so an
estimate holds at most ~120 KB and ekf-mu's 22 estimates ~2.6 MB a gateway.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import msgspec

from railobs_gateway.keys import base_of, is_estimate, is_status, observer_of
from railobs_gateway.ledger import Ledger
from railobs_gateway.payload import EstimatePayload, PayloadError, StatusPayload, decode

WINDOW_POINTS = 600
"""Points per estimate per window: the plots' width in pixels."""
MAX_GATEWAYS = 64
MAX_OBSERVERS = 8
MAX_ESTIMATES = 64

Point = tuple[float, float | None, float | None, bool, bool]
"""``(t_s, value, sigma, valid, steady)``: value null where not valid, sigma null if unknown."""


@dataclass
class ObserverTrack:
    """One observer's latest sample and each estimate's window of points."""

    latest: EstimatePayload
    fresh: bool = True
    emitted_seq: int = 0
    steady: dict[str, bool] = field(default_factory=dict)
    points: dict[str, deque[Point]] = field(default_factory=dict)

    def take(self, payload: EstimatePayload) -> None:
        if payload.t_s < self.latest.t_s:  # the gateway restarted: a new run, a new window
            self.points.clear()
            self.steady.clear()
        self.latest, self.fresh = payload, True
        for name, valid in payload.valid.items():
            self.steady[name] = self.steady.get(name, True) and valid

    def windows(self) -> dict[str, list[Point]]:
        """Each estimate's window, one for every estimate of the latest sample."""
        names = list(self.latest.values)[:MAX_ESTIMATES]
        return {name: list(self.points.get(name, ())) for name in names}

    def point(self) -> dict[str, Point]:
        """The point of each estimate since the last one, added to its window."""
        latest, emitted = self.latest, {}
        for name in list(latest.values)[:MAX_ESTIMATES]:
            valid = latest.valid.get(name, False)
            point = (
                latest.t_s,
                latest.values[name],
                latest.std.get(name),
                valid,
                self.steady.get(name, valid) and valid,
            )
            self.points.setdefault(name, deque(maxlen=WINDOW_POINTS)).append(point)
            emitted[name] = point
        self.steady.clear()
        self.fresh, self.emitted_seq = False, latest.seq
        return emitted


@dataclass
class GatewayView:
    """One base: its liveliness, its latest status, its observers."""

    alive: bool = False
    ever_alive: bool = False
    status: StatusPayload | None = None
    status_fresh: bool = False
    observers: dict[str, ObserverTrack] = field(default_factory=dict)
    samples: int = 0
    foreign_samples: int = 0
    last_sample_s: float | None = None

    def state(self) -> str:
        """``live`` (its liveliness token is there), ``gone`` (it was and went) or ``foreign``
        (samples, never a token: not a gateway)."""
        if self.alive:
            return "live"
        return "gone" if self.ever_alive else "foreign"

    def header(self, now_s: float, lost: int) -> dict[str, Any]:
        return {
            "state": self.state(),
            "samples": self.samples,
            "lost": lost,
            "foreign_samples": self.foreign_samples,
            "age_s": None if self.last_sample_s is None else now_s - self.last_sample_s,
        }


class Fleet:
    """Every gateway heard under the dashboard's key expression, thread-safe."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.gateways: dict[str, GatewayView] = {}
        self.ledger = Ledger()
        """Each gateway's samples lost (gaps in its sequence numbers), a restart a new run."""
        self.taken = 0
        self.malformed = 0
        self.foreign = 0
        self.over_limits = 0

    def token(self, base: str, alive: bool) -> None:
        """A gateway's liveliness token appeared (``alive``) or went."""
        with self.lock:
            view = self._view(base)
            if view is not None:
                view.alive = alive
                view.ever_alive |= alive

    def take(self, key: str, data: bytes, received_s: float, source: str = "") -> None:
        """One sample (from the session ``source``: the id in its timestamp): decoded, checked
        against the schema, added; malformed ones counted."""
        try:
            payload = decode(key, data)
        except PayloadError:
            with self.lock:
                self.malformed += 1
            return
        if not isinstance(payload, EstimatePayload | StatusPayload):
            return  # the queryable's answer or another key: nothing to draw
        with self.lock:
            view = self._view(base_of(key))
            if view is None or not self._add(view, key, payload):
                self.over_limits += 1
                return
            self.taken += 1
            self.ledger.take(key, payload, source, received_s)
            view.samples += 1
            view.last_sample_s = received_s
            if not view.alive:
                view.foreign_samples += 1
                self.foreign += 1

    def _view(self, base: str) -> GatewayView | None:
        view = self.gateways.get(base)
        if view is None and len(self.gateways) < MAX_GATEWAYS:
            view = self.gateways[base] = GatewayView()
        return view

    @staticmethod
    def _add(view: GatewayView, key: str, payload: EstimatePayload | StatusPayload) -> bool:
        if isinstance(payload, StatusPayload):
            if not is_status(key):
                return False
            view.status, view.status_fresh = payload, True
            return True
        if not is_estimate(key) or len(payload.values) > MAX_ESTIMATES:
            return False
        observer = observer_of(key)
        track = view.observers.get(observer)
        if track is None:
            if len(view.observers) >= MAX_OBSERVERS:
                return False
            view.observers[observer] = ObserverTrack(payload)
            view.observers[observer].take(payload)
        else:
            track.take(payload)
        return True

    def flush(self, now_s: float) -> dict[str, Any]:
        """What changed since the last flush: per gateway its header, its status if a new
        one came, and one point per estimate of each observer that published since."""
        with self.lock:
            gateways = {}
            lost = self.ledger.lost_by_gateway()
            for base, view in self.gateways.items():
                entry = view.header(now_s, lost.get(base, 0))
                if view.status_fresh and view.status is not None:
                    entry["status"] = msgspec.to_builtins(view.status)
                    view.status_fresh = False
                observers = {
                    name: _observer_entry(track, track.point(), track.latest.seq)
                    for name, track in view.observers.items()
                    if track.fresh
                }
                if observers:
                    entry["observers"] = observers
                gateways[base] = entry
            return {"type": "frame", "gateways": gateways, **self._counts()}

    def history(self, now_s: float) -> dict[str, Any]:
        """Everything a browser that connects now draws: each window and the latest status."""
        with self.lock:
            gateways = {}
            lost = self.ledger.lost_by_gateway()
            for base, view in self.gateways.items():
                entry = view.header(now_s, lost.get(base, 0))
                if view.status is not None:
                    entry["status"] = msgspec.to_builtins(view.status)
                entry["observers"] = {
                    name: _observer_entry(track, track.windows(), track.emitted_seq)
                    for name, track in view.observers.items()
                }
                gateways[base] = entry
            return {"type": "history", "gateways": gateways, **self._counts()}

    def _counts(self) -> dict[str, int]:
        return {
            "taken": self.taken,
            "malformed": self.malformed,
            "foreign": self.foreign,
            "over_limits": self.over_limits,
        }

    def window_lengths(self) -> list[int]:
        """Every estimate's window length, for a test of the bound."""
        with self.lock:
            return [
                len(points)
                for view in self.gateways.values()
                for track in view.observers.values()
                for points in track.points.values()
            ]


def _observer_entry(track: ObserverTrack, points: dict[str, Any], seq: int) -> dict[str, Any]:
    """``seq``: the publication count of the sample the newest point is of."""
    latest = track.latest
    return {"seq": seq, "health": latest.health, "units": latest.units, "points": points}
