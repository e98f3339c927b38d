"""The rig emulator on real SocketCAN, with can-utils and cantools as third-party peers."""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from railobs.canbus.channels import CHANNEL_MAPS
from railobs.canbus.checksum import frame_checksum
from railobs.canbus.codec import FrameDecoder, Reading
from railobs.canbus.database import load_database
from railobs_sim.scenario import resolve

ROOT = Path(__file__).resolve().parents[2]
DBC = ROOT / "dbc" / "railobs.dbc"
BIN = Path(sys.executable).parent
DATABASE = load_database()
IN_VM = os.environ.get("RAILOBS_IN_VM") == "1"
SPEED = 0.1 if IN_VM else 1.0
"""Simulated seconds per wall second: the emulated guest keeps a tenth of real time."""
P99_TOLERANCE = 1.5 if IN_VM else 0.2
"""Software emulation stalls the guest now and then (a p99 of 2.1 periods was seen there): the VM
checks correctness on real SocketCAN; the timing figures come from ``bench/rig_timing.py``."""
MEASURE_S = 10.5


def tool(name: str) -> str:
    found = shutil.which(name, path=str(BIN)) or shutil.which(name)
    assert found, f"{name} is not installed"
    return found


def cut_scenario(tmp: Path, name: str, duration_s: float) -> Path:
    text = resolve(name).read_text(encoding="utf-8")
    document = tomllib.loads(text)
    cut = re.sub(r"(?m)^duration_s = .*$", f"duration_s = {duration_s}", text, count=1)
    assert (
        tomllib.loads(cut)["scenario"]["duration_s"]
        == duration_s
        != document["scenario"]["duration_s"]
    )
    path = tmp / f"{name}-cut.toml"
    path.write_text(cut, encoding="utf-8")
    return path


@dataclass
class Capture:
    lines: list[str]
    rig_stderr: str
    rig_exit: int
    rig_record: Path


