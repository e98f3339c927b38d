"""The dashboard in a real headless Chromium, watching a fleet through a Zenoh router
(``dashboard_fleet.py`` runs it; this judges what the page showed).

Needs Debian's ``/usr/bin/chromium``, which ``scripts/browser.sh`` installs (``make test``
runs it). The screenshot is kept in ``runs/test-artefacts/`` (the README's figure).
"""

from __future__ import annotations

import json
import math
import shutil
import statistics
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from integration.test_udp_multicast import _namespace_prefix

HERE = Path(__file__).resolve().parent
ARTEFACTS = HERE.parents[1] / "runs" / "test-artefacts"
DELIVERY_S = 0.1
"""The median time, beyond one decimation interval, from the router's subscriber to the DOM:
the WebSocket and a page render on loopback."""
STALL_S = 1.0
"""The most any one update may add to that, with two gateways, a rig, a router and the
browser sharing two cores."""


@pytest.fixture(scope="module")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    if shutil.which("chromium") is None:
        pytest.fail("no chromium: `make test` installs it (scripts/browser.sh)")
    prefix = _namespace_prefix()
    tmp = tmp_path_factory.mktemp("dashboard")
    ARTEFACTS.mkdir(parents=True, exist_ok=True)
    out, screenshot = tmp / "fleet.json", ARTEFACTS / "dashboard-paper1.png"
    subprocess.run(
        [*prefix, sys.executable, str(HERE / "dashboard_fleet.py"), str(out), str(screenshot)],
        check=True, timeout=900,
    )  # fmt: skip
    report: dict[str, Any] = json.loads(out.read_text(encoding="utf-8"))
    report["screenshot"] = screenshot
    return report


def test_every_process_ends_as_it_should_and_the_page_raises_nothing(fleet: dict) -> None:  # type: ignore[type-arg]
    for process in ("dashboard", "dashboard restarted", "gear1", "gear2"):
        assert fleet[f"{process}_exit"] == 0, fleet[f"{process}_stderr"]
    assert fleet["gear1 killed_exit"] == -9  # killed by the test
    assert fleet["page_errors"] == []
    assert fleet["rig_running_at_screenshot"]
    assert fleet["screenshot"].stat().st_size > 20_000


def test_both_gateways_through_the_router_are_live_and_the_foreign_peer_is_marked(
    fleet: dict,  # type: ignore[type-arg]
) -> None:
    assert fleet["both_live"]
    assert fleet["ghost_state"], "the peer with no liveliness token was not marked foreign"


def test_the_values_in_the_dom_are_what_a_zenoh_subscriber_received_one_interval_before(
    fleet: dict,  # type: ignore[type-arg]
) -> None:
    heard, interval_s = fleet["heard"], fleet["page"]["hello"]["interval_s"]
    updates = fleet["updates"]
    assert len(updates) > 100, "the page hardly updated"
    lags_s, valid_shown = [], 0
    for estimate, seq, text, valid, shown_ms in updates:
        received_ms, values = heard[str(seq)]
        value = values[estimate]
        if valid:
            assert value is not None and math.isclose(float(text), value, rel_tol=1e-5), (
                estimate, seq, text, value,
            )  # fmt: skip
            valid_shown += 1
        else:
            assert value is None and text == "not valid", (estimate, seq, text, value)
        lags_s.append((shown_ms - received_ms) / 1000)
    assert valid_shown > 100
    assert statistics.median(lags_s) <= interval_s + DELIVERY_S, statistics.median(lags_s)
    assert max(lags_s) <= interval_s + STALL_S, max(lags_s)


def test_the_websocket_never_sent_more_points_a_second_than_it_states(fleet: dict) -> None:  # type: ignore[type-arg]
    page = fleet["page"]
    assert page["frames"] > 100
    assert 0 < page["maxPointsPerSecond"] <= page["hello"]["points_per_s"]


def test_a_killed_rig_shows_as_stale_inputs_and_a_killed_gateway_as_gone(fleet: dict) -> None:  # type: ignore[type-arg]
    assert fleet["fresh_while_rig_ran"]
    assert fleet["stale_after_rig_killed"]
    assert "RigWheelSpeed12" in fleet["stale_inputs"].split(",")
    assert fleet["gone_after_gateway_killed"]
    assert fleet["other_still_live"]
    assert "RigRoller" in fleet["stale_without_rig"].split(",")  # the gateway with no rig


def test_a_gateway_that_comes_back_and_a_restarted_server_reconnect_by_themselves(
    fleet: dict,  # type: ignore[type-arg]
) -> None:
    assert fleet["live_after_gateway_restarted"]
    assert fleet["page_saw_server_go"]
    assert fleet["page_reconnected"]


def test_each_panel_counts_its_lost_samples_and_a_restart_is_none(fleet: dict) -> None:  # type: ignore[type-arg]
    """The restarted gateway numbers its samples from 1 again: a new run, not a gap."""
    shown = fleet["lost_shown_after_restart"]
    assert set(shown) == {"railobs/rig/gear1", "railobs/rig/gear2"}
    assert set(shown.values()) == {"0"}, shown
