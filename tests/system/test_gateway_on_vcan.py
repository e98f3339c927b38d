"""The rig emulator and the gateway as separate processes on real SocketCAN, a Zenoh subscriber
in a third, candump and cantools reading the gateway's frames."""

from __future__ import annotations

import json
import math
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import can
from bus_tools import (
    IN_VM,
    PLUMBING_OBSERVER,
    START_S,
    STATUS_ID,
    Candump,
    exit_counters,
    fresh_since,
    parse_candump,
    stale_since,
    status_frames,
    tool,
    wait_for,
)

from railobs.canbus.codec import FrameDecoder, Reading
from railobs.canbus.database import load_database
from railobs.canbus.mapping import shipped_mapping
from railobs_sim.scenario import resolve

ROOT = Path(__file__).resolve().parents[2]
SPEED = 0.1 if IN_VM else 1.0
"""The rig's and the gateway's plant seconds per wall second (the VM keeps a tenth)."""
SIMULATED_S = 4.0
"""Paper 1's rig for 4 s, under the gateway's default observer, ekf-mu. ekf-pe's wheel speeds
carry the slip its friction's uncertainty allows: in two full runs of this tier in the guest
they stayed above 1.5 % of the speed (0.92 rad/s at 45 rad/s at the end) and were never
valid, while alone they passed: whether they are valid within 4 s is the guest's pace."""
ZENOH_PORT = 17471
DATABASE = load_database()
CHANNEL_MAPS = shipped_mapping().plants
ESTIMATE = DATABASE.get_message_by_name("GwSpeed12")
SIGMA = DATABASE.get_message_by_name("GwSpeedStd")
MEASURED = DATABASE.get_message_by_name("RigWheelSpeed12")
WHEEL_1 = CHANNEL_MAPS["running-gear"].inputs[("RigWheelSpeed12", "Wheel1Speed")]

