"""The dashboard's fleet state and server: decimation to the plot's pixels, validity never
drawn where it was not, memory bounded by construction, slow browsers dropped, not waited on."""

import asyncio
import collections
import itertools
import json
import math

import pytest
from aiohttp.test_utils import TestClient, TestServer

from railobs_gateway.counters import Counters
from railobs_gateway.dashboard.fleet import (
    MAX_ESTIMATES,
    MAX_GATEWAYS,
    MAX_OBSERVERS,
    WINDOW_POINTS,
    Fleet,
)
from railobs_gateway.dashboard.server import BROWSER_QUEUE, Browser, Dashboard, next_slot
from railobs_gateway.payload import (
    SCHEMA_VERSION,
    EstimateSample,
    LoopStatus,
    StatusPayload,
    encode,
)

BASE = "railobs/rig/gear1"
KEY = f"{BASE}/est/ekf-mu"
INTERVAL_S = 0.05


def _estimate(t_s: float, seq: int, valid: bool = True, names: tuple[str, ...] = ("v", "mu")):
    sample = EstimateSample(
        t_s=t_s, seq=seq, observer="ekf-mu", health=0, names=names,
        values=[1.0 + t_s] * len(names), valid=[valid] * len(names),
        std=[0.1] * len(names), units=dict.fromkeys(names, "1"),
    )  # fmt: skip
    return encode(sample.payload())


def _status() -> bytes:
    return encode(
        StatusPayload(
            version=SCHEMA_VERSION, t_s=1.0, seq=1, primary="ekf-mu", observers=["ekf-mu"],
            health={},
            stale_inputs=["RigRoller"], foreign_sender=False, kernel_drops=False,
            input_conflicts=[], implausible_inputs=[],
            loop=LoopStatus(rate_hz=1000.0, overruns=0, last_lateness_us=0.0),
            counters=Counters().payload(),
        )
    )  # fmt: skip


def _live_fleet() -> Fleet:
    fleet = Fleet()
    fleet.token(BASE, True)
    return fleet


def test_a_flush_gives_one_point_per_estimate_of_the_latest_sample() -> None:
    fleet = _live_fleet()
    for k in range(50):  # 50 samples within one interval
        fleet.take(KEY, _estimate(k * 0.001, k + 1), received_s=0.0)
    frame = fleet.flush(now_s=1.0)
    observer = frame["gateways"][BASE]["observers"]["ekf-mu"]
    assert observer["seq"] == 50
    assert observer["points"]["v"] == (0.049, pytest.approx(1.049), 0.1, True, True)
    assert "observers" not in fleet.flush(now_s=2.0)["gateways"][BASE]  # nothing new: no point
    assert fleet.taken == 50


def test_each_gateways_header_counts_its_lost_samples_and_a_restart_is_not_loss() -> None:
    fleet = _live_fleet()
    for seq in (1, 2, 5):  # 3 and 4 lost
        fleet.take(KEY, _estimate(seq * 0.02, seq), received_s=seq * 0.02, source="first")
    fleet.take(KEY, _estimate(0.0, 1), received_s=1.0, source="restarted")  # from 1 again
    assert fleet.flush(now_s=2.0)["gateways"][BASE]["lost"] == 2
    assert fleet.history(now_s=2.0)["gateways"][BASE]["lost"] == 2


def test_an_estimate_not_valid_for_one_sample_of_an_interval_is_not_drawn_there() -> None:
    fleet = _live_fleet()
    fleet.take(KEY, _estimate(0.0, 1), received_s=0.0)
    fleet.take(KEY, _estimate(0.001, 2, valid=False), received_s=0.0)
    fleet.take(KEY, _estimate(0.002, 3), received_s=0.0)
    _, _, _, valid, steady = fleet.flush(now_s=1.0)["gateways"][BASE]["observers"]["ekf-mu"][
        "points"
    ]["v"]
    assert valid and not steady  # the latest is valid; the stretch was not, all of it
    fleet.take(KEY, _estimate(0.003, 4), received_s=1.0)
    point = fleet.flush(now_s=2.0)["gateways"][BASE]["observers"]["ekf-mu"]["points"]["v"]
    assert point[3] and point[4]


def test_a_late_loop_skips_the_slots_it_missed_and_never_sends_two_in_one() -> None:
    slots, slot = [], 0
    elapsed_s = 0.0
    for late_s in [0.0] * 50 + [0.37] + [0.0] * 50 + [2.0] + [0.001] * 30:
        slot = next_slot(slot, elapsed_s, INTERVAL_S)
        elapsed_s = max(elapsed_s, slot * INTERVAL_S) + late_s  # the flush ran this late
        slots.append(slot)
    assert all(b > a for a, b in itertools.pairwise(slots))  # one flush a slot, at most
    assert slots[50] - slots[49] == 1 and slots[51] - slots[50] == 7  # 0.37 s late: 7 missed
    per_second = collections.Counter(math.floor(s * INTERVAL_S + 1e-9) for s in slots)
    assert max(per_second.values()) == round(1 / INTERVAL_S)


