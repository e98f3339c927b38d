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
from pathlib import Path
from typing import Any

from test_udp_multicast import _namespace_prefix

from railobs_sim.observer_settings import observer_settings
from railobs_sim.scenario import load_scenario, resolve

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
SPEED = 0.5
"""Plant seconds per wall second: three processes on two cores, each with room to spare."""
START_KMH = 20.0


def brake_stop(tmp_path: Path, coarse: bool = False) -> Path:
    """The shipped wet-rail brake test from 20 km/h, braked after 1 s, the wet rail within
    the stop: about 4 simulated seconds, ended at 15 s if it has not stopped by then.
    ``coarse``: the plant integrated at the default tolerances, not the test's ten times
    tighter ones (the rig's CPU a plant second: a third)."""
    text = resolve("brake-test-wet-60").read_text(encoding="utf-8")
    if coarse:
        text, removed = re.subn(r"(?m)^speed_tolerance.*\n", "", text)
        assert removed == 2
    for pattern, replacement in (
        (r"(?m)^duration_s = .*$", "duration_s = 15.0"),
        (r"(?m)^speed_mps = .*$", f"speed_mps = {START_KMH / 3.6!r}"),
        (r"(?m)^time_s = \[0.0, 2.0, 2.5\]$", "time_s = [0.0, 1.0, 1.5]"),
        (r"(?m)^distance_m = .*$", "distance_m = [0.0, 6.0, 8.0]"),
    ):
        text, replaced = re.subn(pattern, replacement, text, count=1)
        assert replaced == 1, pattern
    path = tmp_path / "brake-test-20.toml"
    path.write_text(text, encoding="utf-8")
    return path


def gateway_config(tmp_path: Path, scenario: Path, bus: str, loop: str) -> Path:
    """The gateway as the rig's sensors ask: its speeds half the encoders' window late (the
    rig says so as it starts; at the default 2 ms instead of this test's 5 ms the controller
    ran on the estimates for 181 of 340 periods, against 304 of 332). ``bus`` and ``loop``:
    the ``[bus]`` and ``[loop]`` keys of the bus and pace the trio runs on."""
    lag_s = observer_settings(load_scenario(str(scenario))).measurement_lag_s
    path = tmp_path / "gateway.toml"
    path.write_text(
        f"[bus]\n{bus}[loop]\n{loop}measurement_lag_s = {lag_s}\n"
        '[plant]\nname = "four-axle"\n[[observers]]\nname = "axles-ekf"\n'
        f"initial_speed_mps = {START_KMH / 3.6}\n[zenoh]\nenabled = false\n",
        encoding="utf-8",
    )
    return path


def run_trio(
    tmp_path: Path,
    prefix: list[str],
    bus: str,
    loop: str,
    speed: float,
    *bus_arguments: str,
    coarse: bool = False,
) -> dict[str, Any]:
    """The stop (:func:`brake_stop`), the three processes at ``speed``
    (``closed_loop_trio.py``): what each said."""
    out = tmp_path / "trio.json"
    scenario = brake_stop(tmp_path, coarse)
    config = gateway_config(tmp_path, scenario, bus, loop)
    subprocess.run(
        [*prefix, sys.executable, str(HERE / "closed_loop_trio.py"), str(scenario), str(config),
         str(speed), str(out), *bus_arguments],
        check=True, timeout=3600,
    )  # fmt: skip
    said: dict[str, Any] = json.loads(out.read_text(encoding="utf-8"))
    return said


def number(pattern: str, text: str) -> int:
    found = re.search(pattern, text)
    assert found, (pattern, text)
    return int(found.group(1))