SUBSCRIBER = textwrap.dedent(
    """
    import json, sys, time, zenoh
    from railobs_gateway.zenoh_session import session_config
    out = open(sys.argv[1], "w")

    def take(sample):
        payload = json.loads(sample.payload.to_string())
        out.write(json.dumps({"key": str(sample.key_expr), "payload": payload}) + "\\n")
        out.flush()  # it is stopped with SIGTERM

    with zenoh.open(session_config("peer", [], [sys.argv[2]], False)) as session:
        subscriber = session.declare_subscriber("railobs/**", take)
        open(sys.argv[1] + ".ready", "w").close()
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


def gateway_toml(tmp_path: Path, rest: str, bus: str = "", speed: float = SPEED) -> Path:
    """A gateway config on vcan0 at the VM's pace (a rig at ``speed``); ``rest`` continues its
    ``[loop]`` table (and names the observers, else :data:`PLUMBING_OBSERVER`), ``bus`` its
    ``[bus]`` table."""
    path = tmp_path / "gateway.toml"
    bus_table = f'[bus]\ninterface = "socketcan"\nchannel = "vcan0"\n{bus}'
    loop = f"[loop]\nrate_hz = {100.0 if IN_VM else 500.0}\ntime_scale = {speed}\n"
    observers = "" if "[[observers]]" in rest else PLUMBING_OBSERVER
    path.write_text(bus_table + loop + observers + rest, "utf-8")
    return path


def start_gateway(config: Path) -> subprocess.Popen[str]:
    """``railobs-gateway --config config --log-json``, its structured log on a pipe."""
    return subprocess.Popen(
        [tool("railobs-gateway"), "--config", str(config), "--log-json"],
        stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def wheel_speeds(lines: list[str]) -> tuple[list[float], list[tuple[float, float, bool]]]:
    """The rig's wheel-1 speeds (through our decoder: the corrupt frames left out), and the
    gateway's valid wheel-1 estimates as ``(stamp, value, inputs fresh)``: whether the last
    GwStatus before it said every input was fresh. In the order they crossed the bus."""
    checked = FrameDecoder(DATABASE, CHANNEL_MAPS["running-gear"])
    measured, estimated, fresh = [], [], False
    for stamp, frame_id, data in parse_candump(lines):
        if frame_id == MEASURED.frame_id:
            reading = checked.decode(frame_id, data, stamp)
            if isinstance(reading, Reading):
                measured.append(reading.values[reading.channels.index(WHEEL_1)])
        elif frame_id == STATUS_ID:
            fresh = DATABASE.decode_message(frame_id, data)["InputStale"] == 0
        elif frame_id == ESTIMATE.frame_id:
            estimate = DATABASE.decode_message(frame_id, data)
            if estimate["EstWheel1SpeedValid"]:
                estimated.append((stamp, float(estimate["EstWheel1Speed"]), fresh))
    return measured, estimated


def speed_summary(lines: list[str]) -> dict[str, object]:
    """What the gateway said of wheel 1's speed: how many GwSpeed12 frames, how many valid,
    and the sigmas GwSpeedStd gave (its least and its last), for a failure's message."""
    frames = [DATABASE.decode_message(i, d) for _, i, d in parse_candump(lines)
              if i == ESTIMATE.frame_id]  # fmt: skip
    sigmas = [float(DATABASE.decode_message(i, d)["EstWheel1SpeedStd"])
              for _, i, d in parse_candump(lines) if i == SIGMA.frame_id]  # fmt: skip
    return {
        "frames": len(frames),
        "valid": sum(bool(f["EstWheel1SpeedValid"]) for f in frames),
        "sigma_least_radps": min(sigmas, default=None),
        "sigma_last_radps": sigmas[-1] if sigmas else None,
    }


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
            name = "ekf-mu"
            initial_speed_mps = 0.09
            initial_mu0 = 0.3
            [zenoh]
            vehicle = "vm"
            listen = ["tcp/127.0.0.1:{ZENOH_PORT}"]
            publish_rate_hz = 10.0
            """
        ),
    )
    received = tmp_path / "zenoh.jsonl"
    with Candump(tmp_path / "bus.log") as candump:
        gateway = start_gateway(config)
        gateway_up = wait_for(lambda: bool(status_frames(candump)))
        subscriber = subprocess.Popen(
            [sys.executable, "-c", SUBSCRIBER, str(received), f"tcp/127.0.0.1:{ZENOH_PORT}"]
        )
        subscribed = wait_for(Path(f"{received}.ready").exists)
        rig_started = time.time()
        rig_process = subprocess.Popen(
            [tool("railobs-sim"), "rig", str(scenario_path), "-i", "socketcan", "-c", "vcan0",
             "--speed", str(SPEED)],
            stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        rig_fresh = fresh_since(candump, rig_started)
        wait_for(lambda: rig_fresh() or rig_process.poll() is not None)  # pacing, not a bound
        # Amid the rig's own: rejected, counted, nothing else. Sent from this process (a
        # process start in the emulated guest costs seconds; cansend's frames:
        # test_rig_on_vcan.py).
        with can.Bus(interface="socketcan", channel="vcan0") as injector:
            for frame in CORRUPT_FRAMES:
                injector.send(frame)
        _, rig_stderr = rig_process.communicate(timeout=10 * SIMULATED_S / SPEED + START_S)
        assert rig_process.returncode == 0, rig_stderr
        rig_ended = time.time()
        rig_seen = rig_fresh()  # judged on candump's record: however slowly the guest ran
        seen_stale = wait_for(stale_since(candump, rig_ended))  # its inputs stop: stale
        gateway.send_signal(signal.SIGTERM)
        _, stderr = gateway.communicate(timeout=START_S)
        subscriber.terminate()
        subscriber.wait(timeout=START_S)
        counters = exit_counters(stderr)
        sent = int(re.search(r"rig: sent (\d+) frames", rig_stderr).group(1))  # type: ignore[union-attr]
        candump.stop(expected_lines=sent + len(CORRUPT_FRAMES) + counters["can_published"])
        lines = candump.lines()
    assert gateway.returncode == 0, stderr
    assert gateway_up, "the gateway sent nothing"
    assert subscribed, "the Zenoh subscriber never subscribed"
    assert rig_seen, "the gateway never saw the rig's inputs fresh"
    assert seen_stale, "the gateway never flagged the ended rig's inputs stale"
    assert counters["received"] == sent + len(CORRUPT_FRAMES)  # nothing sent was lost
    assert counters["rejected"] == {"bad-checksum": 1, "out-of-range": 1, "wrong-length": 1}
    assert counters["received"] == counters["used"] + counters["commands"] + counters[
        "ignored"
    ] + sum(counters["rejected"].values())
    assert counters["can_send_failures"] == 0

    # the gateway's frames, as candump captured them, decode with cantools and our DBC
    ours = [line for line in lines if 0x200 <= int(line.split()[2].split("#")[0], 16) < 0x300]
    assert counters["can_published"] == len(ours) > 0
    done = subprocess.run(
        [tool("cantools"), "decode", "--single-line", str(ROOT / "dbc" / "railobs.dbc")],
        input="\n".join(ours) + "\n", capture_output=True, text=True, timeout=600, check=True,
    )  # fmt: skip
    decoded = [line for line in done.stdout.splitlines() if " :: " in line]
    assert len(decoded) == len(ours)
    for frame in ("GwSpeed12(", "GwSpeedStd(", "GwFrictionStd(", "GwStatus("):
        assert any(frame in line for line in decoded), frame
    assert "nan" not in done.stdout.lower()

    # The estimates went up with the rig's wheel and stayed within its reach. How closely they
    # followed it in time is the host's business on a loaded machine (the gateway may be
    # seconds behind in the emulated guest, and catches up): the accuracy is the accuracy
    # and replay tiers', the latency bench/'s.
    # Within reach is asserted while the inputs were fresh: how far a valid estimate may go on
    # prediction alone (max_prediction_s, after the rig stops) is an open question,
    # seen here once under load.
    measured, estimated = wheel_speeds(lines)
    peak = max(measured)
    values = [v for _, v, _ in estimated]
    assert len(values) >= 10 and peak > 1.0, (len(values), peak, speed_summary(lines), counters)
    assert max(values) > 0.5 * peak, (max(values), peak)
    low, high = min(measured) - 0.2 * peak, 1.2 * peak
    beyond = [
        (round(t - rig_ended, 3), v, fresh) for t, v, fresh in estimated if not low <= v <= high
    ]
    print(f"valid estimates beyond [{low:.2f}, {high:.2f}] rad/s (s after the rig ended): {beyond}")
    assert not [b for b in beyond if b[2]], beyond

    # the Zenoh subscriber in its own process got the estimates, finite, with the status
    samples = [json.loads(line) for line in received.read_text().splitlines()]
    estimates = [s["payload"] for s in samples if s["key"] == "railobs/vm/gear1/est/ekf-mu"]
    assert estimates and any(s["key"] == "railobs/vm/gear1/status" for s in samples)
    moving = [e for e in estimates if e["values"]["omega_lr_radps"] is not None]
    assert moving
    assert all(math.isfinite(v) for e in moving for v in e["values"].values() if v is not None)


RESTART_SPEED = SPEED / 2
"""The killed-rig test's rig runs at half the others' pace: in the emulated guest, decoding a
rig's 290 frames a wall second beside the 100 Hz loop overran most of its ticks on a slow
host (16,409 of 28,422), and the inputs of a loop that late are rightly never fresh."""


def test_a_killed_rig_is_seen_stale_and_a_restarted_one_is_taken_again(tmp_path: Path) -> None:
    config = gateway_toml(tmp_path, "[zenoh]\nenabled = false\n", speed=RESTART_SPEED)
    text = resolve("paper1-case1").read_text(encoding="utf-8")
    scenario = tmp_path / "paper1-cut.toml"  # if never taken, a rig that ends in minutes
    scenario.write_text(re.sub(r"(?m)^duration_s = .*$", "duration_s = 8.0", text, count=1))
    rig_command = [tool("railobs-sim"), "rig", str(scenario), "-i", "socketcan", "-c", "vcan0",
                   "--speed", str(RESTART_SPEED)]  # fmt: skip
    with Candump(tmp_path / "status.log", filters=f"{STATUS_ID:03X}:7FF") as candump:
        gateway = start_gateway(config)
        gateway_up = wait_for(lambda: bool(status_frames(candump)))
        fresh, stale, rig_errors = {}, {}, {}
        for run in ("first", "second"):
            started = time.time()
            rig_log = tmp_path / f"{run}-rig.stderr"
            with rig_log.open("w") as rig_stderr:
                rig = subprocess.Popen(rig_command, stderr=rig_stderr)
                fresh[run] = wait_for(fresh_since(candump, started))  # takes its inputs
                rig.kill()  # no clean stop: the frames just end
                rig.wait(timeout=START_S)
            rig_errors[run] = rig_log.read_text()
            stale[run] = wait_for(stale_since(candump, time.time()))
        gateway.send_signal(signal.SIGTERM)
        _, stderr = gateway.communicate(timeout=START_S)
        candump.stop()
    assert gateway.returncode == 0, stderr
    assert gateway_up, "the gateway sent no GwStatus"
    for run in ("first", "second"):
        assert fresh[run], (
            f"{run} rig: the gateway never saw its inputs fresh; the rig said:\n"
            f"{rig_errors[run]}\nthe gateway said:\n{stderr}"
        )
        assert stale[run], f"{run} rig: the gateway never flagged its inputs stale once killed"
    counters = exit_counters(stderr)
    outcomes = counters["used"] + counters["commands"] + counters["ignored"]
    assert counters["received"] == outcomes + sum(counters["rejected"].values()), counters
    assert set(counters["rejected"]) <= {"counter-jump"}  # at most where the new rig began


FLOOD_FRAMES = 20_000


def test_frames_the_kernel_drops_under_a_flood_are_counted_and_flagged(tmp_path: Path) -> None:
    """cangen floods an input id as fast as vcan takes it into the smallest receive buffer the
    config allows: what the gateway could not read, the kernel dropped, and says so
    (SO_RXQ_OVFL, with the next frame it delivers: single frames follow the flood until the
    status shows it). Every frame sent is received or dropped: nothing is lost uncounted."""
    config = gateway_toml(
        tmp_path, "[zenoh]\nenabled = false\n", bus="receive_buffer_bytes = 4096\n"
    )
    single = [tool("cansend"), "vcan0", f"{MEASURED.frame_id:03X}#0000000000000000"]
    with Candump(tmp_path / "status.log", filters=f"{STATUS_ID:03X}:7FF") as candump:
        gateway = start_gateway(config)
        gateway_up = wait_for(lambda: bool(status_frames(candump)))
        subprocess.run(
            [tool("cangen"), "vcan0", "-g", "0", "-I", f"{MEASURED.frame_id:X}", "-L", "8",
             "-D", "i", "-n", str(FLOOD_FRAMES)],
            check=True, timeout=START_S,
        )  # fmt: skip
        singles = 0

        def flagged() -> bool:
            nonlocal singles
            subprocess.run(single, check=True, timeout=START_S)
            singles += 1
            return any(_kernel_drops(line) for line in candump.lines_of(STATUS_ID))

        seen = wait_for(flagged)
        subprocess.run(single, check=True, timeout=START_S)  # after the drain: carries them all
        gateway.send_signal(signal.SIGTERM)
        _, stderr = gateway.communicate(timeout=START_S)
        candump.stop()
    assert gateway.returncode == 0, stderr
    assert gateway_up, "the gateway sent no GwStatus"
    assert seen, "no GwStatus said KernelDrops"
    counters = exit_counters(stderr)
    sent = FLOOD_FRAMES + singles + 1
    print(f"sent {sent}: received {counters['received']}, dropped by the kernel "
          f"{counters['kernel_dropped']}")  # fmt: skip
    assert counters["kernel_dropped"] > 0
    assert counters["received"] + counters["kernel_dropped"] == sent
    outcomes = counters["used"] + counters["commands"] + counters["ignored"]
    assert counters["received"] == outcomes + sum(counters["rejected"].values()), counters


def _kernel_drops(line: str) -> bool:
    """``GwStatus.KernelDrops`` of a candump -L line."""
    [(_, frame_id, data)] = parse_candump([line])
    return bool(DATABASE.decode_message(frame_id, data)["KernelDrops"])
