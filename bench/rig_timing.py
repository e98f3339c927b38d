"""How closely the rig emulator keeps each frame's cycle time, against a bare sender.

Measured on python-can's virtual bus, in process, on this host: the kernel
here has no CAN, and the VM that gives the system tests a real vcan0 runs
under software emulation, far too slow for timing (``tests/system`` checks
correctness there with loose tolerances). Two stamps per frame, both
``time.monotonic()``: as it leaves the sender (what a SocketCAN send hands
the kernel at once) and as a receiver thread in the same process takes it
(which adds that thread's own wake-up delays, under the same interpreter lock).

- baseline: a loop that sends the same frames on the same monotonic
  deadlines with nothing else to do (no plant, no sensors, no encoding);
- rig: ``RigEmulator`` on paper 1's scenario, stepping the plant and
  sampling the sensors between frames.

Per frame: the mean period's error and the p99 period's deviation from
nominal, in %; then the rig's p99 deviation as a ratio of the baseline's.
Targets: mean within 1 %, p99 within 20 % of nominal.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import heapq
import threading
import time
import tomllib

import can
import numpy as np

from railobs.canbus.database import load_database
from railobs_sim.rig import RigEmulator
from railobs_sim.scenario import load_scenario, parse_scenario, resolve

DURATION_S = 10.0
CHANNEL = "rig-timing-bench"


class Stamps(can.Listener):
    def __init__(self) -> None:
        self.by_id: dict[int, list[float]] = {}

    def on_message_received(self, msg: can.Message) -> None:
        self.by_id.setdefault(msg.arbitration_id, []).append(time.monotonic())


def bare_sender(bus: can.BusABC, periods: dict[int, float], sent: Stamps) -> None:
    due = [(0.0, frame_id, 0) for frame_id in periods]
    heapq.heapify(due)
    start = time.monotonic()
    while due:
        t, frame_id, k = heapq.heappop(due)
        if t > DURATION_S:
            break
        remaining = start + t - time.monotonic()
        if remaining > 0:
            time.sleep(remaining)
        message = can.Message(arbitration_id=frame_id, data=bytes(8), is_extended_id=False)
        bus.send(message)
        sent.on_message_received(message)
        heapq.heappush(due, ((k + 1) * periods[frame_id], frame_id, k + 1))


def measure(send: object) -> tuple[Stamps, Stamps]:
    """``(as sent, as received)`` stamps of what ``send(bus, sent_stamps)`` sends."""
    stamps, sent = Stamps(), Stamps()
    with (
        can.Bus(interface="virtual", channel=CHANNEL) as sender,
        can.Bus(interface="virtual", channel=CHANNEL) as receiver,
    ):
        notifier = can.Notifier(receiver, [stamps], timeout=0.005)
        send(sender, sent)  # type: ignore[operator]
        time.sleep(0.05)
        notifier.stop()
    return sent, stamps


def deviations(stamps: Stamps, periods: dict[int, float]) -> dict[int, tuple[float, float]]:
    result = {}
    for frame_id, period in periods.items():
        gaps = np.diff(np.array(stamps.by_id[frame_id]))
        mean = 100.0 * abs(gaps.mean() / period - 1.0)
        p99 = 100.0 * abs(np.percentile(gaps, 99) / period - 1.0)
        result[frame_id] = (mean, p99)
    return result


def main() -> None:
    database = load_database()
    scenario = load_scenario("paper1-case1")
    with can.Bus(interface="virtual", channel="probe") as bus:
        names = RigEmulator(scenario, bus).frame_periods_s
    periods = {database.get_message_by_name(n).frame_id: p for n, p in names.items()}

    bare_sent, bare_received = measure(lambda bus, sent: bare_sender(bus, periods, sent))

    def rig(bus: can.BusABC, sent: Stamps) -> None:
        path = resolve("paper1-case1")
        document = tomllib.loads(path.read_text(encoding="utf-8"))
        document["scenario"]["duration_s"] = DURATION_S
        scenario = parse_scenario(document, source=str(path))
        RigEmulator(scenario, bus, listener=sent).run(threading.Event())

    rig_sent, rig_received = measure(rig)
    print(f"rig timing, the first {DURATION_S:.0f} s of paper1-case1, "
          "python-can virtual bus in process, this host (targets: mean 1 %, p99 20 %)")  # fmt: skip
    for label, rig_stamps, bare_stamps in (
        ("as sent", rig_sent, bare_sent),
        ("as received by a thread", rig_received, bare_received),
    ):
        figures, baseline = deviations(rig_stamps, periods), deviations(bare_stamps, periods)
        print(f"  {label}:")
        print(
            f"  {'frame':18s} {'period':>8s} {'mean err':>9s} {'p99 dev':>8s} "
            f"{'bare p99':>9s} {'ratio':>6s}"
        )
        for name, period in names.items():
            frame_id = database.get_message_by_name(name).frame_id
            mean, p99 = figures[frame_id]
            _, bare = baseline[frame_id]
            print(
                f"  {name:18s} {1000 * period:6.1f}ms {mean:8.3f}% {p99:7.1f}% {bare:8.1f}% "
                f"{p99 / max(bare, 1e-9):5.1f}x"
            )


if __name__ == "__main__":
    main()