def test_the_brake_acts_on_the_gateways_estimates_and_the_stop_completes(tmp_path: Path) -> None:
    bus = 'interface = "udp_multicast"\nchannel = "239.74.163.2"\n'
    said = run_trio(
        tmp_path, _namespace_prefix(), bus, f"rate_hz = 500.0\ntime_scale = {SPEED}\n", SPEED
    )
    judge_trio(said)
    on_estimates = number(r"on the estimates (\d+)", said["controller"][1])
    assert on_estimates > 0, said["controller"]  # idle host: 0.92 of the periods, beside a
    # loaded integration tier 0.23 (the rig's frames then come late and in bursts)
    assert_cantools_reads_what_the_rig_sent_and_took(tmp_path / "rig.log")


def judge_trio(said: dict[str, Any]) -> None:
    """The stop completed, the controller acted only on the gateway's estimate frames (or on
    its fallback, or held), and every frame each process sent was counted by its receiver."""
    assert said["gateway_up"], said["gateway"]
    (rig_exit, rig), (controller_exit, controller), (gateway_exit, gateway) = (
        said["rig"], said["controller"], said["gateway"],
    )  # fmt: skip
    assert (rig_exit, controller_exit, gateway_exit) == (0, 0, 0), (rig, controller, gateway)
    assert "(standstill)" in rig, rig  # the stop completed
    assert "(signal)" in controller, controller

    # the controller acted on the estimates, on the fastest estimated axle while they were
    # not valid, or held, and on nothing else
    periods = number(r"over (\d+) periods", controller)
    on_estimates = number(r"on the estimates (\d+)", controller)
    fallback = number(r"on the fastest axle (\d+)", controller)
    assert periods > 0
    assert on_estimates + fallback + number(r"held (\d+)", controller) == periods
    received = re.search(
        r"received (\d+) frames, used (\d+), rejected (.*), of other nodes (\d+);", controller
    )
    assert received, controller
    rejected = sum(int(n) for n in re.findall(r"(\d+)", received.group(3)))
    assert int(received.group(2)) > 0
    assert int(received.group(1)) == int(received.group(2)) + rejected + int(received.group(4))

    # every frame counted: the rig's by the gateway, the controller's commands by the rig
    counters = exit_counters(gateway)
    assert counters["received"] == number(r"rig: sent (\d+) frames", rig)
    assert counters["received"] == counters["used"] + counters["commands"] + counters[
        "ignored"
    ] + sum(counters["rejected"].values())
    used = number(r"rig: commands used (\d+)", rig)
    assert number(r"rig: commands used \d+, rejected (\d+)", rig) == 0
    assert 0 < used <= number(r"sent (\d+) commands", controller)


def exit_counters(gateway_stderr: str) -> dict[str, Any]:
    """The counters of the gateway's exit summary (its last structured log line)."""
    reports = [json.loads(line) for line in gateway_stderr.splitlines() if line.startswith("{")]
    assert reports, gateway_stderr
    counters: dict[str, Any] = reports[-1]["counters"]
    return counters


def assert_cantools_reads_what_the_rig_sent_and_took(record: Path) -> None:
    """cantools, with our DBC, reads the body's accelerometer and the commands the rig took."""
    lines = [
        line for line in record.read_text().splitlines()
        if line.split()[2].split("#")[0] in ("106", "310", "311")
    ]  # fmt: skip
    decoded = cantools_decode(lines)
    for frame in ("RigBodyAcceleration(", "CtrlTorqueCommand12(", "CtrlTorqueCommand34("):
        assert any(frame in line for line in decoded), frame


def cantools_decode(lines: list[str]) -> list[str]:
    """``cantools decode`` of candump ``-L`` lines with railobs.dbc: a line each, no NaN."""
    assert lines
    done = subprocess.run(
        [sys.executable, "-m", "cantools", "decode", "--single-line",
         str(ROOT / "dbc" / "railobs.dbc")],
        input="\n".join(lines) + "\n", capture_output=True, text=True, timeout=600, check=True,
    )  # fmt: skip
    decoded = [line for line in done.stdout.splitlines() if " :: " in line]
    assert len(decoded) == len(lines)
    assert "nan" not in done.stdout.lower()
    return decoded
