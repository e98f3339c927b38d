"""The gateway's Zenoh publishers: plain by default, advanced (a cache of ``history_s`` of
samples, sequence numbers, a heartbeat) when a history is asked for."""

from __future__ import annotations

import json

import zenoh
import zenoh.ext
from waiting import until

from railobs_gateway.zenoh_settings import ZenohSettings


def _session() -> zenoh.Session:
    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("listen/endpoints", "[]")
    config.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(config)


def test_without_a_history_the_publishers_are_plain_with_the_settings_priority() -> None:
    with _session() as session:
        settings = ZenohSettings(priority="real_time")
        estimate = settings.declare_publisher(session, "railobs/rig/gear1/est/ekf-mu")
        status = settings.declare_publisher(session, "railobs/rig/gear1/status")
        assert isinstance(estimate, zenoh.Publisher) and isinstance(status, zenoh.Publisher)
        assert estimate.priority == zenoh.Priority.REAL_TIME
        assert status.priority == zenoh.Priority.DATA  # the status is not the estimates
        assert estimate.congestion_control == zenoh.CongestionControl.BLOCK


def test_with_a_history_a_missed_sample_comes_back_to_a_recovering_watcher() -> None:
    """The publisher keeps its samples; a late subscriber asking for history gets them."""
    key = "railobs/rig/gear1/est/ekf-mu"
    with _session() as session:
        publisher = ZenohSettings(history_s=1.0).declare_publisher(session, key)
        assert isinstance(publisher, zenoh.ext.AdvancedPublisher)
        for seq in (1, 2, 3):
            publisher.put(json.dumps({"seq": seq}))
        history = zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=10)
        taken: list[int] = []
        zenoh.ext.declare_advanced_subscriber(
            session, key, lambda s: taken.append(json.loads(s.payload.to_bytes())["seq"]),
            history=history,
        )  # fmt: skip
        assert until(lambda: len(taken) == 3, 30.0), taken
        assert taken == [1, 2, 3]
