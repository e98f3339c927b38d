"""Paper 1's rig and the gateway on the example vehicle bus (``dbc/examples``: 29-bit ids, AUTOSAR
E2E Profile 2, the roller speed on a page of a multiplexed frame, the torques in a CAN FD frame)
as separate processes on a vcan with CAN FD's MTU; candump records the bus and ``cantools
decode`` reads the record with the vehicle DBC."""

from __future__ import annotations

import re
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from bus_tools import (
    IN_VM,
    PLUMBING_OBSERVER,
    START_S,
    Candump,
    exit_counters,
    fresh_since,
    parse_candump,
    status_frames,
    tool,
    wait_for,
)

from railobs.canbus.mapping import load_mapping
from railobs_sim.scenario import resolve

ROOT = Path(__file__).resolve().parents[2]
VEHICLE = ROOT / "dbc" / "examples" / "vehicle.mapping.toml"
MAPPING = load_mapping(VEHICLE)
DATABASE = MAPPING.database
CHANNEL = "vcanfd0"
FD_MTU = 72
"""A vcan carries CAN FD frames once its MTU is CANFD_MTU (the VM's vcan0 keeps classic's 16)."""
SPEED = 0.05 if IN_VM else 1.0
"""Plant seconds per wall second: in the emulated guest half the other bus tests' pace, as the
killed-rig test's (the gateway decodes ~250 frames a wall second beside its loop there)."""
SIMULATED_S = 4.0
ROLLER = DATABASE.get_message_by_name("VehRoller")
TORQUES = DATABASE.get_message_by_name("VehTorques")
ESTIMATE = DATABASE.get_message_by_name("GwSpeed12")


@pytest.fixture(scope="module")
def fd_channel() -> Iterator[str]:
    """A vcan with CAN FD's MTU beside vcan0, removed afterwards."""
    commands = [
        ["ip", "link", "add", "dev", CHANNEL, "type", "vcan"],
        ["ip", "link", "set", CHANNEL, "mtu", str(FD_MTU)],
        ["ip", "link", "set", "up", CHANNEL],
    ]
    for command in commands:
        done = subprocess.run(command, capture_output=True, text=True, check=False)
        if done.returncode != 0:
            if IN_VM:
                pytest.fail(f"{' '.join(command)}: {done.stderr}")
            pytest.skip(f"cannot make a CAN FD vcan here: {done.stderr.strip()}")
    yield CHANNEL
    subprocess.run(["ip", "link", "del", CHANNEL], check=False)


def _config(tmp_path: Path) -> Path:
    path = tmp_path / "gateway.toml"
    path.write_text(
        f'[bus]\ninterface = "socketcan"\nchannel = "{CHANNEL}"\nmapping = "{VEHICLE}"\n'
        f"[loop]\nrate_hz = {100.0 if IN_VM else 500.0}\ntime_scale = {SPEED}\n"
        f"{PLUMBING_OBSERVER}initial_speed_mps = 0.09\ninitial_mu0 = 0.3\n"
        "[zenoh]\nenabled = false\n",
        "utf-8",
    )
    return path


def test_rig_and_gateway_on_the_vehicle_bus_with_can_fd_and_a_multiplexed_frame(
    tmp_path: Path, fd_channel: str
) -> None:
    text = resolve("paper1-case1").read_text(encoding="utf-8")
    scenario = tmp_path / "paper1-cut.toml"
    scenario.write_text(
        re.sub(r"(?m)^duration_s = .*$", f"duration_s = {SIMULATED_S}", text, count=1), "utf-8"
    )
    with Candump(tmp_path / "bus.log", channel=fd_channel) as candump:
        gateway = subprocess.Popen(
            [tool("railobs-gateway"), "--config", str(_config(tmp_path)), "--log-json"],
            stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        gateway_up = wait_for(lambda: bool(status_frames(candump)) or gateway.poll() is not None)
        rig_started = time.time()
        rig = subprocess.Popen(
            [tool("railobs-sim"), "rig", str(scenario), "-i", "socketcan", "-c", fd_channel,
             "--speed", str(SPEED), "--mapping", str(VEHICLE)],
            stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        rig_fresh = fresh_since(candump, rig_started)
        _, rig_stderr = rig.communicate(timeout=10 * SIMULATED_S / SPEED + START_S)
        assert rig.returncode == 0, rig_stderr
        rig_seen = rig_fresh()  # judged on candump's record: however slowly the guest ran
        gateway.send_signal(signal.SIGTERM)
        _, stderr = gateway.communicate(timeout=START_S)
        counters = exit_counters(stderr)
        sent = int(re.search(r"rig: sent (\d+) frames", rig_stderr).group(1))  # type: ignore[union-attr]
        candump.stop(expected_lines=sent + counters["can_published"])
        lines = candump.lines()
    assert gateway_up and gateway.returncode == 0, stderr
    assert rig_seen, f"the gateway never saw every input fresh\n{rig_stderr}\n{stderr}"

    frames = parse_candump(lines)
    temperature_pages = sum(
        frame_id == ROLLER.frame_id and DATABASE.decode_message(frame_id, data)["RollerPage"] == 1
        for _, frame_id, data in frames
    )
    fd_lines = [line for line in lines if "##" in line]
    assert fd_lines and all(f"{TORQUES.frame_id:08X}##" in line for line in fd_lines)
    assert all(len(data) == TORQUES.length for _, i, data in frames if i == TORQUES.frame_id)
    # nothing the rig sent was lost or refused; the roller's temperature page is read by no one
    assert counters["received"] == sent and not counters["rejected"], counters
    assert counters["ignored"] == temperature_pages > 0
    assert counters["received"] == counters["used"] + counters["ignored"] + counters["commands"]

    done = subprocess.run(
        [tool("cantools"), "decode", "--single-line", str(VEHICLE.parent / "vehicle.dbc")],
        input="\n".join(lines) + "\n", capture_output=True, text=True, timeout=600, check=True,
    )  # fmt: skip
    decoded = [line for line in done.stdout.splitlines() if " :: " in line]
    assert len(decoded) == len(lines) and "nan" not in done.stdout.lower()
    for wanted in ("VehTorques(", "RollerPage: 0", "RollerPage: 1", "VehWheelSpeedFront(",
                   "GwSpeed12(", "GwStatus("):  # fmt: skip
        assert any(wanted in line for line in decoded), wanted
    valid = [
        DATABASE.decode_message(frame_id, data)["EstWheel1SpeedValid"]
        for _, frame_id, data in frames
        if frame_id == ESTIMATE.frame_id
    ]
    assert any(valid), "no valid estimate came from the vehicle bus"
