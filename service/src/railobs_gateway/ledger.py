"""What a watcher received of each gateway, to tell loss from silence: ``monitor --ledger``.

Per gateway (its base key) and per run of it (a process: the Zenoh session id that stamps
its samples, so that a restarted gateway's sequence numbers starting again at 1 are a new
run, not a jump back): the samples received and, for each estimate key and the status, the
gaps in its sequence numbers (``seq``, 1 upwards a key: a gap is loss), each with the
receive times either side of it, and every silence of ``SILENCE_S`` or more (a gap of none
missing: late). Beside them the gateway's own count of what it put (``zenoh_published`` of
its latest status) and its liveliness token's comings and goings.

Memory is bounded however long it runs: at most ``MAX_RUNS`` runs a gateway,
``MAX_GAPS`` gaps a key and ``MAX_EVENTS`` liveliness events a gateway are kept, the
rest counted.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import zenoh

from railobs_gateway.keys import base_of, is_estimate, is_status
from railobs_gateway.payload import EstimatePayload, StatusPayload

SILENCE_S = 1.0
"""A wait between two samples of a key this long is kept, as a gap of none missing."""
MAX_RUNS = 64
MAX_GAPS = 1000
MAX_EVENTS = 1000


def source_of(sample: zenoh.Sample) -> str:
    """The session that put ``sample``: the id in its timestamp (a gateway stamps every one)."""
    stamp = sample.timestamp
    return "unstamped" if stamp is None else str(stamp.get_id())


@dataclass
class Gap:
    """``missing`` sequence numbers of one key (0: a silence), lost between the sample
    received at ``after_s`` and the next, received at ``resumed_s`` (monotonic seconds)."""

    missing: int
    after_s: float
    resumed_s: float


@dataclass
class KeyTrack:
    """One key of one run: received, the sequence numbers seen, the gaps."""

    received: int = 0
    first_seq: int = 0
    last_seq: int = 0
    last_s: float = 0.0
    out_of_order: int = 0
    gaps: list[Gap] = field(default_factory=list)
    gaps_not_kept: int = 0
    lost: int = 0

    def take(self, seq: int, received_s: float) -> None:
        self.received += 1
        if self.received == 1:
            self.first_seq = seq
        elif seq <= self.last_seq:
            self.out_of_order += 1
            return
        else:
            missing = seq - self.last_seq - 1
            self.lost += missing
            if missing or received_s - self.last_s >= SILENCE_S:
                if len(self.gaps) < MAX_GAPS:
                    self.gaps.append(Gap(missing, self.last_s, received_s))
                else:
                    self.gaps_not_kept += 1
        self.last_seq, self.last_s = seq, received_s


@dataclass
class Run:
    """One process of a gateway, as received."""

    first_s: float
    last_s: float = 0.0
    received: int = 0
    published: int | None = None
    """The gateway's count of its puts, from its latest status received."""
    dropped: int | None = None
    """Samples its publisher's queue dropped, from the same status."""
    keys: dict[str, KeyTrack] = field(default_factory=dict)


@dataclass
class GatewayLedger:
    runs: dict[str, Run] = field(default_factory=dict)
    runs_not_kept: int = 0
    liveliness: list[tuple[float, bool]] = field(default_factory=list)
    events_not_kept: int = 0


class Ledger:
    """Not thread-safe: the caller holds its lock (the monitor's)."""

    def __init__(self) -> None:
        self.gateways: dict[str, GatewayLedger] = {}

    def _gateway(self, base: str) -> GatewayLedger:
        return self.gateways.setdefault(base, GatewayLedger())

    def token(self, base: str, alive: bool, at_s: float) -> None:
        gateway = self._gateway(base)
        if len(gateway.liveliness) < MAX_EVENTS:
            gateway.liveliness.append((at_s, alive))
        else:
            gateway.events_not_kept += 1

    def take(
        self, key: str, payload: EstimatePayload | StatusPayload, source: str, received_s: float
    ) -> None:
        """A sample of ``key`` from the session ``source`` (the id in its timestamp)."""
        gateway = self._gateway(base_of(key))
        run = gateway.runs.get(source)
        if run is None:
            if len(gateway.runs) >= MAX_RUNS:
                gateway.runs_not_kept += 1
                return
            run = gateway.runs[source] = Run(first_s=received_s)
        run.received += 1
        run.last_s = received_s
        if isinstance(payload, StatusPayload):
            run.published = payload.counters.zenoh_published
            run.dropped = payload.counters.zenoh_dropped
        if payload.seq > 0 and (is_estimate(key) or is_status(key)):
            run.keys.setdefault(key, KeyTrack()).take(payload.seq, received_s)

    def lost_by_gateway(self) -> dict[str, int]:
        """Samples missing from the sequences received, per gateway, over its keys and runs."""
        return {
            base: sum(track.lost for run in gateway.runs.values() for track in run.keys.values())
            for base, gateway in self.gateways.items()
        }

    def summary(self) -> dict[str, Any]:
        """Everything kept, as JSON-ready values (``docs/fleet.md``)."""
        return {
            base: {
                "runs": {
                    source: {
                        "first_s": run.first_s,
                        "last_s": run.last_s,
                        "received": run.received,
                        "published": run.published,
                        "dropped": run.dropped,
                        "keys": {
                            key: {
                                "received": track.received,
                                "first_seq": track.first_seq,
                                "last_seq": track.last_seq,
                                "lost": track.lost,
                                "out_of_order": track.out_of_order,
                                "gaps": [[g.missing, g.after_s, g.resumed_s] for g in track.gaps],
                                "gaps_not_kept": track.gaps_not_kept,
                            }
                            for key, track in run.keys.items()
                        },
                    }
                    for source, run in gateway.runs.items()
                },
                "runs_not_kept": gateway.runs_not_kept,
                "liveliness": gateway.liveliness,
                "events_not_kept": gateway.events_not_kept,
            }
            for base, gateway in self.gateways.items()
        }
