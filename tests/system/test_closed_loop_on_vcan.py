"""The closed-loop brake (``tests/integration/test_closed_loop.py``) on real SocketCAN: the
four-axle rig ``--closed-loop``, the gateway with ``axles-ekf`` and the brake controller as
three processes on vcan0, in the VM at its pace. The controller acts only on the gateway's
frames; the stop completes; every frame is counted by its receiver and candump records them
all; ``cantools decode`` reads the vehicle speed the controller acted on and the commands it
sent."""

from __future__ import annotations

import sys
from pathlib import Path

from bus_tools import IN_VM, Candump

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "integration"))

from test_closed_loop import cantools_decode, exit_counters, judge_trio, number, run_trio

SPEED = 0.05 if IN_VM else 0.5
"""Plant seconds per wall second: in the emulated guest, three processes and candump on its
cores (a stop of ~4 s takes ~80 s), the plant integrated coarsely there. With the brake
test's tight tolerances the rig fell behind its plant's time in the guest (at a twentieth,
0.035x), the controller ran out its scenario ahead of it, and the stop never came."""
RATE_HZ = 100.0 if IN_VM else 500.0
"""The gateway's loop (wall clock; its least)."""


def test_the_brake_acts_on_the_gateways_frames_on_vcan_and_every_frame_is_counted(
    tmp_path: Path,
) -> None:
    bus = 'interface = "socketcan"\nchannel = "vcan0"\n'
    loop = f"rate_hz = {RATE_HZ}\ntime_scale = {SPEED}\n"
    with Candump(tmp_path / "bus.log") as candump:
        said = run_trio(tmp_path, [], bus, loop, SPEED, "socketcan", "vcan0", coarse=IN_VM)
        assert said["gateway_up"], said["gateway"]
        rig, controller, gateway = (said[p][1] for p in ("rig", "controller", "gateway"))
        sent = (
            number(r"rig: sent (\d+) frames", rig)
            + number(r"sent (\d+) commands", controller)
            + exit_counters(gateway)["can_published"]
        )
        candump.stop(expected_lines=sent)
        lines = candump.lines()
    judge_trio(said)
    assert len(lines) == sent  # what the three sent, and nothing else, was on the bus

    decoded = cantools_decode(lines)
    for frame in ("GwVehicleSpeed(", "CtrlTorqueCommand12(", "CtrlTorqueCommand34(",
                  "RigBodyAcceleration(", "GwStatus("):  # fmt: skip
        assert any(frame in line for line in decoded), frame
    # the controller heard at least the vehicle speeds candump recorded
    heard = number(r"received (\d+) frames", controller)
    speeds = sum(" GwVehicleSpeed(" in line for line in decoded)
    assert 0 < speeds <= heard
