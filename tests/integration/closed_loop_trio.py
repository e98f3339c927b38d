"""The four-axle rig ``--closed-loop``, the gateway with ``axles-ekf`` and the brake controller,
three processes on python-can's ``udp_multicast`` bus.

    unshare --net [--map-root-user] python closed_loop_trio.py SCENARIO GATEWAY.toml SPEED OUT.json
    python closed_loop_trio.py SCENARIO GATEWAY.toml SPEED OUT.json socketcan vcan0

On ``udp_multicast``, run inside a network namespace whose only interface is loopback
(``udp_pair.py``); given an interface and channel (SocketCAN's ``vcan0``, in the VM), on that
bus (the gateway's config must name the same). It starts
the gateway, waits for its first ``GwStatus``, starts the controller and the rig at ``SPEED``
plant seconds per wall second, waits for the rig to end, then stops the controller and the
gateway with SIGTERM and writes what each said to ``OUT.json``; the rig records what it sent
and the commands it took (``rig.log`` beside ``OUT.json``). ``test_closed_loop.py`` judges.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import can
from udp_pair import BIN, GROUP, START_S, STATUS_ID, loopback_only

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run as a script: tests/
from waiting import until


def _status_heard(listener: can.BusABC) -> bool:
    message = listener.recv(0.5)
    return message is not None and message.arbitration_id == STATUS_ID


def main(
    scenario: str,
    config: str,
    speed: str,
    out: str,
    interface: str = "udp_multicast",
    channel: str = GROUP,
) -> None:
    if interface == "udp_multicast":
        loopback_only()
    bus_arguments = ["-i", interface, "-c", channel, "--speed", speed]
    record = Path(out).with_name("rig.log")
    with can.Bus(interface=interface, channel=channel) as listener:
        gateway = subprocess.Popen(
            [str(BIN / "railobs-gateway"), "--config", config, "--log-json"],
            stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        up = until(lambda: _status_heard(listener) or gateway.poll() is not None,
                   START_S, poll_s=0.0) and gateway.poll() is None  # fmt: skip
    if not up:  # it refused its configuration, or never spoke: nothing to run
        gateway.kill()
        Path(out).write_text(
            json.dumps({"gateway_up": False, "gateway": [gateway.wait(), gateway.communicate()[1]]})
        )
        return
    controller = subprocess.Popen(
        [str(BIN / "railobs-sim"), "controller", scenario, *bus_arguments],
        stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    rig = subprocess.Popen(
        [str(BIN / "railobs-sim"), "rig", scenario, "--closed-loop", "--record", str(record),
         *bus_arguments],
        stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    _, rig_stderr = rig.communicate(timeout=60.0 / float(speed) + START_S)
    controller.send_signal(signal.SIGTERM)
    _, controller_stderr = controller.communicate(timeout=START_S)
    gateway.send_signal(signal.SIGTERM)
    _, gateway_stderr = gateway.communicate(timeout=START_S)
    Path(out).write_text(
        json.dumps(
            {
                "gateway_up": up,
                "rig": [rig.returncode, rig_stderr],
                "controller": [controller.returncode, controller_stderr],
                "gateway": [gateway.returncode, gateway_stderr],
            }
        ),
        encoding="utf-8",
    )


if __name__ == "__main__":
    main(*sys.argv[1:])
