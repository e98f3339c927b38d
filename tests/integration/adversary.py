"""An adversarial node on python-can's ``udp_multicast`` bus (or any other), in a process of
its own.

    python adversary.py KEY_FILE OUT.json [INTERFACE CHANNEL]

It waits for the rig's first wheel-speed frame, then, one attack after the other:

1. ``GwCommand`` Resets without the key (MAC 0) and with a wrong key, paced slower than the
   gateway's command rate so that each is judged on its MAC;
2. a flood of Resets with the right key, far above the command rate;
3. forged ``RigWheelSpeed12`` frames that follow the rig's counter, each sent as soon as the
   rig's previous frame is heard, ahead of the rig's own (wheel 1 half again as fast);
4. spoofed ``GwSpeed12`` frames on the gateway's own output id: wheel 1 at 0 rad/s, valid;
5. a flood of frames on an input id (the roller's), back to back, with a bad checksum.

It writes how many frames of each attack it sent, and the forged and spoofed frames' data,
to ``OUT.json``. Pacing is by the wall
clock, for the gateway's rate limits; nothing is judged on time.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import can
from udp_pair import GROUP, START_S

from railobs.canbus.checksum import frame_checksum
from railobs.canbus.codec import FrameEncoder
from railobs.canbus.database import load_database
from railobs_gateway.secoc import command_signals, read_key_file

DATABASE = load_database()
COMMAND = DATABASE.get_message_by_name("GwCommand")
WHEELS = DATABASE.get_message_by_name("RigWheelSpeed12")
SPEEDS = DATABASE.get_message_by_name("GwSpeed12")
ROLLER = DATABASE.get_message_by_name("RigRoller")
MAC_PACE_S = 0.7
"""Slower than the gateway's default command rate (2 a second): judged on the MAC, not refused
unread."""
RESET_FLOOD = 200
FORGED = 150
SPOOFED = 100
FLOOD = 5000


def _command(bus: can.BusABC, encoder: FrameEncoder, signals: dict[str, int]) -> None:
    frame_id, data = encoder.encode(COMMAND.name, signals)
    bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))


def _forge_next(real: can.Message) -> can.Message:
    """The frame after ``real``: its counter + 1, wheel 1 half again as fast, a good checksum."""
    signals = dict(DATABASE.decode_message(WHEELS.frame_id, real.data, decode_choices=False))
    signals["Wheel1Speed"] = float(signals["Wheel1Speed"]) * 1.5
    signals["Counter"] = (int(signals["Counter"]) + 1) % 16
    data = bytearray(WHEELS.encode(signals, strict=False))
    data[-1] = frame_checksum(WHEELS.frame_id, bytes(data))
    return can.Message(arbitration_id=WHEELS.frame_id, data=bytes(data), is_extended_id=False)


def _wait_for_the_rig(bus: can.BusABC) -> bool:
    deadline = time.monotonic() + START_S
    while time.monotonic() < deadline:
        message = bus.recv(timeout=0.5)
        if message is not None and message.arbitration_id == WHEELS.frame_id:
            return True
    return False


def main(key_file: str, out: str, interface: str = "udp_multicast", channel: str = GROUP) -> None:
    key = read_key_file(Path(key_file), key_file)
    sent = {"unkeyed": 0, "wrong_key": 0, "reset_flood": 0, "forged": 0, "spoofed": 0,
            "flood": 0}  # fmt: skip
    ours: set[bytes] = set()  # the forged frames (the bus loops them back to us too)
    with can.Bus(interface=interface, channel=channel) as bus:
        assert _wait_for_the_rig(bus), "the rig never sent"
        encoder = FrameEncoder(DATABASE)
        for attack, signals in (
            ("unkeyed", {"Reset": 1, "SelectObserver": 0, "Freshness": 1, "Mac": 0}),
            ("wrong_key", command_signals(os.urandom(16), COMMAND.frame_id, True, 0, 2)),
            ("unkeyed", {"Reset": 1, "SelectObserver": 0, "Freshness": 3, "Mac": 0}),
            ("wrong_key", command_signals(os.urandom(16), COMMAND.frame_id, True, 0, 4)),
        ):
            _command(bus, encoder, signals)
            sent[attack] += 1
            time.sleep(MAC_PACE_S)
        for freshness in range(10, 10 + RESET_FLOOD):
            _command(bus, encoder, command_signals(key, COMMAND.frame_id, True, 0, freshness))
            sent["reset_flood"] += 1
        while sent["forged"] < FORGED:
            message = bus.recv(timeout=1.0)
            if message is None:
                break  # the rig has ended
            if message.arbitration_id == WHEELS.frame_id and bytes(message.data) not in ours:
                forged = _forge_next(message)
                ours.add(bytes(forged.data))
                bus.send(forged)
                sent["forged"] += 1
        spoofer, spoofed = FrameEncoder(DATABASE), set()
        for _ in range(SPOOFED):
            frame_id, data = spoofer.encode(
                SPEEDS.name,
                {"EstWheel1Speed": 0.0, "EstWheel2Speed": 0.0, "EstWheel1SpeedValid": 1,
                 "EstWheel2SpeedValid": 1},
            )  # fmt: skip
            bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
            spoofed.add(data)
            sent["spoofed"] += 1
            time.sleep(0.005)
        junk = bytes(8)
        for _ in range(FLOOD):
            bus.send(can.Message(arbitration_id=ROLLER.frame_id, data=junk, is_extended_id=False))
            sent["flood"] += 1
    report = {
        "sent": sent,
        "forged_data": sorted(data.hex() for data in ours),
        "spoofed_data": sorted(data.hex() for data in spoofed),
    }
    Path(out).write_text(json.dumps(report), encoding="utf-8")


if __name__ == "__main__":
    main(*sys.argv[1:5])
