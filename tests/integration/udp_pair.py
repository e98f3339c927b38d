"""The rig emulator and the gateway as two processes on python-can's ``udp_multicast`` bus.

    unshare --net --map-root-user python udp_pair.py SCENARIO GATEWAY.toml OUT.json [KEY]
    python udp_pair.py SCENARIO GATEWAY.toml OUT.json KEY socketcan vcan0 [SPEED]

Run inside a network namespace of its own, whose only interface is loopback: multicast
then cannot leave the machine (outside one, the group's default route is the real NIC).
Given an interface and channel (SocketCAN's ``vcan0``, in the VM) it runs the same on
that bus, the rig at ``SPEED`` plant seconds per wall second (the gateway's config must
say the same ``time_scale``).
It starts the gateway, waits for its first ``GwStatus``, runs the rig to the end of its
scenario, stops the gateway with SIGTERM and writes what each process said and every
frame it heard on the bus to ``OUT.json``; ``test_udp_multicast.py`` judges them. With
``KEY`` (the gateway's command key file) an adversarial node (``adversary.py``) attacks in
a third process while the rig runs, and ``test_fault_injection.py`` judges.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import can

from railobs.canbus.database import load_database
from railobs_gateway.kernel_drops import DropCountingReader

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run as a script: tests/
from waiting import until

GROUP = "239.74.163.2"
"""python-can's IPv4 default group, routed to loopback below."""
START_S = 300.0 if os.environ.get("RAILOBS_IN_VM") == "1" else 120.0
"""How long a process may take to import and open its bus (a guard against a hang only; in
the emulated VM an import of NumPy and the observers takes ~45 s, more beside other work)."""
BIN = Path(sys.executable).parent
DATABASE = load_database()
STATUS_ID = DATABASE.get_message_by_name("GwStatus").frame_id
RECEIVE_BUFFER_BYTES = 16 * 1024 * 1024
"""Room for the rig's frames while this process's listener thread waits for the GIL."""
SO_RCVBUFFORCE = getattr(socket, "SO_RCVBUFFORCE", 33)


def loopback_only() -> None:
    for command in (
        ["ip", "link", "set", "lo", "up"],
        ["ip", "link", "set", "lo", "multicast", "on"],
        ["ip", "route", "add", "224.0.0.0/4", "dev", "lo"],
    ):
        subprocess.run(command, check=True)


class Heard(threading.Thread):
    """Every frame on the bus, as ``(monotonic s, id, hex data)``."""

    def __init__(self, bus: can.BusABC) -> None:
        super().__init__(daemon=True)
        self.bus, self.frames, self.stop = bus, [], threading.Event()
        self.reader = DropCountingReader(bus) if DropCountingReader.suits(bus) else None
        """On SocketCAN: the kernel's count of the frames this recorder lost."""
        with socket.socket(fileno=os.dup(bus.fileno())) as raw:
            try:
                raw.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, RECEIVE_BUFFER_BYTES)
            except PermissionError:  # not root: net.core.rmem_max caps it
                raw.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)

    def stale_after(self, t: float) -> bool:
        """Whether a ``GwStatus`` heard after ``t`` flags an input stale."""
        return any(
            stamp > t and DATABASE.decode_message(frame_id, bytes.fromhex(data))["InputStale"]
            for stamp, frame_id, data in list(self.frames)
            if frame_id == STATUS_ID
        )

    def run(self) -> None:
        receive = self.bus.recv if self.reader is None else self.reader.recv
        while not self.stop.is_set():
            message = receive(0.1)
            if message is not None:
                self.frames.append([time.monotonic(), message.arbitration_id, message.data.hex()])


def main(
    scenario: str,
    config: str,
    out: str,
    key_file: str | None = None,
    interface: str = "udp_multicast",
    channel: str = GROUP,
    speed: str = "1.0",
) -> None:
    if interface == "udp_multicast":
        loopback_only()
    tool = {name: shutil.which(name, path=str(BIN)) for name in ("railobs-gateway", "railobs-sim")}
    with can.Bus(interface=interface, channel=channel) as bus:
        heard = Heard(bus)
        heard.start()
        gateway = subprocess.Popen(
            [tool["railobs-gateway"], "--config", config, "--log-json"],
            stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        gateway_up = until(lambda: bool(heard.frames) or gateway.poll() is not None, START_S)
        if gateway.poll() is not None:  # it refused its configuration: nothing to run
            raise SystemExit(f"the gateway ended at start: {gateway.communicate()[1]}")
        attacks = Path(out).with_suffix(".attacks.json")
        adversary = None if key_file is None else subprocess.Popen(
            [sys.executable, str(Path(__file__).with_name("adversary.py")), key_file,
             str(attacks), interface, channel],
            stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        marks = {"rig started": time.monotonic()}
        rig = subprocess.run(
            [tool["railobs-sim"], "rig", scenario, "-i", interface, "-c", channel,
             "--speed", speed],
            capture_output=True, text=True, timeout=1800,
        )  # fmt: skip
        marks["rig ended"] = time.monotonic()
        adversary_stderr = "" if adversary is None else adversary.communicate(timeout=600)[1]
        until(lambda: heard.stale_after(marks["rig ended"]), START_S)
        gateway.send_signal(signal.SIGTERM)
        _, gateway_stderr = gateway.communicate(timeout=60)
        heard.stop.set()
        heard.join()
    report = {
        "gateway_up": gateway_up,
        "gateway_exit": gateway.returncode,
        "gateway_stderr": gateway_stderr,
        "rig_exit": rig.returncode,
        "rig_stderr": rig.stderr,
        "marks": marks,
        "heard": heard.frames,
        "heard_dropped": None if heard.reader is None else heard.reader.dropped,
        "adversary_exit": None if adversary is None else adversary.returncode,
        "adversary_stderr": adversary_stderr,
        "attacks": json.loads(attacks.read_text()) if attacks.exists() else {},
    }
    Path(out).write_text(json.dumps(report), encoding="utf-8")


if __name__ == "__main__":
    main(*sys.argv[1:8])
