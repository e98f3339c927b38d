"""The fleet soak's short form (``make fleet-soak`` is the long one): four gateways, each with
its rig in a network namespace of its own, two linked Zenoh routers, the monitor's ledger,
and each router killed, a gateway partitioned and a gateway killed, one after the other.

What it asserts holds on any host: counts and sequence numbers, and that each gateway was
seen again after each fault (within ``SEEN_AGAIN_S``, a guard against a hang), never how fast.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

SOAK = Path(__file__).resolve().parents[2] / "bench" / "fleet_soak.py"


@pytest.fixture(scope="module")
def report() -> dict:  # type: ignore[type-arg]
    unshare = shutil.which("unshare")
    if unshare is None or shutil.which("ip") is None:
        pytest.skip("no unshare(1) or ip(8) here")
    prefix = [unshare, "--net", "--mount"] + ([] if os.geteuid() == 0 else ["--map-root-user"])
    probe = subprocess.run([*prefix, "true"], capture_output=True, text=True, check=False)
    if probe.returncode != 0:
        pytest.skip(f"no network namespace for this user: {probe.stderr.strip()}")
    done = subprocess.run(
        [sys.executable, str(SOAK), "--outage-s", "5", "--settle-s", "10"],
        capture_output=True, text=True, timeout=900, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-4000:]
    return json.loads(done.stdout.splitlines()[-1])  # type: ignore[no-any-return]


def test_four_gateways_put_and_the_monitor_received_and_every_process_ended_cleanly(
    report: dict,  # type: ignore[type-arg]
) -> None:
    assert report["gateways"] == 4 and len(report["per_gateway"]) == 4
    for base, gateway in report["per_gateway"].items():
        assert gateway["put"] > 0 and gateway["received"] > 0, base
    assert set(report["exits"]["gateways"].values()) == {0} and report["exits"]["monitor"] == 0
    assert report["monitor_memory_kib"]["start"] > 0 and report["monitor_memory_kib"]["end"] > 0


def test_nothing_is_lost_outside_the_faults_and_put_and_received_add_up(report: dict) -> None:  # type: ignore[type-arg]
    assert len(report["per_gateway"]) == 4  # not a pass over no gateway at all
    assert report["lost_outside_faults"] == 0, report["per_gateway"]
    assert all(g["unaccounted"] == 0 for g in report["per_gateway"].values())


def test_during_a_routers_outage_the_gateways_on_the_other_lose_nothing(report: dict) -> None:  # type: ignore[type-arg]
    first = report["faults"][0]
    assert first["fault"] == "router-a"  # the gateways are where their configs put them
    others = [b for b, g in report["per_gateway"].items() if g["router_first"] == "b"]
    assert len(others) == 2
    assert all(first["lost"].get(base, 0) == 0 for base in others), first


def test_with_the_fleets_history_a_router_kill_or_a_partition_loses_nothing(report: dict) -> None:  # type: ignore[type-arg]
    """docs/fleet/gateway.toml keeps 15 s of history; the monitor asks for what it missed."""
    survived = [f for f in report["faults"] if f["fault"] != "gateway"]
    assert len(survived) == 3
    assert all(sum(f["lost"].values()) == 0 for f in survived), survived


def test_after_every_fault_every_gateway_is_seen_again(report: dict) -> None:  # type: ignore[type-arg]
    faults = {f["fault"]: f for f in report["faults"]}
    assert set(faults) == {"router-a", "router-b", "partition", "gateway"}
    assert all(f["recovery_s"] is not None and f["end_s"] > f["start_s"] for f in faults.values())
    killed = faults["gateway"]["gateway"]
    assert report["per_gateway"][killed]["runs"] == 2  # the restart seen as a run of its own
    assert killed in faults["gateway"]["heard_again_s"]
