"""The rig emulator and the gateway as separate processes on python-can's ``udp_multicast``.

A cross-process bus without vcan: the two talk through the kernel's UDP stack in a
network namespace of their own (``udp_pair.py``), as they would on SocketCAN, and every
assertion here holds whatever else the host is doing: counts, order, decoding, and
staleness seen at some point, never a time.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from railobs.canbus.database import load_database
from railobs_sim.scenario import resolve

HERE = Path(__file__).resolve().parent
DATABASE = load_database()
STATUS = DATABASE.get_message_by_name("GwStatus")
SPEED = DATABASE.get_message_by_name("GwSpeed12")
SIMULATED_S = 3.0


def _namespace_prefix() -> list[str]:
    """``unshare`` into a new network namespace, or skip where the host allows none."""
    unshare = shutil.which("unshare")
    if unshare is None:
        pytest.skip("no unshare(1) here: cannot keep multicast on loopback")
    # Root keeps its capabilities (a receive buffer past net.core.rmem_max); anyone else
    # becomes root of a user namespace of their own, where the kernel allows that.
    prefix = [unshare, "--net"] if os.geteuid() == 0 else [unshare, "--net", "--map-root-user"]
    probe = subprocess.run([*prefix, "true"], capture_output=True, text=True, check=False)
    if probe.returncode != 0:
        pytest.skip(f"no network namespace for this user: {probe.stderr.strip()}")
    return prefix


@pytest.fixture(scope="module", params=["loop", "process"])
def pair(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> dict:  # type: ignore[type-arg]
    """The two processes' run, the gateway receiving in its loop or in a receiver process of
    its own (a third process, beside the loop's)."""
    prefix = _namespace_prefix()
    tmp = tmp_path_factory.mktemp(f"udp-{request.param}")
    document = tomllib.loads(resolve("paper1-case1").read_text(encoding="utf-8"))
    text = resolve("paper1-case1").read_text(encoding="utf-8")
    cut = re.sub(r"(?m)^duration_s = .*$", f"duration_s = {SIMULATED_S}", text, count=1)
    assert tomllib.loads(cut)["scenario"]["duration_s"] != document["scenario"]["duration_s"]
    scenario = tmp / "paper1-cut.toml"
    scenario.write_text(cut, encoding="utf-8")
    config = tmp / "gateway.toml"
    config.write_text(
        '[bus]\ninterface = "udp_multicast"\nchannel = "239.74.163.2"\n'
        f'[loop]\nrate_hz = 500.0\nreceiver = "{request.param}"\n[zenoh]\nenabled = false\n',
        encoding="utf-8",
    )
    out = tmp / "pair.json"
    subprocess.run(
        [*prefix, sys.executable, str(HERE / "udp_pair.py"), str(scenario), str(config), str(out)],
        check=True, timeout=900,
    )  # fmt: skip
    return json.loads(out.read_text(encoding="utf-8"))  # type: ignore[no-any-return]


def _counters(pair: dict) -> dict:  # type: ignore[type-arg]
    lines = [line for line in pair["gateway_stderr"].splitlines() if line.startswith("{")]
    return json.loads(lines[-1])["counters"]  # type: ignore[no-any-return]


def test_both_processes_stop_cleanly(pair: dict) -> None:  # type: ignore[type-arg]
    assert pair["gateway_up"], "the gateway never sent a frame"
    assert pair["rig_exit"] == 0, pair["rig_stderr"]
    assert pair["gateway_exit"] == 0, pair["gateway_stderr"]
    assert "send failures 0" in pair["rig_stderr"]


def test_every_frame_the_rig_sent_reached_the_gateway_and_is_counted(pair: dict) -> None:  # type: ignore[type-arg]
    counters = _counters(pair)
    sent = int(re.search(r"rig: sent (\d+) frames", pair["rig_stderr"]).group(1))  # type: ignore[union-attr]
    assert sent > 0
    assert counters["received"] == sent, (counters, sent)
    assert counters["rejected"] == {}, counters  # none lost in between (a gap is a counter jump)
    assert counters["received"] == counters["used"] + counters["commands"] + counters[
        "ignored"
    ] + sum(counters["rejected"].values())


def test_the_gateway_saw_the_rig_fresh_while_it_sent_and_stale_after(pair: dict) -> None:  # type: ignore[type-arg]
    started, ended = pair["marks"]["rig started"], pair["marks"]["rig ended"]
    statuses = [
        (t, DATABASE.decode_message(STATUS.frame_id, bytes.fromhex(data)))
        for t, frame_id, data in pair["heard"]
        if frame_id == STATUS.frame_id
    ]
    assert any(started < t < ended and s["InputStale"] == 0 for t, s in statuses)
    assert any(t > ended and s["InputStale"] != 0 for t, s in statuses)
    # Consecutive but for the status frames the gateway counted as too late to send (a
    # starved publisher thread drops a frame, its counter taken): one CI run under load had a gap.
    counters = [s["Counter"] for _, s in statuses]
    missing = sum((b - a - 1) % 16 for a, b in itertools.pairwise(counters))
    gateway = _counters(pair)
    assert missing <= gateway["can_late"] + gateway["can_dropped"], (missing, gateway)


def test_the_gateways_speed_frames_decode_finite_and_some_valid(pair: dict) -> None:  # type: ignore[type-arg]
    speeds = [
        DATABASE.decode_message(SPEED.frame_id, bytes.fromhex(data))
        for _, frame_id, data in pair["heard"]
        if frame_id == SPEED.frame_id
    ]
    assert speeds
    assert all(math.isfinite(s["EstWheel1Speed"]) for s in speeds)
    assert any(s["EstWheel1SpeedValid"] == 1 and s["EstWheel1Speed"] > 0.5 for s in speeds)