def test_memory_is_bounded_by_construction_however_much_arrives() -> None:
    fleet = Fleet()
    many = tuple(f"e{k}" for k in range(MAX_ESTIMATES + 1))
    for g in range(MAX_GATEWAYS + 5):
        for o in range(MAX_OBSERVERS + 2):
            fleet.take(f"railobs/v{g}/u/est/o{o}", _estimate(0.0, 1), received_s=0.0)
    fleet.take("railobs/v0/u/est/o0", _estimate(1.0, 2, names=many), received_s=0.0)
    for k in range(3 * WINDOW_POINTS):
        fleet.take("railobs/v0/u/est/o0", _estimate(2.0 + k, k + 3), received_s=0.0)
        fleet.flush(now_s=float(k))
    assert len(fleet.gateways) == MAX_GATEWAYS
    assert all(len(view.observers) == MAX_OBSERVERS for view in fleet.gateways.values())
    lengths = fleet.window_lengths()
    assert max(lengths) == WINDOW_POINTS  # the window filled, and no further
    expected_over = 5 * (MAX_OBSERVERS + 2) + MAX_GATEWAYS * 2 + 1
    assert fleet.over_limits == expected_over


def test_live_gone_and_foreign_gateways_and_malformed_samples() -> None:
    fleet = _live_fleet()
    fleet.take(f"{BASE}/status", _status(), received_s=0.0)
    fleet.take("railobs/ghost/x/est/ekf-mu", _estimate(0.0, 1), received_s=0.0)
    fleet.take(KEY, b'{"values": 3}', received_s=0.0)
    fleet.take(KEY, b"\xff", received_s=0.0)
    states = {base: entry["state"] for base, entry in fleet.flush(1.0)["gateways"].items()}
    assert states == {BASE: "live", "railobs/ghost/x": "foreign"}
    assert (fleet.malformed, fleet.foreign, fleet.taken) == (2, 1, 2)
    fleet.token(BASE, False)
    assert fleet.flush(2.0)["gateways"][BASE]["state"] == "gone"
    assert fleet.history(2.0)["gateways"][BASE]["status"]["stale_inputs"] == ["RigRoller"]


def test_a_restarted_gateway_starts_a_new_window() -> None:
    fleet = _live_fleet()
    for k in range(5):
        fleet.take(KEY, _estimate(10.0 + k, k + 1), received_s=0.0)
        fleet.flush(now_s=float(k))
    fleet.take(KEY, _estimate(0.0, 1), received_s=0.0)  # plant time back to 0: a new run
    fleet.flush(now_s=10.0)
    assert fleet.window_lengths() == [1, 1]


def test_a_browser_that_does_not_read_loses_frames_counted_and_holds_up_nothing() -> None:
    dashboard = Dashboard(window_s=30.0)
    stalled, reading = Browser(), Browser()
    dashboard.browsers |= {stalled, reading}
    for k in range(BROWSER_QUEUE + 7):
        dashboard.fleet.take(KEY, _estimate(k, k + 1), received_s=0.0)
        dashboard.broadcast(k)
        reading.queue.get_nowait()
    assert (stalled.dropped, reading.dropped, dashboard.browser_drops) == (7, 0, 7)


def test_the_page_its_files_and_the_websocket_are_served() -> None:
    async def exchange() -> tuple[list[dict], str, int]:
        dashboard = Dashboard(window_s=30.0)
        dashboard.fleet.token(BASE, True)
        dashboard.fleet.take(KEY, _estimate(1.0, 1), received_s=0.0)
        async with TestClient(TestServer(dashboard.app())) as client:
            page = await (await client.get("/")).text()
            script = await client.get("/static/uPlot.iife.min.js")
            socket = await client.ws_connect("/ws")
            messages = [json.loads(await socket.receive_bytes()) for _ in range(2)]
            dashboard.broadcast(1)
            messages.append(json.loads(await socket.receive_bytes()))
            await socket.close()
        return messages, page, script.status

    messages, page, script_status = asyncio.run(exchange())
    assert "static/dashboard.js" in page and script_status == 200
    hello, history, frame = messages
    assert hello["type"] == "hello" and hello["points_per_s"] == pytest.approx(20.0)
    assert history["gateways"][BASE]["observers"]["ekf-mu"]["points"]["v"] == []
    assert frame["gateways"][BASE]["observers"]["ekf-mu"]["points"]["v"][1] == pytest.approx(2.0)
