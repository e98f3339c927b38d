"""A brake acting on what the gateway publishes: the four-axle rig run ``--closed-loop``, the
gateway with ``axles-ekf``, and the brake controller, three processes on real SocketCAN.

The controller reads only the gateway's estimate frames and sends the torque commands the rig
obeys; the stop completes, and every frame each process sent is counted by the one that
received it and by candump. cantools reads the new frames (the body's accelerometer, the
vehicle speed, the commands) with our DBC.
"""

from __future__ import annotations

import re
import signal
import subprocess
import textwrap
from pathlib import Path

from bus_tools import IN_VM, START_S, Candump, exit_counters, status_frames, tool, wait_for

from railobs.canbus.database import load_database
from railobs_sim.scenario import resolve

ROOT = Path(__file__).resolve().parents[2]
DATABASE = load_database()
SPEED = 0.1 if IN_VM else 0.5
"""Simulated seconds per wall second (the emulated guest keeps a tenth of real time: there the
rig falls behind, and catches up, which changes none of what is asserted)."""
START_KMH = 20.0
"""The shipped wet-rail brake test, begun slower and braked after 1 s of coasting: its stop in
about 8 simulated seconds."""
COMMAND_FRAMES = ("CtrlTorqueCommand12", "CtrlTorqueCommand34")


def _ids(*names: str) -> set[int]:
    return {DATABASE.get_message_by_name(name).frame_id for name in names}


def _scenario(tmp_path: Path) -> Path:
    text = resolve("brake-test-wet-60").read_text(encoding="utf-8")
    speed = f"speed_mps = {START_KMH / 3.6!r}"
    text, replaced = re.subn(r"(?m)^speed_mps = .*$", speed, text, count=1)
    assert replaced == 1
    text, replaced = re.subn(r"(?m)^time_s = \[0.0, 2.0, 2.5\]$", "time_s = [0.0, 1.0, 1.5]", text)
    assert replaced == 1
    path = tmp_path / "brake-test-30.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _gateway_config(tmp_path: Path) -> Path:
    path = tmp_path / "gateway.toml"
    path.write_text(
        textwrap.dedent(
            f"""
            [bus]
            interface = "socketcan"
            channel = "vcan0"
            [loop]
            rate_hz = {100.0 if IN_VM else 500.0}
            time_scale = {SPEED}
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


def _sent(stderr: str) -> int:
    found = re.search(r"rig: sent (\d+) frames", stderr)
    assert found, stderr
    return int(found.group(1))


def test_the_brake_acts_on_the_gateways_estimates_and_the_stop_completes(tmp_path: Path) -> None:
    scenario = _scenario(tmp_path)
    bus = ["-i", "socketcan", "-c", "vcan0", "--speed", str(SPEED)]
    processes: list[subprocess.Popen[str]] = []

    def start(*command: str) -> subprocess.Popen[str]:
        process = subprocess.Popen(command, stderr=subprocess.PIPE, text=True)
        processes.append(process)
        return process

    with Candump(tmp_path / "bus.log") as candump:
        try:
            config = _gateway_config(tmp_path)
            gateway = start(tool("railobs-gateway"), "--config", str(config), "--log-json")
            gateway_up = wait_for(lambda: bool(status_frames(candump)))
            controller = start(tool("railobs-sim"), "controller", str(scenario), *bus)
            rig = start(tool("railobs-sim"), "rig", str(scenario), "--closed-loop", *bus)
            _, rig_stderr = rig.communicate(timeout=20.0 / SPEED + START_S)
            _, controller_stderr = controller.communicate(timeout=10.0 / SPEED + START_S)
            gateway.send_signal(signal.SIGTERM)
            _, gateway_stderr = gateway.communicate(timeout=START_S)
        finally:
            for process in processes:
                if process.poll() is None:
                    process.kill()
                    print(f"killed {process.args!r}: {process.communicate()[1]}")
        counters = exit_counters(gateway_stderr)
        sent_commands = int(re.search(r"sent (\d+) commands", controller_stderr).group(1))  # type: ignore[union-attr]
        candump.stop(expected_lines=_sent(rig_stderr) + counters["can_published"] + sent_commands)
        lines = candump.lines()
    assert gateway_up, "the gateway sent nothing"
    assert rig.returncode == 0, rig_stderr
    assert controller.returncode == 0, controller_stderr
    assert gateway.returncode == 0, gateway_stderr
    assert "(standstill)" in rig_stderr, rig_stderr  # the stop completed
    assert "(standstill)" in controller_stderr, controller_stderr

    # the controller acted on the estimates for most of the stop, on nothing else
    periods = int(re.search(r"over (\d+) periods", controller_stderr).group(1))  # type: ignore[union-attr]
    on_estimates = int(re.search(r"on the estimates (\d+)", controller_stderr).group(1))  # type: ignore[union-attr]
    assert on_estimates > periods // 2, controller_stderr
    received = re.search(
        r"received (\d+) frames, used (\d+), rejected (.*), of other nodes (\d+);",
        controller_stderr,
    )
    assert received, controller_stderr
    rejected = sum(int(n) for n in re.findall(r"(\d+)", received.group(3)))
    assert int(received.group(1)) == int(received.group(2)) + rejected + int(received.group(4))

    # every frame counted: the rig's by the gateway, the commands by candump and the rig
    assert counters["received"] == _sent(rig_stderr)
    assert counters["received"] == counters["used"] + counters["commands"] + counters[
        "ignored"
    ] + sum(counters["rejected"].values())
    command_lines = [line for line in lines if _frame_id(line) in _ids(*COMMAND_FRAMES)]
    assert len(command_lines) == sent_commands
    used = re.search(r"rig: commands used (\d+), rejected (\d+)", rig_stderr)
    assert used and int(used.group(2)) == 0 and 0 < int(used.group(1)) <= sent_commands

    # cantools reads the new frames with our DBC
    new = _ids("RigBodyAcceleration", "GwVehicleSpeed", *COMMAND_FRAMES)
    ours = [line for line in lines if _frame_id(line) in new]
    done = subprocess.run(
        [tool("cantools"), "decode", "--single-line", str(ROOT / "dbc" / "railobs.dbc")],
        input="\n".join(ours) + "\n", capture_output=True, text=True, timeout=600, check=True,
    )  # fmt: skip
    decoded = [line for line in done.stdout.splitlines() if " :: " in line]
    assert len(decoded) == len(ours)
    for frame in ("RigBodyAcceleration(", "GwVehicleSpeed(", "CtrlTorqueCommand12("):
        assert any(frame in line for line in decoded), frame
    assert "nan" not in done.stdout.lower()


def _frame_id(line: str) -> int:
    return int(line.split()[2].split("#")[0], 16)
