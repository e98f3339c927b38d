"""The rig emulator and the gateway as separate processes on real SocketCAN, a Zenoh subscriber
in a third, candump and cantools reading the gateway's frames."""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import tomllib
from collections.abc import Callable
from pathlib import Path

import can
import numpy as np

from railobs.canbus.database import load_database
from railobs_sim.runner import simulate
from railobs_sim.scenario import parse_scenario, resolve

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
IN_VM = os.environ.get("RAILOBS_IN_VM") == "1"
SPEED = 0.1 if IN_VM else 1.0
"""The rig's and the gateway's plant seconds per wall second (the VM keeps a tenth)."""
SIMULATED_S = 2.0
ZENOH_PORT = 17471
DATABASE = load_database()
STATUS_ID = DATABASE.get_message_by_name("GwStatus").frame_id

SUBSCRIBER = textwrap.dedent(
    """
    import json, sys, time, zenoh
    from railobs_gateway.zenoh_link import session_config
    out = open(sys.argv[1], "w")

    def take(sample):
        payload = json.loads(sample.payload.to_string())
        out.write(json.dumps({"key": str(sample.key_expr), "payload": payload}) + "\\n")
        out.flush()  # it is stopped with SIGTERM

    with zenoh.open(session_config("peer", [], [sys.argv[2]], False)) as session:
        subscriber = session.declare_subscriber("railobs/**", take)
        while True:
            time.sleep(1.0)
    """
)


def _corrupt_frames() -> tuple[can.Message, ...]:
    """A bad checksum, a wrong length and an out-of-range wheel speed."""
    from railobs.canbus.checksum import frame_checksum
    from railobs.canbus.codec import FrameEncoder

    frame_id, good = FrameEncoder(DATABASE).encode(
        "RigWheelSpeed12", {"Wheel1Speed": 1.0, "Wheel2Speed": 1.0}
    )
    out_of_range = bytearray(good)
    out_of_range[0:3] = (2**23 - 1).to_bytes(3, "little")
    out_of_range[-1] = frame_checksum(frame_id, bytes(out_of_range))
    bad_checksum = good[:-1] + bytes([good[-1] ^ 0x33])
    return tuple(
        can.Message(arbitration_id=frame_id, data=data, is_extended_id=False)
        for data in (bad_checksum, good[:3], bytes(out_of_range))
    )


CORRUPT_FRAMES = _corrupt_frames()


def gateway_toml(tmp_path: Path, rest: str) -> Path:
    """A gateway config on vcan0 at the VM's pace; ``rest`` continues its ``[loop]`` table."""
    path = tmp_path / "gateway.toml"
    loop = f"[loop]\nrate_hz = {100.0 if IN_VM else 500.0}\ntime_scale = {SPEED}\n"
    path.write_text('[bus]\ninterface = "socketcan"\nchannel = "vcan0"\n' + loop + rest, "utf-8")
    return path


def tool(name: str) -> str:
    found = shutil.which(name, path=str(BIN)) or shutil.which(name)
    assert found, f"{name} is not installed"
    return found


def stale_bits(line: str) -> int:
    """``GwStatus.InputStale`` of a candump -L line."""
    data = bytes.fromhex(line.split("#")[1])
    return data[1] >> 4 | data[2] << 4


def status_frames(dump: Path) -> list[tuple[float, int]]:
    """``(stamp, InputStale)`` of each complete GwStatus line candump has written so far."""
    return [
        (float(line.split()[0].strip("()")), stale_bits(line))
        for line in dump.read_text().splitlines(keepends=True)
        if line.endswith("\n") and f" {STATUS_ID:03X}#" in line
    ]


def fresh_since(dump: Path, since: float) -> Callable[[], bool]:
    """Whether a GwStatus after ``since`` (wall clock) says every input is fresh."""
    return lambda: any(stamp > since and bits == 0 for stamp, bits in status_frames(dump))


def wait_for(condition: Callable[[], bool], timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.2)
    return False


START_S = 300.0 if IN_VM else 30.0
"""How long a process may take to start: in the VM importing NumPy, Numba and the compiled
observers from their cache takes ~45 s."""