def wait_for_lines(path: Path, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists() and path.stat().st_size > 0:
            return
        time.sleep(0.1)
    raise AssertionError(f"nothing reached {path} in {timeout_s} s")


@pytest.fixture(scope="module")
def capture(tmp_path_factory: pytest.TempPathFactory) -> Capture:
    """candump records the rig for ``MEASURE_S`` wall seconds; then the rig gets SIGTERM."""
    tmp = tmp_path_factory.mktemp("rig")
    dump, record = tmp / "candump.log", tmp / "rig.log"
    with dump.open("w") as out:
        candump = subprocess.Popen([tool("candump"), "-L", "-r", "4194304", "vcan0"], stdout=out)
        time.sleep(0.5)
        rig = subprocess.Popen(
            [tool("railobs-sim"), "rig", "paper1-case1", "-i", "socketcan", "-c", "vcan0",
             "--speed", str(SPEED), "--record", str(record)],
            stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        wait_for_lines(dump, timeout_s=120)
        time.sleep(MEASURE_S)
        rig.send_signal(signal.SIGTERM)
        _, stderr = rig.communicate(timeout=60)
        time.sleep(0.5)
        candump.send_signal(signal.SIGINT)
        candump.wait(timeout=10)
    return Capture(dump.read_text().splitlines(), stderr, rig.returncode, record)


def parse_candump(lines: list[str]) -> list[tuple[float, int, bytes]]:
    frames = []
    for line in lines:
        stamp, _, frame = line.split()
        frame_id, data = frame.split("#")
        frames.append((float(stamp.strip("()")), int(frame_id, 16), bytes.fromhex(data)))
    return frames


def test_sigterm_stops_the_rig_cleanly_and_nothing_sent_was_lost(capture: Capture) -> None:
    assert capture.rig_exit == 0, capture.rig_stderr
    assert "stopped by a signal" in capture.rig_stderr
    sent = int(re.search(r"rig: sent (\d+) frames", capture.rig_stderr).group(1))  # type: ignore[union-attr]
    assert "send failures 0" in capture.rig_stderr
    assert len(capture.lines) == sent  # candump saw every frame the rig says it sent


def test_each_frame_keeps_its_cycle_time(capture: Capture) -> None:
    frames = parse_candump(capture.lines)
    report = []
    for message in DATABASE.messages:
        times = np.array([t for t, frame_id, _ in frames if frame_id == message.frame_id])
        if message.senders != ["RIG"] or len(times) == 0:
            continue
        nominal = message.cycle_time / 1000.0 / SPEED
        periods = np.diff(times)
        assert times[-1] - times[0] >= 10.0
        mean_error = abs(np.mean(periods) / nominal - 1.0)
        p99_error = abs(np.percentile(periods, 99) / nominal - 1.0)
        report.append(f"{message.name}: mean {100 * mean_error:.3f} %, p99 {100 * p99_error:.1f} %")
        assert mean_error < 0.01, report[-1]
        assert p99_error < P99_TOLERANCE, report[-1]
    print("\n".join(report))
    assert len(report) == 9


def test_cantools_decodes_the_candump_capture_into_the_rigs_values(capture: Capture) -> None:
    done = subprocess.run(
        [tool("cantools"), "decode", "--single-line", str(DBC)],
        input="\n".join(capture.lines) + "\n",
        capture_output=True, text=True, timeout=600, check=True,
    )  # fmt: skip
    decoded = [line for line in done.stdout.splitlines() if " :: " in line]
    assert len(decoded) == len(capture.lines)
    ours = FrameDecoder(DATABASE, CHANNEL_MAPS["running-gear"])
    roller_speeds = []
    for line, (stamp, frame_id, data) in zip(decoded, parse_candump(capture.lines), strict=True):
        reading = ours.decode(frame_id, data, stamp)
        assert isinstance(reading, Reading), (line, reading)
        signals = dict(re.findall(r"(\w+): (-?[\d.e+-]+)", line.split(" :: ", 1)[1]))
        for channel, value in zip(reading.channels, reading.values, strict=True):
            signal = CHANNEL_MAPS["running-gear"].signal_of(channel)
            assert signal is not None
            assert float(signals[signal[1]]) == pytest.approx(value, abs=1e-6), line
        if reading.message == "RigRoller":
            roller_speeds.append(reading.values[0])
    assert max(roller_speeds) > roller_speeds[0] + 1.0  # the rig spins up, as paper 1's does


def test_the_rigs_own_record_matches_what_crossed_the_bus(capture: Capture) -> None:
    recorded = [
        line.split()[2] for line in capture.rig_record.read_text().splitlines() if line.strip()
    ]
    crossed = [line.split()[2] for line in capture.lines]
    assert recorded == crossed


def cansend(frame: str) -> None:
    subprocess.run([tool("cansend"), "vcan0", frame], check=True, timeout=10)


def test_corrupt_commands_from_cansend_are_rejected_and_counted(tmp_path: Path) -> None:
    scenario = cut_scenario(tmp_path, "paper1-case1", 12.0 * SPEED)
    rig = subprocess.Popen(
        [tool("railobs-sim"), "rig", str(scenario), "-i", "socketcan", "-c", "vcan0",
         "--speed", str(SPEED), "--closed-loop"],
        stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    with subprocess.Popen(
        [tool("candump"), "-n", "1", "vcan0"], stdout=subprocess.DEVNULL
    ) as first:
        first.wait(timeout=120)  # the rig is up and sending
    command = DATABASE.get_message_by_name("CtrlTorqueCommand12")
    good = bytearray(
        command.encode(
            {"Motor1TorqueCommand": 1.0, "Motor2TorqueCommand": 1.0, "Counter": 0, "Checksum": 0}
        )
    )
    good[-1] = frame_checksum(command.frame_id, bytes(good))
    bad_checksum = bytes(good[:-1]) + bytes([good[-1] ^ 0x5A])
    out_of_range = bytearray(
        command.encode(
            {"Motor1TorqueCommand": 0.0, "Motor2TorqueCommand": 0.0, "Counter": 1, "Checksum": 0}
        )
    )
    out_of_range[0:3] = (2**23 - 1).to_bytes(3, "little")  # +83886 N m, beyond the 50000 range
    out_of_range[-1] = frame_checksum(command.frame_id, bytes(out_of_range))
    for payload in (bytes(good), bad_checksum, bytes(out_of_range)):
        cansend(f"{command.frame_id:03X}#{payload.hex().upper()}")
        time.sleep(0.2)
    cansend(f"{command.frame_id:03X}#0102")  # two bytes: the wrong length
    _, stderr = rig.communicate(timeout=300)
    assert rig.returncode == 0, stderr
    assert re.search(
        r"commands used 1, rejected bad-checksum 1, out-of-range 1, wrong-length 1", stderr
    ), stderr
