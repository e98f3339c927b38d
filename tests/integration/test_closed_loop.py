"""A brake acting on what the gateway publishes: the four-axle rig run ``--closed-loop``, the
gateway with ``axles-ekf`` and the brake controller as three processes on ``udp_multicast``
in a loopback-only network namespace (``closed_loop_trio.py``).

The controller reads only the gateway's estimate frames and sends the commands the rig obeys.
The stop completes, every frame each process sent is counted by the one that received it, and
``cantools decode`` reads what the rig sent and took (the body's accelerometer, the commands).
How much of the stop the estimates were valid for is the accuracy tier's and the brake test's
to say: here the three processes share two cores with the test.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import textwrap
from pathlib import Path

from test_udp_multicast import _namespace_prefix

from railobs_sim.observer_settings import observer_settings
from railobs_sim.scenario import load_scenario, resolve

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
SPEED = 0.5
"""Plant seconds per wall second: three processes on two cores, each with room to spare."""
START_KMH = 20.0


def _scenario(tmp_path: Path) -> Path:
    """The shipped wet-rail brake test from 20 km/h, braked after 1 s, the wet rail within
    the stop: about 4 simulated seconds."""
    text = resolve("brake-test-wet-60").read_text(encoding="utf-8")
    for pattern, replacement in (
        (r"(?m)^speed_mps = .*$", f"speed_mps = {START_KMH / 3.6!r}"),
        (r"(?m)^time_s = \[0.0, 2.0, 2.5\]$", "time_s = [0.0, 1.0, 1.5]"),
        (r"(?m)^distance_m = .*$", "distance_m = [0.0, 6.0, 8.0]"),
    ):
        text, replaced = re.subn(pattern, replacement, text, count=1)
        assert replaced == 1, pattern
    path = tmp_path / "brake-test-20.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _config(tmp_path: Path, scenario: Path) -> Path:
    """The gateway as the rig's sensors ask: its speeds half the encoders' window late (the
    rig says so as it starts; at the default 2 ms instead of this test's 5 ms the controller
    ran on the estimates for 181 of 340 periods, against 304 of 332)."""
    lag_s = observer_settings(load_scenario(str(scenario))).measurement_lag_s
    path = tmp_path / "gateway.toml"
    path.write_text(
        textwrap.dedent(
            f"""
            [bus]
            interface = "udp_multicast"
            channel = "239.74.163.2"
            [loop]
            rate_hz = 500.0
            time_scale = {SPEED}
            measurement_lag_s = {lag_s}
            [plant]
            name = "four-axle"
            [[observers]]
            name = "axles-ekf"
            initial_speed_mps = {START_KMH / 3.6}
            [zenoh]
            enabled = false
            """
        ),
        encoding="utf-8",
    )
    return path


def _number(pattern: str, text: str) -> int:
    found = re.search(pattern, text)
    assert found, (pattern, text)
    return int(found.group(1))


def test_the_brake_acts_on_the_gateways_estimates_and_the_stop_completes(tmp_path: Path) -> None:
    prefix = _namespace_prefix()
    out = tmp_path / "trio.json"
    scenario = _scenario(tmp_path)
    subprocess.run(
        [*prefix, sys.executable, str(HERE / "closed_loop_trio.py"), str(scenario),
         str(_config(tmp_path, scenario)), str(SPEED), str(out)],
        check=True, timeout=900,
    )  # fmt: skip
    said = json.loads(out.read_text(encoding="utf-8"))
    (rig_exit, rig), (controller_exit, controller), (gateway_exit, gateway) = (
        said["rig"], said["controller"], said["gateway"],
    )  # fmt: skip
    assert said["gateway_up"], gateway
    assert (rig_exit, controller_exit, gateway_exit) == (0, 0, 0), (rig, controller, gateway)
    assert "(standstill)" in rig, rig  # the stop completed
    assert "(signal)" in controller, controller

    # the controller acted on the estimates (and on the fastest estimated axle while they were
    # not valid, or held), and on nothing else
    periods = _number(r"over (\d+) periods", controller)
    on_estimates = _number(r"on the estimates (\d+)", controller)
    fallback = _number(r"on the fastest axle (\d+)", controller)
    assert on_estimates > 0, controller  # idle host: 0.92 of the periods, beside a loaded
    # integration tier 0.23 (the rig's frames then come late and in bursts)
    assert on_estimates + fallback + _number(r"held (\d+)", controller) == periods
    received = re.search(
        r"received (\d+) frames, used (\d+), rejected (.*), of other nodes (\d+);", controller
    )
    assert received, controller
    rejected = sum(int(n) for n in re.findall(r"(\d+)", received.group(3)))
    assert int(received.group(1)) == int(received.group(2)) + rejected + int(received.group(4))

    # every frame counted: the rig's by the gateway, the controller's commands by the rig
    counters = [json.loads(line) for line in gateway.splitlines() if line.startswith("{")][-1][
        "counters"
    ]
    assert counters["received"] == _number(r"rig: sent (\d+) frames", rig)
    assert counters["received"] == counters["used"] + counters["commands"] + counters[
        "ignored"
    ] + sum(counters["rejected"].values())
    used = _number(r"rig: commands used (\d+)", rig)
    assert _number(r"rig: commands used \d+, rejected (\d+)", rig) == 0
    assert 0 < used <= _number(r"sent (\d+) commands", controller)

    # cantools reads what the rig sent and took with our DBC
    lines = [
        line for line in (tmp_path / "rig.log").read_text().splitlines()
        if line.split()[2].split("#")[0] in ("106", "310", "311")
    ]  # fmt: skip
    assert lines
    done = subprocess.run(
        [sys.executable, "-m", "cantools", "decode", "--single-line",
         str(ROOT / "dbc" / "railobs.dbc")],
        input="\n".join(lines) + "\n", capture_output=True, text=True, timeout=600, check=True,
    )  # fmt: skip
    decoded = [line for line in done.stdout.splitlines() if " :: " in line]
    assert len(decoded) == len(lines)
    for frame in ("RigBodyAcceleration(", "CtrlTorqueCommand12(", "CtrlTorqueCommand34("):
        assert any(frame in line for line in decoded), frame
    assert "nan" not in done.stdout.lower()
