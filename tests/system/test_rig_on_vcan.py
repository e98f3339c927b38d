"""The rig emulator on real SocketCAN, with can-utils and cantools as third-party peers."""

from __future__ import annotations

import itertools
import re
import signal
import subprocess
from dataclasses import dataclass
from pathlib import Path

import pytest
from bus_tools import IN_VM, START_S, Candump, parse_candump, tool, wait_for

from railobs.canbus.checksum import frame_checksum
from railobs.canbus.codec import FrameDecoder, Reading
from railobs.canbus.database import load_database
from railobs.canbus.mapping import shipped_mapping

ROOT = Path(__file__).resolve().parents[2]
DBC = ROOT / "dbc" / "railobs.dbc"
DATABASE = load_database()
CHANNEL_MAPS = shipped_mapping().plants
SPEED = 0.1 if IN_VM else 1.0
"""Simulated seconds per wall second: the emulated guest keeps a tenth of real time."""
RECORD_SIMULATED_S = 10.5 * SPEED
"""How much of the scenario candump records: plant seconds, counted in the rig's own frames, so
the same stretch whatever the host's load. What is asserted holds on any host (counts, order,
decoding); the timing figures (period error, p99) are ``bench/rig_timing.py``'s, beside a bare
sender's on the same host."""
ROLLER = DATABASE.get_message_by_name("RigRoller")


@dataclass
class Capture:
    lines: list[str]
    rig_stderr: str
    rig_exit: int
    rig_record: Path


@pytest.fixture(scope="module")
def capture(tmp_path_factory: pytest.TempPathFactory) -> Capture:
    """candump records ``RECORD_SIMULATED_S`` of the rig; then the rig gets SIGTERM."""
    tmp = tmp_path_factory.mktemp("rig")
    record = tmp / "rig.log"
    with Candump(tmp / "candump.log") as candump:
        rig = subprocess.Popen(
            [tool("railobs-sim"), "rig", "paper1-case1", "-i", "socketcan", "-c", "vcan0",
             "--speed", str(SPEED), "--record", str(record)],
            stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        assert wait_for(lambda: bool(candump.lines())), "the rig sent nothing"
        assert wait_for(
            lambda: _simulated_s(candump) >= RECORD_SIMULATED_S,
            timeout_s=10 * RECORD_SIMULATED_S / SPEED + START_S,
        ), f"the rig simulated {_simulated_s(candump):.2f} s"
        rig.send_signal(signal.SIGTERM)
        _, stderr = rig.communicate(timeout=60)
        sent = re.search(r"rig: sent (\d+) frames", stderr)
        candump.stop(expected_lines=0 if sent is None else int(sent.group(1)))
        lines = candump.lines()
    return Capture(lines, stderr, rig.returncode, record)


def _simulated_s(candump: Candump) -> float:
    """Plant time the rig has sent so far: its roller frames, one a cycle time from 0."""
    return max(len(candump.lines_of(ROLLER.frame_id)) - 1, 0) * ROLLER.cycle_time / 1000.0


def test_sigterm_stops_the_rig_cleanly_and_nothing_sent_was_lost(capture: Capture) -> None:
    assert capture.rig_exit == 0, capture.rig_stderr
    assert "stopped by a signal" in capture.rig_stderr
    sent = int(re.search(r"rig: sent (\d+) frames", capture.rig_stderr).group(1))  # type: ignore[union-attr]
    assert "send failures 0" in capture.rig_stderr
    assert len(capture.lines) == sent  # candump saw every frame the rig says it sent


def test_each_frames_count_follows_its_cycle_time_and_its_counter_runs_in_order(
    capture: Capture,
) -> None:
    """The schedule in plant time: the rig sends every frame due, late or not, so after ``T``
    simulated seconds frame ``i`` went out ``floor(T / T_i) + 1`` times, whatever the host did
    to the wall-clock spacing; and each frame's rolling counter steps by one."""
    frames = parse_candump(capture.lines)
    spans = {}
    for message in DATABASE.messages:
        if message.senders != ["RIG"]:
            continue
        counters = [
            DATABASE.decode_message(frame_id, data)["Counter"]
            for _, frame_id, data in frames
            if frame_id == message.frame_id
        ]
        if not counters:
            continue  # a frame none of paper 1's sensors fills (its brake pressure)
        steps = [(b - a) % 16 for a, b in itertools.pairwise(counters)]
        assert set(steps) <= {1}, f"{message.name}: counter steps {sorted(set(steps))}"
        period_s = message.cycle_time / 1000.0
        spans[message.name] = (period_s, (len(counters) - 1) * period_s)
    assert len(spans) == 9
    longest_s = max(period for period, _ in spans.values())
    simulated_s = max(span for _, span in spans.values())
    assert simulated_s >= 10 * longest_s  # long enough for every frame to say something
    report = {name: f"{span:.3f} s of {simulated_s:.3f} s" for name, (_, span) in spans.items()}
    for period_s, span_s in spans.values():
        assert simulated_s - period_s - 1e-9 <= span_s <= simulated_s + 1e-9, report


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
        if reading.frame == "RigRoller":
            roller_speeds.append(reading.values[0])
    assert max(roller_speeds) > roller_speeds[0] + 1.0  # the rig spins up, as paper 1's does


def test_the_rigs_own_record_matches_what_crossed_the_bus(capture: Capture) -> None:
    recorded = [
        line.split()[2] for line in capture.rig_record.read_text().splitlines() if line.strip()
    ]
    crossed = [line.split()[2] for line in capture.lines]
    assert recorded == crossed


def cansend(frame: str) -> None:
    subprocess.run([tool("cansend"), "vcan0", frame], check=True, timeout=START_S)


def test_corrupt_commands_from_cansend_are_rejected_and_counted(tmp_path: Path) -> None:
    rig = subprocess.Popen(
        [tool("railobs-sim"), "rig", "paper1-case1", "-i", "socketcan", "-c", "vcan0",
         "--speed", str(SPEED), "--closed-loop"],
        stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    with subprocess.Popen(
        [tool("candump"), "-n", "1", "vcan0"], stdout=subprocess.DEVNULL
    ) as first:
        first.wait(timeout=START_S)  # the rig is up and sending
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
    cansend(f"{command.frame_id:03X}#0102")  # two bytes: the wrong length
    # Stopped once every frame is on the bus, however long that took: the rig counts the
    # commands the kernel still holds for it when it stops.
    rig.send_signal(signal.SIGTERM)
    _, stderr = rig.communicate(timeout=300)
    assert rig.returncode == 0, stderr
    assert re.search(
        r"commands used 1, rejected bad-checksum 1, out-of-range 1, wrong-length 1", stderr
    ), stderr