def test_rig_gateway_zenoh_and_candump_as_separate_processes(tmp_path: Path) -> None:
    text = resolve("paper1-case1").read_text(encoding="utf-8")
    cut_text = re.sub(r"(?m)^duration_s = .*$", f"duration_s = {SIMULATED_S}", text, count=1)
    scenario_path = tmp_path / "paper1-cut.toml"
    scenario_path.write_text(cut_text, encoding="utf-8")
    config = gateway_toml(
        tmp_path,
        textwrap.dedent(
            f"""
            measurement_lag_s = 0.002
            [[observers]]
            name = "ekf-pe"
            tuning = "{ROOT / "docs" / "tuned" / "ekf-pe.toml"}"
            initial_speed_mps = 0.09
            initial_mu0 = 0.3
            [zenoh]
            vehicle = "vm"
            listen = ["tcp/127.0.0.1:{ZENOH_PORT}"]
            publish_rate_hz = 10.0
            """
        ),
    )
    wall_s = SIMULATED_S / SPEED
    dump = tmp_path / "gateway-frames.log"
    received = tmp_path / "zenoh.jsonl"
    with dump.open("w") as out:
        candump = subprocess.Popen([tool("candump"), "-L", "vcan0,200:700"], stdout=out)
        gateway = subprocess.Popen(
            [tool("railobs-gateway"), "--config", str(config), "--log-json"],
            stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        gateway_up = wait_for(lambda: bool(status_frames(dump)), START_S)
        subscriber = subprocess.Popen(
            [sys.executable, "-c", SUBSCRIBER, str(received), f"tcp/127.0.0.1:{ZENOH_PORT}"]
        )
        time.sleep(15 if IN_VM else 3)  # the subscriber imports and connects
        rig_started = time.time()
        rig_process = subprocess.Popen(
            [tool("railobs-sim"), "rig", str(scenario_path), "-i", "socketcan", "-c", "vcan0",
             "--speed", str(SPEED)],
            stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        rig_seen = wait_for(fresh_since(dump, rig_started), START_S)
        time.sleep(wall_s / 2)
        # Amid the rig's own: rejected, counted, nothing else. Sent from this process: with three
        # cansend processes started mid-run the speed check below failed in 3 of ~10 VM runs,
        # likely the guest stalling the rig (cansend's own frames: test_rig_on_vcan.py).
        with can.Bus(interface="socketcan", channel="vcan0") as injector:
            for frame in CORRUPT_FRAMES:
                injector.send(frame)
        _, rig_stderr = rig_process.communicate(timeout=wall_s + 120)
        assert rig_process.returncode == 0, rig_stderr
        time.sleep(1.0)
        gateway.send_signal(signal.SIGTERM)
        _, stderr = gateway.communicate(timeout=60)
        subscriber.terminate()
        subscriber.wait(timeout=30)
        candump.send_signal(signal.SIGINT)
        candump.wait(timeout=10)
    assert gateway.returncode == 0, stderr
    assert gateway_up, "the gateway sent nothing"
    assert rig_seen, "the gateway never saw the rig's inputs fresh"
    counters = [json.loads(line) for line in stderr.splitlines() if line.startswith("{")][-1][
        "counters"
    ]
    sent = int(re.search(r"rig: sent (\d+) frames", rig_stderr).group(1))  # type: ignore[union-attr]
    assert counters["received"] == sent + len(CORRUPT_FRAMES)  # nothing sent was lost
    assert counters["rejected"] == {"bad-checksum": 1, "out-of-range": 1, "wrong-length": 1}
    assert counters["received"] == counters["used"] + counters["commands"] + counters[
        "ignored"
    ] + sum(counters["rejected"].values())
    assert counters["can_send_failures"] == 0

    # the gateway's frames, as candump captured them, decode with cantools and our DBC
    lines = dump.read_text().splitlines()
    assert counters["can_published"] >= len(lines) > 0
    done = subprocess.run(
        [tool("cantools"), "decode", "--single-line", str(ROOT / "dbc" / "railobs.dbc")],
        input="\n".join(lines) + "\n", capture_output=True, text=True, timeout=600, check=True,
    )  # fmt: skip
    decoded = [line for line in done.stdout.splitlines() if " :: " in line]
    assert len(decoded) == len(lines)
    assert any("GwSpeed12(" in line for line in decoded) and any(
        "GwStatus(" in line for line in decoded
    )
    assert "nan" not in done.stdout.lower()

    # the Zenoh subscriber in its own process got the estimates; they follow the simulated truth
    samples = [json.loads(line) for line in received.read_text().splitlines()]
    estimates = [s["payload"] for s in samples if s["key"] == "railobs/vm/gear1/est/ekf-pe"]
    assert estimates and any(s["key"] == "railobs/vm/gear1/status" for s in samples)
    offline = simulate(parse_scenario(tomllib.loads(cut_text), source=str(scenario_path)))
    truth = offline.state_of("omega_lr_radps")
    moving = [e for e in estimates if e["values"]["omega_lr_radps"] is not None]
    assert all(math.isfinite(v) for e in moving for v in e["values"].values() if v is not None)
    t = np.array([e["t_s"] for e in moving])
    estimated = np.array([e["values"]["omega_lr_radps"] for e in moving])
    # The gateway's clock started before the rig's: find the offset, then compare. The median
    # error, not the RMS: a stall of the emulated guest gives a short excursion now and then.
    offsets = np.arange(0.0, max(float(t.max()) - 0.5, 0.0), 0.005)
    errors = {}
    for offset in offsets:
        inside = (t - offset > 0.2) & (t - offset < SIMULATED_S)
        if inside.sum() >= 5:
            gap = estimated[inside] - np.interp(t[inside] - offset, offline.time_s, truth)
            errors[float(offset)] = (float(np.median(np.abs(gap))), float(np.abs(gap).max()))
    assert errors
    offset, (median, worst) = min(errors.items(), key=lambda item: item[1][0])
    assert median < 0.05 * float(np.max(truth)), (offset, median, worst, len(t))


def test_a_killed_rig_is_seen_stale_and_a_restarted_one_is_taken_again(tmp_path: Path) -> None:
    config = gateway_toml(tmp_path, "[zenoh]\nenabled = false\n")
    dump = tmp_path / "status.log"
    rig_command = [tool("railobs-sim"), "rig", "paper1-case1", "-i", "socketcan", "-c", "vcan0",
                   "--speed", str(SPEED)]  # fmt: skip
    with dump.open("w") as out:
        candump = subprocess.Popen(
            [tool("candump"), "-L", f"vcan0,{STATUS_ID:03X}:7FF"], stdout=out
        )
        gateway = subprocess.Popen(
            [tool("railobs-gateway"), "--config", str(config), "--log-json"],
            stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        gateway_up = wait_for(lambda: bool(status_frames(dump)), START_S)
        marks, fresh = {}, {}
        for run in ("first", "second"):
            marks[f"{run} started"] = started = time.time()
            rig = subprocess.Popen(rig_command, stderr=subprocess.DEVNULL)
            fresh[run] = wait_for(fresh_since(dump, started), START_S)  # takes its inputs
            time.sleep(1.0)  # then it sends a while longer
            rig.kill()  # no clean stop: the frames just end
            rig.wait(timeout=30)
            marks[f"{run} killed"] = time.time()
            time.sleep(3)
        gateway.send_signal(signal.SIGTERM)
        _, stderr = gateway.communicate(timeout=60)
        candump.send_signal(signal.SIGINT)
        candump.wait(timeout=10)
    assert gateway.returncode == 0, stderr
    assert gateway_up, "the gateway sent no GwStatus"
    frames = status_frames(dump)

    def mask_at(t: float) -> int:
        return [bits for stamp, bits in frames if stamp <= t][-1]

    for run in ("first", "second"):
        assert fresh[run], f"{run} rig: the gateway never saw its inputs fresh"
        assert mask_at(marks[f"{run} killed"] + 2.5) != 0, run  # stale once it is gone
    counters = [json.loads(line) for line in stderr.splitlines() if line.startswith("{")][-1][
        "counters"
    ]
    assert counters["received"] == counters["used"] + sum(counters["rejected"].values())
    assert set(counters["rejected"]) <= {"counter-jump"}  # at most where the new rig began
